"""The benchmark's PNG plots: learning curves in one panel per group of rows, and global search by N.

The panels come from the rows' specs (:data:`~gan_transfer.benchmark.specs.GROUPS`): each group that
ran gets a panel with its rows, the rows they are paired with (``versus``) and the reference rows.
:func:`replot` redraws a results folder from its raw CSV without running anything.
"""

from __future__ import annotations

import csv
import gzip
import json
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from gan_transfer.benchmark import figures
from gan_transfer.benchmark import metrics as mt
from gan_transfer.benchmark.plotstyle import curve_styles
from gan_transfer.benchmark.specs import GROUPS, METHOD_SPECS, REFERENCES, MethodSpec

#: Thesis table 7.2 (global search), by number of samples.
THESIS_SEARCH = {1: 0.2123, 10: 0.2738, 1000: 0.2801, 5000: 0.2832, 10_000: 0.2902, 100_000: 0.2932}
#: The thesis's threshold on its rolling-20 curve.
THRESHOLD = 0.32


def specs_of(names: Sequence[str], specs: Mapping[str, MethodSpec] | Sequence[MethodSpec] | None) -> dict:
    """``{name: spec}`` for the rows named: from ``specs`` (a mapping or a list), else the registry."""
    given = {s.name: s for s in specs} if isinstance(specs, Sequence) else dict(specs or {})
    out = {}
    for n in names:
        spec = given.get(n) or METHOD_SPECS.get(n)
        out[n] = spec if spec is not None else MethodSpec(n, n)
    return out


def curve_groups(data: Mapping[str, Any], specs: Mapping[str, MethodSpec]) -> list[tuple[str, list[str]]]:
    """The panels of the curve plots: a title and the rows drawn in it (the references in each).

    :param data: the rows that ran (keys).
    :param specs: their specs.
    :return: ``[(title, rows)]`` in the order of :data:`GROUPS`.
    """
    refs = [n for n in REFERENCES if n in data]
    panels = []
    for group, info in GROUPS.items():
        members = [n for n in data if specs[n].group == group and n not in refs]
        if not members:
            continue
        paired = [specs[n].versus for n in members if specs[n].versus in data]
        names = list(dict.fromkeys([*refs, *members, *paired]))
        panels.append((info["title"], names))
    return panels or [(GROUPS["baselines"]["title"], refs or list(data))]


def _plot(path: Path, data: dict, specs: Mapping[str, MethodSpec], key: str, ylabel: str, opt: np.ndarray | None,
          groups: list[tuple[str, list[str]]], title: str) -> None:
    fig = curve_figure(data, specs, key, ylabel, opt, groups, title)
    figures.save_figure(fig, path, dpi=CURVE_DPI)


#: resolution of the curve plots and of the global-search plot
CURVE_DPI = 90
#: the range each plotted quantity can take (a band is clipped to it): success and its fraction of the optimum are
#: probabilities, the shaped return is in [0, 1]; the online reward may be a failure penalty below 0
BOUNDS = {"success": (0.0, 1.0), "shaped": (0.0, 1.0), "online": (-1.0, 1.0)}


def curve_figure(data: dict, specs: Mapping[str, MethodSpec], key: str, ylabel: str, opt: np.ndarray | None,
                 groups: list[tuple[str, list[str]]], title: str, n_boot: int = 1000) -> Any:
    """One curve plot as a matplotlib figure: a panel per group, the mean over maps x seeds of every row with
    its 95 % bootstrap band (clipped to the quantity's range), legends to the right of the data.

    :param data: ``{method: {"grid", key: [M, S, T]}}``.
    :param specs: the rows' specs.
    :param key: ``"success"``, ``"shaped"`` or ``"online"``.
    :param ylabel: the y axis.
    :param opt: each map's optimum to divide by (``None``: the raw value).
    :param groups: :func:`curve_groups`' panels.
    :param title: the figure's title.
    :param n_boot: bootstrap replicates of the bands.
    :return: the figure (not yet saved).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    # styles follow the registry's order, so a row looks the same in every panel and plot
    order = [*METHOD_SPECS, *[n for n in data if n not in METHOD_SPECS]]
    styles = curve_styles(order, max(len(d["grid"]) for d in data.values()))
    cols = 1 if len(groups) <= 2 else 2
    n_rows = (len(groups) + cols - 1) // cols
    # constrained layout leaves room for the figure's title and for the legends beside the panels
    fig, axes = plt.subplots(n_rows, cols, figsize=(11.5 * cols, 4.4 * n_rows + 0.6), squeeze=False,
                             layout="constrained")
    for ax in axes.flat[len(groups):]:
        ax.set_visible(False)
    bounds = (0.0, 1.0) if opt is not None else BOUNDS.get(key)
    for ax, (panel, names) in zip(axes.flat, groups):
        for name in names:
            if name not in data or np.isnan(data[name][key]).all():
                continue  # a row without this curve (global search has no online reward)
            y = data[name][key]
            if opt is not None:
                y = y / opt[:, None, None]
            mean, lo, hi = mt.bootstrap_band(y, n_boot=n_boot, bounds=bounds)
            grid = data[name]["grid"] / 1000
            label = specs[name].label + (" (yardstick, not a competitor)" if specs[name].yardstick else "")
            ax.plot(grid, mean, label=label, **styles[name])
            if lo is not None:
                ax.fill_between(grid, lo, hi, color=styles[name]["color"], alpha=0.12, linewidth=0)
        if key in ("success", "online") and opt is None:
            ax.axhline(THRESHOLD, color="grey", ls=(0, (1, 3)), lw=1, label="thesis threshold 0.32", zorder=1)
        ax.set_title(figures.wrap_label(panel, 70), fontsize=10)
        ax.set_xlabel("timesteps (thousands)")
        ax.set_ylabel(ylabel)
        ax.grid(alpha=0.3)
        figures.legend_outside(ax)
    fig.suptitle(figures.wrap_label(title, 150), fontsize=11)
    return fig


def _plot_search(path: Path, curves: dict[str, tuple[Sequence[int], np.ndarray, np.ndarray]], title: str) -> None:
    figures.save_figure(search_figure(curves, title), path, dpi=CURVE_DPI)


def search_figure(curves: dict[str, tuple[Sequence[int], np.ndarray, np.ndarray]], title: str) -> Any:
    """The global-search plot as a figure (not yet saved).

    :param curves: ``{label: (N values, mean success scored by rollouts, mean success scored exactly)}``.
    :param title: its title.
    :return: the figure.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(9.5, 4.8), layout="constrained")
    for (lab, (ns, rollout, exact)), colour in zip(curves.items(), ("tab:blue", "tab:orange", "tab:green")):
        ax.plot(ns, rollout, "o-", color=colour, label=f"{lab}, scored by rollouts")
        ax.plot(ns, exact, "s--", color=colour, label=f"{lab}, scored exactly (not counted)")
    ax.plot(list(THESIS_SEARCH), list(THESIS_SEARCH.values()), "k^:", label="thesis table 7.2")
    ax.set_xscale("log")
    ax.set_xlabel("tables sampled (N)")
    ax.set_ylabel("exact success of the chosen table")
    ax.set_title(title, fontsize=10)
    ax.grid(alpha=0.3)
    figures.legend_outside(ax)
    return fig


def write_plots(out: Path, data: dict, opt: np.ndarray, preset_name: str,
                search: dict[str, tuple[Sequence[int], np.ndarray, np.ndarray]],
                specs: Mapping[str, MethodSpec] | Sequence[MethodSpec] | None = None) -> list[Path]:
    """Draw the curve plots and the global-search plot of a results folder.

    :param out: the results folder.
    :param data: ``{method: {"grid": [T], "success" | "shaped" | "online": [M, S, T]}}``.
    :param opt: each map's exact optimum under the 0/1 reward, ``[M]``.
    :param preset_name: named in the titles.
    :param search: ``{search method: (N values, mean rollout-scored success, mean exactly scored success)}``.
    :param specs: the rows' specs (default: the registry's, by name).
    :return: the PNG paths written.
    """
    specs = specs_of([*data, *search], specs)
    n_maps, n_seeds = next(iter(data.values()))["success"].shape[:2]
    band = ("band = 95 % bootstrap interval of the mean over maps x seeds" if n_maps * n_seeds >= mt.MIN_INTERVAL_RUNS
            else f"no band: fewer than {mt.MIN_INTERVAL_RUNS} runs")
    setting = f"{preset_name} preset, {n_maps} maps x {n_seeds} seeds: mean over maps x seeds, {band}"
    groups = curve_groups(data, specs)
    plots = []
    for key, fname, ylabel, o, what in (
            ("success", "curves_success.png", "exact greedy success", None, "Exact greedy success"),
            ("success", "curves_fraction_of_optimum.png", "success / map's optimum", opt,
             "Exact greedy success as a fraction of each map's optimum"),
            ("shaped", "curves_shaped_return.png", "exact greedy return (inverse-steps reward)", None,
             "Exact greedy return under the shaped inverse-steps reward"),
            ("online", "curves_online_reward.png", "online reward (rolling 20 episodes)", None,
             "Online reward while learning (rolling mean of 20 episodes)")):
        path = out / fname
        _plot(path, data, specs, key, ylabel, o, groups, f"{what} ({setting})")
        plots.append(path)
    curves = {(specs[n].short or n): c for n, c in search.items()}
    if curves:
        path = out / "search_by_n.png"
        _plot_search(path, curves, f"Global search: the best of N sampled tables\n({preset_name} preset, "
                                   f"{n_maps} maps x {n_seeds} seeds, mean)")
        plots.append(path)
    return plots


def _read_curves(raw: Path) -> tuple[list[str], dict[str, dict[str, np.ndarray]]]:
    """The map ids and ``{method: {"grid", "success", "shaped", "online"}}`` of a raw ``curves.csv[.gz]``."""
    with (gzip.open(raw, "rt", newline="") if raw.suffix == ".gz" else open(raw, newline="")) as fh:
        rows = list(csv.DictReader(fh))
    if not rows:
        raise ValueError(f"{raw} has no rows")
    ids = list(dict.fromkeys(r["map_id"] for r in rows))
    data: dict[str, dict[str, np.ndarray]] = {}
    for name in dict.fromkeys(r["method"] for r in rows):
        mine = [r for r in rows if r["method"] == name]
        grid = np.array(sorted({int(r["timestep"]) for r in mine}))
        seeds = sorted({int(r["seed"]) for r in mine})
        d = {k: np.full((len(ids), len(seeds), len(grid)), np.nan) for k in ("success", "shaped", "online")}
        m_of, s_of, t_of = ({v: i for i, v in enumerate(x)} for x in (ids, seeds, grid.tolist()))
        for r in mine:
            at = (m_of[r["map_id"]], s_of[int(r["seed"])], t_of[int(r["timestep"])])
            for k, col in (("success", "success"), ("shaped", "shaped_return"), ("online", "online_reward")):
                d[k][at] = float(r[col]) if r[col] not in ("", "nan") else np.nan  # empty: no such value
        data[name] = {"grid": grid, **d}
    return ids, data


def _specs_from_config(config: dict) -> dict[str, MethodSpec]:
    """The rows' specs as config.json records them (the registry's where it does not)."""
    out = {}
    for name, row in (config.get("rows") or {}).items():
        settings = {k: v for k, v in row.get("settings", {}).items() if k != "q_settings"}
        settings["beats"] = tuple(tuple(b) for b in settings.get("beats", ()))
        try:
            out[name] = MethodSpec(**settings)
        except (TypeError, ValueError):  # a folder of another version: fall back to the registry
            continue
    return out


def replot(folder: str | Path) -> list[Path]:
    """Redraw a results folder's PNG plots from its raw files, without running anything.

    Reads ``curves.csv`` (or ``curves.csv.gz``), ``search.csv`` and ``config.json``, as written by
    :func:`~gan_transfer.benchmark.run_benchmark`.

    :param folder: the results folder.
    :return: the PNG paths written.
    """
    from gan_transfer.envs.model import optimal_value

    out = Path(folder)
    config = json.loads((out / "config.json").read_text())
    raw = out / "curves.csv"
    if not raw.is_file():
        raw = out / "curves.csv.gz"
    if not raw.is_file():
        raise ValueError(f"{out} has no curves.csv or curves.csv.gz to plot from")
    ids, data = _read_curves(raw)
    search: dict[str, tuple[list[int], np.ndarray, np.ndarray]] = {}
    if (out / "search.csv").is_file():
        with open(out / "search.csv", newline="") as fh:
            for r in csv.reader(list(fh)[1:]):
                ns, rollout, exact = search.setdefault(r[0], ([], [], []))
                ns.append(int(r[1]))
                rollout.append(float(r[2]))
                exact.append(float(r[6]) if r[6] else np.nan)
        search = {n: (ns, np.array(ro), np.array(ex)) for n, (ns, ro, ex) in search.items()}
    opt = optimal_value(ids, "sparse", int(config["job"]["max_steps"]))
    return write_plots(out, data, opt, str(config["preset"]["name"]), search, _specs_from_config(config))
