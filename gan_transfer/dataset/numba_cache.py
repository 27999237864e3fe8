"""Where numba keeps the compiled kernels on disk, so that a read-only install with no writable home still runs.

For each ``cache=True`` function numba (``numba.core.caching``) tries, in order, the folder named by
``NUMBA_CACHE_DIR``, the ``__pycache__`` beside the function's source file, then the user's cache folder
(``~/.cache/numba`` on Linux), and raises ``RuntimeError`` at import time when none of them can be
written. :func:`configure_cache` runs before the engine's kernels are decorated: when neither the
package's folders nor the user's cache folder is writable (a system-wide install run by a user whose
home is read-only or absent), it points ``NUMBA_CACHE_DIR`` at a private temporary folder; when not
even that can be had it returns ``False`` and the kernels are compiled without a disk cache.
"""

from __future__ import annotations

import os
import stat
import tempfile
import warnings
from collections.abc import Sequence
from pathlib import Path

#: prefix of the fallback folder in the temporary directory (one per user)
FALLBACK_PREFIX = "gan_transfer-numba-cache-"


def _writable(folder: Path) -> bool:
    """Whether numba could cache in ``folder``: the test numba makes (create it, write a temporary file)."""
    try:
        folder.mkdir(parents=True, exist_ok=True)
        tempfile.TemporaryFile(dir=folder).close()
    except OSError:
        return False
    return True


def _user_cache_dir() -> Path:
    """numba's user-wide cache folder, computed as numba computes it."""
    from numba.misc.appdirs import AppDirs

    return Path(AppDirs(appname="numba", appauthor=False).user_cache_dir)


def _owned_private(folder: Path) -> bool:
    """A real folder (no link) of this user that nobody else can write: numba's cache files are
    pickles, so a folder another user could fill must never be read from."""
    st = folder.lstat()
    if not stat.S_ISDIR(st.st_mode):
        return False
    if not hasattr(os, "getuid"):  # Windows: the per-user temporary folder is private already
        return True
    return st.st_uid == os.getuid() and not st.st_mode & (stat.S_IWGRP | stat.S_IWOTH)


def fallback_dir() -> Path | None:
    """A private, writable temporary folder for the cache, or None when none can be made.

    The same folder serves every run of this user (``<tmp>/gan_transfer-numba-cache-<uid>``, mode 0700);
    if that name is taken by something this user does not own privately, a fresh folder is made instead.
    """
    try:
        base = Path(tempfile.gettempdir())
    except OSError:  # no usable temporary directory at all
        return None
    user = str(os.getuid()) if hasattr(os, "getuid") else os.environ.get("USERNAME", "user")
    folder = base / f"{FALLBACK_PREFIX}{user}"
    try:
        folder.mkdir(mode=0o700, exist_ok=True)
        if _owned_private(folder) and _writable(folder):
            return folder
    except OSError:
        pass
    try:
        return Path(tempfile.mkdtemp(prefix=FALLBACK_PREFIX))
    except OSError:
        return None


def configure_cache(sources: Sequence[str | os.PathLike]) -> bool:
    """Make sure numba has a writable cache folder for kernels defined in ``sources``.

    Leaves numba alone when it can cache every source where it would anyway (the user's
    ``NUMBA_CACHE_DIR``, the package's ``__pycache__``, the user's cache folder); otherwise sets
    ``NUMBA_CACHE_DIR`` (the environment, so that spawned workers inherit it, and numba's loaded
    config) to :func:`fallback_dir`.

    :param sources: the source files whose functions are compiled with ``cache=True``.
    :return: whether the kernels can be cached (``False``: compile them with ``cache=False``).
    """
    user_dir = os.environ.get("NUMBA_CACHE_DIR", "")
    if user_dir and _writable(Path(user_dir)):
        return True
    in_tree = all(_writable(Path(s).resolve().parent / "__pycache__") for s in sources)
    if in_tree or _writable(_user_cache_dir()):
        return True
    folder = fallback_dir()
    if folder is None:
        warnings.warn("numba cannot cache the compiled kernels: no writable folder (package, user cache or "
                      "temporary); they are compiled anew in every process", RuntimeWarning, stacklevel=2)
        return False
    os.environ["NUMBA_CACHE_DIR"] = str(folder)
    from numba.core import config

    config.CACHE_DIR = str(folder)  # read when a function is decorated; the env var when numba reloads
    return True
