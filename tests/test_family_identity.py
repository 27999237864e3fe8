"""A family's identity is explicit: its version and the layouts it draws, never its file's bytes.

A comment in a family's file changes no hash (it used to change 42 of the 55 published families rows' hashes and
turn the learning rows untuned); a version bump or another generator changes every hash, and a tuned record, a
dataset or a layout prior of another identity is an error naming both, never a silent fallback. A results folder
of a family's legacy identity (its source file's sha256) is reused on resume, migrated in place.
"""

from __future__ import annotations

import importlib.util
import inspect
import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from gan_transfer.benchmark import families as fb
from gan_transfer.benchmark.family_migrate import migrate_family_folder
from gan_transfer.benchmark.family_results import read_row_result, rehash_row_result
from gan_transfer.families import identity
from gan_transfer.families.base import layout_id
from gan_transfer.families.loader import load_family_file
from gan_transfer.families.registry import get_family

REPO = Path(__file__).resolve().parents[1]
RESULTS = REPO / "benchmarks" / "results" / "families"
ENTRY = next(e for e in fb.FAMILIES_PRESET.entries if e.family == "SimpleCrossingS9N2")


def _minigrid_copy_with_a_comment(tmp_path: Path) -> type:
    """MiniGridFamily built from a copy of its file with one comment line added (as the same module)."""
    source = REPO / "gan_transfer" / "families" / "minigrid.py"
    copy = tmp_path / "minigrid.py"
    copy.write_text(source.read_text() + "# a one-line comment\n")
    spec = importlib.util.spec_from_file_location("gan_transfer.families.minigrid", copy)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)  # not put in sys.modules: the package's own module stays as it is
    return module.MiniGridFamily


def _hashes(family, entry: fb.FamilyEntry) -> dict[str, str]:
    rows = tuple(r for r in fb.FAMILIES_PRESET.rows if r not in dict(entry.skip))
    specs = fb.resolved_rows(family, entry.size, entry.timesteps, rows)
    grid = fb.evaluation_grid(entry.timesteps)
    ids = [layout_id(x) for x in fb.held_out_layouts(family, entry.size, fb.FAMILIES_PRESET.n_layouts)]
    return {name: fb.config_hash(family, specs[name], entry.timesteps, grid, ids) for name in rows}


def test_a_comment_in_minigrid_py_changes_no_hash(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    family = get_family(ENTRY.family)
    legacy = identity.legacy_identity(family)
    edited = _minigrid_copy_with_a_comment(tmp_path)(ENTRY.family)
    # every read of a family's source now reads the edited copy: the legacy identity changes, the identity does not
    monkeypatch.setattr(inspect, "getsourcefile", lambda obj: str(tmp_path / "minigrid.py"))
    assert identity.legacy_identity(edited) != legacy
    assert edited.describe() == family.describe()
    assert fb.effective_record(edited, ENTRY.size, ENTRY.timesteps, None) == fb.SHIPPED_FAMILY_RECORD
    published = {n: r["config_hash"] for n, r in json.loads((RESULTS / "SimpleCrossingS9N2_9" / "config.json")
                                                            .read_text())["rows"].items()}
    assert _hashes(edited, ENTRY) == published


def test_a_comment_in_the_example_family_changes_no_identity(tmp_path: Path) -> None:
    for name in ("clustered_lake.py", "clustered_lake_sampler.py"):
        shutil.copy(REPO / "examples" / name, tmp_path / name)
    with open(tmp_path / "clustered_lake.py", "a") as fh:
        fh.write("# a one-line comment\n")
    edited = load_family_file(f"{tmp_path / 'clustered_lake.py'}:ClusteredLake")
    original = fb.resolve_family(fb.EXAMPLE_FAMILY)
    assert edited.describe() == original.describe() and edited.describe()["class"] == "file:ClusteredLake"


def test_the_identity_names_version_layouts_and_sampler() -> None:
    family = get_family("LavaGapS5")
    described = family.describe()
    assert set(described) == {"family", "class", "params", "version", "layouts_sha256", "sampler"}
    assert described["version"] == 1 and described["class"] == "gan_transfer.families.minigrid.MiniGridFamily"
    assert described["sampler"] == "gan_transfer.families.minigrid.MiniGridFamily.conditional_sampler"
    lines = "".join(f"5:{s}:{layout_id(family.generate(5, s))}\n" for s in range(identity.IDENTITY_DRAWS))
    import hashlib

    assert described["layouts_sha256"] == hashlib.sha256(lines.encode()).hexdigest()
    frozen = get_family("FrozenLake").describe()
    assert frozen["sampler"] == "gan_transfer.families.frozen_lake.FrozenLakeFamily.conditional_sampler"
    assert identity.identity_sizes(get_family("FrozenLake")) == list(range(2, 17))


def test_another_generator_or_version_changes_the_identity(monkeypatch: pytest.MonkeyPatch) -> None:
    family = get_family("LavaGapS6")
    before = family.describe()
    other = get_family("LavaGapS6")
    monkeypatch.setattr(other, "generate", lambda size, seed: family.generate(size, seed + 1))
    assert other.describe()["layouts_sha256"] != before["layouts_sha256"]
    monkeypatch.setattr(type(family), "version", 2)
    assert get_family("LavaGapS6").describe() == {**before, "version": 2}
    monkeypatch.setattr(type(family), "version", 0)
    with pytest.raises(ValueError, match="version is 0; expected a positive integer"):
        get_family("LavaGapS6").describe()


def test_a_tuned_record_or_prior_of_another_version_is_an_error_naming_both(monkeypatch: pytest.MonkeyPatch) -> None:
    family = get_family(ENTRY.family)
    monkeypatch.setattr(type(family), "version", 2)
    bumped = get_family(ENTRY.family)
    both = '"version": 1.*"version": 2'
    with pytest.raises(ValueError, match=f"tuned_family_baselines.json.*{both}"):
        fb.effective_record(bumped, ENTRY.size, ENTRY.timesteps, None)  # never None: the rows would run untuned
    with pytest.raises(ValueError, match=f"tuned_family_baselines.json.*{both}"):
        fb.resolved_rows(bumped, ENTRY.size, ENTRY.timesteps, ("vanilla",), fb.SHIPPED_FAMILY_RECORD)
    with pytest.raises(ValueError, match=f"layout prior.*{both}"):
        fb.family_layout_prior(bumped, ENTRY.size)
    assert fb.effective_record(bumped, ENTRY.size, 1234, None) is None  # no search of that budget at all: untuned


def test_a_dataset_of_another_version_is_an_error_naming_both(tmp_path: Path,
                                                              monkeypatch: pytest.MonkeyPatch) -> None:
    from gan_transfer.dataset.family import build_family_dataset, load_family_dataset

    build_family_dataset(tmp_path / "gap", get_family("LavaGapS5"), 5, masks_per_layout=2, test_fraction=0.34)
    monkeypatch.setattr(type(get_family("LavaGapS5")), "version", 2)
    with pytest.raises(ValueError, match='family dataset.*"version": 1.*"version": 2'):
        load_family_dataset(tmp_path / "gap", get_family("LavaGapS5"))


def _unmigrate(folder: Path, family) -> dict[str, str]:
    """Put a migrated folder back under the family's published legacy identity (as a user's old folder is)."""
    legacy = next(p["old"] for p in identity.read_identity_map()["identities"] if p["new"] == family.describe())
    config = json.loads((folder / "config.json").read_text())
    old = {}
    for name, row in config["rows"].items():
        old[name] = fb.row_hash(legacy, row["settings"], config["timesteps"], config["grid"], config["layout_ids"])
        for path in (folder / "runs").glob(f"{name}__seed*.npz"):
            rehash_row_result(path, [row["config_hash"]], old[name])
        row["config_hash"] = old[name]
    config["family"] = legacy
    (folder / "config.json").write_text(json.dumps(config, indent=2, sort_keys=True))
    return old


def test_a_folder_of_the_legacy_identity_is_reused_and_migrated(tmp_path: Path) -> None:
    family = get_family(ENTRY.family)
    src = RESULTS / "SimpleCrossingS9N2_9"
    folder = fb.family_folder(tmp_path, family, ENTRY.size)
    shutil.copytree(src, folder)
    published = {n: r["config_hash"] for n, r in json.loads((src / "config.json").read_text())["rows"].items()}
    old = _unmigrate(folder, family)
    assert set(old.values()).isdisjoint(published.values())
    before = {p.name: read_row_result(p)["success"] for p in (folder / "runs").glob("*.npz")}
    run = fb.run_family(family, ENTRY.size, ENTRY.timesteps, tmp_path, fb.FAMILIES_PRESET.n_layouts,
                        fb.FAMILIES_PRESET.seeds, rows=("model_based", "vanilla"))
    assert not run.computed and len(run.reused) == 10
    config = json.loads((folder / "config.json").read_text())
    assert config["family"] == family.describe()
    assert {n: r["config_hash"] for n, r in config["rows"].items()} == published  # every row, not only those run
    for path in (folder / "runs").glob("*.npz"):
        row = path.stem.rpartition("__seed")[0]
        out = read_row_result(path, published[row])
        np.testing.assert_array_equal(out["success"], before[path.name])  # the results, untouched
    mapped = identity.read_identity_map()["rows"]["benchmarks/results/families/SimpleCrossingS9N2_9"]
    assert {n: old[n] for n in published} == {n: mapped[n][0] for n in published}
    stamps = {p: p.stat().st_mtime_ns for p in folder.rglob("*")}
    assert migrate_family_folder(folder, family) == {n: tuple(mapped[n]) for n in published}
    assert stamps == {p: p.stat().st_mtime_ns for p in folder.rglob("*")}  # a second migration rewrites nothing


def test_a_folder_of_another_identity_is_refused_naming_both(tmp_path: Path) -> None:
    family = get_family(ENTRY.family)
    folder = fb.family_folder(tmp_path, family, ENTRY.size)
    shutil.copytree(RESULTS / "SimpleCrossingS9N2_9", folder)
    config = json.loads((folder / "config.json").read_text())
    config["family"] = {**config["family"], "version": 7}
    (folder / "config.json").write_text(json.dumps(config))
    with pytest.raises(ValueError, match='"version": 7.*neither.*"version": 1'):
        migrate_family_folder(folder, family)
    with pytest.raises(ValueError, match='another run.*"version": 7.*"version": 1'):
        fb.run_family(family, ENTRY.size, ENTRY.timesteps, tmp_path, fb.FAMILIES_PRESET.n_layouts,
                      fb.FAMILIES_PRESET.seeds, rows=("model_based",))


def test_tuning_candidates_of_the_legacy_identity_are_reused(tmp_path: Path) -> None:
    from gan_transfer.benchmark.tune_family import find_family_search, run_tune_family

    family = get_family(ENTRY.family)
    name = f"{family.name}_{ENTRY.size}_T{ENTRY.timesteps}"
    work = tmp_path / "work"
    shutil.copytree(REPO / "benchmarks" / "results" / "tune_baselines" / "families" / name, work / name)
    mapped = identity.read_identity_map()["rows"][f"benchmarks/results/tune_baselines/families/{name}"]
    for path in (work / name / "runs").glob("*.npz"):  # back to the hashes they were published with
        old, new = mapped[path.stem.rpartition("__seed")[0]]
        rehash_row_result(path, [new], old)
    shipped = find_family_search(fb.SHIPPED_FAMILY_RECORD, family, ENTRY.size, ENTRY.timesteps)
    lines: list[str] = []
    search = run_tune_family(family, ENTRY.size, ENTRY.timesteps, tmp_path / "record.json", work,
                             n_layouts=len(shipped["layout_ids"]), seeds=shipped["seeds"], log=lines.append)
    assert len(lines) == len(mapped) and all(f"(0 of {shipped['seeds']} seeds computed" in line for line in lines)
    for kind, found in shipped["baseline_kinds"].items():  # the same search, from the same files
        assert search["baseline_kinds"][kind]["chosen"] == found["chosen"]
        assert search["baseline_kinds"][kind]["candidates"] == found["candidates"]
    for path in (work / name / "runs").glob("*.npz"):
        assert str(read_row_result(path)["config_hash"]) == mapped[path.stem.rpartition("__seed")[0]][1]


def test_a_record_search_of_the_legacy_identity_is_the_familys_the_identity_todays_first(tmp_path: Path) -> None:
    import copy

    from gan_transfer.benchmark.tune_family import family_tuned_settings, read_family_record

    family = get_family(ENTRY.family)
    legacy = next(p["old"] for p in identity.read_identity_map()["identities"] if p["new"] == family.describe())
    rec = read_family_record(fb.SHIPPED_FAMILY_RECORD)
    search = next(s for s in rec["searches"] if s["family"] == family.describe() and s["size"] == ENTRY.size)
    old = copy.deepcopy(search)
    old["family"] = legacy
    old["baseline_kinds"]["vanilla"]["chosen"]["settings"]["learning_rate"] = 0.5
    chosen = search["baseline_kinds"]["vanilla"]["chosen"]["settings"]
    path = tmp_path / "record.json"
    for searches, expected in (([old, search], chosen), ([old], {**chosen, "learning_rate": 0.5})):
        path.write_text(json.dumps({**rec, "searches": searches}))
        assert family_tuned_settings(path, family, "vanilla", ENTRY.size, ENTRY.timesteps) == expected


def test_the_migration_script_migrates_a_results_root_and_reruns_as_a_no_op(tmp_path: Path) -> None:
    spec = importlib.util.spec_from_file_location("migrate_family_hashes",
                                                  REPO / "benchmarks" / "migrate_family_hashes.py")
    script = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(script)
    family = get_family(ENTRY.family)
    root = tmp_path / "families"
    folder = fb.family_folder(root, family, ENTRY.size)
    shutil.copytree(RESULTS / "SimpleCrossingS9N2_9", folder)
    _unmigrate(folder, family)
    shutil.copy(identity.MAP_FILE, tmp_path / "map.json")
    argv = [str(root), "--record", "none", "--prior", "none", "--map", str(tmp_path / "map.json")]
    assert script.main(argv) == 0
    published = json.loads((RESULTS / "SimpleCrossingS9N2_9" / "config.json").read_text())
    assert json.loads((folder / "config.json").read_text())["rows"] == published["rows"]
    stamps = {p: p.stat().st_mtime_ns for p in tmp_path.rglob("*")}
    assert script.main(argv) == 0
    assert stamps == {p: p.stat().st_mtime_ns for p in tmp_path.rglob("*")}  # nothing left to migrate
    assert (tmp_path / "map.json").read_text() == identity.MAP_FILE.read_text()  # a folder elsewhere is not recorded
