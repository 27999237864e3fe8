"""One writer per folder: a second process fails at once naming the holder; a killed holder leaves no stale lock."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from cli_checks import HOLD_LOCK

from gan_transfer.locking import LOCK_FILE, FolderLockedError, acquire_folder, holds_folder, lock_folder, release_folder


@pytest.fixture
def holder(tmp_path: Path):
    """Another process that holds ``tmp_path / "out"``'s lock until it is killed."""
    folder = tmp_path / "out"
    proc = subprocess.Popen([sys.executable, "-c", HOLD_LOCK, str(folder), "--marker-arg"], stdout=subprocess.PIPE,
                            text=True)  # fmt: skip
    try:
        assert proc.stdout is not None and proc.stdout.readline().strip() == "locked"
        yield folder, proc
    finally:
        if proc.poll() is None:
            proc.kill()
        proc.wait(timeout=30)


def _snapshot(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def test_a_second_process_fails_at_once_naming_the_holder(holder) -> None:
    folder, proc = holder
    start = time.monotonic()
    with pytest.raises(FolderLockedError, match=rf"being written by process {proc.pid} \(.*--marker-arg\)"):
        acquire_folder(folder, "results folder")
    assert time.monotonic() - start < 1.0
    assert not holds_folder(folder)


def test_a_killed_holder_leaves_no_stale_lock(holder) -> None:
    folder, proc = holder
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait(timeout=30)
    assert (folder / LOCK_FILE).exists()  # the file stays, the lock went with the process
    with lock_folder(folder, "results folder") as path:
        assert path == folder and holds_folder(folder)
        assert (folder / LOCK_FILE).read_text().split()[0] == str(os.getpid())
    assert not holds_folder(folder)


def test_the_lock_is_reentrant_within_a_process_and_waits_when_asked(holder, tmp_path: Path) -> None:
    mine = tmp_path / "mine"
    with lock_folder(mine):
        with lock_folder(mine):  # the scale preset locks size_<n>/ and then runs the benchmark into it
            assert holds_folder(mine)
        assert holds_folder(mine)
    assert not holds_folder(mine)
    release_folder(mine)  # releasing what is not held is harmless
    folder, proc = holder
    start = time.monotonic()
    with pytest.raises(FolderLockedError):
        acquire_folder(folder, wait=0.3)
    assert 0.25 < time.monotonic() - start < 5.0


def test_a_second_dataset_build_fails_at_once_and_writes_nothing(holder) -> None:
    from gan_transfer.dataset import build_dataset

    folder, proc = holder
    before = _snapshot(folder)
    start = time.monotonic()
    with pytest.raises(FolderLockedError, match=f"dataset folder .* process {proc.pid}"):
        build_dataset(folder, size=3, solver="value-iteration", workers=1, progress=False)
    assert time.monotonic() - start < 3.0
    assert _snapshot(folder) == before


def test_a_second_benchmark_fails_at_once_and_writes_nothing(holder) -> None:
    from gan_transfer.benchmark import run_benchmark

    folder, proc = holder
    before = _snapshot(folder)
    start = time.monotonic()
    with pytest.raises(FolderLockedError, match=f"benchmark results folder .* process {proc.pid}"):
        run_benchmark("quick", out=folder, methods=("vanilla",), n_maps=2, seeds=1, timesteps=1000, progress=False)
    assert time.monotonic() - start < 3.0
    assert _snapshot(folder) == before


def test_the_cli_reports_a_locked_folder_as_an_error_line(holder, capsys) -> None:
    from gan_transfer.cli import main

    folder, proc = holder
    rc = main(["dataset", "--size", "3", "--solver", "value-iteration", "--workers", "1", "--quiet",
               "--out", str(folder)])  # fmt: skip
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and "error:" in err[-1] and f"process {proc.pid}" in err[-1]


def test_a_search_that_would_compute_into_a_held_work_folder_fails_at_once(holder) -> None:
    from gan_transfer.benchmark.methods import JobConfig
    from gan_transfer.benchmark.runner import cached_runs
    from gan_transfer.benchmark.specs import METHOD_SPECS

    folder, proc = holder
    maps = [("SFFF", "FHFH", "FFFH", "HFFG"), ("SFFF", "FFFF", "FFFF", "FFFG")]
    cfg = JobConfig(1000, 500, (1,), 1, 1, 1, 1, max_steps=100)
    before = _snapshot(folder)
    with pytest.raises(FolderLockedError, match=f"search work folder .* process {proc.pid}"):
        cached_runs(METHOD_SPECS["vanilla"], maps, ["".join(m) for m in maps], [0], cfg, None, None, folder, "setting")
    assert _snapshot(folder) == before


def test_the_scale_preset_locks_only_the_size_it_writes(tmp_path: Path, monkeypatch) -> None:
    """size_6/ held by another process does not stop size_4/; the size's lock is held while it runs, the root not."""
    import gan_transfer.benchmark.scale as scale
    from gan_transfer.benchmark.runner import BenchmarkResult

    out = tmp_path / "scale"
    proc = subprocess.Popen([sys.executable, "-c", HOLD_LOCK, str(out / "size_6")], stdout=subprocess.PIPE, text=True)
    try:
        assert proc.stdout is not None and proc.stdout.readline().strip() == "locked"
        maps = [("SFFF", "FHFH", "FFFH", "HFFG")]
        seen = {}

        def fake_benchmark(preset, out, **kwargs):
            seen.update(size=holds_folder(out), root=holds_folder(out.parent))
            return BenchmarkResult(out=out, report=out / "report.md", csv=out / "curves.csv", plots=[],
                                   summary=out / "summary.csv", seconds=0.0)

        monkeypatch.setattr(scale, "scale_maps", lambda *a, **k: (maps, {"how": "test"}))
        monkeypatch.setattr(scale, "check_scale_maps", lambda *a, **k: None)
        monkeypatch.setattr(scale, "prior_id", lambda p: "")
        monkeypatch.setattr(scale, "run_benchmark", fake_benchmark)
        plan = scale.size_plan(4)
        scale._run_size(plan, out, None, None, None, "process", None, None, 1, False, False)
        assert seen == {"size": True, "root": False}
        assert (out / "size_4" / scale.SIZE_RECORD).is_file() and not holds_folder(out / "size_4")
        with pytest.raises(FolderLockedError, match=f"size_6/.* process {proc.pid}"):
            scale._run_size(scale.size_plan(6), out, None, None, None, "process", None, None, 1, False, False)
    finally:
        proc.kill()
        proc.wait(timeout=30)


def test_a_benchmark_that_fails_before_writing_leaves_no_folder(tmp_path: Path) -> None:
    from gan_transfer.benchmark import run_benchmark

    out = tmp_path / "new" / "results"
    with pytest.raises((ValueError, FileNotFoundError)):
        run_benchmark("quick", out=out, prior=tmp_path / "no_such_prior", methods=("vanilla", "disc_pair"), n_maps=2,
                      seeds=1, timesteps=1000, progress=False)  # fmt: skip
    assert not (tmp_path / "new").exists() and not holds_folder(out)
    kept = tmp_path / "kept"
    kept.mkdir()
    (kept / "notes.txt").write_text("mine")
    with lock_folder(kept):
        pass
    assert sorted(p.name for p in kept.iterdir()) == [LOCK_FILE, "notes.txt"]  # a folder it did not make stays
