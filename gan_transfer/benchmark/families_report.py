"""The families benchmark's cross-family report: regret per row, ratios over the yardstick, plain words, plots.

Per run (a layout and a seed) the *regret* is the area between the optimum's exact success (reaching the goal
within the family's step limit, :func:`gan_transfer.families.exact.optimal_value`) and the greedy policy's exact
success, over the evaluation grid (trapezoids), divided by the budget: the mean shortfall per step, 0 for a run
that is optimal from its first step. MiniGrid's return is reported beside it the same way (regret of the return).
A row's regret over the yardstick's is the ratio of their means over the same runs; its 95 % interval is a paired
bootstrap over layouts (a layout's seeds stay together, both rows resampled with the same layouts).

The layout prior's row (``prior``) is also compared with the exact-posterior planner's and PSRL's regret, and the
report says in plain words whether its targets hold (:func:`prior_target_lines`). ``summary.csv`` gains those
columns (every row's regret over ``posterior_planner``'s and ``psrl``'s) when a family of the report ran the prior
row; a report without it keeps the columns it had.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from gan_transfer.outputs import write_text_atomic

#: rows whose regret is compared with the yardstick's in the plain-words verdict
POSTERIOR_ROWS = ("psrl", "posterior_planner")
#: the model-free rows whose best sets the budget rule (reach :data:`BUDGET_FRACTION` of the optimum)
MODEL_FREE_ROWS = ("vanilla", "optimistic", "ucb")
BUDGET_FRACTION = 0.9
#: the layout prior's row, and the rows its regret is compared with beside the yardstick
PRIOR_ROW = "prior"
PRIOR_REFERENCES = ("posterior_planner", "psrl")
#: the prior's targets where PSRL or the exact-posterior planner is below the yardstick: at most these ratios
PRIOR_OVER_POSTERIOR_PLANNER = 1.1
PRIOR_OVER_YARDSTICK = 0.8
#: the example family's target: the interval of the prior's regret over PSRL's ends at or below this
PRIOR_OVER_PSRL_EXAMPLE = 1.0


def first_reach(grid: np.ndarray, curve: np.ndarray, fraction: float = BUDGET_FRACTION) -> int | None:
    """The first grid point at which a mean curve (success / optimum) reaches ``fraction``; ``None`` if never."""
    hit = np.flatnonzero(curve >= fraction)
    return int(grid[hit[0]]) if hit.size else None


def run_regret(grid: np.ndarray, curves: np.ndarray, optimum: np.ndarray) -> np.ndarray:
    """``[M]`` the area between ``optimum [M]`` and ``curves [M, T]`` over ``grid [T]``, per step of the budget."""
    gap = optimum[:, None] - curves
    widths = np.diff(grid.astype(np.float64))
    return ((gap[:, 1:] + gap[:, :-1]) * 0.5 * widths).sum(axis=1) / float(grid[-1])


def paired_ratio(num: np.ndarray, den: np.ndarray, n_boot: int, seed: int = 0) -> tuple[float, float, float]:
    """``mean(num) / mean(den)`` and its 95 % paired bootstrap interval over layouts.

    :param num: ``[M, S]`` regrets of a row (layouts x seeds).
    :param den: ``[M, S]`` the yardstick's, on the same runs.
    :return: ``(ratio, low, high)``; nan where the yardstick's mean is 0.
    """
    rng = np.random.default_rng(seed)
    a, b = num.mean(axis=1), den.mean(axis=1)
    idx = rng.integers(0, len(a), size=(int(n_boot), len(a)))
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = a.mean() / b.mean() if b.mean() > 0 else np.nan
        boot = a[idx].mean(axis=1) / b[idx].mean(axis=1)
    boot = boot[np.isfinite(boot)]
    if boot.size == 0:
        return float(ratio), np.nan, np.nan
    return float(ratio), float(np.quantile(boot, 0.025)), float(np.quantile(boot, 0.975))


def load_family(run: Any, rows: Sequence[str]) -> dict[str, dict[str, np.ndarray]]:
    """Every row's ``[M, S]`` regrets (success and return) of one family's folder, from its result files."""
    from gan_transfer.benchmark.family_results import read_row_result, result_path, row_expect

    expect = getattr(run, "expect", None)
    if expect is None:  # a run not made by run_family (the report's script): its bounds from the family's model
        expect = row_expect(run.family, list(run.layout_ids), run.layout_ids, run.grid)
    opt_success, opt_return = expect.success_max, expect.return_max
    out: dict[str, dict[str, np.ndarray]] = {}
    for name in rows:
        chash = run.hashes.get(name)
        if chash is None:
            continue
        per_seed = []
        for s in range(1000):
            # a damaged file is refused naming it (a run of the benchmark recomputes it)
            res = read_row_result(result_path(run.folder, name, s), chash, expect)
            if res is None:
                break
            per_seed.append(res)
        if not per_seed:
            continue
        success = np.stack([r["success"] for r in per_seed], axis=1)  # [M, S, T]
        returns = np.stack([r["returns"] for r in per_seed], axis=1)
        m, n_seeds, t = success.shape
        out[name] = {
            "success": run_regret(run.grid, success.reshape(m * n_seeds, t), np.repeat(opt_success, n_seeds)
                                  ).reshape(m, n_seeds),
            "return": run_regret(run.grid, returns.reshape(m * n_seeds, t), np.repeat(opt_return, n_seeds)
                                 ).reshape(m, n_seeds),
            "final": success[:, :, -1] / np.maximum(opt_success[:, None], 1e-12),
            "curve": (success / np.maximum(opt_success[:, None, None], 1e-12)).mean(axis=(0, 1)),
            "seconds": np.array([float(r["seconds"]) for r in per_seed]).mean(),
        }
    return out


def _common(row: dict[str, np.ndarray], ref: dict[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """The two rows' ``[M, S]`` success regrets on the seeds both ran (seeds ``0 .. S - 1``)."""
    n = min(row["success"].shape[1], ref["success"].shape[1])
    return row["success"][:, :n], ref["success"][:, :n]


def _verdict(name: str, ratio: tuple[float, float, float]) -> str:
    r, lo, hi = ratio
    if not np.isfinite(hi):
        return f"{name}: no interval (the yardstick's regret is 0)"
    if hi < 1:
        return (f"{name}'s regret is {r:.2f}x the yardstick's [{lo:.2f}, {hi:.2f}]: below 1, the family's "
                "distribution carries knowledge that planning alone lacks")
    if lo > 1:
        return (f"{name}'s regret is {r:.2f}x the yardstick's [{lo:.2f}, {hi:.2f}]: above 1, the distribution does "
                "worse here than planning on free unknown cells")
    return (f"{name}'s regret is {r:.2f}x the yardstick's [{lo:.2f}, {hi:.2f}]: the interval holds 1, so no "
            "knowledge beyond planning alone is shown here")


Ratio = tuple[float, float, float]


def _ratio_text(ratio: Ratio) -> str:
    return "n/a" if not np.isfinite(ratio[0]) else f"{ratio[0]:.2f} [{ratio[1]:.2f}, {ratio[2]:.2f}]"


def _target_text(what: str, ratio: Ratio, target: float) -> str:
    r, lo, hi = ratio
    if not np.isfinite(r):
        return f"{what} at most {target}x: not judged (no ratio)"
    if not np.isfinite(hi):
        return f"{what} at most {target}x: {'met' if r <= target else 'NOT met'} ({r:.2f}, no interval)"
    if hi <= target:
        return f"{what} at most {target}x: met, and shown ({_ratio_text(ratio)}: the whole interval is at most it)"
    if r <= target:
        return (f"{what} at most {target}x: met by the estimate but not shown ({_ratio_text(ratio)}: the interval "
                f"reaches above {target})")
    return f"{what} at most {target}x: NOT met ({_ratio_text(ratio)})"


def prior_target_lines(over: dict[str, Ratio], room: dict[str, Ratio], example: bool) -> list[str]:
    """The layout prior's ratios and whether its targets hold, in plain words.

    :param over: the prior's regret over each reference's (``model_based``, ``posterior_planner``, ``psrl``).
    :param room: PSRL's and the exact-posterior planner's regret over the yardstick's (``psrl``,
        ``posterior_planner``): where one's interval lies below 1 the family leaves room for a prior, and the
        targets are the prior's regret at most :data:`PRIOR_OVER_POSTERIOR_PLANNER` x the exact-posterior planner's
        and at most :data:`PRIOR_OVER_YARDSTICK` x the yardstick's.
    :param example: the example family, whose target is at most PSRL's regret (the interval's upper end at
        :data:`PRIOR_OVER_PSRL_EXAMPLE` or below).
    :return: report lines (markdown bullets).
    """
    nan = (np.nan, np.nan, np.nan)
    lines = [f"- The layout prior's regret is {_ratio_text(over.get('model_based', nan))} x the yardstick's, "
             f"{_ratio_text(over.get('posterior_planner', nan))} x the exact-posterior planner's and "
             f"{_ratio_text(over.get('psrl', nan))} x PSRL's (95 % paired intervals)."]
    below = [n for n, (_, _, hi) in room.items() if np.isfinite(hi) and hi < 1]
    if below:
        names = " and ".join({"psrl": "PSRL", "posterior_planner": "the exact-posterior planner"}[n] for n in below)
        lines.append(f"- Targets (here {names} {'is' if len(below) == 1 else 'are'} below the yardstick, so the "
                     "family leaves room for a prior): "
                     + _target_text("the exact-posterior planner's regret", over.get("posterior_planner", nan),
                                    PRIOR_OVER_POSTERIOR_PLANNER) + "; "
                     + _target_text("the yardstick's regret", over.get("model_based", nan), PRIOR_OVER_YARDSTICK)
                     + ".")
    elif room:
        lines.append("- Targets: neither PSRL nor the exact-posterior planner is below the yardstick here (no "
                     "interval below 1), so the family shows no room for a prior and the prior has no ratio target.")
    if example:
        r, lo, hi = over.get("psrl", nan)
        met = np.isfinite(hi) and hi <= PRIOR_OVER_PSRL_EXAMPLE
        lines.append(f"- The example family's target, at most PSRL's regret (the interval's upper end at "
                     f"{PRIOR_OVER_PSRL_EXAMPLE} or below): {'met' if met else 'NOT met'} "
                     f"({_ratio_text((r, lo, hi))}).")
    return lines


def write_families_report(out: str | Path, runs: Sequence[Any], rows: Sequence[str], n_boot: int = 2000) -> Path:
    """Write ``<out>/report.md``, ``<out>/summary.csv`` and ``<out>/families_ratios.png`` from the runs' folders.

    :param out: the parent folder of the families' folders.
    :param runs: :class:`~gan_transfer.benchmark.families.FamilyRun` of each family (their result files are read).
    :param rows: the rows reported.
    :param n_boot: bootstrap replicates.
    :return: the report's path.
    """
    from gan_transfer.benchmark.families import EXAMPLE_FAMILY, YARDSTICK

    out = Path(out)
    loaded = [load_family(run, rows) for run in runs]
    with_prior = any(PRIOR_ROW in data for data in loaded)
    lines = ["# Families benchmark", "",
             "Regret of the greedy policy's exact success within the family's step limit (area between the optimum "
             "and the curve over the evaluation grid, per step of the budget; lower is better), MiniGrid's return "
             "regret beside it; ratios over the MODEL-BASED yardstick with 95 % paired bootstrap intervals over "
             "layouts. Each row's label says whether its Q-learning settings were tuned on the family's validation "
             "layouts (tune-baselines --family) or are the tuned-vanilla settings of FrozenLake.", ""]
    csv = ["family,size,row,layouts,seeds,budget,regret_success,regret_return,final_fraction,ratio,ratio_low,"
           "ratio_high,seconds_per_seed,reaches_0.9_at"
           + "".join(f",ratio_{r},ratio_{r}_low,ratio_{r}_high" for r in PRIOR_REFERENCES if with_prior)]
    plot: list[tuple[str, str, tuple[float, float, float]]] = []
    curves: dict[str, tuple[np.ndarray, dict[str, np.ndarray]]] = {}
    for run, data in zip(runs, loaded):
        key = f"{run.family.name} {run.size}x{run.size}"
        curves[key] = (run.grid, {name: d["curve"] for name, d in data.items()})
        budget = int(run.grid[-1])
        lines += [f"## {key}", "", f"{len(run.layout_ids)} held-out layouts, budget {budget:,} steps, grid of "
                  f"{len(run.grid)} points. Folder `{run.folder}`.", "",
                  "| row | seeds | regret (success) | regret (return) | final success / optimum | regret / "
                  f"yardstick's [95 %] | s per seed | mean reaches {BUDGET_FRACTION} of the optimum at |",
                  "|---|---|---|---|---|---|---|---|"]
        ref = data.get(YARDSTICK)
        for name, d in data.items():
            n_seeds = d["success"].shape[1]
            ratio = (np.nan, np.nan, np.nan)
            if ref is not None:
                ratio = paired_ratio(*_common(d, ref), n_boot)
            text = "n/a" if not np.isfinite(ratio[0]) else f"{ratio[0]:.2f} [{ratio[1]:.2f}, {ratio[2]:.2f}]"
            reach = first_reach(run.grid, d["curve"])
            when = "not within the budget" if reach is None else f"{reach:,}"
            lines.append(f"| {run.labels.get(name, name)} | {n_seeds} | {d['success'].mean():.4f} | "
                         f"{d['return'].mean():.4f} | {d['final'].mean():.3f} | {text} | {d['seconds']:.1f} | "
                         f"{when} |")
            csv.append(f"{run.family.name},{run.size},{name},{len(run.layout_ids)},{n_seeds},{budget},"
                       f"{d['success'].mean():.6g},{d['return'].mean():.6g},{d['final'].mean():.6g},{ratio[0]:.6g},"
                       f"{ratio[1]:.6g},{ratio[2]:.6g},{d['seconds']:.3g},{'' if reach is None else reach}"
                       + "".join(",{:.6g},{:.6g},{:.6g}".format(*(paired_ratio(*_common(d, data[r]), n_boot)
                                                                    if r in data else (np.nan,) * 3))
                                 for r in PRIOR_REFERENCES if with_prior))
            if (name in POSTERIOR_ROWS or name == PRIOR_ROW) and np.isfinite(ratio[0]):
                plot.append((key, name, ratio))
        lines.append("")
        free = {n: first_reach(run.grid, data[n]["curve"]) for n in MODEL_FREE_ROWS if n in data}
        reached = [t for t in free.values() if t is not None]
        if free and not reached:
            lines.append(f"- Budget: no model-free row's mean reaches {BUDGET_FRACTION} of the optimum within "
                         f"{budget:,} steps, so this budget is shorter than the rule's (the best model-free row at "
                         f"{BUDGET_FRACTION} of the optimum); the Q-learning rows' figures are of a short budget.")
        elif reached:
            lines.append(f"- Budget: the best model-free row's mean reaches {BUDGET_FRACTION} of the optimum at step "
                         f"{min(reached):,} of {budget:,}.")
        for name in POSTERIOR_ROWS:
            if name in data and ref is not None:
                a, b = _common(data[name], ref)
                lines.append("- " + _verdict(name, paired_ratio(a, b, n_boot))
                             + (f" (on the {a.shape[1]} seeds both ran)" if a.shape != ref["success"].shape else ""))
        if PRIOR_ROW in data:
            refs = {r: data[r] for r in (YARDSTICK, *PRIOR_REFERENCES) if r in data}
            over = {r: paired_ratio(*_common(data[PRIOR_ROW], d), n_boot) for r, d in refs.items()}
            room = {r: paired_ratio(*_common(data[r], ref), n_boot) for r in POSTERIOR_ROWS
                    if r in data and ref is not None}
            lines += prior_target_lines(over, room, run.family.name == EXAMPLE_FAMILY.split(":")[-1])
        lines.append("")
    write_text_atomic(out / "summary.csv", "\n".join(csv) + "\n")
    _plots(out, plot, curves)
    plotted = "PSRL's, the exact-posterior planner's and the layout prior's" if with_prior else \
        "PSRL's and the exact-posterior planner's"
    lines += [f"Plots: `families_ratios.png` ({plotted} regret over the yardstick's), "
              "`families_curves.png` (mean success / optimum over the grid).", ""]
    return write_text_atomic(out / "report.md", "\n".join(lines))


def _plots(out: Path, ratios: list[tuple[str, str, tuple[float, float, float]]],
           curves: dict[str, tuple[np.ndarray, dict[str, np.ndarray]]]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 0.5 + 0.45 * max(1, len(ratios))))
    for i, (_key, name, (r, lo, hi)) in enumerate(ratios):
        ax.errorbar([r], [i], xerr=[[r - lo], [hi - r]] if np.isfinite(lo) else None, fmt="o",
                    color={"psrl": "C0", PRIOR_ROW: "C2"}.get(name, "C1"))
    ax.set_yticks(range(len(ratios)), [f"{k}: {n}" for k, n, _ in ratios])
    ax.axvline(1.0, color="grey", lw=1, ls="--")
    ax.set_xlabel("regret / MODEL-BASED yardstick's regret (95 % paired bootstrap)")
    fig.tight_layout()
    fig.savefig(out / "families_ratios.png", dpi=110)
    plt.close(fig)
    n = max(1, len(curves))
    fig, axes = plt.subplots(1, n, figsize=(3.2 * n, 2.8), squeeze=False)
    for ax, (key, (grid, rows)) in zip(axes[0], curves.items()):
        for name, curve in rows.items():
            ax.plot(grid, curve, label=name)
        ax.set_xscale("symlog", linthresh=100)
        ax.set_title(key, fontsize=8)
        ax.set_xlabel("timesteps (linear to 100, then log)")
    axes[0][0].set_ylabel("success / optimum")
    axes[0][-1].legend(fontsize=6)
    fig.tight_layout()
    fig.savefig(out / "families_curves.png", dpi=110)
    plt.close(fig)
