"""The families cross-check: each row's SB3 agent on the family's real env against the lockstep engine.

For every family of the run and every row named (:data:`CROSSCHECK_ROWS`), :func:`cross_check_family` trains the
SB3 agent on the family's own env (``family.make_env(layout)``, one env per layout and seed) with every setting
passed explicitly from the row, none left to the agent's defaults:

- the learning rows ``vanilla``, ``optimistic``, ``ucb``: ``QLearning`` with the row's Q-learning settings (a
  tuned record's where one is given, :func:`~gan_transfer.benchmark.families.resolved_rows`), built by the
  FrozenLake cross-check's :func:`~gan_transfer.benchmark.crosscheck.agent_settings`;
- the layout prior's row ``prior``: ``GANQLearning(env, prior=...)`` with the family's prior (``"conditional"``:
  the shipped one; a family written in a file: the checkpoint path the row resolved) and the planner rows'
  settings (:data:`gan_transfer.presets.MODEL_BASED`: gamma 0.99, epsilon 0.05 throughout),

and runs the same row on the engine (:func:`~gan_transfer.benchmark.families.run_row`) on the same layouts and
seeds. The comparison is the FrozenLake cross-check's (:class:`~gan_transfer.benchmark.crosscheck.CrossCheck`):
the paired difference (agent - engine) of the final exact success over layouts x seeds, its 95 % bootstrap
interval, *fail* when the interval excludes 0 and the difference exceeds
:data:`~gan_transfer.benchmark.crosscheck.TOLERANCE`, no verdict below
:data:`~gan_transfer.benchmark.crosscheck.MIN_PAIRED_RUNS` paired runs.

**The budget is mid-learning.** A check where both loops saturate (or both stay at 0) shows nothing. Per family
and row, :func:`mid_learning_budget` runs the row on the engine (cheap) at each budget of a ladder
(:data:`LEARNING_LADDER` for the learning rows, :data:`PLANNING_LADDER` for the planning ``prior`` row), on the
same layouts but other seeds (:data:`LADDER_SEED_OFFSET` on), so the budget is not chosen on the runs compared; it
takes the budget whose mean final success / optimum lies in :data:`MID_LEARNING` closest to 0.5 (the smaller on a
tie). Where no budget of the ladder gets there, the row gets no verdict and its agent is not run: the output
says so, with the fractions it found.

Outputs (:func:`write_crosscheck`), in ``<out>/crosscheck/``: ``crosscheck.md`` (the table per family x row, with
the budgets), ``crosscheck.json`` (the same figures and the ladders) and ``runs.csv`` (the raw per-run numbers).
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from gan_transfer import presets
from gan_transfer.benchmark.crosscheck import MIN_PAIRED_RUNS, TOLERANCE, CrossCheck, agent_settings
from gan_transfer.benchmark.families import (
    FAMILIES_PRESET,
    FAMILY_ROWS,
    PRIOR_ROW,
    FamiliesPreset,
    FamilyEntry,
    FamilyRow,
    check_rows,
    held_out_layouts,
    resolve_family,
    resolved_rows,
    run_row,
)
from gan_transfer.benchmark.methods import JobConfig, engine_settings
from gan_transfer.benchmark.metrics import bootstrap_difference
from gan_transfer.families import exact
from gan_transfer.families.base import TaskFamily, layout_id
from gan_transfer.outputs import check_output_dir, write_text_atomic
from gan_transfer.progress import progress_log

#: the rows with an SB3 agent counterpart (the yardstick and the posterior rows have none)
CROSSCHECK_ROWS = ("vanilla", "optimistic", "ucb", PRIOR_ROW)
#: the engine's mean final success / optimum a cross-check budget must reach (both ends included)
MID_LEARNING = (0.2, 0.8)
#: the budgets tried for a learning row (ascending; capped at 50,000 so that the SB3 agents of the whole preset's
#: cross-check take minutes: MiniGrid's env steps at a few thousand steps/s)
LEARNING_LADDER = (1_000, 2_000, 5_000, 10_000, 20_000, 50_000)
#: the budgets tried for the planning ``prior`` row (it solves a layout in tens to hundreds of steps)
PLANNING_LADDER = (10, 20, 30, 50, 100, 200, 500)
#: the ladder's engine runs use seeds ``LADDER_SEED_OFFSET + k``, not the compared ones
LADDER_SEED_OFFSET = 1000
#: the default layouts per family and seeds per layout (5 x 2 = :data:`MIN_PAIRED_RUNS` paired runs)
DEFAULT_LAYOUTS, DEFAULT_SEEDS = 5, 2


@dataclass
class FamilyCheck:
    """One row's agreement on one family at one size.

    :param family: the family's name.
    :param size: the layouts' side.
    :param row: the row.
    :param layout_ids: the layouts compared.
    :param seeds: the seeds compared.
    :param optimum: ``[M]`` the optimum's exact success per layout.
    :param ladder: the engine's mean final success / optimum at each budget tried.
    :param budget: the mid-learning budget (``None``: none of the ladder's).
    :param check: the paired comparison (``None`` without a budget).
    :param seconds: wall-clock seconds of the agent runs and of the engine runs (ladder included).
    :param settings: the row's settings (:meth:`~gan_transfer.benchmark.families.FamilyRow.settings`) and label.
    """

    family: str
    size: int
    row: str
    layout_ids: list[str]
    seeds: list[int]
    optimum: np.ndarray
    ladder: dict[int, float]
    budget: int | None = None
    check: CrossCheck | None = None
    seconds: dict[str, float] = field(default_factory=dict)
    settings: dict[str, Any] = field(default_factory=dict)

    @property
    def passed(self) -> bool:
        """False only when the agent and the engine disagree (no verdict is not a failure)."""
        return self.check is None or self.check.passed

    @property
    def verdict(self) -> str:
        """``"agree"``, ``"DISAGREE (...)"`` or ``"no verdict (...)"``."""
        if self.check is None:
            found = ", ".join(f"{b:,}: {f:.2f}" for b, f in self.ladder.items())
            return (f"no verdict (no budget of the ladder puts the engine's mean between {MID_LEARNING[0]} and "
                    f"{MID_LEARNING[1]} of the optimum: {found})")
        return self.check.verdict


def mid_learning_budget(family: TaskFamily, row: FamilyRow, layouts: Sequence[Sequence[str]], n_seeds: int,
                        ladder: Sequence[int], optimum: np.ndarray,
                        log: Any = None) -> tuple[int | None, dict[int, float]]:
    """The ladder's budget at which the row's engine runs are mid-learning (module docs).

    Runs the ladder in ascending order on seeds ``LADDER_SEED_OFFSET ..`` and stops after the first budget past
    :data:`MID_LEARNING`'s upper end; a row whose runs do not depend on the budget (:func:`budget_free`) is one run
    evaluated at every budget.

    :param family: the family.
    :param row: the (resolved) row.
    :param layouts: the layouts.
    :param n_seeds: seeds per layout.
    :param ladder: the budgets, ascending.
    :param optimum: ``[M]`` the optimum's exact success per layout.
    :param log: ``print``-like callable for a line per budget tried, or ``None``.
    :return: ``(budget or None, {budget: mean final success / optimum})``.
    """
    seeds = [LADDER_SEED_OFFSET + k for k in range(n_seeds)]
    low, high = MID_LEARNING
    found: dict[int, float] = {}
    budgets = sorted(int(b) for b in ladder)
    scale = np.maximum(optimum[:, None], 1e-12)
    say = progress_log(log)
    if budget_free(row):  # one run evaluated at every budget is the runs of each budget
        res = run_row(family, row, layouts, seeds, np.array(budgets, dtype=np.int64))
        for k, budget in enumerate(budgets):
            found[budget] = float((np.stack([res[s]["success"][:, k] for s in seeds], axis=1) / scale).mean())
            say(f"  ladder: engine at {budget:,} steps reaches {found[budget]:.3f} of the optimum")
            if found[budget] > high:
                break
    else:
        for budget in budgets:
            found[budget] = float((engine_final_success(family, row, layouts, seeds, budget) / scale).mean())
            say(f"  ladder: engine at {budget:,} steps reaches {found[budget]:.3f} of the optimum")
            if found[budget] > high:
                break
    inside = [b for b, f in found.items() if low <= f <= high]
    if not inside:
        return None, found
    return min(inside, key=lambda b: (abs(found[b] - 0.5), b)), found


def budget_free(row: FamilyRow) -> bool:
    """Whether the row's runs do not depend on the budget (no schedule): a run's state after ``b`` steps is then a
    run of budget ``b`` (UCB and the planning rows; epsilon-greedy rows decay their epsilon over the budget)."""
    if row.spec is None:
        return True
    from gan_transfer.engine import EpsilonSchedule

    return not isinstance(engine_settings(row.spec)["epsilon"], EpsilonSchedule)


def engine_final_success(family: TaskFamily, row: FamilyRow, layouts: Sequence[Sequence[str]], seeds: Sequence[int],
                         budget: int) -> np.ndarray:
    """``[M, S]`` the engine's final exact success of the row after ``budget`` steps, per layout and seed."""
    out = run_row(family, row, layouts, [int(s) for s in seeds], np.array([int(budget)], dtype=np.int64))
    return np.stack([out[int(s)]["success"][:, -1] for s in seeds], axis=1)


def agent_for_row(family: TaskFamily, size: int, row: FamilyRow, budget: int) -> tuple[str, dict[str, Any]]:
    """The SB3 agent that runs a row, and every keyword it is built with (module docs).

    :param family: the family.
    :param size: the layouts' side.
    :param row: the (resolved) row.
    :param budget: the budget of ``learn`` (a schedule's fraction is of it, as the engine's).
    :return: ``("QLearning" | "GANQLearning", keywords)``.
    :raises ValueError: a row without an agent counterpart.
    """
    if row.spec is not None:
        cfg = JobConfig(int(budget), int(budget), (), 0, 0, 0, 0, max_steps=family.max_steps(size))
        return agent_settings(row.spec, None, cfg, size)
    if row.planner == "prior":
        from gan_transfer.prior.family_shipped import shipped_family_priors

        if row.prior is None:
            raise ValueError(f"row {row.name!r} has no layout prior yet: resolve it with resolved_rows(family, ...)")
        shipped = shipped_family_priors().get(family.name)
        prior = "conditional" if shipped is not None and Path(shipped) == Path(row.prior) else row.prior
        q = presets.MODEL_BASED
        return "GANQLearning", {"prior": prior, "gamma": q["gamma"],
                                "exploration_initial_eps": q["exploration_initial_eps"],
                                "exploration_final_eps": q["exploration_final_eps"],
                                "exploration_fraction": q["exploration_fraction"]}
    raise ValueError(f"row {row.name!r} has no SB3 agent counterpart (the cross-check's rows: "
                     f"{list(CROSSCHECK_ROWS)})")


def agent_final_success(family: TaskFamily, size: int, row: FamilyRow, layouts: Sequence[Sequence[str]],
                        seeds: Sequence[int], budget: int, log: Any = None) -> np.ndarray:
    """``[M, S]`` the SB3 agent's final exact success after ``learn(budget)``, one env per layout and seed (``log``:
    a ``print``-like callable for a line per layout, or ``None``)."""
    from gan_transfer.agents import GANQLearning, QLearning

    name, kwargs = agent_for_row(family, size, row, budget)
    cls = {"QLearning": QLearning, "GANQLearning": GANQLearning}[name]
    out = np.zeros((len(layouts), len(seeds)))
    say = progress_log(log)
    t0 = time.perf_counter()
    for i, layout in enumerate(layouts):
        if i:  # the time so far says how long the rest takes
            say(f"  {name}: layout {i + 1} of {len(layouts)} ({len(seeds)} seeds x {int(budget):,} steps; "
                f"{time.perf_counter() - t0:.0f} s so far)")
        else:
            say(f"  {name}: layout 1 of {len(layouts)} ({len(seeds)} seeds x {int(budget):,} steps)")
        model = family.exact_model([layout])
        for j, s in enumerate(seeds):
            env = family.make_env(layout)
            try:
                agent = cls(env, seed=int(s), **kwargs)
                agent.learn(int(budget))
                out[i, j] = exact.evaluate_greedy(model, np.asarray(agent.q_table, dtype=np.float64)[None]).success[0]
            finally:
                env.close()
    return out


def cross_check_family(family: TaskFamily, size: int, rows: Mapping[str, FamilyRow], n_layouts: int = DEFAULT_LAYOUTS,
                       seeds: int = DEFAULT_SEEDS, ladders: Mapping[str, Sequence[int]] | None = None,
                       n_boot: int = 2000, log: Any = None) -> list[FamilyCheck]:
    """Every row's agent against the engine on one family at one size, at each row's mid-learning budget.

    :param family: the family.
    :param size: the layouts' side.
    :param rows: the resolved rows (:func:`~gan_transfer.benchmark.families.resolved_rows`).
    :param n_layouts: held-out test layouts (an unsplit family: all of them).
    :param seeds: seeds ``0 .. seeds - 1`` per layout.
    :param ladders: each row's budgets (default: :data:`PLANNING_LADDER` for ``prior``, else
        :data:`LEARNING_LADDER`).
    :param n_boot: bootstrap replicates of each interval.
    :param log: ``print``-like callable for a line per row, or ``None``.
    :return: one :class:`FamilyCheck` per row, in order.
    """
    layouts = held_out_layouts(family, size, n_layouts)
    ids = [layout_id(x) for x in layouts]
    optimum = exact.optimal_value(family.exact_model(layouts), "success")
    seed_list = list(range(int(seeds)))
    out = []
    for row in rows.values():
        agent_for_row(family, size, row, 1)  # a row without an agent is refused before any work
    say = progress_log(log)
    for k, (name, row) in enumerate(rows.items(), 1):
        ladder = (ladders or {}).get(name) or (PLANNING_LADDER if row.spec is None else LEARNING_LADDER)
        t0 = time.perf_counter()
        say(f"{family.name} {size}x{size} {name} (row {k} of {len(rows)}): the engine's budget ladder on "
            f"{len(layouts)} layouts x {len(seed_list)} seeds")
        budget, found = mid_learning_budget(family, row, layouts, len(seed_list), ladder, optimum, log)
        result = FamilyCheck(family.name, int(size), name, ids, seed_list, optimum, found, budget,
                             settings={"label": row.label, **row.settings()})
        if budget is not None:
            say(f"  engine at {budget:,} steps on the compared seeds")
            engine = engine_final_success(family, row, layouts, seed_list, budget)
            t1 = time.perf_counter()
            sb3 = agent_final_success(family, size, row, layouts, seed_list, budget, log)
            result.seconds["sb3"] = time.perf_counter() - t1
            result.check = CrossCheck(name, sb3, engine, bootstrap_difference(sb3, engine, n_boot=n_boot, rng=0))
        result.seconds["engine"] = time.perf_counter() - t0 - result.seconds.get("sb3", 0.0)
        out.append(result)
        if log is not None:
            log(f"{family.name} {size}x{size} {name}: budget {'-' if budget is None else f'{budget:,}'}, "
                f"{result.verdict} ({result.seconds.get('sb3', 0.0):.0f} s agent, {result.seconds['engine']:.0f} s "
                "engine)")
    return out


def format_family_checks(checks: Sequence[FamilyCheck]) -> str:
    """A markdown table of the checks: one line per family x row, with its budget and verdict."""
    lines = ["| family | row | budget | paired runs | SB3 agent | engine | SB3 - engine [95 %] | verdict | s agent | "
             "s engine |", "|---|---|---|---|---|---|---|---|---|---|"]
    for c in checks:
        key = f"{c.family} {c.size}x{c.size}"
        if c.check is None:
            lines.append(f"| {key} | {c.row} | - | - | - | - | - | {c.verdict} | - | {c.seconds['engine']:.0f} |")
            continue
        lines.append(f"| {key} | {c.row} | {c.budget:,} | {c.check.n_runs} | {c.check.sb3.mean():.3f} | "
                     f"{c.check.engine.mean():.3f} | {format(c.check.difference, '.3f')} | {c.verdict} | "
                     f"{c.seconds['sb3']:.0f} | {c.seconds['engine']:.0f} |")
    return "\n".join(lines)


def write_crosscheck(out: str | os.PathLike, checks: Sequence[FamilyCheck], seconds: float) -> Path:
    """Write ``crosscheck.md``, ``crosscheck.json`` and ``runs.csv`` into ``out`` (each atomically).

    :return: the folder.
    """
    folder = Path(out)
    folder.mkdir(parents=True, exist_ok=True)
    head = (f"# Families cross-check\n\nThe SB3 agent of each row on the family's real env against the lockstep "
            f"engine, configured from the same row, on the same held-out layouts and seeds; final exact success "
            f"(means over layouts x seeds) and the paired difference with its 95 % bootstrap interval. A row fails "
            f"when the interval excludes 0 and the difference exceeds {TOLERANCE}; no verdict below "
            f"{MIN_PAIRED_RUNS} paired runs. Each budget is mid-learning: the ladder's budget at which the "
            f"engine's mean final success lies between {MID_LEARNING[0]} and {MID_LEARNING[1]} of the optimum "
            f"(closest to 0.5), found on seeds from {LADDER_SEED_OFFSET} on. {seconds:.0f} s in all.\n\n")
    write_text_atomic(folder / "crosscheck.md", head + format_family_checks(checks) + "\n")
    summary = [{"family": c.family, "size": c.size, "row": c.row, "budget": c.budget,
                "ladder": {str(b): f for b, f in c.ladder.items()}, "layout_ids": c.layout_ids, "seeds": c.seeds,
                "paired_runs": None if c.check is None else c.check.n_runs,
                "sb3_mean": None if c.check is None else float(c.check.sb3.mean()),
                "engine_mean": None if c.check is None else float(c.check.engine.mean()),
                "difference": None if c.check is None else [c.check.difference.value, c.check.difference.low,
                                                            c.check.difference.high],
                "passed": c.passed, "verdict": c.verdict, "seconds": c.seconds, "settings": c.settings}
               for c in checks]
    document = {"tolerance": TOLERANCE, "min_paired_runs": MIN_PAIRED_RUNS, "mid_learning": list(MID_LEARNING),
                "seconds": seconds, "checks": summary}
    write_text_atomic(folder / "crosscheck.json", json.dumps(document, indent=2, default=str) + "\n")
    csv = ["family,size,row,budget,layout_id,seed,optimum,sb3_success,engine_success"]
    for c in checks:
        if c.check is None:
            continue
        for i, lid in enumerate(c.layout_ids):
            for j, s in enumerate(c.seeds):
                csv.append(f"{c.family},{c.size},{c.row},{c.budget},{lid},{s},{c.optimum[i]:.6g},"
                           f"{c.check.sb3[i, j]:.6g},{c.check.engine[i, j]:.6g}")
    write_text_atomic(folder / "runs.csv", "\n".join(csv) + "\n")
    return folder


def run_families_crosscheck(preset: FamiliesPreset = FAMILIES_PRESET,
                            out: str | os.PathLike = "runs/benchmark/families",
                            families: Sequence[str] | None = None, sizes: Sequence[int] | None = None,
                            rows: Sequence[str] = CROSSCHECK_ROWS, n_layouts: int = DEFAULT_LAYOUTS,
                            seeds: int = DEFAULT_SEEDS, timesteps: int | None = None,
                            tuned_record: str | os.PathLike | None = None, publish: bool = False,
                            n_boot: int = 2000, log: Any = None) -> tuple[list[FamilyCheck], Path]:
    """The cross-check of every entry of the preset (or its ``families`` / ``sizes``), into ``<out>/crosscheck/``.

    :param preset: the preset (its entries, and their budgets for a tuned record's settings).
    :param out: the parent folder (the outputs go to ``<out>/crosscheck/``).
    :param families: only these entries' families (names or ``FILE.py:NAME``, as the benchmark's).
    :param sizes: only these sizes.
    :param rows: rows of :data:`CROSSCHECK_ROWS`.
    :param n_layouts: held-out layouts per family.
    :param seeds: seeds per layout.
    :param timesteps: the benchmark budget whose tuned settings the learning rows take (default: each entry's);
        the cross-check's own budget is the mid-learning one.
    :param tuned_record: a families tuned-baselines record for the learning rows (``None``: the tuned-vanilla
        settings, as the benchmark's default).
    :param publish: allow ``out`` inside the published results.
    :param n_boot: bootstrap replicates.
    :param log: ``print``-like callable, or ``None``.
    :return: the checks and the output folder.
    :raises ValueError: before any work, for a row without an agent, a family without what a row needs, a tuned
        record without the search, or fewer than :data:`MIN_PAIRED_RUNS` paired runs.
    """
    from gan_transfer.publishing import check_publish

    rows = tuple(rows)
    bad = [r for r in rows if r not in CROSSCHECK_ROWS]
    if bad:
        known = [r for r in bad if r in FAMILY_ROWS]
        why = f" ({known} have no SB3 agent counterpart)" if known else ""
        raise ValueError(f"the families cross-check's rows are among {list(CROSSCHECK_ROWS)}; got {bad}{why}")
    for what, value in (("layouts", n_layouts), ("seeds", seeds)):
        if isinstance(value, bool) or not isinstance(value, int) or value < 1:
            raise ValueError(f"the families cross-check's {what} is {value!r}; expected at least 1")
    folder = Path(out) / "crosscheck"
    check_publish(folder, publish, "families cross-check folder")
    check_output_dir(folder, "families cross-check folder")
    entries = list(preset.entries)
    if families is not None:
        entries = []
        for f in families:  # the preset's entries of it, and the sizes given that it lacks (the largest budget)
            own = [e for e in preset.entries if f in (e.family, e.family.split(":")[-1])]
            fam = resolve_family(f)
            if not own and sizes is None and len(fam.sizes) != 1:
                raise ValueError(f"task family {fam.name!r} is not in the preset and supports sizes "
                                 f"{list(fam.sizes)}: pass the sizes to check (--sizes)")
            budget = max(e.timesteps for e in (own or preset.entries))
            have = {e.size for e in own}
            entries += own + [FamilyEntry(own[0].family if own else f, fam.check_size(s), budget)
                              for s in (sizes or ([] if own else fam.sizes)) if s not in have]
    if sizes is not None:
        entries = [e for e in entries if e.size in set(sizes)]
    if not entries:
        raise ValueError(f"no family of the preset {preset.name!r} matches {list(families or [])}")
    plans = []
    for e in entries:  # every entry checked before any work
        fam = resolve_family(e.family)
        check_rows(fam, e.size, rows)
        resolved = resolved_rows(fam, e.size, int(timesteps or e.timesteps), rows, tuned_record)
        layouts = held_out_layouts(fam, e.size, n_layouts)
        if len(layouts) * seeds < MIN_PAIRED_RUNS:
            raise ValueError(f"the families cross-check needs at least {MIN_PAIRED_RUNS} paired runs per family; "
                             f"{fam.name} {e.size}x{e.size} has {len(layouts)} layouts x {seeds} seeds")
        for row in resolved.values():
            agent_for_row(fam, e.size, row, 1)
        plans.append((fam, e, resolved))
    t0 = time.perf_counter()
    checks: list[FamilyCheck] = []
    for fam, e, resolved in plans:
        checks += cross_check_family(fam, e.size, resolved, n_layouts, seeds, n_boot=n_boot, log=log)
    write_crosscheck(folder, checks, time.perf_counter() - t0)
    return checks, folder


def run_from_args(args: Any) -> int:
    """``gan-transfer benchmark --preset families --cross-check N``: N layouts per family x ``--seeds`` (default 2).

    Reads ``--methods`` (rows of :data:`CROSSCHECK_ROWS`, default all of them), ``--family``, ``--sizes``,
    ``--timesteps`` (the benchmark budget whose tuned settings the learning rows take), ``--tuned-record``,
    ``--out`` (default ``runs/benchmark/families``; the outputs go to ``<out>/crosscheck/``), ``--publish`` and
    ``--quiet``.

    :return: 1 when a row disagrees, else 0.
    """
    from gan_transfer.progress import ProgressLog

    out = args.out or "runs/benchmark/families"
    t0 = time.perf_counter()
    checks, folder = run_families_crosscheck(
        out=out, families=args.family, sizes=args.sizes, rows=tuple(args.methods) if args.methods else CROSSCHECK_ROWS,
        n_layouts=int(args.cross_check), seeds=int(args.seeds or DEFAULT_SEEDS), timesteps=args.timesteps,
        tuned_record=args.tuned_record, publish=args.publish,
        log=ProgressLog("benchmark --cross-check", enabled=not args.quiet))
    print(format_family_checks(checks))
    print(f"\ncross-check   {folder} ({time.perf_counter() - t0:.0f} s)")
    failed = [f"{c.family} {c.size}x{c.size} {c.row}" for c in checks if not c.passed]
    if failed:
        print(f"\nFAILED for {', '.join(failed)}: the interval excludes 0 and the difference exceeds {TOLERANCE}")
        return 1
    undecided = [c for c in checks if c.check is None or not c.check.decided]
    print(f"\nevery row with a verdict agrees ({len(checks) - len(undecided)} of {len(checks)}; "
          f"{len(undecided)} without a verdict)")
    return 0
