"""One writer per folder: an advisory ``flock`` on a lock file inside the folder a process writes.

A results folder or a dataset folder is written by one process at a time. :func:`lock_folder` takes
an exclusive, non-blocking ``flock`` on ``<folder>/.gan-transfer.lock``; a second process that asks
for the same folder fails at once with a :class:`FolderLockedError` that names the holder (its pid
and command line, which the holder writes into the lock file). The kernel releases a ``flock`` when
its process ends, however it ends, so a killed run never leaves a stale lock that blocks its resume:
the lock file itself may stay, but it is only a place to lock, never a sign of a running process.

Within one process the lock is re-entrant (the scale preset locks ``size_<n>/`` and then runs the
benchmark into that same folder). A folder the lock created and nothing else was written into (a run
that failed on a bad prior, say) is removed again when the lock is released. The holder's line in
the lock file is the one file the package writes in place rather than atomically: the lock belongs
to the file's inode, which a rename would replace. This module needs nothing but the standard
library (``fcntl``: POSIX systems only).
"""

from __future__ import annotations

import contextlib
import fcntl
import os
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import IO

#: the lock file's name inside a locked folder
LOCK_FILE = ".gan-transfer.lock"
#: longest holder description read back from a lock file, in bytes
_MAX_HOLDER_BYTES = 4096
#: longest command line written into a lock file, in characters
_MAX_COMMAND_CHARS = 400


class FolderLockedError(BlockingIOError):
    """Another process is writing the folder (the message names it: pid and command)."""


class _Held:
    """A lock this process holds: the open lock file, how many callers share it, whether it made the folder."""

    def __init__(self, handle: IO[str], path: Path, created: list[Path]) -> None:
        self.handle = handle
        self.path = path
        self.created = created  # the folders the lock made, deepest first
        self.count = 1


_held: dict[str, _Held] = {}
_guard = threading.Lock()


def _command() -> str:
    text = " ".join([Path(sys.argv[0]).name if sys.argv and sys.argv[0] else "python", *sys.argv[1:]])
    return text if len(text) <= _MAX_COMMAND_CHARS else text[: _MAX_COMMAND_CHARS - 3] + "..."


def describe_holder(folder: str | os.PathLike) -> str:
    """What the lock file of ``folder`` says about the process that holds (or last held) it.

    :param folder: the folder.
    :return: ``"process <pid> (<command>)"``, or ``"another process"`` when the file says nothing readable.
    """
    try:
        with open(Path(folder) / LOCK_FILE, "rb") as fh:
            raw = fh.read(_MAX_HOLDER_BYTES)
    except OSError:
        return "another process"
    line = raw.decode("utf-8", errors="replace").strip().splitlines()
    if not line:
        return "another process"
    pid, _, command = line[0].partition(" ")
    if not pid.isdigit():
        return "another process"
    return f"process {pid} ({command.strip() or 'command unknown'})"


def _try_lock(handle: IO[str], deadline: float) -> bool:
    """Take the ``flock``; keep trying until ``deadline`` (a ``time.monotonic`` value) while it is busy."""
    while True:
        try:
            fcntl.flock(handle.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
            return True
        except BlockingIOError:
            if time.monotonic() >= deadline:
                return False
            time.sleep(0.05)


def acquire_folder(folder: str | os.PathLike, what: str = "output folder", wait: float = 0.0) -> Path:
    """Lock ``folder`` for this process (created if missing); release it with :func:`release_folder`.

    :param folder: the folder to write.
    :param what: what the folder is, for the message (``"benchmark results folder"``).
    :param wait: seconds to wait for a busy lock before giving up (0: fail at once).
    :return: the folder as a :class:`~pathlib.Path`.
    :raises FolderLockedError: another process holds the lock; the message names its pid and command.
    :raises OSError: the folder or its lock file cannot be created.
    """
    path = Path(folder)
    key = os.path.realpath(path)
    with _guard:
        if key in _held:
            _held[key].count += 1
            return path
        created = [p for p in (path, *path.parents) if not p.exists()]
        path.mkdir(parents=True, exist_ok=True)
        handle = open(path / LOCK_FILE, "a+", encoding="utf-8")  # noqa: SIM115 - held until release
        try:
            if not _try_lock(handle, time.monotonic() + max(0.0, float(wait))):
                holder = describe_holder(path)
                raise FolderLockedError(
                    f"{what} {str(path)!r} is being written by {holder}; wait for it to finish, stop it, or "
                    "choose another folder (a killed process releases its lock: rerun to resume)"
                )
            handle.seek(0)
            handle.truncate()
            handle.write(f"{os.getpid()} {_command()}\n")
            handle.flush()
        except BaseException:
            handle.close()
            raise
        _held[key] = _Held(handle, path, created)
    return path


def release_folder(folder: str | os.PathLike) -> None:
    """Release one :func:`acquire_folder` of ``folder`` (the ``flock`` goes with the last one).

    :param folder: the folder.
    """
    key = os.path.realpath(Path(folder))
    with _guard:
        held = _held.get(key)
        if held is None:
            return
        held.count -= 1
        if held.count == 0:
            del _held[key]
            if held.created:  # a run that failed before writing anything leaves no folder behind
                with contextlib.suppress(OSError):
                    if [p.name for p in held.path.iterdir()] == [LOCK_FILE]:
                        (held.path / LOCK_FILE).unlink()
                        for folder in held.created:
                            folder.rmdir()  # an OSError (not empty) ends it
            with contextlib.suppress(OSError):
                fcntl.flock(held.handle.fileno(), fcntl.LOCK_UN)
            held.handle.close()


def holds_folder(folder: str | os.PathLike) -> bool:
    """Whether this process holds the lock of ``folder``."""
    return os.path.realpath(Path(folder)) in _held


@contextlib.contextmanager
def lock_folder(folder: str | os.PathLike, what: str = "output folder", wait: float = 0.0) -> Iterator[Path]:
    """Hold ``folder``'s lock for the ``with`` block (see :func:`acquire_folder`).

    :param folder: the folder to write (created if missing).
    :param what: what the folder is, for the message.
    :param wait: seconds to wait for a busy lock (0: fail at once).
    :return: the folder, as the ``with`` target.
    :raises FolderLockedError: another process holds the lock.
    """
    path = acquire_folder(folder, what, wait)
    try:
        yield path
    finally:
        release_folder(path)
