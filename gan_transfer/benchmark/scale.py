"""The ``scale`` benchmark: the same rows on held-out maps of growing size, so the gain of transfer can be read
against the difficulty of the task.

For each map size of :data:`SCALE_PLAN` (4, 6, 8, 10 and 12, and 16 as a smoke row) :func:`run_scale` runs
the one benchmark (:func:`~gan_transfer.benchmark.runner.run_benchmark`) once, into ``<out>/size_<n>/``, so
each size resumes on its own and keeps its raw per-run files and its own report. The rows
(:data:`SCALE_ROWS`) are the prior-free baselines tuned for each size and budget on validation maps
(``vanilla_sized``, ``optimistic_sized``, ``ucb_sized``: :mod:`gan_transfer.benchmark.tuned`), posterior
sampling with the task family as its prior (``psrl``), the model-based yardstick and ``cond_any`` (the
any-size conditional prior with its own settings, :data:`~gan_transfer.presets.CONDITIONAL_ANY_SIZE`); on 4x4
also ``cond_pull`` with the 4x4-only prior and its settings (the extra prior slot
:data:`PRIOR_4X4_SLOT`, the row :data:`PRIOR_4X4_ROW`).

Held-out maps (:func:`scale_maps`): on 4x4, 100 maps of the dataset's test split, chosen as the
``conditional`` preset chooses them (the 4x4-only prior's test maps, a fixed subset); above 4x4, the
first maps of the generator's *test* seed range (:func:`~gan_transfer.envs.map_sets.map_set`), skipping
any map the any-size prior was trained on. Every map of every size is then checked by content against
each prior's training and validation maps (:func:`check_scale_maps`): a collision is refused, never
skipped silently. Each size's maps, budget and the way they were drawn go to ``<out>/size_<n>/size.json``,
written when the size is complete; the cross-size report and plots
(:mod:`gan_transfer.benchmark.scale_report`, :mod:`gan_transfer.benchmark.scale_plots`) read those
folders.
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Collection, Mapping, Sequence
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from types import MappingProxyType
from typing import Any

from gan_transfer.benchmark.arguments import check_run_arguments
from gan_transfer.benchmark.executor import JobRunner, job_runner
from gan_transfer.benchmark.priors import held_out_maps, load_slot, prior_id
from gan_transfer.benchmark.runner import BenchmarkResult, run_benchmark
from gan_transfer.benchmark.specs import EXTRA_PRIOR_ROW, SCALE_METHODS, Preset
from gan_transfer.envs.map_sets import SEED_STARTS, map_set
from gan_transfer.envs.maps import Map, map_id
from gan_transfer.locking import lock_folder
from gan_transfer.outputs import check_output_dir, write_text_atomic
from gan_transfer.publishing import check_publish


@dataclass(frozen=True)
class SizePlan:
    """What one size of the ``scale`` benchmark runs.

    :param size: the map side.
    :param timesteps: the budget of every run (every figure is read from a full-budget curve).
    :param eval_every: timesteps between exact evaluations (the grid holds every point of
        :data:`FIXED_BUDGETS` within the budget).
    :param n_maps: held-out maps.
    :param seeds: seeds per map.
    :param smoke: a smoke row: reported, no target.
    """

    size: int
    timesteps: int
    eval_every: int
    n_maps: int
    seeds: int
    smoke: bool = False

    @property
    def max_steps(self) -> int:
        """The episode's step limit: ``25 * size`` (100 on 4x4, 200 on 8x8, 300 on 12x12)."""
        return STEPS_PER_SIDE * self.size


#: the step limit per map side (gymnasium's 100 for 4x4 and 200 for 8x8)
STEPS_PER_SIDE = 25
#: the report's fixed budgets: success at each, as a fraction of the optimum (those within a size's budget)
FIXED_BUDGETS = (10_000, 20_000, 50_000)
#: the sizes with targets, then the 16x16 smoke row. 16x16 gets 100k timesteps (not 12x12's 200k): it has
#: no target, runs 5 maps x 1 seed, and its tuned baselines need a search at its budget, which at 200k would
#: cost as much as the 10x10 and 12x12 searches together.
SCALE_PLAN: Mapping[int, SizePlan] = MappingProxyType({
    4: SizePlan(4, 50_000, 1000, 100, 5),
    6: SizePlan(6, 50_000, 2500, 20, 5),
    8: SizePlan(8, 100_000, 5000, 20, 5),
    10: SizePlan(10, 150_000, 5000, 20, 5),
    12: SizePlan(12, 200_000, 5000, 20, 5),
    16: SizePlan(16, 100_000, 5000, 5, 1, smoke=True),
})
#: the sizes run by default (all of the plan, the smoke row last)
DEFAULT_SIZES = tuple(SCALE_PLAN)
#: the prior-free model-free baselines, each tuned per size and budget; the best of them by regret is the
#: reference of every "x best prior-free" ratio
PRIOR_FREE = ("vanilla_sized", "optimistic_sized", "ucb_sized")
#: the rows of every size
SCALE_ROWS = SCALE_METHODS
#: the row of the transfer the targets are about: ``cond_any``, the any-size conditional prior with its own settings
TRANSFER_ROW = "cond_any"
#: the extra prior slot of the 4x4-only conditional prior, and its row (4x4 only)
PRIOR_4X4_SLOT = "conditional_4x4"
PRIOR_4X4_ROW = f"{EXTRA_PRIOR_ROW}_{PRIOR_4X4_SLOT}"
#: the shipped 4x4-only conditional prior (its name in the prior registry)
PRIOR_4X4 = "conditional_4x4"
#: the file that marks a size as complete, and says what it ran
SIZE_RECORD = "size.json"
#: seconds a run waits for another process to finish writing the root report (each size is locked apart)
REPORT_LOCK_WAIT = 120.0
SIZE_FORMAT = "gan_transfer.scale_size"


def size_folder(out: str | os.PathLike, size: int) -> Path:
    """Where one size's results live: ``<out>/size_<n>``."""
    return Path(out) / f"size_{int(size)}"


def size_plan(size: int, seeds: int | None = None, n_maps: int | None = None, timesteps: int | None = None,
              eval_every: int | None = None) -> SizePlan:
    """One size's plan, with any override.

    :param size: a map side; one outside :data:`SCALE_PLAN` needs ``timesteps``.
    :param seeds: override the seeds.
    :param n_maps: override the number of maps.
    :param timesteps: override the budget.
    :param eval_every: override the evaluation interval.
    :return: the plan.
    :raises ValueError: a bad size or override, or a grid that misses a fixed budget within the budget.
    """
    if isinstance(size, bool) or not isinstance(size, int) or not 4 <= size <= 32:
        raise ValueError(f"map size is {size!r}; the scale benchmark runs integer sizes 4..32")
    base = SCALE_PLAN.get(size)
    if base is None:
        if timesteps is None:
            raise ValueError(f"size {size} is not in the scale plan {tuple(SCALE_PLAN)}; pass timesteps for it")
        base = SizePlan(size, int(timesteps), 5000 if size > 6 else 2500, 20, 5)
    changes = {k: v for k, v in (("seeds", seeds), ("n_maps", n_maps), ("timesteps", timesteps),
                                 ("eval_every", eval_every)) if v is not None}
    for k, v in changes.items():
        if isinstance(v, bool) or not isinstance(v, int) or v < 1:
            raise ValueError(f"{k} is {v!r}; expected an integer >= 1")
    plan = replace(base, **changes)
    if plan.timesteps % plan.eval_every:
        raise ValueError(f"size {size}: timesteps ({plan.timesteps}) must be a multiple of eval_every "
                         f"({plan.eval_every})")
    off_grid = [t for t in FIXED_BUDGETS if t <= plan.timesteps and t % plan.eval_every]
    if off_grid:
        raise ValueError(f"size {size}: the fixed budgets {off_grid} are not on the evaluation grid (every "
                         f"{plan.eval_every}); choose an eval_every that divides them")
    return plan


def size_rows(size: int, methods: Sequence[str] | None = None) -> tuple[str, ...]:
    """The rows of one size: ``methods`` (default :data:`SCALE_ROWS`), plus :data:`PRIOR_4X4_ROW` on 4x4
    when :data:`TRANSFER_ROW` is among them (the runner adds it with the extra prior).

    :param size: the map side.
    :param methods: the rows asked for.
    :return: the rows, in order.
    """
    rows = tuple(dict.fromkeys(methods if methods is not None else SCALE_ROWS))
    if size == 4 and TRANSFER_ROW in rows and PRIOR_4X4_ROW not in rows:
        rows += (PRIOR_4X4_ROW,)
    return rows


def held_out_ids(prior: Any) -> set[str]:
    """The maps a prior must never be tested on: those it was trained on and those its settings were chosen on."""
    return {str(i) for i in (*getattr(prior, "train_map_ids", ()), *(getattr(prior, "val_map_ids", None) or ()))}


def tuned_validation_ids(size: int, record: str | os.PathLike | None = None) -> set[str]:
    """The validation maps the tuned baselines of one size were chosen on (none without a record).

    :param size: the map side.
    :param record: the tuned-baselines record (``None``: the shipped one).
    """
    from gan_transfer.benchmark.tuned import read_tuned_record

    try:
        rec = read_tuned_record(record)
    except ValueError:
        return set()
    return {str(i) for s in rec["searches"] if int(s["size"]) == int(size) for i in s["maps"]["map_ids"]}


def check_scale_maps(maps: Sequence[Map], priors: Mapping[str, Any], validation: Collection[str] = ()) -> None:
    """Refuse held-out maps that any prior trained on (or chose its settings on), or that a baseline was tuned
    on, compared by content.

    :param maps: the held-out maps of one size.
    :param priors: ``{name: prior}``; each must record its ``train_map_ids``.
    :param validation: the maps the tuned baselines were chosen on (:func:`tuned_validation_ids`).
    :raises ValueError: naming the prior (or the baselines), how many maps collide and one of them.
    """
    ids = [map_id(m) for m in maps]
    tuned_on = sorted(set(ids) & {str(i) for i in validation})
    if tuned_on:
        raise ValueError(f"{len(tuned_on)} of the {len(ids)} held-out maps are validation maps the baselines were "
                         f"tuned on (e.g. {tuned_on[0]}); refusing to run")
    for name, prior in priors.items():
        if not getattr(prior, "train_map_ids", None):
            raise ValueError(f"the {name!r} prior records no training maps, so the held-out maps cannot be checked "
                             "against it")
        clash = sorted(set(ids) & held_out_ids(prior))
        if clash:
            raise ValueError(f"{len(clash)} of the {len(ids)} held-out {len(maps[0])}x{len(maps[0])} maps are among "
                             f"the {name!r} prior's training or validation maps (e.g. {clash[0]}); refusing to run")


def scale_maps(size: int, n_maps: int, prior: Any, prior_4x4: Any = None) -> tuple[list[Map], dict[str, Any]]:
    """The held-out maps of one size, and how they were drawn.

    :param size: the map side.
    :param n_maps: how many.
    :param prior: the any-size conditional prior (its ``train_map_ids`` are skipped above 4x4).
    :param prior_4x4: the 4x4-only prior, whose test split gives the 4x4 maps (as the ``conditional`` preset).
    :return: ``(maps, source)``; ``source`` says where they come from.
    """
    if size == 4:
        if prior_4x4 is None:
            raise ValueError("the 4x4 maps are the 4x4-only prior's test maps: pass prior_4x4")
        maps = held_out_maps(prior_4x4, n_maps)
        return maps, {"source": "test split of the 4x4 dataset (the 4x4-only prior's test maps, a fixed subset "
                                "with seed 0, as the conditional preset)", "n_test_maps": len(prior_4x4.test_map_ids)}
    banned = held_out_ids(prior)
    maps = map_set(size, "test", n_maps, exclude=banned)
    first = SEED_STARTS["test"]
    return maps, {"source": f"map_set({size}, 'test', {n_maps}, exclude=the any-size prior's training and "
                            f"validation maps): generator seeds from {first} on, deduplicated by content",
                  "excluded_ids": len(banned)}


@dataclass
class ScaleResult:
    """What :func:`run_scale` returns.

    :param out: the results folder.
    :param sizes: each size's :class:`~gan_transfer.benchmark.runner.BenchmarkResult`.
    :param report: the cross-size report (``None`` without ``report``).
    :param plots: its plots.
    :param seconds: wall-clock seconds of this call.
    :param summary: the cross-size figures (:func:`gan_transfer.benchmark.scale_report.summarise_scale`).
    """

    out: Path
    sizes: dict[int, BenchmarkResult] = field(default_factory=dict)
    report: Path | None = None
    plots: list[Path] = field(default_factory=list)
    seconds: float = 0.0
    summary: dict[str, Any] = field(default_factory=dict)


def run_scale(
    out: str | os.PathLike = "runs/benchmark/scale",
    sizes: Sequence[int] | None = None,
    seeds: int | None = None,
    n_maps: int | None = None,
    timesteps: int | None = None,
    eval_every: int | None = None,
    methods: Sequence[str] | None = None,
    any_size_prior: Any = "conditional",
    conditional_prior: Any = PRIOR_4X4,
    executor: str = "process",
    address: str | None = None,
    device: str | None = None,
    torch_threads: int = 1,
    progress: bool = True,
    report: bool = True,
    tuned_record: str | os.PathLike | None = None,
    publish: bool = False,
    workers: int | None = None,
) -> ScaleResult:
    """Run (or resume) the ``scale`` benchmark: one benchmark per map size, then the cross-size report.

    :param out: results folder; each size in ``<out>/size_<n>/`` (finished runs are reused, as the benchmark's).
    :param sizes: map sizes (default :data:`DEFAULT_SIZES`).
    :param seeds: override every size's seeds.
    :param n_maps: override every size's number of maps.
    :param timesteps: override every size's budget (a tuned row then needs a search at that budget).
    :param eval_every: override every size's evaluation interval.
    :param methods: rows instead of :data:`SCALE_ROWS` (:data:`PRIOR_4X4_ROW` is added on 4x4 with ``cond_any``).
    :param any_size_prior: the any-size conditional prior of ``cond_any`` (``"conditional"``: the shipped one).
    :param conditional_prior: the 4x4-only conditional prior of the 4x4 comparison (its test maps are the 4x4
        maps; ``"conditional_4x4"``: the shipped one), as the benchmark's ``conditional`` slot.
    :param executor: ``"process"`` or ``"ray"`` (see :func:`~gan_transfer.benchmark.runner.run_benchmark`); one pool
        (or Ray session) serves every size.
    :param address: Ray cluster address.
    :param device: torch device of the priors' batched calls.
    :param torch_threads: torch threads per job.
    :param progress: progress bars.
    :param report: write each size's report and the cross-size report and plots.
    :param tuned_record: the tuned-baselines record the ``*_sized`` rows read (``None``: the shipped one).
    :param publish: allow ``out`` inside the published results (:mod:`gan_transfer.publishing`).
    :param workers: processes of the pool (``None`` or 1: this process; the command line: one per core).
    :return: a :class:`ScaleResult`.
    """
    check_run_arguments(out=out, sizes=sizes, seeds=seeds, n_maps=n_maps, timesteps=timesteps, eval_every=eval_every,
                        methods=methods, executor=executor, address=address, device=device,
                        torch_threads=torch_threads, progress=progress, report=report, tuned_record=tuned_record,
                        publish=publish, workers=workers)  # every argument's type before any work
    t0 = time.perf_counter()
    check_publish(out, publish, "scale results folder")
    out = check_output_dir(out, "scale results folder")
    sizes = tuple(dict.fromkeys(DEFAULT_SIZES if sizes is None else sizes))
    if not sizes:
        raise ValueError("no sizes to run")
    plans = [size_plan(n, seeds, n_maps, timesteps, eval_every) for n in sizes]  # every bad size before any work
    if tuned_record is not None:
        from gan_transfer.benchmark.tuned import read_tuned_record

        read_tuned_record(tuned_record)  # a bad record before any work
    with job_runner(executor, workers, address, torch_threads) as runner:  # one pool for every size
        runner.check()  # a dead Ray address before a prior is loaded
        any_size = load_slot(any_size_prior, "any_size", "conditional", device)
        only_4x4 = load_slot(conditional_prior, PRIOR_4X4_SLOT, "conditional", device) if 4 in sizes else None
        result = ScaleResult(out=out)
        for plan in plans:
            result.sizes[plan.size] = _run_size(plan, out, methods, any_size, only_4x4, runner, address, device,
                                                torch_threads, progress, report, tuned_record, publish)
    if report:
        from gan_transfer.benchmark.scale_report import write_scale_report

        with lock_folder(out, "scale results folder", wait=REPORT_LOCK_WAIT):  # the root report only, while written
            result.report, result.plots, result.summary = write_scale_report(out)
    result.seconds = time.perf_counter() - t0
    return result


def _run_size(plan: SizePlan, out: Path, methods: Sequence[str] | None, any_size: Any, only_4x4: Any,
              executor: str | JobRunner,
              address: str | None, device: str | None, torch_threads: int, progress: bool,
              report: bool, tuned_record: str | os.PathLike | None = None, publish: bool = False) -> BenchmarkResult:
    """One size: its maps drawn and checked, the benchmark run into its folder, then its record written."""
    maps, source = scale_maps(plan.size, plan.n_maps, any_size, only_4x4)
    checked = {"any_size": any_size, **({PRIOR_4X4_SLOT: only_4x4} if plan.size == 4 else {})}
    check_scale_maps(maps, checked, tuned_validation_ids(plan.size, tuned_record))
    rows = size_rows(plan.size, methods)
    extra = {PRIOR_4X4_SLOT: only_4x4} if PRIOR_4X4_ROW in rows else None
    base_rows = tuple(r for r in rows if r != PRIOR_4X4_ROW)
    preset = Preset(f"scale_{plan.size}x{plan.size}", n_maps=len(maps), seeds=plan.seeds, timesteps=plan.timesteps,
                    eval_every=plan.eval_every, methods=base_rows, map_size=plan.size,
                    success_at=20_000 if plan.timesteps >= 20_000 else None)
    folder = size_folder(out, plan.size)
    with lock_folder(folder, f"scale results folder size_{plan.size}/"):  # this size only, while written
        t0 = time.perf_counter()
        res = run_benchmark(preset, out=folder, executor=executor, methods=base_rows, progress=progress, report=report,
                            torch_threads=torch_threads, device=device,
                            address=None if isinstance(executor, JobRunner) else address, any_size_prior=any_size,
                            conditional_prior=only_4x4 if only_4x4 is not None else PRIOR_4X4, extra_priors=extra,
                            maps=maps, max_steps=plan.max_steps, tuned_record=tuned_record, publish=publish)
        record = {
            "format": SIZE_FORMAT, "plan": asdict(plan), "max_steps": plan.max_steps,
            "rows": [s.name for s in res.specs],
            "map_ids": [map_id(m) for m in maps], "maps": source,
            "tuned_record": None if tuned_record is None else str(tuned_record),
            "priors": {name: prior_id(p) for name, p in checked.items()},
            "seconds_this_call": round(time.perf_counter() - t0, 1),
            "computed": len(res.computed), "reused": len(res.reused),
        }
        write_text_atomic(folder / SIZE_RECORD, json.dumps(record, indent=1) + "\n")
    return res


def read_size_record(folder: str | os.PathLike) -> dict[str, Any]:
    """A size folder's ``size.json``, its format checked.

    :param folder: ``<out>/size_<n>``.
    :return: the record.
    :raises ValueError: missing, unreadable or of another format.
    """
    from gan_transfer.jsonio import read_json

    path = Path(folder) / SIZE_RECORD
    if not path.is_file():
        raise ValueError(f"{folder} holds no {SIZE_RECORD}: that size has not finished (rerun the scale benchmark)")
    rec = read_json(path, "scale size record", max_bytes=8 << 20)
    if rec.get("format") != SIZE_FORMAT or not isinstance(rec.get("plan"), dict):
        raise ValueError(f"{path} is not a scale size record")
    return rec
