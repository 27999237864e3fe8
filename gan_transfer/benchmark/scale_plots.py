"""The ``scale`` benchmark's plots against map size: regret, its ratio to the best prior-free baseline, and
success at fixed budgets; one line per row with its 95 % interval as a band.

Drawn from :func:`gan_transfer.benchmark.scale_report.summarise_scale`'s figures; the styles are the
benchmark's (:mod:`gan_transfer.benchmark.plotstyle`), so a row looks the same here as in the curves.
"""

from __future__ import annotations

import textwrap
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from gan_transfer.benchmark import figures
from gan_transfer.benchmark.plotstyle import curve_styles
from gan_transfer.benchmark.specs import METHOD_SPECS


def _series(sizes: Mapping[int, Mapping[str, Any]], row: str, key: str) -> tuple[np.ndarray, np.ndarray, np.ndarray,
                                                                                   np.ndarray]:
    """``(sizes, value, low, high)`` of one row's figure, over the sizes where it ran."""
    pts = [(n, s["rows"][row][key]) for n, s in sizes.items() if row in s["rows"] and s["rows"][row].get(key)]
    if not pts:
        return (np.array([]),) * 4
    n, iv = zip(*pts)

    def col(key: str) -> np.ndarray:  # an end that was not computed (too few runs) leaves a gap
        return np.array([np.nan if i.get(key) is None else i[key] for i in iv], dtype=float)

    return np.array(n, dtype=float), col("value"), col("low"), col("high")


def _draw(ax: Any, sizes: Mapping[int, Mapping[str, Any]], rows: list[str], key: str, styles: dict,
          log: bool, bounds: tuple[float, float] = (0.0, np.inf)) -> None:
    for r in rows:
        x, y, lo, hi = _series(sizes, r, key)
        if not x.size or (log and not np.all(y > 0)):
            continue
        style = {k: v for k, v in styles[r].items() if k != "markevery"}
        ax.plot(x, y, label=r, **style)
        # a size without an interval (too few runs) leaves a gap in the band; the band stays in the possible range
        ax.fill_between(x, np.clip(lo, *bounds), np.clip(hi, *bounds), color=style["color"], alpha=0.12,
                        linewidth=0)
    if log:
        ax.set_yscale("log")
    ax.set_xticks(sorted(sizes))
    ax.set_xticklabels([f"{n}x{n}" for n in sorted(sizes)])
    ax.set_xlabel("map size")
    ax.grid(alpha=0.3, which="both")


def _legend(ax: Any) -> None:
    figures.legend_outside(ax)  # nothing drawn (a row that ran nowhere): no empty legend


#: resolution of the scale plots
SCALE_DPI = 90


def write_scale_plots(out: str | Path, summary: Mapping[str, Any]) -> list[Path]:
    """Draw ``regret_vs_size.png``, ``regret_ratio_vs_size.png`` and ``success_vs_size.png`` (atomically).

    :param out: the scale results folder.
    :param summary: :func:`~gan_transfer.benchmark.scale_report.summarise_scale`'s figures.
    :return: the PNG paths written.
    """
    out = Path(out)
    paths = []
    for name, fig in scale_figures(summary).items():
        paths.append(figures.save_figure(fig, out / name, dpi=SCALE_DPI))
    return paths


def scale_figures(summary: Mapping[str, Any]) -> dict[str, Any]:
    """The scale plots as figures (not yet saved), by file name.

    :param summary: :func:`~gan_transfer.benchmark.scale_report.summarise_scale`'s figures.
    :return: ``{"regret_vs_size.png": figure, ...}``.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    sizes = summary["sizes"]
    rows = list(dict.fromkeys(r for s in sizes.values() for r in s["rows"]))
    order = [*METHOD_SPECS, *[r for r in rows if r not in METHOD_SPECS]]
    styles = curve_styles(order, len(sizes))
    setting = ", ".join(f"{n}x{n}: {s['n_maps']} maps x {s['plan']['seeds']} seeds, {s['budget'] // 1000}k"
                        for n, s in sizes.items())
    figs: dict[str, Any] = {}

    fig, axes = plt.subplots(1, 2, figsize=(15, 4.8), layout="constrained")
    _draw(axes[0], sizes, rows, "regret", styles, log=True)
    axes[0].set_ylabel("regret over 0-budget (success x 1k steps, log)")
    axes[0].set_title("regret (each size at its own budget)")
    _draw(axes[1], sizes, rows, "regret_share", styles, log=False, bounds=(0.0, 1.0))
    axes[1].set_ylabel("regret / area of the optimum")
    axes[1].set_title("regret as a share of the optimum's area\n(1 - mean fraction of optimum)")
    axes[1].set_ylim(0, 1.02)
    _legend(axes[1])
    fig.suptitle(textwrap.fill(f"Regret against map size ({setting}); band = 95 % bootstrap interval", 150),
                 fontsize=9)
    figs["regret_vs_size.png"] = fig

    fig, ax = plt.subplots(figsize=(9.5, 4.8), layout="constrained")
    others = [r for r in rows if any(s["rows"][r].get("regret_ratio/best_prior_free") for s in sizes.values()
                                     if r in s["rows"])]
    _draw(ax, sizes, others, "regret_ratio/best_prior_free", styles, log=True)
    ax.axhline(1.0, color="grey", lw=1, ls="-", zorder=1)
    if 8 in sizes:
        ax.plot([8], [0.25], marker="*", color="black", ms=12, ls="none", label="8x8 target 0.25x")
    ax.set_ylabel("regret / best prior-free baseline's (log)")
    ax.set_title("Regret relative to the best prior-free baseline of each size", fontsize=10)
    _legend(ax)
    figs["regret_ratio_vs_size.png"] = fig

    points = sorted({p for s in sizes.values() for p in s["points"] if p < s["budget"]})
    panels = [(f"success@{p}", f"at {p // 1000}k timesteps", p) for p in points] + [("end", "at each size's budget",
                                                                                      None)]
    fig, axes = plt.subplots(1, len(panels), figsize=(4.6 * len(panels) + 2.5, 4.4), squeeze=False,
                             layout="constrained")
    for ax, (key, title, p) in zip(axes[0], panels):
        if key == "end":  # each size's own budget: rebuild the key per size
            view = {n: {**s, "rows": {r: {"end": v.get(f"success@{s['budget']}")} for r, v in s["rows"].items()}}
                    for n, s in sizes.items()}
            _draw(ax, view, rows, "end", styles, log=False, bounds=(0.0, 1.0))
        else:
            _draw(ax, {n: s for n, s in sizes.items() if p in s["points"]}, rows, key, styles, log=False,
                  bounds=(0.0, 1.0))
        ax.set_ylim(0, 1.05)
        ax.set_title(title)
        ax.set_ylabel("success / optimum")
    _legend(axes[0][-1])
    fig.suptitle(textwrap.fill(f"Success as a fraction of each map's optimum against map size ({setting})",
                               40 * len(panels)), fontsize=9)
    figs["success_vs_size.png"] = fig
    return figs
