"""The families benchmark's cross-family report: regret per row, ratios over the yardstick, plain words, plots.

Per run (a layout and a seed) the *regret* is the area between the optimum's exact success (reaching the goal
within the family's step limit, :func:`gan_transfer.families.exact.optimal_value`) and the greedy policy's exact
success, over the evaluation grid (trapezoids), divided by the budget: the mean shortfall per step, 0 for a run
that is optimal from its first step. MiniGrid's return is reported beside it the same way (regret of the return).
A row's regret over the yardstick's is the ratio of their means over the same runs; its 95 % interval is a paired
bootstrap over layouts (a layout's seeds stay together, both rows resampled with the same layouts).

The yardstick is the first row of :data:`~gan_transfer.benchmark.families.YARDSTICKS` that a family ran
(:func:`yardstick_of`): on MiniGrid the planner whose ties go forward first (``model_based_forward``, the order
chosen on validation layouts), on the example family ``model_based``. Where the yardstick is not ``model_based``,
every row's ratio over ``model_based`` (ties to the first action, turning before moving forward) stays beside it,
labelled, in the table, the plain words and ``summary.csv`` (``ratio_model_based``).

The layout prior's row (``prior``) is also compared with the posterior planners' (the exact one,
``exact_posterior_planner``, where the family ran it, and the Monte Carlo one on 32 draws, ``posterior_planner``) and
PSRL's regret, and the report says in plain words whether its targets hold (:func:`prior_target_lines`).
``summary.csv`` gains those columns (every row's regret over each reference's, :data:`PRIOR_REFERENCES`) when a
family of the report ran the prior row; a report without it keeps the columns it had.

One writer: each family's part of the report is kept in its folder (:data:`SECTION_FILE`), and the root files
(``report.md``, ``summary.csv``, the plots, each written atomically) are written under the root folder's lock from
every family folder's part, so two benchmarks of two families into one folder leave a report of both.
"""

from __future__ import annotations

import json
import warnings
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from gan_transfer.benchmark.figures import save_figure
from gan_transfer.outputs import write_text_atomic

#: each family folder's part of the root report, so a later benchmark of another family into the same folder
#: reports both (:func:`write_families_report`)
SECTION_FILE = "report_section.json"
SECTION_FORMAT = "gan_transfer.families_report_section/2"  # 2: summary.csv's yardstick columns
MAX_SECTION_BYTES = 16 << 20
#: seconds a benchmark waits for another to finish writing the root report (it takes seconds)
REPORT_LOCK_WAIT = 300.0
#: rows whose regret is compared with the yardstick's in the plain-words verdict
POSTERIOR_ROWS = ("psrl", "posterior_planner", "exact_posterior_planner")
#: what the plain words add to "the yardstick's" for each yardstick
YARDSTICK_NAMES = {"model_based": "", "model_based_forward": " (ties forward first)"}
#: how the plain words name the first-ties yardstick beside a stronger one
FIRST_TIES_NAME = "the ties-first yardstick's (turning before moving forward, as published before)"
#: panels per row of ``families_curves.png`` (one strip of eight was too narrow to read)
CURVE_COLUMNS = 4
#: the model-free rows whose best sets the budget rule (reach :data:`BUDGET_FRACTION` of the optimum)
MODEL_FREE_ROWS = ("vanilla", "optimistic", "ucb")
BUDGET_FRACTION = 0.9
#: the layout prior's row, and the rows its regret is compared with beside the yardstick
PRIOR_ROW = "prior"
PRIOR_REFERENCES = ("exact_posterior_planner", "posterior_planner", "psrl")
#: how the plain words name the reference rows
REFERENCE_NAMES = {"psrl": "PSRL", "posterior_planner": "the 32-draw posterior planner",
                   "exact_posterior_planner": "the exact posterior planner"}
#: the prior's targets where a posterior row is below the yardstick: at most these ratios (the first over each
#: posterior planner the family ran)
PRIOR_OVER_POSTERIOR_PLANNER = 1.1
PRIOR_OVER_YARDSTICK = 0.8
#: the example family's target: the interval of the prior's regret over PSRL's ends at or below this
PRIOR_OVER_PSRL_EXAMPLE = 1.0


def yardstick_of(rows: Sequence[str]) -> str | None:
    """The report's yardstick among a family's rows: the first of
    :data:`~gan_transfer.benchmark.families.YARDSTICKS` it ran, else ``None``."""
    from gan_transfer.benchmark.families import YARDSTICKS

    return next((r for r in YARDSTICKS if r in rows), None)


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


def prior_target_lines(over: dict[str, Ratio], room: dict[str, Ratio], example: bool,
                       yardstick: str = "model_based") -> list[str]:
    """The layout prior's ratios and whether its targets hold, in plain words.

    :param over: the prior's regret over each reference's (``model_based``, ``exact_posterior_planner``,
        ``posterior_planner``, ``psrl``; the exact row only where the family ran it).
    :param room: the posterior rows' regret over the yardstick's (:data:`POSTERIOR_ROWS`): where one's interval lies
        below 1 the family leaves room for a prior, and the targets are the prior's regret at most
        :data:`PRIOR_OVER_POSTERIOR_PLANNER` x each posterior planner's and at most :data:`PRIOR_OVER_YARDSTICK` x
        the yardstick's.
    :param example: the example family, whose target is at most PSRL's regret (the interval's upper end at
        :data:`PRIOR_OVER_PSRL_EXAMPLE` or below).
    :param yardstick: the report's yardstick (:func:`yardstick_of`), the key of ``over`` the targets read; where it is
        not ``model_based``, ``over["model_based"]`` is said beside it, labelled.
    :return: report lines (markdown bullets).
    """
    nan = (np.nan, np.nan, np.nan)
    first = "model_based"
    beside = f", {_ratio_text(over[first])} x {FIRST_TIES_NAME}" if yardstick != first and first in over else ""
    named = YARDSTICK_NAMES.get(yardstick, f" ({yardstick})")
    planners = [r for r in ("exact_posterior_planner", "posterior_planner") if r in over]
    if "posterior_planner" not in planners:  # said as before, n/a, where the family did not run it
        planners.append("posterior_planner")
    parts = [f"{_ratio_text(over.get(r, nan))} x {REFERENCE_NAMES[r]}'s" for r in planners]
    lines = [f"- The layout prior's regret is {_ratio_text(over.get(yardstick, nan))} x the yardstick's{named}"
             f"{beside}, {', '.join(parts)} and {_ratio_text(over.get('psrl', nan))} x PSRL's (95 % paired intervals)."]
    below = [n for n, (_, _, hi) in room.items() if np.isfinite(hi) and hi < 1]
    if below:
        said = [REFERENCE_NAMES[n] for n in below]
        names = said[0] if len(said) == 1 else ", ".join(said[:-1]) + " and " + said[-1]
        targets = [_target_text(f"{REFERENCE_NAMES[r]}'s regret", over.get(r, nan), PRIOR_OVER_POSTERIOR_PLANNER)
                   for r in planners]
        lines.append(f"- Targets (here {names} {'is' if len(below) == 1 else 'are'} below the yardstick, so the "
                     "family leaves room for a prior): " + "; ".join(targets) + "; "
                     + _target_text(f"the yardstick's regret{named}", over.get(yardstick, nan), PRIOR_OVER_YARDSTICK)
                     + ".")
    elif room:
        lines.append("- Targets: no posterior row (PSRL, the posterior planners) is below the yardstick here (no "
                     "interval below 1), so the family shows no room for a prior and the prior has no ratio target.")
    if example:
        r, lo, hi = over.get("psrl", nan)
        met = np.isfinite(hi) and hi <= PRIOR_OVER_PSRL_EXAMPLE
        lines.append(f"- The example family's target, at most PSRL's regret (the interval's upper end at "
                     f"{PRIOR_OVER_PSRL_EXAMPLE} or below): {'met' if met else 'NOT met'} "
                     f"({_ratio_text((r, lo, hi))}).")
    return lines


def family_section(run: Any, data: dict[str, dict[str, np.ndarray]], n_boot: int) -> dict[str, Any]:
    """One family's part of the report as plain data (:data:`SECTION_FILE` keeps it in the family's folder).

    :param run: the family's :class:`~gan_transfer.benchmark.families.FamilyRun`.
    :param data: its rows' regrets (:func:`load_family`).
    :param n_boot: bootstrap replicates.
    :return: ``{"key", "folder", "lines", "csv": [[row, prior columns]], "has_prior", "ratios", "grid", "curves"}``
        (NaN as ``None``).
    """
    from gan_transfer.benchmark.families import EXAMPLE_FAMILY, FIRST_TIES_YARDSTICK

    key = f"{run.family.name} {run.size}x{run.size}"
    budget = int(run.grid[-1])
    yardstick = yardstick_of(list(data))
    first = data.get(FIRST_TIES_YARDSTICK) if yardstick != FIRST_TIES_YARDSTICK else None
    named = YARDSTICK_NAMES.get(yardstick, f" ({yardstick})") if yardstick is not None else ""
    lines = [f"## {key}", "", f"{len(run.layout_ids)} held-out layouts, budget {budget:,} steps, grid of "
             f"{len(run.grid)} points. Folder `{run.folder}`."
             + (f" The yardstick is `{yardstick}`; the ratios over `{FIRST_TIES_YARDSTICK}` (ties to turning first, "
                "the yardstick published before) are beside them." if first is not None else ""), "",
             "| row | seeds | regret (success) | regret (return) | final success / optimum | regret / "
             f"yardstick's{named} [95 %] |" + (" regret / ties-first yardstick's [95 %] |" if first is not None else "")
             + f" s per seed | mean reaches {BUDGET_FRACTION} of the optimum at |",
             "|---|---|---|---|---|---|---|---|" + ("---|" if first is not None else "")]
    csv: list[list[str]] = []
    plot: list[list[Any]] = []
    ref = data.get(yardstick) if yardstick is not None else None
    nan3 = (np.nan, np.nan, np.nan)
    for name, d in data.items():
        n_seeds = d["success"].shape[1]
        ratio = paired_ratio(*_common(d, ref), n_boot) if ref is not None else nan3
        ratio_first = paired_ratio(*_common(d, data[FIRST_TIES_YARDSTICK]), n_boot) \
            if FIRST_TIES_YARDSTICK in data else nan3
        reach = first_reach(run.grid, d["curve"])
        when = "not within the budget" if reach is None else f"{reach:,}"
        beside = f" {_ratio_text(ratio_first)} |" if first is not None else ""
        lines.append(f"| {run.labels.get(name, name)} | {n_seeds} | {d['success'].mean():.4f} | "
                     f"{d['return'].mean():.4f} | {d['final'].mean():.3f} | {_ratio_text(ratio)} |{beside} "
                     f"{d['seconds']:.1f} | {when} |")
        # the prior's columns are kept for every row: the report shows them when any family ran the prior row
        csv.append([f"{run.family.name},{run.size},{name},{len(run.layout_ids)},{n_seeds},{budget},"
                    f"{d['success'].mean():.6g},{d['return'].mean():.6g},{d['final'].mean():.6g},{ratio[0]:.6g},"
                    f"{ratio[1]:.6g},{ratio[2]:.6g},{d['seconds']:.3g},{'' if reach is None else reach},"
                    f"{yardstick or ''},{ratio_first[0]:.6g},{ratio_first[1]:.6g},{ratio_first[2]:.6g}",
                    "".join(",{:.6g},{:.6g},{:.6g}".format(*(paired_ratio(*_common(d, data[r]), n_boot)
                                                             if r in data else (np.nan,) * 3))
                            for r in PRIOR_REFERENCES)])
        shown = name in POSTERIOR_ROWS or name == PRIOR_ROW or (first is not None and name == FIRST_TIES_YARDSTICK)
        if shown and np.isfinite(ratio[0]):
            plot.append([key, name, *(_plain(v) for v in ratio)])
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
    if first is not None and ref is not None:
        lines.append(f"- The ties-first yardstick (`{FIRST_TIES_YARDSTICK}`)'s regret is "
                     f"{_ratio_text(paired_ratio(*_common(first, ref), n_boot))} x the yardstick's{named}.")
    if PRIOR_ROW in data:
        refs = {r: data[r] for r in dict.fromkeys((yardstick, FIRST_TIES_YARDSTICK, *PRIOR_REFERENCES)) if r in data}
        over = {r: paired_ratio(*_common(data[PRIOR_ROW], d), n_boot) for r, d in refs.items()}
        room = {r: paired_ratio(*_common(data[r], ref), n_boot) for r in POSTERIOR_ROWS
                if r in data and ref is not None}
        lines += prior_target_lines(over, room, run.family.name == EXAMPLE_FAMILY.split(":")[-1],
                                    yardstick or FIRST_TIES_YARDSTICK)
    lines.append("")
    return {"format": SECTION_FORMAT, "key": key, "family": run.family.name, "size": int(run.size),
            "folder": Path(run.folder).name, "lines": lines, "csv": csv, "has_prior": PRIOR_ROW in data,
            "ratios": plot, "grid": [int(t) for t in run.grid],
            "curves": {name: [_plain(v) for v in d["curve"]] for name, d in data.items()}}


def write_families_report(out: str | Path, runs: Sequence[Any], rows: Sequence[str], n_boot: int = 2000) -> Path:
    """Write ``<out>/report.md``, ``<out>/summary.csv`` and the plots from the runs' folders, and every other family
    folder of ``out`` that a families benchmark reported on before.

    Each run's part is kept in its folder (:data:`SECTION_FILE`, when the folder is in ``out``); the root files are
    then written under ``out``'s lock (:mod:`gan_transfer.locking`, waiting up to :data:`REPORT_LOCK_WAIT`) from
    every part found, so two benchmarks of two families into one ``out`` leave a report of both, whichever ends
    last. A family folder without a part (made by an older version), or with a damaged one, is named in the report
    as not covered.

    :param out: the parent folder of the families' folders.
    :param runs: :class:`~gan_transfer.benchmark.families.FamilyRun` of each family (their result files are read).
    :param rows: the rows reported.
    :param n_boot: bootstrap replicates.
    :return: the report's path.
    """
    from gan_transfer.locking import lock_folder

    out = Path(out)
    sections = [family_section(run, load_family(run, rows), n_boot) for run in runs]
    own = {Path(run.folder).resolve() for run in runs}
    for run, section in zip(runs, sections):
        if Path(run.folder).resolve().parent == out.resolve():
            with lock_folder(run.folder, "families results folder", wait=REPORT_LOCK_WAIT):
                write_text_atomic(Path(run.folder) / SECTION_FILE, json.dumps(section, indent=1) + "\n")
    with lock_folder(out, "families report folder", wait=REPORT_LOCK_WAIT):  # the root files: one writer at a time
        others, uncovered = _other_sections(out, own)
        return _write_root(out, _ordered(sections, others), uncovered)


def _ordered(sections: list[dict[str, Any]], others: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """This call's sections in its order, alone; with stored ones of other folders, all by folder name (the order
    of the report's script, ``benchmarks/families_report.py``)."""
    if not others:
        return sections
    return sorted([*sections, *others], key=lambda s: s["folder"])


def _write_root(out: Path, sections: list[dict[str, Any]], uncovered: list[str]) -> Path:
    """report.md, summary.csv and the two plots from the families' sections."""
    with_prior = any(s["has_prior"] for s in sections)
    lines = ["# Families benchmark", "",
             "Regret of the greedy policy's exact success within the family's step limit (area between the optimum "
             "and the curve over the evaluation grid, per step of the budget; lower is better), MiniGrid's return "
             "regret beside it; ratios over the MODEL-BASED yardstick with 95 % paired bootstrap intervals over "
             "layouts: on MiniGrid the yardstick whose ties go forward first (`model_based_forward`, the order of "
             "the three tried, today's, forward first and random, that planned best on the families' validation "
             "layouts), its ratios over the ties-first `model_based` (published before) beside them; on the example "
             "family (no forward action) `model_based`. Each row's label says whether its Q-learning settings were "
             "tuned on the family's validation layouts (tune-baselines --family) or are the tuned-vanilla settings "
             "of FrozenLake.", ""]
    csv = ["family,size,row,layouts,seeds,budget,regret_success,regret_return,final_fraction,ratio,ratio_low,"
           "ratio_high,seconds_per_seed,reaches_0.9_at,yardstick,ratio_model_based,ratio_model_based_low,"
           "ratio_model_based_high"
           + "".join(f",ratio_{r},ratio_{r}_low,ratio_{r}_high" for r in PRIOR_REFERENCES if with_prior)]
    plot: list[tuple[str, str, tuple[float, float, float]]] = []
    curves: dict[str, tuple[np.ndarray, dict[str, np.ndarray]]] = {}
    for s in sections:
        lines += s["lines"]
        csv += [base + (prior if with_prior else "") for base, prior in s["csv"]]
        plot += [(key, name, tuple(np.nan if v is None else float(v) for v in ratio))
                 for key, name, *ratio in s["ratios"]]
        curves[s["key"]] = (np.asarray(s["grid"], dtype=np.int64),
                            {n: np.array([np.nan if v is None else v for v in c], dtype=float)
                             for n, c in s["curves"].items()})
    if uncovered:
        lines += [f"Not covered: {', '.join(f'`{u}`' for u in uncovered)} (a family folder without a readable "
                  f"{SECTION_FILE}: made by an older version, or damaged; rerun its family into this folder to "
                  "include it).", ""]
    write_text_atomic(out / "summary.csv", "\n".join(csv) + "\n")
    _plots(out, plot, curves)
    plotted = "PSRL's, the posterior planners', the layout prior's and the ties-first yardstick's" if with_prior \
        else "PSRL's, the posterior planners' and the ties-first yardstick's"
    lines += [f"Plots: `families_ratios.png` ({plotted} regret over the yardstick's), "
              "`families_curves.png` (mean success / optimum over the grid).", ""]
    return write_text_atomic(out / "report.md", "\n".join(lines))


def _plain(value: float) -> float | None:
    """A float for JSON: ``None`` for NaN or infinity (strict JSON has neither)."""
    return float(value) if np.isfinite(value) else None


def _other_sections(out: Path, own: set[Path]) -> tuple[list[dict[str, Any]], list[str]]:
    """The stored sections of ``out``'s family folders other than ``own``, and the folders without a readable one."""
    from gan_transfer.jsonio import read_json

    found, uncovered = [], []
    for folder in sorted(p for p in out.iterdir() if p.is_dir() and p.resolve() not in own):
        path = folder / SECTION_FILE
        if not path.is_file():
            if (folder / "config.json").is_file():
                uncovered.append(folder.name)
            continue
        try:
            section = read_json(path, "families report section", max_bytes=MAX_SECTION_BYTES)
            problem = _section_problem(section, folder.name)
        except (ValueError, OSError) as err:
            problem = str(err)
        if problem is not None:
            warnings.warn(f"{path}: {problem}; its family is left out of the report", RuntimeWarning, stacklevel=3)
            uncovered.append(folder.name)
            continue
        found.append(section)
    return found, uncovered


def _section_problem(s: Any, folder: str) -> str | None:
    """What is wrong with a stored section (``None``: nothing): read as untrusted, every field's type checked."""
    def number(v: Any) -> bool:
        return v is None or (isinstance(v, (int, float)) and not isinstance(v, bool) and np.isfinite(v))

    if not isinstance(s, dict) or s.get("format") != SECTION_FORMAT:
        return f"not a families report section (format {SECTION_FORMAT})"
    if s.get("folder") != folder:
        return f"it names folder {str(s.get('folder'))[:80]!r}, not its own"
    if not (isinstance(s.get("key"), str) and isinstance(s.get("family"), str) and isinstance(s.get("size"), int)
            and isinstance(s.get("has_prior"), bool)):
        return "its key, family, size or has_prior is missing or of another type"
    if not isinstance(s.get("lines"), list) or not all(isinstance(x, str) for x in s["lines"]):
        return "its lines are not a list of strings"
    if not isinstance(s.get("csv"), list) or not all(isinstance(r, list) and len(r) == 2 and
                                                      all(isinstance(x, str) and "\n" not in x for x in r)
                                                      for r in s["csv"]):
        return "its csv rows are not pairs of one-line strings"
    if not isinstance(s.get("ratios"), list) or not all(
            isinstance(r, list) and len(r) == 5 and all(isinstance(x, str) for x in r[:2]) and all(map(number, r[2:]))
            for r in s["ratios"]):
        return "its ratios are not [key, row, ratio, low, high]"
    grid, curves = s.get("grid"), s.get("curves")
    if not isinstance(grid, list) or not grid or not all(isinstance(t, int) and not isinstance(t, bool) for t in grid):
        return "its grid is not a list of integers"
    if not isinstance(curves, dict) or not all(isinstance(c, list) and len(c) == len(grid) and all(map(number, c))
                                               for c in curves.values()):
        return "its curves are not one number per grid point"
    return None


def _plots(out: Path, ratios: list[tuple[str, str, tuple[float, float, float]]],
           curves: dict[str, tuple[np.ndarray, dict[str, np.ndarray]]]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.lines
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 0.5 + 0.45 * max(1, len(ratios))))
    for i, (_key, name, (r, lo, hi)) in enumerate(ratios):
        ax.errorbar([r], [i], xerr=[[r - lo], [hi - r]] if np.isfinite(lo) else None, fmt="o",
                    color={"psrl": "C0", PRIOR_ROW: "C2", "exact_posterior_planner": "C3",
                           "model_based": "C7"}.get(name, "C1"))
    ax.set_yticks(range(len(ratios)), [f"{k}: {n}" for k, n, _ in ratios])
    ax.axvline(1.0, color="grey", lw=1, ls="--")
    ax.set_xlabel("regret / MODEL-BASED yardstick's regret (MiniGrid: ties forward first)\n"
                  "(95 % paired bootstrap over layouts)")
    fig.tight_layout()
    save_figure(fig, out / "families_ratios.png", dpi=110)  # atomically: a failed write keeps the old plot
    n = max(1, len(curves))
    n_cols = min(n, CURVE_COLUMNS)
    n_rows = -(-n // n_cols)
    fig, axes = plt.subplots(n_rows, n_cols, figsize=(4.2 * n_cols, 3.4 * n_rows), squeeze=False)
    # one colour per row across the panels (a panel without a row must not shift the others' colours)
    names = list(dict.fromkeys(name for _grid, rows in curves.values() for name in rows))
    colours = {name: f"C{i % 10}" for i, name in enumerate(names)}
    for ax, (key, (grid, rows)) in zip(axes.flat, curves.items()):
        for name, curve in rows.items():
            ax.plot(grid, curve, label=name, color=colours[name])
        ax.set_xscale("symlog", linthresh=100)
        ax.set_title(key, fontsize=10)
        ax.set_xlabel("timesteps (linear to 100, then log)", fontsize=8)
        ax.set_ylabel("success / optimum", fontsize=8)
    for ax in axes.flat[n:]:  # the last row's empty panels
        ax.set_visible(False)
    # one legend for all panels, below them (each panel has the rows its family ran)
    handles = [matplotlib.lines.Line2D([], [], color=colours[name]) for name in names]
    fig.legend(handles, names, loc="lower center", ncol=min(len(names), 4), fontsize=8)
    fig.tight_layout(rect=(0, (0.04 + 0.03 * -(-len(names) // 4)) / n_rows, 1, 1))
    save_figure(fig, out / "families_curves.png", dpi=110)
