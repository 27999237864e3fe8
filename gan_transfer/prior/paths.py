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
