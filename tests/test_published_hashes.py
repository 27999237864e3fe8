"""Pins of the published results: every row's configuration hash, recomputed from today's code, is the stored one.

A rerun into a copy of a published folder reuses a file only when its row's configuration hash is unchanged, so a
refactor that moves what a hash covers silently turns every published result into "to be computed". These tests
recompute each hash with the package's own functions (the row from today's registry, the job from today's preset,
the maps or layouts drawn again, the priors loaded and content-hashed) without running a row, and compare it with
the hash ``config.json`` records and the one every raw file in ``runs/`` carries; the set of raw files must be
exactly the rows x seeds. They also pin the chosen settings of the two shipped tuned records and check that the
rows reading them by default still find them.

Covered (rows, raw files):

- ``standard``: 18 rows, 90 files (``runner.config_hash``);
- ``conditional``: 5 rows (the published command's ``--methods``), 25 files;
- ``scale/size_{4,6,8,10,12,16}``: 37 rows, 161 files (``scale``'s plan, maps and rows; ``size.json`` too);
- ``families/<family>_<size>``, the eight entries: 67 rows, 335 files (``families.config_hash`` of
  ``families.resolved_rows``, i.e. with the tuned record ``effective_record`` finds);
- ``tune_baselines/size_<n>_T<budget>``, six searches: 144 candidates, 288 files (``tune_q``'s candidates,
  inherited settings from the record's chosen Q-learning);
- ``tune_baselines/families/<family>_<size>_T<budget>``, eight searches: 168 candidates, 336 files;
- ``yardstick_ties/<family>_<size>``, the yardstick's tie-order search: 6 families x 3 orders, 90 files.

Not covered, and why:

- ``8x8``, ``standard_mixture``, ``vi_unconditional``: ``config.json`` records no row hashes (an older format) and
  no ``runs/`` folder was published;
- ``any_size_search``: its raw files (``benchmarks/search_any_size_prior.py``, a script) hold no configuration
  hash, and half of its candidates used a prior that is not shipped (``runs/grid/l1_100``);
- ``families/crosscheck``: a CSV of paired runs, no hashes;
- ``defaults``, ``defaults/families``, ``defaults_hard``, ``defaults_search``: per-run JSON/CSV records of agents
  made with defaults, no configuration hashes;
- ``conditional_grad``, ``conditional_v0``, ``speed``, and the ``scale`` root: summaries, logs and reports only.

What the hashes depend on besides settings: a families row's hash covers ``TaskFamily.describe()``, the family's
identity (name, class, parameters, declared version, the sha256 of layouts drawn from fixed seeds and its sampler;
:mod:`gan_transfer.families.identity`), never a file's bytes: a comment in ``gan_transfer/families/minigrid.py``
changes no hash (``tests/test_family_identity.py``). ``tuned_family_baselines.json`` is keyed by the same
identity; a search of another identity of the family is an error naming both, never a fallback to untuned
settings. A FrozenLake row's hash covers its prior's content hash (tensor bytes, not file bytes).

The identity used to hold the family's source file's sha256; ``benchmarks/migrate_family_hashes.py`` moved every
published families row and tuning candidate to the explicit identity and recorded each old hash beside its new one
in ``gan_transfer/families/identity_map.json``: (c) below recomputes every old hash under the published legacy
identity and checks it maps to the row's hash today.
"""

from __future__ import annotations

import inspect
import json
from collections.abc import Mapping, Sequence
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from gan_transfer.benchmark import families as fb
from gan_transfer.benchmark import scale, tune_q
from gan_transfer.benchmark.methods import JobConfig
from gan_transfer.benchmark.priors import load_slot, prior_id
from gan_transfer.benchmark.runner import (
    config_hash,
    fill_slots,
    given_maps,
    pick_maps,
    resolve_preset,
    resolve_rows,
    run_benchmark,
)
from gan_transfer.benchmark.specs import METHOD_SPECS, PRESETS, PRIOR_SLOTS, Preset, q_settings
from gan_transfer.benchmark.tune_family import KIND_ROWS, _candidate_row, read_family_record, validation_layouts
from gan_transfer.benchmark.tuned import BASELINE_KINDS, read_tuned_record, tuned_settings
from gan_transfer.envs.maps import map_id
from gan_transfer.envs.model import default_max_steps
from gan_transfer.families.base import TaskFamily, layout_id
from gan_transfer.prior.grid_conditional import fit_size

pytestmark = pytest.mark.usefixtures("one_torch_thread")

RESULTS = Path(__file__).resolve().parents[1] / "benchmarks" / "results"


# ------------------------------------------------------------------------------------------------- helpers
def read_config(folder: Path) -> dict[str, Any]:
    """A published folder's config.json."""
    return json.loads((folder / "config.json").read_text())


def stored(path: Path, *names: str) -> list[np.ndarray]:
    """Some arrays of a raw file (no pickles; the others are not read)."""
    with np.load(path, allow_pickle=False) as npz:
        return [npz[name] for name in names]


def check_raw_files(folder: Path, hashes: Mapping[str, str], seeds: Sequence[int], ids: Sequence[str],
                    ids_key: str) -> int:
    """Every (row, seed) has its file and there is no other; each carries its row's hash and the maps or layouts.

    :param folder: the folder whose ``runs/`` holds ``<row>__seed<k>.npz``.
    :param hashes: each row's recomputed configuration hash.
    :param seeds: the seeds every row ran.
    :param ids: the map or layout ids every file must hold, in order.
    :param ids_key: the array holding them (``map_ids`` or ``layout_ids``).
    :return: how many files were checked.
    """
    files = {}
    for path in sorted((folder / "runs").glob("*.npz")):
        row, _, seed = path.stem.rpartition("__seed")
        files[(row, int(seed))] = path
    expected = {(row, int(s)) for row in hashes for s in seeds}
    assert set(files) == expected, (f"{folder}: raw files without a row {sorted(set(files) - expected)[:5]}, rows "
                                    f"without a file {sorted(expected - set(files))[:5]}")
    wrong = []
    for (row, _), path in files.items():
        chash, held = stored(path, "config_hash", ids_key)
        if str(chash) != hashes[row]:
            wrong.append(f"{path.name}: stored {chash}, today {hashes[row]}")
        assert [str(i) for i in held] == list(ids), f"{path} holds other {ids_key} than today's draw"
    assert not wrong, f"{folder}: {len(wrong)} of {len(files)} raw files no longer match: {wrong[:3]}"
    return len(files)


def check_config_rows(folder: Path, config: Mapping[str, Any], hashes: Mapping[str, str]) -> None:
    """config.json names exactly these rows, each with its recomputed hash."""
    recorded = {name: row["config_hash"] for name, row in config["rows"].items()}
    assert sorted(recorded) == sorted(hashes), f"{folder}: config.json's rows differ from today's"
    changed = {name: (recorded[name], h) for name, h in hashes.items() if recorded[name] != h}
    assert not changed, f"{folder}: rows whose hash changed (stored, today): {changed}"


def job_config(preset: Preset, max_steps: int) -> JobConfig:
    """The job of a preset, as run_benchmark builds it."""
    return JobConfig(preset.timesteps, preset.eval_every, tuple(preset.search_ns), preset.search_episodes,
                     preset.search_exact_max, preset.hybrid_n, preset.hybrid_exact_n, max_steps=int(max_steps))


def benchmark_hashes(preset: Preset, given: Mapping[str, Any], maps: Sequence[Sequence[str]] | None = None,
                     max_steps: int | None = None, extra: Mapping[str, Any] | None = None
                     ) -> tuple[dict[str, str], list[str], JobConfig]:
    """Each row's hash as :func:`run_benchmark` computes it: its preamble (slots, maps, job, prior ids), no row run.

    :param preset: the preset (its rows, budget, grid, size).
    :param given: ``{slot: prior}`` as run_benchmark's arguments fill them.
    :param maps: the held-out maps given (``None``: the first prior's test maps).
    :param max_steps: the step limit (``None``: the maps' default).
    :param extra: extra priors (``cond_pull_<name>`` rows).
    :return: ``({row: hash}, map ids, job)``.
    """
    rows = resolve_rows(preset.methods, extra)
    slots = {**given, **dict(extra or {})}
    priors = fill_slots(rows, slots, None) if maps is None or any(r.uses_prior for r in rows) else {}
    if preset.map_size is not None:  # an any-size prior answers for the preset's side, as in run_benchmark
        priors = {slot: fit_size(p, preset.map_size ** 2) for slot, p in priors.items()}
    maps = pick_maps(priors, preset) if maps is None else given_maps(priors, maps)
    ids = [map_id(m) for m in maps]
    priors = {slot: fit_size(p, len(ids[0])) for slot, p in priors.items()}
    cfg = job_config(preset, max_steps if max_steps is not None else default_max_steps(len(maps[0])))
    ids_of = {slot: prior_id(p) for slot, p in priors.items()}
    return {r.name: config_hash(r, cfg, ids, ids_of.get(r.prior)) for r in rows}, ids, cfg


def default_priors() -> dict[str, Any]:
    """What run_benchmark fills each prior slot with when not told (the published folders used these)."""
    params = inspect.signature(run_benchmark).parameters
    return {slot: params[arg].default for slot, arg in PRIOR_SLOTS.items()}


def plain(value: Any) -> Any:
    """A value as config.json holds it (tuples as lists)."""
    return json.loads(json.dumps(value))


@pytest.fixture(scope="module")
def scale_priors() -> dict[str, Any]:
    """The scale benchmark's two priors by their default names, loaded once for every size."""
    params = inspect.signature(scale.run_scale).parameters
    return {"any_size": load_slot(params["any_size_prior"].default, "any_size", "conditional"),
            scale.PRIOR_4X4_SLOT: load_slot(params["conditional_prior"].default, scale.PRIOR_4X4_SLOT, "conditional")}


# -------------------------------------------------------------------------------- (a) the benchmark's folders
@pytest.mark.parametrize("name", ["standard", "conditional"])
def test_preset_folder_hashes(name: str) -> None:
    folder = RESULTS / name
    config = read_config(folder)
    published = tuple(config["preset"]["methods"])  # conditional's command named a subset of the preset's rows
    assert set(published) <= set(PRESETS[name].methods)
    preset = resolve_preset(name, published)
    hashes, ids, cfg = benchmark_hashes(preset, default_priors())
    assert config["job"] == plain(asdict(cfg)), f"{folder}: today's {name} preset has another job"
    check_config_rows(folder, config, hashes)
    assert check_raw_files(folder, hashes, range(preset.seeds), ids, "map_ids") == len(hashes) * preset.seeds


@pytest.mark.parametrize("size", list(scale.SCALE_PLAN))
def test_scale_folder_hashes(size: int, scale_priors: Mapping[str, Any]) -> None:
    # as scale._run_size: its maps, rows and preset, then run_benchmark's hashes
    plan = scale.SCALE_PLAN[size]
    folder = scale.size_folder(RESULTS / "scale", size)
    only_4x4 = scale_priors[scale.PRIOR_4X4_SLOT] if size == 4 else None
    maps, _ = scale.scale_maps(size, plan.n_maps, scale_priors["any_size"], only_4x4)
    rows = scale.size_rows(size)
    extra = {scale.PRIOR_4X4_SLOT: only_4x4} if scale.PRIOR_4X4_ROW in rows else None
    base = tuple(r for r in rows if r != scale.PRIOR_4X4_ROW)
    preset = Preset(f"scale_{size}x{size}", n_maps=len(maps), seeds=plan.seeds, timesteps=plan.timesteps,
                    eval_every=plan.eval_every, methods=base, map_size=size,
                    success_at=20_000 if plan.timesteps >= 20_000 else None)
    given = {"any_size": scale_priors["any_size"], "conditional": only_4x4 if only_4x4 is not None else scale.PRIOR_4X4}
    hashes, ids, cfg = benchmark_hashes(preset, given, maps, plan.max_steps, extra)
    config = read_config(folder)
    assert config["job"] == plain(asdict(cfg))
    check_config_rows(folder, config, hashes)
    record = scale.read_size_record(folder)
    assert record["map_ids"] == ids and record["rows"] == list(hashes) and record["plan"] == asdict(plan)
    assert check_raw_files(folder, hashes, range(plan.seeds), ids, "map_ids") == len(hashes) * plan.seeds


def _entry_id(entry: fb.FamilyEntry) -> str:
    """A preset entry's test id, as its folder is named."""
    return f"{entry.family.split(':')[-1]}_{entry.size}"


@pytest.mark.parametrize("entry", fb.FAMILIES_PRESET.entries, ids=_entry_id)
def test_families_folder_hashes(entry: fb.FamilyEntry) -> None:
    preset = fb.FAMILIES_PRESET
    family = fb.resolve_family(entry.family)
    folder = fb.family_folder(RESULTS / "families", family, entry.size)
    config = read_config(folder)
    skipped = {name for name, _ in entry.skip}
    rows = tuple(r for r in preset.rows if r not in skipped)  # the preset's rows of this entry, as run_families
    specs = fb.resolved_rows(family, entry.size, entry.timesteps, rows)  # the default record lookup included
    grid = fb.evaluation_grid(entry.timesteps)
    ids = [layout_id(x) for x in fb.held_out_layouts(family, entry.size, preset.n_layouts)]
    assert config["layout_ids"] == ids and config["grid"] == [int(t) for t in grid]
    hashes = {name: fb.config_hash(family, specs[name], entry.timesteps, grid, ids) for name in rows}
    check_config_rows(folder, config, hashes)
    assert config["timesteps"] == entry.timesteps and config["family"] == family.describe()
    seeds = {row["seeds"] for row in config["rows"].values()}
    assert seeds == {preset.seeds}
    assert check_raw_files(folder, hashes, range(preset.seeds), ids, "layout_ids") == len(rows) * preset.seeds


# ------------------------------------------------------------------------------ (a) the tuning searches' runs
def _frozen_lake_searches() -> list[dict[str, Any]]:
    """The searches of the shipped tuned-baselines record (one per scale size and budget)."""
    return read_tuned_record()["searches"]


def _family_searches() -> list[dict[str, Any]]:
    """The searches of the shipped families tuned-baselines record (one per preset entry)."""
    return read_family_record(fb.SHIPPED_FAMILY_RECORD)["searches"]


def _family_of(search: Mapping[str, Any]) -> TaskFamily:
    """The family of a search, resolved as the preset resolves it (the example from its file)."""
    entry = next(e for e in fb.FAMILIES_PRESET.entries if e.family.split(":")[-1] == search["family_name"])
    return fb.resolve_family(entry.family)


@pytest.mark.parametrize("search", _frozen_lake_searches(), ids=lambda s: f"size_{s['size']}_T{s['budget']}")
def test_tune_baselines_candidate_hashes(search: dict[str, Any], scale_priors: Mapping[str, Any]) -> None:
    size, budget = int(search["size"]), int(search["budget"])
    plan = scale.size_plan(size, timesteps=budget)
    assert (plan.eval_every, plan.max_steps) == (search["eval_every"], search["max_steps"])
    maps, _ = tune_q.validation_maps(size, len(search["maps"]["map_ids"]), scale_priors[scale.PRIOR_4X4_SLOT])
    ids = [map_id(m) for m in maps]
    assert ids == search["maps"]["map_ids"]
    cfg = JobConfig(plan.timesteps, plan.eval_every, (1,), 1, 1, 1, 1, max_steps=plan.max_steps)  # as run_tune_q
    chosen = search["families"]["vanilla"]["chosen"]["settings"]
    hashes = {}
    for kind in BASELINE_KINDS:
        inherited = {k: chosen[k] for k in tune_q.INHERITED.get(kind, ())}
        for cand in tune_q.candidates(kind, tune_q.default_grid(size)[kind], inherited):
            hashes[cand.name] = config_hash(cand.spec(), cfg, ids, None)
    folder = RESULTS / "tune_baselines" / f"size_{size}_T{budget}"
    assert check_raw_files(folder, hashes, search["seeds"], ids, "map_ids") == len(hashes) * len(search["seeds"])


@pytest.mark.parametrize("search", _family_searches(), ids=lambda s: f"{s['family_name']}_{s['size']}_T{s['budget']}")
def test_tune_family_candidate_hashes(search: dict[str, Any]) -> None:
    family = _family_of(search)
    size, budget = int(search["size"]), int(search["budget"])
    layouts, split = validation_layouts(family, size, len(search["layout_ids"]))
    ids = [layout_id(x) for x in layouts]
    assert ids == search["layout_ids"] and split == search["split"]
    grid = fb.evaluation_grid(budget)
    grids = tune_q.parse_grid(None, size)
    chosen = search["baseline_kinds"]["vanilla"]["chosen"]["settings"]
    hashes = {}
    for kind in BASELINE_KINDS:
        inherited = {k: chosen[k] for k in tune_q.INHERITED.get(kind, ())}
        for cand in tune_q.candidates(kind, grids[kind], inherited):
            hashes[cand.name] = fb.config_hash(family, _candidate_row(kind, cand), budget, grid, ids)
    folder = RESULTS / "tune_baselines" / "families" / f"{family.name}_{size}_T{budget}"
    seeds = range(int(search["seeds"]))
    assert check_raw_files(folder, hashes, seeds, ids, "layout_ids") == len(hashes) * len(seeds)


def test_yardstick_ties_search_hashes() -> None:
    """The yardstick's tie-order search (``benchmarks/search_yardstick_ties.py``): every order's files, per family."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("search_yardstick_ties",
                                                  RESULTS.parent / "search_yardstick_ties.py")
    script = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(script)
    from dataclasses import replace

    from gan_transfer.benchmark.tune_family import validation_layouts

    record = json.loads((RESULTS / "yardstick_ties" / "search.json").read_text())
    entries = {e.family: e for e in script.minigrid_entries()}
    assert sorted(s["family"] for s in record["searches"]) == sorted(entries)
    for search in record["searches"]:
        entry = entries[search["family"]]
        family = fb.resolve_family(entry.family)
        layouts, _ = validation_layouts(family, entry.size, len(search["layout_ids"]))
        ids = [layout_id(x) for x in layouts]
        assert ids == search["layout_ids"] and search["budget"] == entry.timesteps
        grid = fb.evaluation_grid(entry.timesteps)
        hashes = {f"ties_{o}": fb.config_hash(family, replace(fb.FAMILY_ROWS[script.BASE_ROW], name=f"ties_{o}",
                                                              ties=o), entry.timesteps, grid, ids)
                  for o in search["orders"]}
        assert {f"ties_{o}": v["config_hash"] for o, v in search["orders"].items()} == hashes
        folder = fb.family_folder(RESULTS / "yardstick_ties", family, entry.size)
        seeds = range(int(search["seeds"]))
        assert check_raw_files(folder, hashes, seeds, ids, "layout_ids") == len(hashes) * len(seeds)


# ------------------------------------------------------------------------ (b) the shipped tuned records' choices
def vanilla(learning_rate: float, exploration_fraction: float) -> dict[str, float]:
    """A chosen epsilon-greedy setting, every key written out."""
    return {"exploration_final_eps": 0.05, "exploration_fraction": exploration_fraction,
            "exploration_initial_eps": 1.0, "failure_penalty": 0.0, "gamma": 0.99, "learning_rate": learning_rate}


def optimistic(learning_rate: float, q_init_value: float) -> dict[str, float]:
    """A chosen optimistic-initial-values setting, every key written out."""
    return {"exploration_final_eps": 0.05, "exploration_fraction": 1.0, "exploration_initial_eps": 0.05,
            "failure_penalty": 0.0, "gamma": 0.99, "learning_rate": learning_rate, "q_init_value": q_init_value}


def ucb(ucb_bonus: float) -> dict[str, float]:
    """A chosen UCB setting, every key written out."""
    return {"exploration_final_eps": 0.0, "exploration_fraction": 1.0, "exploration_initial_eps": 0.0,
            "failure_penalty": 0.0, "gamma": 0.99, "learning_rate": 0.1, "q_init_value": 1.0, "ucb_bonus": ucb_bonus}


#: tuned_baselines.json: (size, budget) -> the chosen (name, settings) of vanilla, optimistic, ucb
TUNED_CHOSEN: dict[tuple[int, int], tuple[tuple[str, dict[str, float]], ...]] = {
    (4, 50_000): (("vanilla_lr0p1_frac0p5", vanilla(0.1, 0.5)), ("optimistic_q0p5", optimistic(0.1, 0.5)),
                  ("ucb_c0p01", ucb(0.01))),
    (6, 50_000): (("vanilla_lr0p3_frac0p5", vanilla(0.3, 0.5)), ("optimistic_q0p5", optimistic(0.3, 0.5)),
                  ("ucb_c0p001", ucb(0.001))),
    (8, 100_000): (("vanilla_lr0p3_frac0p8", vanilla(0.3, 0.8)), ("optimistic_q0p5", optimistic(0.3, 0.5)),
                   ("ucb_c0p0003", ucb(0.0003))),
    (10, 150_000): (("vanilla_lr0p3_frac0p5", vanilla(0.3, 0.5)), ("optimistic_q0p1", optimistic(0.3, 0.1)),
                    ("ucb_c0p0003", ucb(0.0003))),
    (12, 200_000): (("vanilla_lr0p1_frac0p5_g0p99", vanilla(0.1, 0.5)), ("optimistic_q0p5", optimistic(0.1, 0.5)),
                    ("ucb_c0p001", ucb(0.001))),
    (16, 100_000): (("vanilla_lr0p1_frac0p5_g0p99", vanilla(0.1, 0.5)), ("optimistic_q1", optimistic(0.1, 1.0)),
                    ("ucb_c0p001", ucb(0.001))),
}
#: tuned_family_baselines.json: (family, size, budget) -> the chosen (name, settings) of vanilla, optimistic, ucb
FAMILY_CHOSEN: dict[tuple[str, int, int], tuple[tuple[str, dict[str, float]], ...]] = {
    ("LavaCrossingS9N2", 9, 300_000): (("vanilla_lr0p1_frac0p5", vanilla(0.1, 0.5)),
                                       ("optimistic_q0p03", optimistic(0.1, 0.03)), ("ucb_c0p0001", ucb(0.0001))),
    ("LavaCrossingS9N3", 9, 300_000): (("vanilla_lr0p1_frac0p5", vanilla(0.1, 0.5)),
                                       ("optimistic_q0p03", optimistic(0.1, 0.03)), ("ucb_c0p0003", ucb(0.0003))),
    ("LavaCrossingS11N5", 11, 300_000): (("vanilla_lr0p1_frac0p5", vanilla(0.1, 0.5)),
                                         ("optimistic_q0p03", optimistic(0.1, 0.03)), ("ucb_c0p0003", ucb(0.0003))),
    ("SimpleCrossingS9N2", 9, 100_000): (("vanilla_lr0p1_frac0p5", vanilla(0.1, 0.5)),
                                         ("optimistic_q0p03", optimistic(0.1, 0.03)), ("ucb_c0p003", ucb(0.003))),
    ("SimpleCrossingS9N3", 9, 100_000): (("vanilla_lr0p1_frac0p5", vanilla(0.1, 0.5)),
                                         ("optimistic_q0p03", optimistic(0.1, 0.03)), ("ucb_c0p0003", ucb(0.0003))),
    ("SimpleCrossingS11N5", 11, 300_000): (("vanilla_lr0p1_frac0p5", vanilla(0.1, 0.5)),
                                           ("optimistic_q0p03", optimistic(0.1, 0.03)), ("ucb_c0p0001", ucb(0.0001))),
    ("ClusteredLake", 6, 100_000): (("vanilla_lr0p1_frac0p5", vanilla(0.1, 0.5)),
                                    ("optimistic_q0p5", optimistic(0.1, 0.5)), ("ucb_c0p001", ucb(0.001))),
    ("ClusteredLake", 8, 300_000): (("vanilla_lr0p1_frac0p5", vanilla(0.1, 0.5)),
                                    ("optimistic_q0p5", optimistic(0.1, 0.5)), ("ucb_c0", ucb(0.0))),
}


def _chosen(kinds: Mapping[str, Any]) -> tuple[tuple[str, dict[str, float]], ...]:
    """A search's chosen (name, settings) per baseline kind, in BASELINE_KINDS order."""
    return tuple((kinds[k]["chosen"]["name"], kinds[k]["chosen"]["settings"]) for k in BASELINE_KINDS)


def test_tuned_record_chosen_settings_unchanged() -> None:
    record = {(int(s["size"]), int(s["budget"])): _chosen(s["families"]) for s in _frozen_lake_searches()}
    assert record == TUNED_CHOSEN


@pytest.mark.parametrize("key", list(TUNED_CHOSEN), ids=lambda k: f"size_{k[0]}_T{k[1]}")
def test_sized_rows_read_the_shipped_record(key: tuple[int, int]) -> None:
    size, budget = key
    assert scale.SCALE_PLAN[size].timesteps == budget  # the scale size runs at the budget that was tuned
    for kind, (_, settings) in zip(BASELINE_KINDS, TUNED_CHOSEN[key]):
        assert tuned_settings(kind, size, budget) == settings
        resolved = q_settings(METHOD_SPECS[f"{kind}_sized"], size, budget)  # the row, with no record named
        assert {k: resolved[k] for k in settings} == settings


def test_family_record_chosen_settings_unchanged() -> None:
    record = {(s["family_name"], int(s["size"]), int(s["budget"])): _chosen(s["baseline_kinds"])
              for s in _family_searches()}
    assert record == FAMILY_CHOSEN


@pytest.mark.parametrize("entry", fb.FAMILIES_PRESET.entries, ids=_entry_id)
def test_family_rows_find_and_use_the_shipped_record(entry: fb.FamilyEntry) -> None:
    family = fb.resolve_family(entry.family)
    # a None here means the learning rows silently run untuned (e.g. the family's source file changed)
    assert fb.effective_record(family, entry.size, entry.timesteps, None) == fb.SHIPPED_FAMILY_RECORD
    rows = fb.resolved_rows(family, entry.size, entry.timesteps, tuple(KIND_ROWS.values()))
    pinned = FAMILY_CHOSEN[(family.name, entry.size, entry.timesteps)]
    for kind, (_, settings) in zip(BASELINE_KINDS, pinned):
        row = rows[KIND_ROWS[kind]]
        assert row.spec.q_overrides == tuple(sorted(settings.items()))
        assert row.label.endswith("(tuned on validation layouts)")


def test_every_published_entry_is_pinned() -> None:
    # a new published entry or search must get its pins here
    assert {(e.family.split(":")[-1], e.size, e.timesteps) for e in fb.FAMILIES_PRESET.entries} == set(FAMILY_CHOSEN)
    assert {(size, plan.timesteps) for size, plan in scale.SCALE_PLAN.items()} == set(TUNED_CHOSEN)


# ------------------------------------------------- (c) the identity change: every published row's old -> new hash
#: the source files' sha256 of the legacy identities every published families row was made under
PUBLISHED_SOURCES = {"gan_transfer.families.minigrid.MiniGridFamily": "569a87b0a326c515477da5e4022bb3dfdcc10106bdce22"
                     "1a08feb0c48c143fc7",
                     "ClusteredLake": "a87b99f2ef75d01749ffc209dc65371cd62c0f9e3b4eb3a2255c36ddd29e2379"}
#: published (folder, row) made under the explicit identity, so with no old hash (none yet)
ROWS_AFTER_VERSIONS: frozenset[tuple[str, str]] = frozenset()


def _published_legacy(family: TaskFamily) -> dict[str, Any]:
    """The one legacy identity the map pairs with the family's identity today, checked to be the published one."""
    from gan_transfer.families.identity import read_identity_map

    olds = [p["old"] for p in read_identity_map()["identities"] if p["new"] == family.describe()]
    assert len(olds) == 1, f"{family.name}: {len(olds)} legacy identities paired with its identity today"
    cls = olds[0]["class"]  # a family file's class: a module named after the file's digest, then its name
    source = PUBLISHED_SOURCES[cls] if cls in PUBLISHED_SOURCES else PUBLISHED_SOURCES[cls.rpartition(".")[2]]
    assert olds[0]["source_sha256"] == source
    return olds[0]


def _mapped(folder: Path) -> dict[str, list[str]]:
    from gan_transfer.families.identity import read_identity_map

    return read_identity_map()["rows"][folder.relative_to(RESULTS.parent.parent).as_posix()]


@pytest.mark.parametrize("entry", fb.FAMILIES_PRESET.entries, ids=_entry_id)
def test_families_rows_old_hashes_map_to_new(entry: fb.FamilyEntry) -> None:
    family = fb.resolve_family(entry.family)
    folder = fb.family_folder(RESULTS / "families", family, entry.size)
    config = read_config(folder)
    legacy = _published_legacy(family)
    mapped = _mapped(folder)
    key = folder.relative_to(RESULTS.parent.parent).as_posix()
    assert set(mapped) == {n for n in config["rows"] if (key, n) not in ROWS_AFTER_VERSIONS}
    for name, row in config["rows"].items():
        if (key, name) in ROWS_AFTER_VERSIONS:
            continue
        old = fb.row_hash(legacy, row["settings"], entry.timesteps, config["grid"], config["layout_ids"])
        assert mapped[name] == [old, row["config_hash"]], f"{folder} row {name}"


@pytest.mark.parametrize("search", _family_searches(), ids=lambda s: f"{s['family_name']}_{s['size']}_T{s['budget']}")
def test_tune_family_candidates_old_hashes_map_to_new(search: dict[str, Any]) -> None:
    family = _family_of(search)
    size, budget = int(search["size"]), int(search["budget"])
    legacy = _published_legacy(family)
    grid = fb.evaluation_grid(budget)
    grids = tune_q.parse_grid(None, size)
    chosen = search["baseline_kinds"]["vanilla"]["chosen"]["settings"]
    expected = {}
    for kind in BASELINE_KINDS:
        inherited = {k: chosen[k] for k in tune_q.INHERITED.get(kind, ())}
        for cand in tune_q.candidates(kind, grids[kind], inherited):
            row = _candidate_row(kind, cand)
            expected[cand.name] = [fb.row_hash(legacy, plain(row.settings()), budget, grid, search["layout_ids"]),
                                   fb.config_hash(family, row, budget, grid, search["layout_ids"])]
    assert _mapped(RESULTS / "tune_baselines" / "families" / f"{family.name}_{size}_T{budget}") == expected


def test_yardstick_ties_old_hashes_map_to_new() -> None:
    import importlib.util
    from dataclasses import replace

    spec = importlib.util.spec_from_file_location("search_yardstick_ties",
                                                  RESULTS.parent / "search_yardstick_ties.py")
    script = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(script)
    record = json.loads((RESULTS / "yardstick_ties" / "search.json").read_text())
    entries = {e.family: e for e in script.minigrid_entries()}
    for search in record["searches"]:
        entry = entries[search["family"]]
        family = fb.resolve_family(entry.family)
        legacy = _published_legacy(family)
        grid = fb.evaluation_grid(entry.timesteps)
        expected = {}
        for order in search["orders"]:
            row = replace(fb.FAMILY_ROWS[script.BASE_ROW], name=f"ties_{order}", ties=order)
            expected[row.name] = [fb.row_hash(legacy, plain(row.settings()), entry.timesteps, grid,
                                              search["layout_ids"]),
                                  search["orders"][order]["config_hash"]]
        assert _mapped(fb.family_folder(RESULTS / "yardstick_ties", family, entry.size)) == expected
