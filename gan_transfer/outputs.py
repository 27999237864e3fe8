"""Writing results safely: the output path checked before any work, every file written atomically.

:func:`check_output_dir` and :func:`check_output_file` refuse a path that cannot take the output (a
file where a folder is wanted, a folder where a file is wanted, a parent that is a file, a folder
this process cannot write) with a ``ValueError`` naming the path, so that a long run does not fail at
its last line. Writability is proved the only reliable way, by creating and removing a probe file in
the nearest folder that exists; nothing is created otherwise. :func:`atomic_write` writes a file as a
temporary file in the same folder and renames it, so a kill leaves the old file or the new one, never
part of one, and a failed write (a full disk, an error while filling it) leaves no temporary file.
:func:`atomic_write_all` writes files that belong together (a checkpoint's pair) so that a failed write leaves
none of them changed.

Every file the package writes is written this way (records, reports, CSVs, plots, run files, dataset
chunks and files, checkpoints, agent zips), with three exceptions: TensorBoard's
event files (written by TensorBoard's own writer, appended while training runs), a file object the
caller passes (``save(fh)``: the caller owns it), and a folder's lock file
(:mod:`gan_transfer.locking`: the lock belongs to the file's inode, which a rename would replace).
This module needs nothing but the standard library.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import BinaryIO


def _nearest_existing(path: Path) -> Path:
    """``path`` itself or its closest ancestor that exists (the folder a new path would be made in)."""
    path = Path(os.path.abspath(path))
    while not path.exists() and path != path.parent:
        path = path.parent
    return path


def _probe(folder: Path, target: Path, what: str) -> None:
    """Create and remove a file in ``folder``; a ``ValueError`` naming ``target`` if that fails."""
    try:
        with tempfile.NamedTemporaryFile(dir=folder, prefix=".gan-transfer-probe-"):
            pass
    except OSError as err:
        reason = err.strerror or str(err)
        where = "" if folder == Path(os.path.abspath(target)) else f" (its nearest existing folder {str(folder)!r})"
        raise ValueError(f"{what} {str(target)!r} is not writable{where}: {reason}") from None


def check_output_dir(path: str | os.PathLike, what: str = "output folder") -> Path:
    """Check that ``path`` is, or can become, a folder this process can write in.

    :param path: the folder (it need not exist; its missing parents will be created with it).
    :param what: what the folder is, for messages (``"--out"``).
    :return: ``path`` as a :class:`~pathlib.Path`.
    :raises ValueError: ``path`` or one of its ancestors is a file, or the folder cannot be written.
    """
    if not os.fspath(path):  # Path("") would be the current folder
        raise ValueError(f"{what} is an empty path")
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise ValueError(f"{what} {str(path)!r} exists and is not a folder")
    base = _nearest_existing(path)
    if not base.is_dir():
        raise ValueError(f"{what} {str(path)!r} cannot be created: {str(base)!r} is a file, not a folder")
    _probe(base, path, what)
    return path


def check_output_file(path: str | os.PathLike, what: str = "output file") -> Path:
    """Check that ``path`` can be written as a file (replacing an existing file is allowed).

    :param path: the file.
    :param what: what the file is, for messages (``"--json"``).
    :return: ``path`` as a :class:`~pathlib.Path`.
    :raises ValueError: ``path`` is a folder or another non-regular file (``/dev/null``), one of its ancestors is a
        file, or its folder cannot be written.
    """
    if not os.fspath(path):
        raise ValueError(f"{what} is an empty path")
    path = Path(path)
    if path.is_dir():
        raise ValueError(f"{what} {str(path)!r} is a folder, not a file")
    if path.exists() and not path.is_file():  # /dev/null, a pipe: a rename would replace the device itself
        raise ValueError(f"{what} {str(path)!r} exists and is not a regular file")
    base = _nearest_existing(path.parent if str(path.parent) else Path("."))
    if not base.is_dir():
        raise ValueError(f"{what} {str(path)!r} cannot be created: {str(base)!r} is a file, not a folder")
    _probe(base, path, what)
    return path


def atomic_write(path: str | os.PathLike, write: Callable[[BinaryIO], None]) -> Path:
    """Write a file atomically: ``write(fh)`` fills a temporary file beside it, which is then renamed.

    The temporary file is ``.<name>.<random>.tmp`` (no reader takes it for a result) and is removed if
    ``write`` fails; the data is flushed to disk before the rename.

    :param path: the file to (re)place.
    :param write: fills the open binary file handle.
    :return: ``path`` as a :class:`~pathlib.Path`.
    """
    path = Path(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as fh:
            write(fh)
            fh.flush()
            os.fsync(fh.fileno())
        os.chmod(tmp, 0o644)  # mkstemp makes it private; a results file is meant to be read
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    _fsync_folder(path.parent)
    return path


def atomic_write_all(files: Sequence[tuple[str | os.PathLike, Callable[[BinaryIO], None]]]) -> list[Path]:
    """Write files that belong together (a checkpoint's ``.safetensors`` and ``.json``): all or none.

    Every file is filled and flushed as a temporary file beside its target first; only when all are complete
    are they renamed, in order. A failed write (a full disk, an error while filling one) leaves no temporary
    file and none of the targets changed, so a crash while writing leaves the old files or, once the renames
    (which need no space) are done, the new ones. The one window left is between two renames; write the file
    that vouches for the others (a checkpoint's JSON, which holds its tensors' sha256) last, so that a kill in
    it leaves a pair its reader refuses rather than one it trusts.

    :param files: ``(path, write)`` pairs, ``write(fh)`` filling the open binary file handle.
    :return: the paths, in order.
    """
    done: list[tuple[Path, str]] = []
    try:
        for path, write in files:
            path = Path(path)
            fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
            done.append((path, tmp))
            with os.fdopen(fd, "wb") as fh:
                write(fh)
                fh.flush()
                os.fsync(fh.fileno())
            os.chmod(tmp, 0o644)  # mkstemp makes it private; a results file is meant to be read
        for path, tmp in done:
            os.replace(tmp, path)
    except BaseException:
        for _, tmp in done:
            Path(tmp).unlink(missing_ok=True)
        raise
    for folder in dict.fromkeys(path.parent for path, _ in done):
        _fsync_folder(folder)
    return [path for path, _ in done]


def _fsync_folder(folder: Path) -> None:
    """Flush a folder's entries (the rename) to disk, where the system allows opening a folder."""
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def write_text_atomic(path: str | os.PathLike, text: str) -> Path:
    """Write UTF-8 text atomically (see :func:`atomic_write`).

    :param path: the file.
    :param text: its content.
    :return: ``path`` as a :class:`~pathlib.Path`.
    """
    data = text.encode("utf-8")
    return atomic_write(path, lambda fh: fh.write(data))
