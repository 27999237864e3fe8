"""Atomic writes: a failed write (a full disk, an error while filling) leaves the old file or none, no temp file."""

from __future__ import annotations

import errno
import hashlib
import os
import stat
from pathlib import Path

import numpy as np
import pytest

import gan_transfer.outputs as outputs
from gan_transfer.outputs import atomic_write, write_text_atomic


def _full_disk(monkeypatch: pytest.MonkeyPatch, after: int = 0) -> list[int]:
    """Make the atomic writer's flush fail with ENOSPC from the ``after + 1``-th file on; returns the call count."""
    calls = [0]
    real = outputs.os.fsync

    def fsync(fd: int) -> None:
        if stat.S_ISREG(os.fstat(fd).st_mode):  # a file's data; a folder's entries are flushed best-effort
            calls[0] += 1
            if calls[0] > after:
                raise OSError(errno.ENOSPC, "No space left on device")
        real(fd)

    monkeypatch.setattr(outputs.os, "fsync", fsync)
    return calls


def _temporaries(folder: Path) -> list[Path]:
    return [p for p in folder.rglob("*") if p.is_file() and (".tmp" in p.name or p.name.startswith(".gan-transfer-p"))]


def test_a_failed_fill_keeps_the_old_file_and_leaves_no_temporary(tmp_path: Path) -> None:
    target = write_text_atomic(tmp_path / "record.json", "old\n")

    def broken(fh) -> None:
        fh.write(b"half of a new")
        raise RuntimeError("the writer failed")

    with pytest.raises(RuntimeError):
        atomic_write(target, broken)
    assert target.read_text() == "old\n" and _temporaries(tmp_path) == []


def test_a_full_disk_keeps_the_old_file_and_leaves_no_temporary(tmp_path: Path, monkeypatch) -> None:
    target = write_text_atomic(tmp_path / "curves.csv", "a,b\n1,2\n")
    _full_disk(monkeypatch)
    with pytest.raises(OSError, match="No space left"):
        write_text_atomic(target, "a,b\n" + "3,4\n" * 1000)
    with pytest.raises(OSError):
        write_text_atomic(tmp_path / "new.csv", "x")
    assert target.read_text() == "a,b\n1,2\n" and not (tmp_path / "new.csv").exists()
    assert _temporaries(tmp_path) == []


def test_a_result_file_on_a_full_disk_is_not_written(tmp_path: Path, monkeypatch) -> None:
    from gan_transfer.benchmark.results import result_path, write_result

    path = result_path(tmp_path, "vanilla", 0)
    path.parent.mkdir(parents=True)
    _full_disk(monkeypatch)
    with pytest.raises(OSError):
        write_result(path, "0" * 16, "", ["SFFG"], np.array([0, 10]),
                     {k: np.zeros((1, 2)) for k in ("success", "shaped", "online")})  # fmt: skip
    assert list(tmp_path.rglob("*.npz")) == [] and _temporaries(tmp_path) == []


def test_a_checkpoint_on_a_full_disk_keeps_the_old_one(tmp_path: Path, monkeypatch) -> None:
    import torch

    from gan_transfer.prior.checkpoint import checkpoint_paths, save_checkpoint

    stem = tmp_path / "prior"
    save_checkpoint({"w": torch.zeros(3)}, {"format": "x"}, stem)
    before = {p.name: p.read_bytes() for p in checkpoint_paths(stem)}
    _full_disk(monkeypatch)
    with pytest.raises(OSError):
        save_checkpoint({"w": torch.ones(3)}, {"format": "x"}, stem)
    assert {p.name: p.read_bytes() for p in checkpoint_paths(stem)} == before and _temporaries(tmp_path) == []


def test_a_dataset_build_on_a_full_disk_leaves_no_temporary_and_resumes(tmp_path: Path, monkeypatch) -> None:
    from gan_transfer.dataset import build_dataset

    kwargs = dict(size=3, solver="value-iteration", workers=1, progress=False, chunk_size=10)
    clean = build_dataset(tmp_path / "clean", **kwargs)
    calls = _full_disk(monkeypatch, after=2)  # two chunks reach the disk, the third does not
    with pytest.raises(OSError, match="No space left"):
        build_dataset(tmp_path / "full", **kwargs)
    assert calls[0] == 3 and _temporaries(tmp_path / "full") == []
    assert len(list((tmp_path / "full").glob(".work-*/chunk_*.npz"))) == 2
    assert not (tmp_path / "full" / "dataset.npz").exists()
    monkeypatch.undo()
    resumed = build_dataset(tmp_path / "full", **kwargs)
    assert resumed.meta["execution"]["chunks_resumed"] == 2

    def digest(folder: Path) -> str:
        return hashlib.sha256((folder / "dataset.npz").read_bytes()).hexdigest()

    assert digest(tmp_path / "full") == digest(tmp_path / "clean") and resumed.map_ids == clean.map_ids
    assert _temporaries(tmp_path) == [] and not list((tmp_path / "full").glob(".work-*"))


def test_stale_temporaries_of_a_killed_build_are_removed_on_resume(tmp_path: Path) -> None:
    from gan_transfer.dataset import build_dataset

    kwargs = dict(size=3, solver="value-iteration", workers=1, progress=False, chunk_size=10)
    build_dataset(tmp_path / "ds", **kwargs)
    (tmp_path / "ds" / "dataset.json").unlink()  # as if killed before the description was written
    stale = [tmp_path / "ds" / ".dataset.npz.abc123.tmp", tmp_path / "ds" / ".chunk_000001.npz.tmp-4242"]
    for p in stale:
        p.write_bytes(b"partial")
    build_dataset(tmp_path / "ds", **kwargs)
    assert not any(p.exists() for p in stale) and _temporaries(tmp_path) == []
