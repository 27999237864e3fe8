"""Fuzzing the families layer's outputs: tampered run files and config.json, two writers, unwritable outputs.

Every case asserts the behaviour, not only the absence of a traceback: a damaged run file is recomputed with a
warning naming it (its recomputed figures equal the original's), a file of another configuration or a damaged
``config.json`` is refused naming the file before any work (nothing changed), two writers lose nothing, and an
output that cannot be written is refused before any work. One tiny run (2 layouts, 100 steps) is made once and
copied for each case, so the file stays fast and deterministic.
"""

from __future__ import annotations

import errno
import json
import os
import shutil
import stat
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
from cli_checks import HOLD_LOCK

from gan_transfer.benchmark import families as fb
from gan_transfer.benchmark.family_results import read_row_result, row_expect

FAMILY = "LavaCrossingS9N2"
SIZE, STEPS, LAYOUTS = 9, 100, 2
ROWS = ("vanilla", "model_based")
RUN = dict(n_layouts=LAYOUTS, seeds=1, rows=ROWS)


@pytest.fixture(scope="module")
def base(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A finished tiny run: ``<base>/LavaCrossingS9N2_9`` with both rows' files and config.json."""
    out = tmp_path_factory.mktemp("families_base")
    fb.run_family(FAMILY, SIZE, STEPS, out, **RUN)
    return out


@pytest.fixture
def copy(base: Path, tmp_path: Path) -> Path:
    """A fresh copy of the finished run, to tamper with."""
    out = tmp_path / "out"
    shutil.copytree(base, out)
    return out


def _folder(out: Path) -> Path:
    return out / f"{FAMILY}_{SIZE}"


def _file(out: Path, row: str = "vanilla") -> Path:
    return _folder(out) / "runs" / f"{row}__seed0.npz"


def _arrays(path: Path) -> dict[str, np.ndarray]:
    with np.load(path) as npz:
        return {k: npz[k] for k in npz.files}


def _rewrite(path: Path, change: Callable[[dict[str, np.ndarray]], dict[str, np.ndarray]]) -> None:
    np.savez_compressed(path, **change(_arrays(path)))


def _set(**new: object) -> Callable[[dict[str, np.ndarray]], dict[str, np.ndarray]]:
    def change(a: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        return {**a, **{k: (v(a) if callable(v) else v) for k, v in new.items()}}
    return change


def _drop(name: str) -> Callable[[dict[str, np.ndarray]], dict[str, np.ndarray]]:
    return lambda a: {k: v for k, v in a.items() if k != name}


def _fewer_layouts(a: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    return {**a, "layout_ids": a["layout_ids"][:1], "success": a["success"][:1], "returns": a["returns"][:1],
            "episodes": a["episodes"][:1]}


def _snapshot(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*"))
            if p.is_file() and p.name != ".gan-transfer.lock"}


# tampered run files, each recomputed (a warning naming the file)
TAMPERED = {
    "success_int_zeros": _set(success=lambda a: np.zeros(a["success"].shape, dtype=np.int64)),
    "success_int_ones": _set(success=lambda a: np.ones(a["success"].shape, dtype=np.int64)),
    "success_bool": _set(success=lambda a: a["success"] > 0.5),
    "success_above_one": _set(success=lambda a: a["success"] + 1.5),
    "success_just_above_optimum": _set(success=lambda a: np.full_like(a["success"], 1.001)),
    "success_negative": _set(success=lambda a: a["success"] - 0.1),
    "success_nan": _set(success=lambda a: np.full_like(a["success"], np.nan)),
    "success_inf": _set(success=lambda a: np.full_like(a["success"], np.inf)),
    "success_transposed": _set(success=lambda a: a["success"].T.copy()),
    "success_1d": _set(success=lambda a: a["success"].ravel()),
    "success_3d": _set(success=lambda a: a["success"][None]),
    "success_string": _set(success=lambda a: a["success"].astype(str)),
    "returns_huge": _set(returns=lambda a: np.full_like(a["returns"], 1e300)),
    "returns_minus_five": _set(returns=lambda a: np.full_like(a["returns"], -5.0)),
    "returns_nan": _set(returns=lambda a: np.full_like(a["returns"], np.nan)),
    "returns_short": _set(returns=lambda a: a["returns"][:, :-1]),
    "grid_shifted": _set(grid=lambda a: a["grid"] + 1),
    "grid_altered_value": _set(grid=lambda a: np.concatenate([a["grid"][:-1], a["grid"][-1:] + 7])),
    "grid_reversed": _set(grid=lambda a: a["grid"][::-1].copy()),
    "grid_float": _set(grid=lambda a: a["grid"].astype(np.float64)),
    "grid_negative": _set(grid=lambda a: a["grid"] - 10),
    "layouts_swapped": _set(layout_ids=lambda a: a["layout_ids"][::-1].copy()),
    "layouts_replaced": _set(layout_ids=lambda a: np.array(["x" * 9] * len(a["layout_ids"]))),
    "layouts_fewer": _fewer_layouts,
    "layouts_2d": _set(layout_ids=lambda a: a["layout_ids"][:, None]),
    "layouts_int": _set(layout_ids=lambda a: np.arange(len(a["layout_ids"]))),
    "episodes_negative": _set(episodes=lambda a: -np.abs(a["episodes"]) - 1),
    "episodes_float": _set(episodes=lambda a: a["episodes"].astype(np.float64)),
    "episodes_wrong_length": _set(episodes=lambda a: np.zeros(5, dtype=np.int64)),
    "seconds_negative": _set(seconds=np.array(-1.0)),
    "seconds_nan": _set(seconds=np.array(np.nan)),
    "seconds_vector": _set(seconds=np.zeros(3)),
    "config_hash_int": _set(config_hash=np.array(7)),
    "member_missing": _drop("episodes"),
    "member_extra": _set(extra=np.zeros(3)),
    "object_array": _set(success=lambda a: np.array([object()] * a["success"].size, dtype=object)),
}


def _savez_pickled(path: Path, change: Callable) -> None:
    arrays = change(_arrays(path))
    np.savez_compressed(path, **arrays)  # numpy pickles an object array when saving; the reader must refuse it


@pytest.mark.parametrize("case", sorted(TAMPERED))
def test_a_tampered_run_file_is_recomputed_naming_it(copy: Path, case: str) -> None:
    path = _file(copy)
    before = _arrays(path)
    _savez_pickled(path, TAMPERED[case])
    with pytest.warns(RuntimeWarning, match=r"vanilla__seed0\.npz.*recomputing"):
        run = fb.run_family(FAMILY, SIZE, STEPS, copy, **RUN)
    assert run.computed == [("vanilla", 0)] and run.reused == [("model_based", 0)]
    after = read_row_result(path, run.hashes["vanilla"], run.expect)
    for name in ("success", "returns", "episodes", "layout_ids", "grid", "config_hash"):
        assert np.array_equal(after[name], before[name]), name


@pytest.mark.parametrize("damage", ["truncated", "empty", "text", "zeros"])
def test_a_broken_run_file_is_recomputed_naming_it(copy: Path, damage: str) -> None:
    path = _file(copy, "model_based")
    data = path.read_bytes()
    path.write_bytes({"truncated": data[: len(data) // 2], "empty": b"", "text": b"not an npz\n",
                      "zeros": bytes(len(data))}[damage])
    with pytest.warns(RuntimeWarning, match=r"model_based__seed0\.npz"):
        run = fb.run_family(FAMILY, SIZE, STEPS, copy, **RUN)
    assert run.computed == [("model_based", 0)]
    assert read_row_result(path, run.hashes["model_based"], run.expect) is not None


def test_a_run_file_of_another_configuration_is_refused_before_any_work(copy: Path) -> None:
    _file(copy, "model_based").unlink()  # a missing row that must not be computed
    _rewrite(_file(copy), _set(config_hash=np.array("0" * 16)))
    before = _snapshot(copy)
    with pytest.raises(ValueError, match=r"vanilla__seed0\.npz.*another configuration"):
        fb.run_family(FAMILY, SIZE, STEPS, copy, **RUN)
    assert _snapshot(copy) == before


def test_the_report_refuses_a_file_damaged_after_the_run(copy: Path) -> None:
    from gan_transfer.benchmark.families_report import load_family

    run = fb.run_family(FAMILY, SIZE, STEPS, copy, **RUN)
    _rewrite(_file(copy), _fewer_layouts)
    with pytest.raises(ValueError, match=r"vanilla__seed0\.npz.*other layouts"):
        load_family(run, ROWS)


def test_the_strict_reader_bounds_success_by_each_layouts_optimum() -> None:
    family = fb.resolve_family(FAMILY)
    layouts = fb.held_out_layouts(family, SIZE, LAYOUTS)
    ids = [fb.layout_id(x) for x in layouts]
    expect = row_expect(family, layouts, ids, fb.evaluation_grid(STEPS))
    assert expect.success_max.shape == (LAYOUTS,) and np.all(expect.success_max <= 1.0)
    assert np.all(expect.return_min <= 0.0) and np.all(expect.return_max >= 0.0)


def _json_edit(change: Callable[[dict], object]) -> Callable[[Path], None]:
    def edit(path: Path) -> None:
        path.write_text(json.dumps(change(json.loads(path.read_text()))))
    return edit


CONFIGS = {
    "truncated": lambda p: p.write_bytes(p.read_bytes()[:40]),
    "empty": lambda p: p.write_bytes(b""),
    "binary": lambda p: p.write_bytes(b"\xff\xfe\x00garbage"),
    "nan_constant": lambda p: p.write_text('{"rows": NaN}'),
    "a_list": _json_edit(lambda c: [c]),
    "rows_a_string": _json_edit(lambda c: {**c, "rows": "vanilla"}),
    "row_without_hash": _json_edit(lambda c: {**c, "rows": {"vanilla": {"label": "x", "seeds": 1}}}),
    "row_seeds_negative": _json_edit(lambda c: {**c, "rows": {n: {**r, "seeds": -1} for n, r in c["rows"].items()}}),
    "layouts_missing": _json_edit(lambda c: {k: v for k, v in c.items() if k != "layout_ids"}),
    "layouts_replaced": _json_edit(lambda c: {**c, "layout_ids": ["x"] * len(c["layout_ids"])}),
    "grid_strings": _json_edit(lambda c: {**c, "grid": [str(t) for t in c["grid"]]}),
    "timesteps_string": _json_edit(lambda c: {**c, "timesteps": "100"}),
    "timesteps_other": _json_edit(lambda c: {**c, "timesteps": 5000}),
    "family_replaced": _json_edit(lambda c: {**c, "family": {"family": "Other"}}),
    "size_bool": _json_edit(lambda c: {**c, "size": True}),
}


@pytest.mark.parametrize("case", sorted(CONFIGS))
def test_a_damaged_config_is_refused_before_any_work(copy: Path, case: str) -> None:
    _file(copy, "model_based").unlink()  # a missing row: it must not be computed before the refusal
    config = _folder(copy) / "config.json"
    CONFIGS[case](config)
    before = _snapshot(copy)
    with pytest.raises(ValueError, match=r"config\.json"):
        fb.run_family(FAMILY, SIZE, STEPS, copy, **RUN)
    assert _snapshot(copy) == before and not _file(copy, "model_based").exists()


def test_two_tune_searches_into_one_record_both_survive(tmp_path: Path, monkeypatch) -> None:
    from gan_transfer.benchmark import tune_family as tf

    record = tmp_path / "rec.json"
    grid = {"vanilla": {"learning_rate": [0.5]}, "optimistic": {"q_init_value": [1.0]}, "ucb": {"ucb_bonus": [0.01]}}
    real = tf._search_kind
    other: list[dict] = []

    def search_kind(family, kind, *args, **kwargs):  # the second search runs and writes while the first searches
        if family.name == FAMILY and kind == "vanilla" and not other:
            other.append(tf.run_tune_family("SimpleCrossingS9N2", 9, STEPS, record, n_layouts=1, seeds=1, grid=grid))
        return real(family, kind, *args, **kwargs)

    monkeypatch.setattr(tf, "_search_kind", search_kind)
    tf.run_tune_family(FAMILY, 9, STEPS, record, n_layouts=1, seeds=1, grid=grid)
    names = sorted(s["family_name"] for s in tf.read_family_record(record)["searches"])
    assert names == ["LavaCrossingS9N2", "SimpleCrossingS9N2"]


def test_two_families_benchmarks_into_one_out_report_both(tmp_path: Path) -> None:
    small = dict(n_layouts=1, seeds=1, timesteps=STEPS, rows=("vanilla",))
    fb.run_families(out=tmp_path, families=[FAMILY], **small)
    fb.run_families(out=tmp_path, families=["SimpleCrossingS9N2"], **small)
    summary = (tmp_path / "summary.csv").read_text()
    report = (tmp_path / "report.md").read_text()
    assert f"{FAMILY},9,vanilla" in summary and "SimpleCrossingS9N2,9,vanilla" in summary
    assert f"## {FAMILY} 9x9" in report and "## SimpleCrossingS9N2 9x9" in report


def test_a_damaged_report_section_is_named_and_its_family_left_out(copy: Path) -> None:
    from gan_transfer.benchmark.families_report import SECTION_FILE

    other = copy / "SimpleCrossingS9N2_9"
    other.mkdir()
    (other / SECTION_FILE).write_text('{"format": "nope"}')
    with pytest.warns(RuntimeWarning, match=SECTION_FILE):
        fb.run_families(out=copy, families=[FAMILY], n_layouts=LAYOUTS, seeds=1, timesteps=STEPS, rows=ROWS)
    assert "Not covered: `SimpleCrossingS9N2_9`" in (copy / "report.md").read_text()


@pytest.fixture
def held(tmp_path: Path):
    """Another process holding ``tmp_path / "held"``'s lock."""
    folder = tmp_path / "held"
    proc = subprocess.Popen([sys.executable, "-c", HOLD_LOCK, str(folder)], stdout=subprocess.PIPE, text=True)
    try:
        assert proc.stdout is not None and proc.stdout.readline().strip() == "locked"
        yield folder
    finally:
        proc.kill()
        proc.wait(timeout=30)


PRIOR_ARGS = ["train-family-prior", "--family", "LavaGapS5", "--n-train", "3", "--n-validation", "1",
              "--masks-per-layout", "2", "--widths", "4", "--depth", "1", "--epochs", "1"]


def test_a_second_family_prior_training_into_a_held_folder_fails_at_once(held: Path, capsys) -> None:
    from gan_transfer.cli import main

    t0 = time.perf_counter()
    assert main([*PRIOR_ARGS, "--out", str(held)]) != 0
    assert "being written by process" in capsys.readouterr().err and time.perf_counter() - t0 < 10
    assert not list(held.glob("family_*"))


def test_a_second_tune_search_into_a_held_work_folder_fails_at_once(held: Path, tmp_path: Path) -> None:
    from gan_transfer.benchmark.tune_family import run_tune_family
    from gan_transfer.locking import FolderLockedError

    work = held.parent / "work"
    proc_folder = work / f"{FAMILY}_9_T{STEPS}"
    subprocess.run([sys.executable, "-c", "import sys; from pathlib import Path; Path(sys.argv[1]).mkdir(parents=True)",
                    str(proc_folder)], check=True)
    holder = subprocess.Popen([sys.executable, "-c", HOLD_LOCK, str(proc_folder)], stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout is not None and holder.stdout.readline().strip() == "locked"
        with pytest.raises(FolderLockedError, match="tuning work folder"):
            run_tune_family(FAMILY, 9, STEPS, tmp_path / "rec.json", work=work, n_layouts=1, seeds=1)
    finally:
        holder.kill()
        holder.wait(timeout=30)
    assert not (tmp_path / "rec.json").exists()


def test_a_family_prior_is_never_replaced_without_overwrite(tmp_path: Path, capsys) -> None:
    from gan_transfer.cli import main

    out = tmp_path / "p"
    assert main([*PRIOR_ARGS, "--out", str(out)]) == 0
    before = _snapshot(out)
    assert main([*PRIOR_ARGS, "--out", str(out), "--seed", "1"]) == 2
    assert "--overwrite" in capsys.readouterr().err and _snapshot(out) == before
    (out / "family_LavaGapS5.json").unlink()  # half of a pair (an old crash's): no checkpoint, replaced
    assert main([*PRIOR_ARGS, "--out", str(out)]) == 0
    assert (out / "family_LavaGapS5.json").is_file()


def _full_disk(monkeypatch: pytest.MonkeyPatch, after: int) -> None:
    import gan_transfer.outputs as outputs

    calls = [0]
    real = outputs.os.fsync

    def fsync(fd: int) -> None:
        if stat.S_ISREG(os.fstat(fd).st_mode):
            calls[0] += 1
            if calls[0] > after:
                raise OSError(errno.ENOSPC, "No space left on device")
        real(fd)

    monkeypatch.setattr(outputs.os, "fsync", fsync)


@pytest.mark.parametrize("after", [0, 1])
def test_a_checkpoint_pair_on_a_full_disk_is_written_whole_or_not_at_all(tmp_path: Path, monkeypatch,
                                                                        after: int) -> None:
    import torch

    from gan_transfer.prior.checkpoint import checkpoint_paths, save_checkpoint

    stem = tmp_path / "family_X"
    _full_disk(monkeypatch, after)  # the tensors fail (0) or the JSON after the tensors were written (1)
    with pytest.raises(OSError, match="No space"):
        save_checkpoint({"w": torch.zeros(3)}, {"format": "x"}, stem)
    assert not any(p.exists() for p in checkpoint_paths(stem)) and list(tmp_path.iterdir()) == []


def test_a_families_plot_on_a_full_disk_keeps_the_old_one(tmp_path: Path, monkeypatch) -> None:
    from gan_transfer.benchmark.families_report import _plots

    curves = {"x": (np.array([0, 10]), {"vanilla": np.array([0.0, 1.0])})}
    _plots(tmp_path, [("x", "psrl", (1.0, 0.5, 1.5))], curves)
    before = {p.name: p.read_bytes() for p in tmp_path.glob("*.png")}
    assert set(before) == {"families_ratios.png", "families_curves.png"}
    _full_disk(monkeypatch, 0)
    with pytest.raises(OSError):
        _plots(tmp_path, [("x", "psrl", (2.0, 1.5, 2.5))], curves)
    assert {p.name: p.read_bytes() for p in tmp_path.glob("*.png")} == before
    assert [p for p in tmp_path.iterdir() if p.suffix == ".tmp"] == []


@pytest.mark.parametrize("where", ["dev_null", "a_file", "under_a_file"])
def test_train_family_prior_refuses_an_unwritable_out_before_training(tmp_path: Path, capsys, where: str) -> None:
    from gan_transfer.cli import main

    (tmp_path / "f").write_text("x")
    out = {"dev_null": "/dev/null", "a_file": str(tmp_path / "f"), "under_a_file": str(tmp_path / "f" / "d")}[where]
    t0 = time.perf_counter()
    assert main([*PRIOR_ARGS, "--out", out]) == 2
    err = capsys.readouterr().err
    assert "--out" in err and "Traceback" not in err and time.perf_counter() - t0 < 10
    assert (tmp_path / "f").read_text() == "x"


@pytest.mark.parametrize("where", ["dev_null", "a_folder", "under_a_file"])
def test_tune_family_refuses_an_unwritable_record_before_any_work(tmp_path: Path, where: str) -> None:
    from gan_transfer.benchmark.tune_family import run_tune_family

    (tmp_path / "f").write_text("x")
    (tmp_path / "d").mkdir()
    record = {"dev_null": Path("/dev/null"), "a_folder": tmp_path / "d", "under_a_file": tmp_path / "f" / "r.json"}
    with pytest.raises(ValueError, match="tuned-baselines record"):
        run_tune_family(FAMILY, 9, STEPS, record[where], work=tmp_path / "w", n_layouts=1, seeds=1)
    assert not (tmp_path / "w").exists()


@pytest.mark.parametrize("where", ["dev_null", "a_file", "family_folder_a_file"])
def test_the_families_benchmark_refuses_an_unwritable_out_before_any_work(tmp_path: Path, where: str) -> None:
    (tmp_path / "f").write_text("x")
    out = {"dev_null": Path("/dev/null"), "a_file": tmp_path / "f", "family_folder_a_file": tmp_path / "o"}[where]
    if where == "family_folder_a_file":
        out.mkdir()
        (out / f"{FAMILY}_{SIZE}").write_text("x")
    with pytest.raises(ValueError, match="families results folder"):
        fb.run_families(out=out, families=[FAMILY], n_layouts=1, seeds=1, timesteps=STEPS, rows=("vanilla",))
    assert (tmp_path / "f").read_text() == "x"
