"""Safe files for priors: a safetensors file of tensors beside a JSON file of metadata.

Nothing here unpickles: safetensors holds raw tensor bytes behind a JSON header, and the metadata is
plain JSON. A checkpoint is the pair ``<stem>.safetensors`` + ``<stem>.json``; the JSON records the
sha256 of the tensor file, so a truncated, swapped or edited tensor file is refused before it is
read. Map ids (strings of ``S``/``F``/``H``/``G``) travel as ``uint8`` tensors of their ASCII codes.
"""

from __future__ import annotations

import hashlib
import json
import os
import tempfile
from collections.abc import Iterable
from pathlib import Path

import numpy as np
import torch
from safetensors import SafetensorError
from safetensors.torch import load as load_safetensors_bytes
from safetensors.torch import save as save_safetensors_bytes

TENSORS_SUFFIX = ".safetensors"
METADATA_SUFFIX = ".json"
#: Larger metadata files are refused before parsing (a real one is a few kB).
MAX_METADATA_BYTES = 1 << 20
#: Larger tensor files are refused before reading (the 4x4 prior is under 4 MB).
MAX_TENSOR_BYTES = 1 << 31


def ids_sha256(ids: Iterable[str]) -> str:
    """sha256 of the sorted map ids joined by newlines: the same set of maps gives the same hash."""
    return hashlib.sha256("\n".join(sorted(ids)).encode()).hexdigest()


def encode_ids(ids: Iterable[str]) -> torch.Tensor:
    """Map ids of one length as a ``uint8`` tensor ``[n, len]`` of ASCII codes (sorted, exact)."""
    ids = sorted(ids)
    if not ids:
        return torch.zeros((0, 0), dtype=torch.uint8)
    if len({len(i) for i in ids}) != 1:
        raise ValueError("map ids of several lengths cannot be stored together")
    if any(not i.isascii() for i in ids):
        raise ValueError("map ids must be ASCII")
    codes = np.frombuffer("".join(ids).encode("ascii"), dtype=np.uint8).reshape(len(ids), -1)
    return torch.from_numpy(codes.copy())


def decode_ids(codes: torch.Tensor) -> list[str]:
    """Inverse of :func:`encode_ids`."""
    if codes.dtype != torch.uint8 or codes.ndim != 2:
        raise ValueError(f"map ids tensor must be uint8 [n, len], got {codes.dtype} {tuple(codes.shape)}")
    arr = codes.numpy()
    return [bytes(row).decode("ascii") for row in arr]


def checkpoint_paths(path: str | os.PathLike) -> tuple[Path, Path]:
    """The tensor and metadata files of a checkpoint named by its stem or by either file.

    :param path: ``dir/name``, ``dir/name.safetensors`` or ``dir/name.json``.
    :return: ``(dir/name.safetensors, dir/name.json)``.
    """
    path = Path(path)
    if path.suffix in (TENSORS_SUFFIX, METADATA_SUFFIX):
        path = path.with_suffix("")
    return path.with_name(path.name + TENSORS_SUFFIX), path.with_name(path.name + METADATA_SUFFIX)


def _atomic_write(path: Path, data: bytes) -> None:
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
        os.chmod(tmp, 0o644)  # mkstemp makes 0600; a checkpoint is meant to be shared and shipped
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def save_checkpoint(tensors: dict[str, torch.Tensor], metadata: dict, path: str | os.PathLike) -> tuple[Path, Path]:
    """Write ``tensors`` and ``metadata`` (plus the tensor file's sha256) atomically.

    :param tensors: name -> tensor (moved to the CPU and made contiguous here).
    :param metadata: JSON-able dict; the key ``tensors_sha256`` is set by this function.
    :param path: the checkpoint's stem or either of its file names.
    :return: the two paths written.
    """
    tensor_path, meta_path = checkpoint_paths(path)
    tensor_path.parent.mkdir(parents=True, exist_ok=True)
    blob = save_safetensors_bytes({k: v.detach().cpu().contiguous() for k, v in tensors.items()})
    meta = dict(metadata)
    meta["tensors_sha256"] = hashlib.sha256(blob).hexdigest()
    text = json.dumps(meta, indent=2, sort_keys=True, allow_nan=False) + "\n"
    _atomic_write(tensor_path, blob)
    _atomic_write(meta_path, text.encode())
    return tensor_path, meta_path


def load_checkpoint(path: str | os.PathLike) -> tuple[dict[str, torch.Tensor], dict]:
    """Read a checkpoint without unpickling anything; every failure is a ValueError naming the file.

    :param path: the checkpoint's stem or either of its file names (other suffixes are refused).
    :return: ``(tensors, metadata)``.
    """
    p = Path(path)
    if p.suffix and p.suffix not in (TENSORS_SUFFIX, METADATA_SUFFIX):
        raise ValueError(
            f"{p} is not a prior checkpoint: expected a '{TENSORS_SUFFIX}' + '{METADATA_SUFFIX}' pair "
            "(pickled files such as .pt/.pkl are never loaded)"
        )
    tensor_path, meta_path = checkpoint_paths(p)
    for f in (tensor_path, meta_path):
        if not f.is_file():
            raise FileNotFoundError(f"prior checkpoint file {f} does not exist")
    if meta_path.stat().st_size > MAX_METADATA_BYTES:
        raise ValueError(f"{meta_path} is {meta_path.stat().st_size} bytes; a prior's metadata is a few kB")
    try:
        metadata = json.loads(meta_path.read_bytes().decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as err:
        raise ValueError(f"{meta_path} is not a JSON metadata file: {err}") from None
    if not isinstance(metadata, dict):
        raise ValueError(f"{meta_path} must hold a JSON object, got {type(metadata).__name__}")
    if tensor_path.stat().st_size > MAX_TENSOR_BYTES:
        raise ValueError(f"{tensor_path} is {tensor_path.stat().st_size} bytes, over the {MAX_TENSOR_BYTES}-byte limit")
    blob = tensor_path.read_bytes()
    expected = metadata.get("tensors_sha256")
    if not isinstance(expected, str):
        raise ValueError(f"{meta_path} has no 'tensors_sha256'; it is not a checkpoint written by save_checkpoint")
    if hashlib.sha256(blob).hexdigest() != expected:
        raise ValueError(
            f"{tensor_path} does not match its metadata (sha256 differs): the file is truncated, "
            "corrupted or belongs to another checkpoint"
        )
    try:
        tensors = load_safetensors_bytes(blob)
    except (SafetensorError, ValueError, RuntimeError) as err:
        raise ValueError(f"{tensor_path} is not a valid safetensors file: {err}") from None
    return tensors, metadata


def check_format(metadata: object, fmt: str, version: int, what: str) -> None:
    """Refuse metadata that is not a ``what`` checkpoint of format ``fmt``, version ``version``."""
    if not isinstance(metadata, dict) or metadata.get("format") != fmt:
        raise ValueError(f"not a {what} checkpoint: metadata 'format' is not {fmt!r}")
    if metadata.get("format_version") != version:
        raise ValueError(
            f"{what} checkpoint format version {metadata.get('format_version')!r}; this package reads version {version}"
        )
