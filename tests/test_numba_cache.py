"""numba's disk cache falls back to a private temporary folder when neither the package nor the home is writable."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from gan_transfer.dataset import numba_cache

PACKAGE = Path(__file__).resolve().parents[1] / "gan_transfer"


def _read_only_install(root: Path) -> Path:
    """A copy of the package whose every ``__pycache__`` is a regular file: no one, root included, can cache
    beside the sources (the situation of a system-wide install run by an ordinary user)."""
    copy = root / "site" / "gan_transfer"
    shutil.copytree(PACKAGE, copy, ignore=shutil.ignore_patterns("__pycache__", "pretrained", "*.pyc"))
    for folder in [copy, *[p for p in copy.rglob("*") if p.is_dir()]]:
        (folder / "__pycache__").write_text("a file where the cache folder would be")
    return copy.parent


def test_unwritable_package_and_home_fall_back_to_a_temporary_folder(tmp_path):
    site = _read_only_install(tmp_path)
    blocker = tmp_path / "not-a-folder"
    blocker.write_text("x")
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    env = {k: v for k, v in os.environ.items() if k not in ("NUMBA_CACHE_DIR", "XDG_CACHE_HOME")}
    # HOME below a regular file: ~/.cache/numba cannot be created, whoever runs this
    env.update(HOME=str(blocker / "home"), TMPDIR=str(tmp), PYTHONPATH=str(site), PYTHONDONTWRITEBYTECODE="1",
               OMP_NUM_THREADS="1")
    code = ("import os, gan_transfer.dataset.engine as e; assert e.__file__.startswith(os.environ['PYTHONPATH']); "
            "print(e._CACHE, os.environ['NUMBA_CACHE_DIR']); print(e._td_target(1.0, 0.5, 0.9, 1.0))")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, cwd=tmp_path,
                          timeout=120)
    assert proc.returncode == 0, proc.stderr[-2000:]
    cached, folder, value = proc.stdout.split()
    assert cached == "True" and float(value) == 1.45  # 1.0 + 0.9 * 0.5 * 1.0, compiled and run
    assert Path(folder) == tmp / f"{numba_cache.FALLBACK_PREFIX}{os.getuid()}"
    assert oct(Path(folder).stat().st_mode & 0o777) == oct(0o700)
    assert list(Path(folder).rglob("*.nbi")), "the compiled kernel was cached in the fallback folder"


def test_a_writable_package_folder_changes_nothing(tmp_path, monkeypatch):
    monkeypatch.delenv("NUMBA_CACHE_DIR", raising=False)
    source = tmp_path / "module.py"
    source.write_text("")
    assert numba_cache.configure_cache([source]) is True
    assert "NUMBA_CACHE_DIR" not in os.environ and (tmp_path / "__pycache__").is_dir()


def test_fallback_is_used_only_when_numba_would_find_no_folder(tmp_path, monkeypatch):
    from numba.core import config

    monkeypatch.delenv("NUMBA_CACHE_DIR", raising=False)
    monkeypatch.setattr(config, "CACHE_DIR", config.CACHE_DIR)  # restored after the test
    monkeypatch.setattr(numba_cache.tempfile, "tempdir", str(tmp_path))
    source_dir = tmp_path / "pkg"
    source_dir.mkdir()
    (source_dir / "__pycache__").write_text("blocked")
    source = source_dir / "module.py"
    source.write_text("")
    # the user's cache folder still works: numba uses it, nothing to do
    monkeypatch.setattr(numba_cache, "_user_cache_dir", lambda: tmp_path / "user-cache")
    assert numba_cache.configure_cache([source]) is True and "NUMBA_CACHE_DIR" not in os.environ
    # neither works: the fallback, in the environment (for spawned workers) and in numba's loaded config
    monkeypatch.setattr(numba_cache, "_user_cache_dir", lambda: tmp_path / "pkg" / "__pycache__" / "numba")
    assert numba_cache.configure_cache([source]) is True
    assert os.environ["NUMBA_CACHE_DIR"] == config.CACHE_DIR
    assert Path(config.CACHE_DIR).parent == tmp_path
    monkeypatch.delenv("NUMBA_CACHE_DIR")


@pytest.mark.skipif(not hasattr(os, "getuid"), reason="POSIX ownership and modes")
def test_a_fallback_folder_others_can_write_is_never_used(tmp_path, monkeypatch):
    """numba's cache files are pickles: a shared folder another user could fill would run their code."""
    monkeypatch.setattr(numba_cache.tempfile, "tempdir", str(tmp_path))
    planted = tmp_path / f"{numba_cache.FALLBACK_PREFIX}{os.getuid()}"
    planted.mkdir()
    planted.chmod(0o777)
    chosen = numba_cache.fallback_dir()
    assert chosen is not None and chosen != planted and chosen.parent == tmp_path
    assert oct(chosen.stat().st_mode & 0o777) == oct(0o700)
    planted.chmod(0o700)
    assert numba_cache.fallback_dir() == planted  # this user's private folder is reused
