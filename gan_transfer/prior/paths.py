"""The two file names of a prior checkpoint, computed without torch (the command line checks them before any work).

A checkpoint is the pair ``<stem>.safetensors`` + ``<stem>.json`` (:mod:`gan_transfer.prior.checkpoint`);
:func:`checkpoint_paths` is the one function that turns a stem, or either file's name, into the pair, for
saving, loading and the checks before a save alike.
"""

from __future__ import annotations

import os
from pathlib import Path

TENSORS_SUFFIX = ".safetensors"
METADATA_SUFFIX = ".json"


def checkpoint_paths(path: str | os.PathLike) -> tuple[Path, Path]:
    """The tensor and metadata files of a checkpoint named by its stem or by either file.

    The suffix is appended, never substituted: the stem ``dir/any.v1`` names ``dir/any.v1.safetensors``.

    :param path: ``dir/name``, ``dir/name.safetensors`` or ``dir/name.json``.
    :return: ``(dir/name.safetensors, dir/name.json)``.
    """
    path = Path(path)
    if path.suffix in (TENSORS_SUFFIX, METADATA_SUFFIX):
        path = path.with_suffix("")
    return path.with_name(path.name + TENSORS_SUFFIX), path.with_name(path.name + METADATA_SUFFIX)


def _is_pair(stem: Path) -> bool:
    return all(p.is_file() for p in checkpoint_paths(stem))


def locate_checkpoint(path: str | os.PathLike, preferred: str | None = None, what: str = "prior") -> Path:
    """The stem of a checkpoint named the way a ``train-*`` command wrote it: its ``--out`` folder, a stem, or a file.

    A folder gives ``<folder>/<preferred>`` when that pair is there (``train-family-prior`` writes
    ``<out>/family_<FAMILY>.*``), else its one checkpoint pair.

    :param path: a folder, ``dir/name``, ``dir/name.safetensors`` or ``dir/name.json``.
    :param preferred: the stem's name to take in a folder first (e.g. ``"family_LavaCrossingS9N1"``).
    :param what: what is looked for, for the message.
    :return: the stem whose two files exist.
    :raises FileNotFoundError: nothing there, naming every place looked at.
    :raises ValueError: a folder holding several pairs and not ``preferred``, naming them.
    """
    given = Path(path)
    if given.is_dir():
        if preferred is not None and _is_pair(given / preferred):
            return given / preferred
        pairs = sorted(p.with_suffix("") for p in given.glob("*" + METADATA_SUFFIX) if _is_pair(p.with_suffix("")))
        if len(pairs) == 1:
            return pairs[0]
        wanted = f"{preferred}{TENSORS_SUFFIX} + {preferred}{METADATA_SUFFIX} or " if preferred else ""
        if not pairs:
            raise FileNotFoundError(f"{what}: folder {os.fspath(given)!r} holds no checkpoint (looked for "
                                    f"{wanted}one <name>{TENSORS_SUFFIX} + <name>{METADATA_SUFFIX} pair)")
        raise ValueError(f"{what}: folder {os.fspath(given)!r} holds {len(pairs)} checkpoints "
                         f"({', '.join(p.name for p in pairs[:5])}) and not {wanted or 'one alone'}: name one")
    if given.name in ("", ".", ".."):
        raise FileNotFoundError(f"{what}: {os.fspath(given)!r} is neither a folder holding a checkpoint nor a "
                                "checkpoint's stem or file")
    tensors, metadata = checkpoint_paths(given)
    if tensors.is_file() and metadata.is_file():
        return tensors.with_name(tensors.name[: -len(TENSORS_SUFFIX)])
    raise FileNotFoundError(f"{what}: {os.fspath(given)!r} is not a folder, and {tensors} + {metadata} "
                            f"{'do not both' if tensors.is_file() or metadata.is_file() else 'do not'} exist")
