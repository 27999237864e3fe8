"""Run (or resume) the benchmark: every row of any mix, on held-out maps, several seeds, locally or on Ray.

Each method x seed is one job (:mod:`gan_transfer.benchmark.executor`: in this process, on a process pool or on
Ray, the same files from each) and one result file ``<out>/runs/<method>__seed<k>.npz``
(:mod:`gan_transfer.benchmark.results`) written atomically as soon as it is computed; a rerun with the
same configuration skips the files that exist (a file made with another configuration is refused, never
silently mixed; a damaged one is named in a warning and recomputed). A row's configuration hash covers
its settings, the job's budget and grid, the maps and the content hash of the prior it used, so one
folder can hold rows of several priors. Learning rows and the yardstick run on the lockstep engine
(:mod:`gan_transfer.engine`), one seed a job; global search rolls out greedy
policies on the same counter streams. Every figure is exact (the known model) unless labelled *online*
(the thesis's rolling mean of training-episode returns).
"""

from __future__ import annotations

import hashlib
import json
import os
import time
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from gan_transfer.benchmark.arguments import check_run_arguments
from gan_transfer.benchmark.executor import Job, JobRunner, Payload, check_workers, job_runner
from gan_transfer.benchmark.methods import JobConfig, run_method
from gan_transfer.benchmark.priors import SLOT_KINDS, check_held_out, held_out_maps, load_slot, prior_id, prior_kind
from gan_transfer.benchmark.results import (
    RESULT_FORMAT,
    load_results,
    read_result,
    result_path,
    reusable_result,
    row_layout,
    write_result,
)
from gan_transfer.benchmark.specs import (
    EXTRA_PRIOR_ROW,
    METHOD_SPECS,
    MIXTURE_METHODS,
    PRESETS,
    PRIOR_SLOTS,
    REFERENCES,
    SIZED,
    MethodSpec,
    Preset,
    spec_settings,
    with_prior,
)
from gan_transfer.distributed import EXECUTORS as EXECUTORS  # the dataset's executors: process, ray
from gan_transfer.distributed import check_ray_address, resolve_executor
from gan_transfer.envs.maps import map_id
from gan_transfer.envs.model import default_max_steps, optimal_value
from gan_transfer.locking import lock_folder
from gan_transfer.outputs import check_output_dir, write_text_atomic
from gan_transfer.prior.grid_conditional import fit_size
from gan_transfer.publishing import check_publish


@dataclass
class BenchmarkResult:
    """What :func:`run_benchmark` returns.

    :param out: the results folder.
    :param report: path of the Markdown report.
    :param csv: path of the raw CSV (one row per method x seed x map x evaluation point).
    :param plots: paths of the PNG plots.
    :param summary: path of the per-method metric table (CSV).
    :param seconds: wall-clock seconds of this call.
    :param computed: (method, seed) pairs computed by this call.
    :param tables: the report's figures per method (after ``report=True``).
    :param reused: (method, seed) pairs whose finished result files were loaded instead.
    :param specs: the rows run, in order.
    :param prior_ids: the content hash of each prior slot used.
    """

    out: Path
    report: Path
    csv: Path
    plots: list[Path]
    summary: Path
    seconds: float
    computed: list[tuple[str, int]] = field(default_factory=list)
    tables: dict[str, Any] = field(default_factory=dict)
    reused: list[tuple[str, int]] = field(default_factory=list)
    specs: list[MethodSpec] = field(default_factory=list)
    prior_ids: dict[str, str] = field(default_factory=dict)


def config_hash(spec: MethodSpec, cfg: JobConfig, map_ids: Sequence[str], prior_hash: str | None) -> str:
    """The hash that keys a row's result files: its settings (resolved for the maps' size and the budget), the
    job, the maps and its prior's content hash."""
    settings = spec_settings(spec, presentation=False, size=_side(map_ids), timesteps=cfg.timesteps)
    blob = json.dumps({"spec": settings, "cfg": asdict(cfg), "maps": list(map_ids),
                       "prior": prior_hash, "format": RESULT_FORMAT}, sort_keys=True, default=str)
    return hashlib.sha256(blob.encode()).hexdigest()[:16]


def _side(map_ids: Sequence[str]) -> int | None:
    """The side of the maps (ids are the rows joined)."""
    return int(round(len(map_ids[0]) ** 0.5)) if map_ids else None


def cached_runs(spec: MethodSpec, maps: Sequence[Sequence[str]], ids: Sequence[str], seeds: Sequence[int],
                cfg: JobConfig, prior: Any, pid: str | None, work: Path, what: str,
                progress: bool = False) -> tuple[dict[int, dict[str, np.ndarray]], list[int]]:
    """One row's result per seed: read from ``work/runs/`` when finished there, else computed and saved.

    The searches (``tune``, ``tune-baselines``) keep every candidate's runs this way, so an interrupted
    search resumes and a rerun that changes nothing computes nothing.

    :param pid: the prior's content hash (``None``: the row uses no prior).
    :param what: names the row in the error for a file of another configuration.
    :return: ``({seed: arrays}, the seeds computed now)``.
    """
    chash = config_hash(spec, cfg, ids, pid)
    done: dict[int, dict[str, np.ndarray]] = {}
    missing = []
    for s in seeds:
        stored = reusable_result(result_path(work, spec.name, s), chash, what, ids, cfg.max_steps, row_layout(spec))
        if stored is None:
            missing.append(s)
        else:
            done[s] = stored
    if missing:
        with lock_folder(work, "search work folder"):  # one writer: a second search computing here fails at once
            (work / "runs").mkdir(parents=True, exist_ok=True)
            for s, arrays in run_method(spec, maps, missing, cfg, prior, progress=progress).items():
                write_result(result_path(work, spec.name, s), chash, pid or "", ids, cfg.grid, arrays)
                done[s] = read_result(result_path(work, spec.name, s), cfg.max_steps)
    return {s: done[s] for s in seeds}, missing


def resolve_preset(preset: str | Preset, methods: Sequence[str] | None = None, **overrides: Any) -> Preset:
    """A :class:`Preset` by name (or as given) with the overrides that are not ``None``.

    :param preset: a name of :data:`~gan_transfer.benchmark.specs.PRESETS` or a preset.
    :param methods: the rows to run instead of the preset's.
    :param overrides: ``seeds``, ``n_maps``, ``timesteps``, ``eval_every``.
    :return: the preset.
    """
    if isinstance(preset, str):
        if preset not in PRESETS:
            raise ValueError(f"unknown preset {preset!r}; expected one of {tuple(PRESETS)}")
        preset = PRESETS[preset]
    changes = {k: v for k, v in overrides.items() if v is not None}
    if methods is not None:
        changes["methods"] = tuple(methods)
    preset = replace(preset, **changes)
    if preset.seeds < 1:
        raise ValueError(f"seeds is {preset.seeds}; expected at least 1")
    if preset.timesteps < 1 or preset.eval_every < 1 or preset.timesteps % preset.eval_every:
        raise ValueError(f"timesteps ({preset.timesteps}) must be a positive multiple of eval_every "
                         f"({preset.eval_every})")
    if min(preset.search_ns) < 1:
        raise ValueError(f"search sample sizes must be positive, got {preset.search_ns}")
    if preset.success_at is not None and preset.success_at > preset.timesteps:
        preset = replace(preset, success_at=None)  # a shorter budget than the preset's: no such column
    if preset.success_at is not None and preset.success_at % preset.eval_every:
        raise ValueError(f"success_at ({preset.success_at}) must be on the evaluation grid (every "
                         f"{preset.eval_every})")
    return preset


def resolve_rows(names: Sequence[str], extra_priors: Mapping[str, Any] | None = None,
                 require_reference: bool = True) -> list[MethodSpec]:
    """The rows named (``cond_pull_<name>`` for each extra prior added after them, unless named already).

    :param names: names of :data:`~gan_transfer.benchmark.specs.METHOD_SPECS`, or ``cond_pull_<extra prior>``.
    :param extra_priors: ``{name: prior}``: :data:`~gan_transfer.benchmark.specs.EXTRA_PRIOR_ROW` again with each.
    :param require_reference: refuse a list without a reference row (the report compares with it).
    :return: the specs, in order, each once.
    """
    extra = dict(extra_priors or {})
    variants = {f"{EXTRA_PRIOR_ROW}_{slot}": with_prior(METHOD_SPECS[EXTRA_PRIOR_ROW], slot) for slot in extra}
    names = list(dict.fromkeys(names))
    names += [n for n in variants if n not in names]
    unknown = [n for n in names if n not in METHOD_SPECS and n not in variants]
    if unknown:
        raise ValueError(f"unknown methods {unknown}; expected names from {tuple(METHOD_SPECS)}"
                         + (f" or {tuple(variants)}" if variants else ""))
    if require_reference and not any(n in REFERENCES for n in names):
        raise ValueError(f"the method list must include one of {tuple(REFERENCES)}: every comparison is against it")
    return [METHOD_SPECS[n] if n in METHOD_SPECS else variants[n] for n in names]


def with_tuned_record(rows: Sequence[MethodSpec], record: str | os.PathLike | None) -> list[MethodSpec]:
    """The rows, each ``q="sized"`` one reading its settings from ``record`` (``None``: the rows as they are).

    :param rows: the rows.
    :param record: a tuned-baselines record (``gan-transfer tune-baselines --record``); read and checked here.
    :return: the rows.
    :raises ValueError: the record cannot be read or is not a tuned-baselines record.
    """
    if record is None:
        return list(rows)
    from gan_transfer.benchmark.tuned import read_tuned_record

    read_tuned_record(record)
    return [replace(r, tuned_record=str(record)) if r.q == SIZED else r for r in rows]


def fill_slots(rows: Sequence[MethodSpec], given: Mapping[str, Any], device: str | None) -> dict[str, Any]:
    """Load the prior of every slot the rows use (the GAN slot's too when no row uses a prior: it picks the maps).

    :param rows: the rows.
    :param given: ``{slot: what the caller gave}`` (a name, a path or a prior object).
    :param device: torch device to move every prior to (``None``: where it was loaded).
    :return: ``{slot: prior}``, in the order the rows first use them.
    """
    used = list(dict.fromkeys(r.prior for r in rows if r.prior is not None)) or ["gan"]
    priors = {}
    for slot in used:
        if given.get(slot) is None:
            names = [r.name for r in rows if r.prior == slot]
            arg = PRIOR_SLOTS.get(slot, "extra_priors")
            raise ValueError(f"methods {names} need a {slot} prior ({arg}= / --{arg.replace('_', '-')})")
        priors[slot] = load_slot(given[slot], slot, SLOT_KINDS.get(slot), device)
    return priors


def pick_maps(priors: Mapping[str, Any], preset: Preset) -> list[tuple[str, ...]]:
    """The held-out maps, from the first prior loaded; every prior must be for their size and not trained on them.

    :param priors: :func:`fill_slots`'s priors.
    :param preset: the preset (its ``n_maps`` and ``map_size``).
    :return: the maps.
    """
    # an any-size prior's test maps are its training data's split: a prior for one size picks them when one is used
    first = next((p for p in priors.values() if not getattr(p, "any_size", False)), next(iter(priors.values())))
    if preset.map_size is not None and first.size != preset.map_size:
        raise ValueError(f"preset {preset.name!r} is for {preset.map_size}x{preset.map_size} maps, but the prior is "
                         f"for {first.size}x{first.size}; pass --prior with a {preset.map_size}x{preset.map_size} one")
    maps = held_out_maps(first, preset.n_maps)
    ids = [map_id(m) for m in maps]
    for p in priors.values():
        check_held_out(p, ids)
    return maps


def given_maps(priors: Mapping[str, Any], maps: Sequence[Sequence[str]]) -> list[tuple[str, ...]]:
    """Maps given by the caller, checked: valid, distinct, of one size, and held out from every prior.

    :param priors: :func:`fill_slots`'s priors (each must fit the maps' size and not have trained on them).
    :param maps: the maps (rows or ids).
    :return: the maps, as row tuples, in the order given.
    """
    from gan_transfer.envs.maps import as_map

    out = [as_map(m) for m in maps]
    if not out:
        raise ValueError("maps is empty; give at least one held-out map")
    if len({len(m) for m in out}) != 1:
        raise ValueError(f"the maps have several sizes {sorted({len(m) for m in out})}; one run is of one size")
    ids = [map_id(m) for m in out]
    if len(set(ids)) != len(ids):
        raise ValueError("the maps repeat a map; every held-out map must be distinct")
    for p in priors.values():
        check_held_out(p, ids)
    return out


def _plan(rows: Sequence[MethodSpec], out: Path, seeds: Sequence[int], cfg: JobConfig, ids: Sequence[str],
          prior_ids: Mapping[str, str]) -> tuple[list[tuple[MethodSpec, list[int], str]], list[tuple[str, int]]]:
    """Which (row, seed) results exist and can be reused, and which must be computed."""
    todo, reused = [], []
    for spec in rows:
        chash = config_hash(spec, cfg, ids, prior_ids.get(spec.prior))
        missing = []
        for s in seeds:
            if reusable_result(result_path(out, spec.name, s), chash, "method settings", ids, cfg.max_steps,
                               row_layout(spec)) is None:
                missing.append(s)
            else:
                reused.append((spec.name, s))
        if missing:
            todo.append((spec, missing, chash))
    return todo, reused


def _method_job(spec: MethodSpec, maps: Sequence[Sequence[str]], seed: int, cfg: JobConfig, prior: Any,
                torch_threads: int) -> dict[str, Any]:
    """One job of the benchmark: one row on every map for one seed (in whichever process runs it)."""
    return run_method(spec, maps, [seed], cfg, prior, progress=False, torch_threads=torch_threads)[seed]


def method_jobs(todo: Sequence[tuple[MethodSpec, list[int], str]], maps: Sequence[Sequence[str]], cfg: JobConfig,
                priors: Mapping[str, Any], torch_threads: int, where: str) -> list[Job]:
    """One job per missing (row, seed), the priors each sent once (:class:`~gan_transfer.benchmark.executor.Payload`).

    :param todo: :func:`_plan`'s rows to compute, with their missing seeds.
    :param where: the results folder, for messages.
    """
    payloads = {slot: Payload(p) for slot, p in priors.items()}
    return [Job(spec.name, s, where, _method_job,
                (spec, [tuple(m) for m in maps], s, cfg, payloads.get(spec.prior), torch_threads))
            for spec, missing, _ in todo for s in missing]


def _progress_bar(total: int, what: str, enabled: bool) -> Any:
    """A bar of the jobs finished (``None`` when disabled or nothing runs): the jobs run in other processes, so the
    bar counts whole jobs, not timesteps."""
    if not enabled or not total:
        return None
    from tqdm.auto import tqdm

    return tqdm(total=total, desc=f"{what}: row x seed jobs", unit="job")


def _check_call(executor: str | JobRunner, address: str | None, torch_threads: int, device: str | None,
                out: str | os.PathLike | None, preset: Preset, publish: bool = False,
                workers: int | None = None) -> tuple[str | JobRunner, str | None, Path]:
    if not isinstance(executor, JobRunner):
        executor = resolve_executor(executor, address, legacy_local=True)
        check_workers(workers)
    if isinstance(torch_threads, bool) or not isinstance(torch_threads, int) or torch_threads < 1:
        raise ValueError(f"torch_threads is {torch_threads}; expected at least 1")
    if device is not None:
        from gan_transfer.prior.device import resolve_device

        device = resolve_device(device)
    out = Path(out) if out is not None else Path("runs") / "benchmark" / preset.name
    check_publish(out, publish, "benchmark results folder")
    check_output_dir(out, "benchmark results folder")
    check_output_dir(out / "runs", "the results folder's runs/ folder")
    if executor == "ray":
        check_ray_address(address)  # a dead cluster address fails here, before a prior is even loaded
    return executor, device, out


def _config(preset: Preset, cfg: JobConfig, rows: Sequence[MethodSpec], priors: Mapping[str, Any],
            given: Mapping[str, Any], prior_ids: Mapping[str, str], hashes: Mapping[str, str], n_maps: int,
            executor: str, address: str | None, size: int | None = None) -> dict[str, Any]:
    """What config.json records: the preset, the job, every prior slot (content hash, training) and every row."""
    slots = {slot: {"id": prior_ids[slot], "kind": prior_kind(p), "given": str(given.get(slot)),
                    "training": p.training_info, "device": str(getattr(p, "device", "cpu"))}
             for slot, p in priors.items()}
    return {"preset": asdict(preset), "job": asdict(cfg), "n_maps": n_maps, "executor": executor, "address": address,
            "priors": slots, "prior_id": prior_ids.get("gan"),
            "rows": {r.name: {"prior": r.prior, "prior_id": prior_ids.get(r.prior), "config_hash": hashes[r.name],
                              "settings": spec_settings(r, size=size, timesteps=cfg.timesteps)} for r in rows},
            "tuned": _tuned_note(rows)}


def _tuned_note(rows: Sequence[MethodSpec]) -> str:
    """What config.json says was tuned."""
    note = ("every hyperparameter is the thesis's (author's code), QLearning's default or the conditional prior's "
            "preset (gan_transfer.presets)")
    sized = [r.name for r in rows if r.q == SIZED]
    if not sized:
        return "nothing: " + note
    return (f"the rows {sized}: their Q-learning settings were searched for this map size and budget on validation "
            "maps (gan_transfer.benchmark.tuned, resolved in each row's settings); for the others " + note)


def run_benchmark(
    preset: str | Preset = "quick",
    out: str | os.PathLike | None = None,
    prior: Any = "default",
    executor: str = "process",
    methods: Sequence[str] | None = None,
    seeds: int | None = None,
    n_maps: int | None = None,
    timesteps: int | None = None,
    eval_every: int | None = None,
    progress: bool = True,
    report: bool = True,
    torch_threads: int = 1,
    mixture_prior: Any = None,
    device: str | None = None,
    address: str | None = None,
    conditional_prior: Any = "conditional_4x4",
    extra_priors: Mapping[str, Any] | None = None,
    maps: Sequence[Sequence[str]] | None = None,
    max_steps: int | None = None,
    any_size_prior: Any = "conditional",
    tuned_record: str | os.PathLike | None = None,
    publish: bool = False,
    workers: int | None = None,
) -> BenchmarkResult:
    """Run (or resume) a benchmark and write its results folder.

    :param preset: a name of :data:`~gan_transfer.benchmark.specs.PRESETS` (``"quick"``, ``"standard"``,
        ``"thesis"``, ``"8x8"``, ``"conditional"``) or a :class:`Preset`.
    :param out: results folder (default ``runs/benchmark/<preset>``); existing results of the same
        configuration are reused, a damaged one is recomputed (with a warning naming it), and results of
        another configuration are refused. The folder is checked before any work.
    :param prior: the unconditional Policy GAN of the ``gan`` rows: ``"default"`` (shipped), a checkpoint
        path, or a PolicyGAN.
    :param executor: ``"process"`` (a pool of ``workers`` local processes; one worker: this process) or ``"ray"``
        (one Ray task per method x seed), or an open :class:`~gan_transfer.benchmark.executor.JobRunner` (one pool
        for several calls, as :func:`~gan_transfer.benchmark.scale.run_scale` passes). The job is one row on every
        map for one seed whatever the executor, so the result files are the same with any of them.
        ``"local"``, the old name of ``"process"``, is accepted with a ``DeprecationWarning``. The pool starts its
        workers with ``spawn``: a script that calls this with several workers needs ``if __name__ ==
        "__main__":``.
    :param methods: the rows to run instead of the preset's (any mix of
        :data:`~gan_transfer.benchmark.specs.METHOD_SPECS`; one of ``vanilla`` / ``vanilla_tuned`` among them).
    :param seeds: override the number of seeds.
    :param n_maps: override the number of test maps.
    :param timesteps: override the learning budget.
    :param eval_every: override the evaluation interval.
    :param progress: show progress bars.
    :param report: write the CSV, Markdown report and plots (otherwise only the per-run files).
    :param torch_threads: torch threads per job for the priors' batched calls (see :func:`run_method`).
    :param mixture_prior: a :class:`~gan_transfer.prior.mixture.MixturePrior` or its checkpoint, trained on the
        same split; its rows (``MIXTURE_METHODS``) are added to the preset's unless ``methods`` is given.
    :param device: torch device of the priors' batched calls (``"cpu"``, ``"cuda[:i]"``, ``"auto"``;
        default: where each prior was loaded, the CPU).
    :param address: Ray cluster address (``executor="ray"`` only; ``None``: an initialised Ray, else
        ``RAY_ADDRESS``, else a new local Ray). One that does not answer fails within a minute
        (:func:`gan_transfer.distributed.init_ray`).
    :param conditional_prior: the experience-conditioned prior of the ``conditional`` slot: every ``cond_*`` row
        but ``cond_any`` (``"conditional_4x4"``: the shipped 4x4-only one, as every published ``cond_*`` result),
        loaded only when such a row runs.
    :param extra_priors: ``{name: prior}``: ``cond_pull`` again with each of these conditional priors, as
        the row ``cond_pull_<name>``.
    :param maps: the held-out maps to run on instead of the first prior's test maps (e.g. a
        :func:`~gan_transfer.envs.map_sets.map_set`); every prior used is checked against them
        (:func:`given_maps`), and no prior is loaded to pick them.
    :param max_steps: the episode's step limit (``None``: ``default_max_steps`` of the maps' size).
    :param any_size_prior: the any-size experience-conditioned prior of the ``any_size`` slot, the row ``cond_any``
        (``"conditional"``: the shipped one, what ``GANQLearning(env, prior="conditional")`` loads), in every preset.
    :param tuned_record: the tuned-baselines record the ``*_sized`` rows read (``None``: the shipped
        ``gan_transfer/benchmark/tuned_baselines.json``), e.g. one ``gan-transfer tune-baselines`` wrote under
        ``runs/``; checked before any work.
    :param publish: allow ``out`` inside the published results or the package (:mod:`gan_transfer.publishing`);
        refused otherwise.
    :param workers: processes of the pool (``None`` or 1: every job in this process; the command line passes one
        per core this process may run on, ``os.sched_getaffinity``), or the CPUs of a new local Ray.
    :return: a :class:`BenchmarkResult`.
    """
    check_run_arguments(preset=preset, out=out, methods=methods, seeds=seeds, n_maps=n_maps, timesteps=timesteps,
                        eval_every=eval_every, max_steps=max_steps, torch_threads=torch_threads, progress=progress,
                        report=report, publish=publish, executor=executor, device=device, address=address,
                        tuned_record=tuned_record, workers=workers)  # every argument's type before any work
    preset = resolve_preset(preset, methods, seeds=seeds, n_maps=n_maps, timesteps=timesteps, eval_every=eval_every)
    if methods is None and mixture_prior is not None:
        preset = replace(preset, methods=tuple(dict.fromkeys((*preset.methods, *MIXTURE_METHODS))))
    rows = with_tuned_record(resolve_rows(preset.methods, extra_priors), tuned_record)
    preset = replace(preset, methods=tuple(r.name for r in rows))
    executor, device, out = _check_call(executor, address, torch_threads, device, out, preset, publish, workers)
    with lock_folder(out, "benchmark results folder"):  # one writer per folder: a second process fails here
        t0 = time.perf_counter()
        given = {"gan": prior, "mixture": mixture_prior, "conditional": conditional_prior, "any_size": any_size_prior,
                 **dict(extra_priors or {})}
        priors = fill_slots(rows, given, device) if maps is None or any(r.uses_prior for r in rows) else {}
        if preset.map_size is not None:  # an any-size prior answers for the preset's side
            priors = {slot: fit_size(p, preset.map_size ** 2) for slot, p in priors.items()}
        maps = pick_maps(priors, preset) if maps is None else given_maps(priors, maps)
        ids = [map_id(m) for m in maps]
        priors = {slot: fit_size(p, len(ids[0])) for slot, p in priors.items()}
        cfg = JobConfig(preset.timesteps, preset.eval_every, tuple(preset.search_ns), preset.search_episodes,
                        preset.search_exact_max, preset.hybrid_n, preset.hybrid_exact_n,
                        max_steps=int(max_steps) if max_steps is not None else default_max_steps(len(maps[0])))
        prior_ids = {slot: prior_id(p) for slot, p in priors.items()}
        seed_list = list(range(preset.seeds))
        todo, reused = _plan(rows, out, seed_list, cfg, ids, prior_ids)
        (out / "runs").mkdir(parents=True, exist_ok=True)
        computed: list[tuple[str, int]] = []

        planned = {spec.name: (spec, chash) for spec, _, chash in todo}

        jobs = method_jobs(todo, maps, cfg, priors, torch_threads, str(out))
        bar = _progress_bar(len(jobs), preset.name, progress)

        def save(job: Job, arrays: dict[str, Any]) -> None:  # each result written as soon as it arrives
            spec, chash = planned[job.row]
            write_result(result_path(out, spec.name, job.seed), chash, prior_ids.get(spec.prior, ""), ids, cfg.grid,
                         arrays)
            computed.append((spec.name, job.seed))
            if bar is not None:
                bar.update(1)

        try:
            with job_runner(executor, workers, address, torch_threads) as runner:
                runner.run(jobs, save)
        finally:
            if bar is not None:
                bar.close()
        executor, address = (executor.executor, executor.address) if isinstance(executor, JobRunner) else \
            (executor, address)
        result = BenchmarkResult(out=out, report=out / "report.md", csv=out / "curves.csv", plots=[],
                                 summary=out / "summary.csv", seconds=0.0, computed=computed, reused=reused,
                                 specs=list(rows), prior_ids=prior_ids)
        _finish(result, preset, cfg, rows, priors, given, maps, executor, address, report)
        result.seconds = time.perf_counter() - t0
        return result


def _finish(result: BenchmarkResult, preset: Preset, cfg: JobConfig, rows: Sequence[MethodSpec],
            priors: Mapping[str, Any], given: Mapping[str, Any], maps: Sequence[Sequence[str]], executor: str,
            address: str | None, report: bool) -> None:
    """Write config.json and, with ``report``, the report, its CSVs and plots."""
    out, prior_ids = result.out, result.prior_ids
    ids = [map_id(m) for m in maps]
    hashes = {r.name: config_hash(r, cfg, ids, prior_ids.get(r.prior)) for r in rows}
    config = _config(preset, cfg, rows, priors, given, prior_ids, hashes, len(maps), executor, address, len(maps[0]))
    write_text_atomic(out / "config.json", json.dumps(config, indent=2, sort_keys=True, default=str) + "\n")
    if report:
        from gan_transfer.benchmark.report import write_report

        data = load_results(out, preset.methods, range(preset.seeds), ids, cfg.max_steps)
        opt = {"sparse": optimal_value(maps, "sparse", cfg.max_steps),
               "inverse_steps": optimal_value(maps, "inverse_steps", cfg.max_steps)}
        write_report(result, data, opt, preset, ids, config)
