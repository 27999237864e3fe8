"""The prior-free baselines tuned for each map size and budget, on validation maps only, the search on record.

:func:`run_tune_q` (``gan-transfer tune-baselines``) runs, for each map size of the ``scale`` benchmark at
that size's budget (:data:`~gan_transfer.benchmark.scale.SCALE_PLAN`), every candidate setting of each
family of prior-free baseline (:data:`~gan_transfer.benchmark.tuned.FAMILIES`) as the benchmark's row of
that family, on validation maps x seeds, and scores it by its regret over 0-budget. The rule
(:data:`RULE`) was fixed before the search ran. The families are searched in order: epsilon-greedy
Q-learning (its learning rate and exploration fraction, and its discount on the larger maps) first, then
optimistic initial values (with the chosen Q-learning's learning rate and discount) and the UCB-style bonus
(with its discount). The record (:data:`~gan_transfer.benchmark.tuned.RECORD`; every candidate's regret with its 95 %
interval, the maps, the command) is what :func:`~gan_transfer.benchmark.tuned.tuned_settings` reads.

Validation maps: on 4x4 a fixed subset of the 4x4-only conditional prior's validation maps (carved from
the dataset's train split, the maps of its own selection record,
``gan_transfer/prior/pretrained/conditional_4x4_selection.json``; a test map is refused); above 4x4 the
first maps of the generator's *validation* seed range (:func:`~gan_transfer.envs.map_sets.map_set`).
The ``scale`` benchmark refuses any test map that is among them.

The work folder keeps every run (``<work>/size_<n>_T<budget>/runs/<candidate>__seed<k>.npz``, the
benchmark's result files), so an interrupted search resumes; the record's figures and timings are read
back from those files, so a rerun that changes nothing writes the same record.
"""

from __future__ import annotations

import itertools
import json
import os
import shlex
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from types import MappingProxyType
from typing import TYPE_CHECKING, Any

import numpy as np

from gan_transfer import presets
from gan_transfer.benchmark.metrics import bootstrap_difference, bootstrap_mean, cumulative_regret
from gan_transfer.benchmark.specs import METHOD_SPECS, MethodSpec
from gan_transfer.benchmark.tuned import FAMILIES, RECORD, TUNED_FORMAT, TUNED_FORMAT_VERSION, read_tuned_record
from gan_transfer.envs.map_sets import map_set
from gan_transfer.envs.maps import Map, as_map, map_id
from gan_transfer.envs.model import optimal_value
from gan_transfer.hyperparameters import DivergedError, check_setting
from gan_transfer.outputs import check_output_dir, check_output_file, write_text_atomic
from gan_transfer.version import __version__

if TYPE_CHECKING:  # the runner and its job config import torch: only a search needs them (a record's checks do not)
    from gan_transfer.benchmark.methods import JobConfig

#: the benchmark row of each family (its candidates are this row with the candidate's settings)
FAMILY_ROWS: Mapping[str, str] = MappingProxyType({f: f"{f}_sized" for f in FAMILIES})
#: what every candidate of a family shares (on top of ``QLearning``'s defaults, :data:`~gan_transfer.presets.TUNED_Q`):
#: Q-learning's epsilon runs 1 -> 0.05; optimism explores by its initial values and keeps epsilon at 0.05;
#: UCB is greedy on tables bounded by ``v_max`` = ``q_init_value`` 1, the largest return of the 0/1 reward (its
#: step sizes are count-based, so it uses no learning rate)
FIXED: Mapping[str, Mapping[str, Any]] = MappingProxyType({
    "vanilla": MappingProxyType({"gamma": 0.99, "exploration_initial_eps": 1.0, "exploration_final_eps": 0.05,
                                 "failure_penalty": 0.0}),
    "optimistic": MappingProxyType({"exploration_initial_eps": 0.05, "exploration_final_eps": 0.05,
                                    "exploration_fraction": 1.0, "failure_penalty": 0.0}),
    "ucb": MappingProxyType({"exploration_initial_eps": 0.0, "exploration_final_eps": 0.0,
                             "exploration_fraction": 1.0, "failure_penalty": 0.0, "q_init_value": 1.0}),
})
#: the settings optimistic and UCB take from the chosen Q-learning setting of the same size and budget
INHERITED: Mapping[str, tuple[str, ...]] = MappingProxyType({"optimistic": ("learning_rate", "gamma"),
                                                             "ucb": ("gamma",)})
#: each family's grid; values listed from the simplest outward (``QLearning``'s defaults first), the order the
#: rule breaks ties within noise by
BASE_GRID: Mapping[str, Mapping[str, tuple[Any, ...]]] = MappingProxyType({
    "vanilla": MappingProxyType({"learning_rate": (0.1, 0.3, 0.5), "exploration_fraction": (0.5, 0.2, 0.8)}),
    "optimistic": MappingProxyType({"q_init_value": (1.0, 0.5, 0.1, 0.03)}),
    "ucb": MappingProxyType({"ucb_bonus": (0.01, 0.003, 0.03, 0.1, 0.001, 0.0003, 0.0001, 0.0)}),
})
#: from this size up Q-learning's discount is searched too (0.99 first): 25 n-step episodes are long (not from
#: 10x10, to keep the whole search near 15 minutes on 2 cores)
LONG_HORIZON_SIZE = 12
LONG_HORIZON_GAMMAS = (0.99, 0.995)
#: validation maps x seeds per size (the defaults of ``gan-transfer tune-baselines``)
N_MAPS, SEEDS = 10, 2
RULE = ("per family and (size, budget): the candidate with the lowest mean regret (each map's exact optimum minus "
        "the exact greedy success, area over 0-budget, success x 1k timesteps) over the validation maps x seeds; "
        "among the candidates whose paired difference of regret from it has a 95 % bootstrap interval that "
        "reaches below 0 (a tie within noise; an interval that starts at 0 is a candidate never better on any run, "
        "not a tie), the first in the grid's order, which lists each family's values from the simplest outward "
        "(QLearning's defaults first: learning_rate 0.1, exploration_fraction 0.5, gamma 0.99; q_init_value 1.0, "
        "the largest return of the 0/1 reward; ucb_bonus 0.01, the package's default). Optimistic takes the chosen "
        "Q-learning's learning_rate and gamma, UCB its gamma. Fixed before the search ran.")
DECIMALS = 6
_N_BOOT = 2000


def default_grid(size: int) -> dict[str, dict[str, tuple[Any, ...]]]:
    """The grid of one size: :data:`BASE_GRID`, and the discount too from :data:`LONG_HORIZON_SIZE` up."""
    grid = {f: dict(g) for f, g in BASE_GRID.items()}
    if size >= LONG_HORIZON_SIZE:
        grid["vanilla"]["gamma"] = LONG_HORIZON_GAMMAS
    return grid


def parse_grid(value: str | Mapping[str, Any] | None, size: int) -> dict[str, dict[str, tuple[Any, ...]]]:
    """A grid from JSON text or a mapping ``{family: {setting: [values]}}``; a family left out keeps the default.

    :param value: ``None`` (:func:`default_grid`), JSON text, or a mapping.
    :param size: the map size (its default grid).
    :return: ``{family: {setting: values}}`` for every family.
    :raises ValueError: an unknown family, an empty or repeated list, a non-finite or negative value.
    """
    from gan_transfer.jsonio import parse_json

    grid = default_grid(size)
    if value is None:
        return grid
    if isinstance(value, str):
        value = parse_json(value, "--grid", max_depth=4)
    if not isinstance(value, Mapping):
        raise ValueError(f"the grid must be a JSON object of families {FAMILIES}")
    unknown = sorted(set(value) - set(FAMILIES))
    if unknown:
        raise ValueError(f"the grid has unknown families {unknown}; expected some of {FAMILIES}")
    for fam, settings in value.items():
        if not isinstance(settings, Mapping) or not settings:
            raise ValueError(f"the grid's {fam!r} must be a non-empty object of setting -> list of values")
        parsed = {}
        for key, raw in settings.items():
            values = list(raw) if isinstance(raw, (list, tuple)) else [raw]
            ok = all(isinstance(v, (int, float)) and not isinstance(v, bool) and np.isfinite(v) and v >= 0
                     for v in values)
            if not values or not ok or len(set(values)) != len(values):
                raise ValueError(f"the grid's {fam}.{key} is {raw!r}; expected distinct finite numbers >= 0")
            # bounded as the agents bound each setting, before any work
            parsed[str(key)] = tuple(float(check_setting(str(key), v, f"the grid's {fam}.{key}")) for v in values)
        grid[fam] = parsed
    return grid


def _num(x: float) -> str:
    return f"{x:.12g}".replace(".", "p").replace("-", "m")


_ABBREVIATIONS = {"learning_rate": "lr", "exploration_fraction": "frac", "gamma": "g", "q_init_value": "q",
                  "ucb_bonus": "c"}


@dataclass(frozen=True)
class Candidate:
    """One setting of one family.

    :param family: one of :data:`~gan_transfer.benchmark.tuned.FAMILIES`.
    :param searched: the grid's values of this candidate, in the grid's key order.
    :param settings: the full Q-learning settings it runs with (``QLearning``'s defaults, the family's fixed
        settings, the inherited ones, then ``searched``).
    """

    family: str
    searched: tuple[tuple[str, Any], ...]
    settings: tuple[tuple[str, Any], ...]

    @property
    def name(self) -> str:
        """A file-safe name, e.g. ``vanilla_lr0p1_frac0p5``."""
        return self.family + "".join(f"_{_ABBREVIATIONS.get(k, k)}{_num(v)}" for k, v in self.searched)

    def spec(self) -> MethodSpec:
        """The family's benchmark row with this candidate's settings (its other fields unchanged)."""
        base = METHOD_SPECS[FAMILY_ROWS[self.family]]
        return replace(base, name=self.name, label=f"{base.label} ({self.name})", q="tuned", tuned_family=None,
                       q_overrides=self.settings)


def candidates(family: str, grid: Mapping[str, Sequence[Any]], inherited: Mapping[str, Any] | None = None
               ) -> list[Candidate]:
    """Every candidate of one family's grid, in the grid's order (its first key outermost).

    :param family: the family.
    :param grid: ``{setting: values}``.
    :param inherited: settings taken from another family's chosen candidate (``learning_rate``, ``gamma``).
    :return: the candidates.
    """
    keys = list(grid)
    out = []
    for combo in itertools.product(*(grid[k] for k in keys)):
        searched = tuple(zip(keys, (float(v) for v in combo)))
        full = {**presets.TUNED_Q, **FIXED[family], **dict(inherited or {}), **dict(searched)}
        out.append(Candidate(family, searched, tuple(sorted(full.items()))))
    return out


def validation_maps(size: int, n_maps: int, prior_4x4: Any = None, seed: int = 0) -> tuple[list[Map], str]:
    """The validation maps of one size, and where they come from.

    :param size: the map side.
    :param n_maps: how many.
    :param prior_4x4: the 4x4-only conditional prior (4x4: a fixed subset of its validation maps).
    :param seed: seed of the 4x4 subset.
    :return: ``(maps, source)``.
    :raises ValueError: a 4x4 validation map that is one of the prior's test or training maps.
    """
    if size != 4:
        return map_set(size, "validation", n_maps), f"map_set({size}, 'validation', {n_maps}): the generator's " \
                                                     "validation seed range, deduplicated by content"
    if prior_4x4 is None:
        raise ValueError("the 4x4 validation maps are the 4x4-only prior's: pass prior_4x4")
    ids = sorted(prior_4x4.val_map_ids)
    if not 1 <= n_maps <= len(ids):
        raise ValueError(f"n_maps is {n_maps}; the 4x4-only prior holds {len(ids)} validation maps")
    pick = np.sort(np.random.default_rng(seed).choice(len(ids), n_maps, replace=False))
    chosen = [ids[i] for i in pick]
    bad = sorted(set(chosen) & (set(prior_4x4.test_map_ids) | set(prior_4x4.train_map_ids)))
    if bad:
        raise ValueError(f"{len(bad)} of the 4x4 validation maps are the prior's test or training maps (e.g. "
                         f"{bad[0]}); the search runs on validation maps only")
    return [as_map(i) for i in chosen], (f"a fixed subset (seed {seed}) of {n_maps} of the 4x4-only conditional "
                                         f"prior's {len(ids)} validation maps (its selection record's), from the "
                                         "dataset's train split")


# ------------------------------------------------------------------------------------------- the search
@dataclass
class TuneQResult:
    """What :func:`run_tune_q` returns.

    :param record: the record, as written.
    :param path: its file.
    :param computed: ``(size, candidate, seed)`` runs computed by this call.
    :param reused: ``(size, candidate, seed)`` runs read from the work folder.
    :param searches: the searches of this call (also in ``record``).
    """

    record: dict[str, Any]
    path: Path
    searches: list[dict[str, Any]] = field(default_factory=list)
    computed: list[tuple[int, str, int]] = field(default_factory=list)
    reused: list[tuple[int, str, int]] = field(default_factory=list)


def _round(x: float) -> float:
    return round(float(x), DECIMALS)


def _interval(iv: Any) -> dict[str, float]:
    return {"mean": _round(iv.value), "low": _round(iv.low), "high": _round(iv.high)}


def _runs(cand: Candidate, maps: list[Map], ids: list[str], seeds: list[int], cfg: JobConfig, work: Path,
          progress: bool) -> tuple[dict[int, dict[str, np.ndarray]], list[int]]:
    """One candidate's result per seed: read from the work folder when finished there, else computed and saved."""
    from gan_transfer.benchmark.runner import cached_runs

    return cached_runs(cand.spec(), maps, ids, seeds, cfg, None, None, work, "candidate settings", progress)


def choose(regrets: Sequence[np.ndarray], n_boot: int = _N_BOOT) -> tuple[int, list[Any]]:
    """The rule (:data:`RULE`): the lowest mean regret, a tie within noise to the first in grid order.

    :param regrets: per candidate, in grid order, ``[M, S]`` regrets (paired by map and seed).
    :param n_boot: bootstrap replicates.
    :return: ``(index chosen, each candidate's paired difference from the lowest-regret one)``.
    """
    best = int(np.argmin([float(r.mean()) for r in regrets]))
    diffs = [bootstrap_difference(r, regrets[best], n_boot=n_boot, rng=0) for r in regrets]
    tied = [i for i, d in enumerate(diffs) if i == best or d.low < 0.0]
    return tied[0], diffs


def _search_family(family: str, grid: Mapping[str, Sequence[Any]], inherited: Mapping[str, Any], maps: list[Map],
                   ids: list[str], seeds: list[int], cfg: JobConfig, opt: np.ndarray, work: Path, progress: bool,
                   log: dict[str, list], say: Any = None, where: str = "") -> dict[str, Any]:
    cands, failed = list(candidates(family, grid, inherited)), []
    regrets, finals, seconds = [], [], []
    n_cands = len(cands)
    for i, c in enumerate(list(cands), 1):
        if say is not None:  # a line before each candidate: one can take minutes at the larger sizes
            say(f"{where}{family} candidate {i} of {n_cands}: {c.name}")
        try:
            per_seed, missing = _runs(c, maps, ids, seeds, cfg, work, progress)
        except DivergedError as err:  # a table turned NaN or infinite: the candidate failed, never chosen
            failed.append({"name": c.name, "settings": dict(c.settings), "error": str(err)})
            cands.remove(c)
            continue
        succ = np.stack([per_seed[s]["success"] for s in seeds], axis=1)  # [M, S, T]
        regrets.append(cumulative_regret(cfg.grid, succ, opt))
        finals.append(succ[:, :, -1] / opt[:, None])
        seconds.append(float(sum(float(per_seed[s]["seconds"]) for s in seeds)))
        log["computed"] += [(c.name, s) for s in missing]
        log["reused"] += [(c.name, s) for s in seeds if s not in missing]
    if not cands:
        raise DivergedError(f"every {family} candidate diverged; the first: {failed[0]['error']}")
    chosen, diffs = choose(regrets)
    rows = []
    for i, c in enumerate(cands):
        rows.append({"name": c.name, "searched": dict(c.searched), "settings": dict(c.settings),
                     "regret": _interval(bootstrap_mean(regrets[i], n_boot=_N_BOOT, rng=0)),
                     "final_fraction_of_optimum": _interval(bootstrap_mean(finals[i], n_boot=_N_BOOT, rng=0)),
                     "regret_minus_lowest": _interval(diffs[i]), "seconds": round(seconds[i], 1)})
    return {"grid": {k: list(v) for k, v in grid.items()}, "inherited": dict(inherited),
            "chosen": {"name": cands[chosen].name, "settings": dict(cands[chosen].settings)}, "candidates": rows,
            **({"failed": failed} if failed else {})}


def tune_command(sizes: Sequence[int], budget: int | None, n_maps: int, seeds: int, grid: str | None,
                 work: str | os.PathLike | None, record: str | os.PathLike | None) -> str:
    """The ``gan-transfer tune-baselines`` command line of these arguments, as the record keeps it."""
    parts = ["gan-transfer tune-baselines", f"--sizes {','.join(str(n) for n in sizes)}", f"--n-maps {n_maps}",
             f"--seeds {seeds}"]
    for flag, value in (("--budget", budget), ("--grid", grid), ("--work", work), ("--record", record)):
        if value is not None:
            parts.append(f"{flag} {shlex.quote(str(value))}")
    return " ".join(parts)


#: the default work folder of ``tune-baselines``; its record is ``<work>/tuned_baselines.json``
DEFAULT_WORK = Path("runs") / "tune_baselines"


def run_tune_q(
    sizes: Sequence[int] | None = None,
    budget: int | None = None,
    eval_every: int | None = None,
    n_maps: int = N_MAPS,
    seeds: int = SEEDS,
    grid: str | Mapping[str, Any] | None = None,
    work: str | os.PathLike | None = None,
    record: str | os.PathLike | None = None,
    prior_4x4: Any = None,
    command: str | None = None,
    progress: bool = False,
    publish: bool = False,
    log: Any = None,
) -> TuneQResult:
    """Search the prior-free baselines of each size at its budget on validation maps; add the searches to the record.

    :param sizes: map sizes (default: every size of the ``scale`` plan).
    :param budget: the timesteps of every run, for every size (default: each size's budget in the ``scale`` plan).
    :param eval_every: timesteps between exact evaluations (default: the plan's for the size).
    :param n_maps: validation maps per size.
    :param seeds: seeds per candidate.
    :param grid: JSON text or a mapping ``{baseline kind: {setting: [values]}}`` replacing kinds of the default grid.
    :param work: folder of the runs, reused on a rerun (default ``runs/tune_baselines``).
    :param record: the record (default ``<work>/tuned_baselines.json``; the package's own,
        :data:`~gan_transfer.benchmark.tuned.RECORD`, which the ``*_sized`` rows read by default, only with
        ``publish``); searches of other (size, budget) already there are kept, those of the same are replaced.
        ``gan-transfer benchmark --tuned-record`` runs the rows from a record written here.
    :param prior_4x4: the 4x4-only conditional prior whose validation maps the 4x4 search uses (default: the
        shipped one).
    :param command: the command line recorded (default: :func:`tune_command` of these arguments).
    :param progress: progress bars.
    :param publish: allow ``work`` or ``record`` inside the published results or the package
        (:mod:`gan_transfer.publishing`); refused otherwise, before any work.
    :param log: ``print``-like callable for the overall progress (size *k* of *n*, each baseline kind's candidate
        *i* of *m*; :class:`~gan_transfer.progress.ProgressLog`), or ``None``.
    :return: a :class:`TuneQResult`.
    """
    from gan_transfer.benchmark.scale import DEFAULT_SIZES, PRIOR_4X4, size_plan
    from gan_transfer.publishing import check_publish

    sizes = tuple(dict.fromkeys(DEFAULT_SIZES if sizes is None else sizes))
    for name, v in (("n_maps", n_maps), ("seeds", seeds)):
        if isinstance(v, bool) or not isinstance(v, int) or v < 1:
            raise ValueError(f"{name} is {v!r}; expected an integer >= 1")
    plans = [size_plan(n, timesteps=budget, eval_every=eval_every) for n in sizes]
    grids = {p.size: parse_grid(grid, p.size) for p in plans}  # a bad grid before any work
    work = Path(work) if work is not None else DEFAULT_WORK
    record = Path(record) if record is not None else work / RECORD.name
    check_publish(work, publish, "tune-baselines work folder (--work)")
    check_publish(record, publish, "tune-baselines record (--record)")
    work = check_output_dir(work, "tune-baselines work folder")
    record_path = check_output_file(record, "tune-baselines record")
    previous = read_tuned_record(record_path) if record_path.is_file() else None
    if 4 in sizes and prior_4x4 is None:
        from gan_transfer.benchmark.priors import load_slot

        prior_4x4 = load_slot(PRIOR_4X4, "conditional_4x4", "conditional")
    if command is None:
        command = tune_command(sizes, budget, n_maps, seeds, grid if isinstance(grid, str) or grid is None
                               else json.dumps(grid, separators=(",", ":")), work, record)
    result = TuneQResult(record={}, path=record_path)
    searches = []
    t_all = time.perf_counter()
    log_lines = log  # the loop's `log` is the runs' bookkeeping
    for k_plan, plan in enumerate(plans, 1):
        where = f"{plan.size}x{plan.size} (size {k_plan} of {len(plans)}) "
        if log_lines is not None:
            log_lines(f"{where}{plan.timesteps:,} timesteps, {n_maps} validation maps x {seeds} seeds: "
                f"{', '.join(FAMILIES)} searched in turn")
        t_plan = time.perf_counter()
        maps, source = validation_maps(plan.size, n_maps, prior_4x4)
        ids = [map_id(m) for m in maps]
        from gan_transfer.benchmark.methods import JobConfig

        cfg = JobConfig(plan.timesteps, plan.eval_every, (1,), 1, 1, 1, 1, max_steps=plan.max_steps)
        opt = optimal_value(maps, "sparse", plan.max_steps)
        folder = work / f"size_{plan.size}_T{plan.timesteps}"
        log: dict[str, list] = {"computed": [], "reused": []}
        families: dict[str, Any] = {}
        seed_list = list(range(seeds))
        families["vanilla"] = _search_family("vanilla", grids[plan.size]["vanilla"], {}, maps, ids, seed_list, cfg,
                                             opt, folder, progress, log, say=log_lines, where=where)
        for fam in FAMILIES[1:]:
            inherited = {k: families["vanilla"]["chosen"]["settings"][k] for k in INHERITED[fam]}
            families[fam] = _search_family(fam, grids[plan.size][fam], inherited, maps, ids, seed_list, cfg, opt,
                                           folder, progress, log, say=log_lines, where=where)
        if log_lines is not None:
            log_lines(f"{where}done in {time.perf_counter() - t_plan:.0f} s ({time.perf_counter() - t_all:.0f} s in "
                      f"all); chosen: " + ", ".join(f"{f} {families[f]['chosen']['name']}" for f in families))
        result.computed += [(plan.size, c, s) for c, s in log["computed"]]
        result.reused += [(plan.size, c, s) for c, s in log["reused"]]
        searches.append({"size": plan.size, "budget": plan.timesteps, "eval_every": plan.eval_every,
                         "max_steps": plan.max_steps, "seeds": seed_list,
                         "maps": {"source": source, "map_ids": ids},
                         "optimum_mean": _round(float(np.mean(opt))), "command": command, "families": families,
                         "seconds": round(sum(c["seconds"] for f in families.values() for c in f["candidates"]), 1)})
    kept = [s for s in (previous or {}).get("searches", [])
            if (int(s["size"]), int(s["budget"])) not in {(x["size"], x["budget"]) for x in searches}]
    rec = {"format": TUNED_FORMAT, "format_version": TUNED_FORMAT_VERSION, "package_version": __version__,
           "rule": RULE, "fixed": {f: dict(v) for f, v in FIXED.items()},
           "inherited": {f: list(v) for f, v in INHERITED.items()},
           "searches": sorted([*kept, *searches], key=lambda s: (int(s["size"]), int(s["budget"])))}
    write_text_atomic(record_path, json.dumps(rec, indent=1, sort_keys=True) + "\n")
    result.record, result.searches = rec, searches
    return result


def format_search(search: Mapping[str, Any]) -> str:
    """One (size, budget) search as a text table: every candidate's regret and final success, the chosen marked."""
    def cell(iv: Mapping[str, float], spec: str) -> str:
        return f"{iv['mean']:{spec}} [{iv['low']:{spec}}, {iv['high']:{spec}}]"

    lines = [f"{search['size']}x{search['size']} at {search['budget']:,} timesteps ({len(search['maps']['map_ids'])} "
             f"validation maps x {len(search['seeds'])} seeds)"]
    width = max(len(c["name"]) for f in search["families"].values() for c in f["candidates"])
    lines.append(f"  {'candidate':<{width}}  {'regret [95 % CI]':<26}{'final / optimum':<28}regret - lowest")
    for fam in search["families"].values():
        for c in fam["candidates"]:
            mark = " *" if c["name"] == fam["chosen"]["name"] else ""
            lines.append(f"  {c['name']:<{width}}  {cell(c['regret'], '.2f'):<26}"
                         f"{cell(c['final_fraction_of_optimum'], '.3f'):<28}{cell(c['regret_minus_lowest'], '+.2f')}"
                         f"{mark}")
    return "\n".join(lines)
