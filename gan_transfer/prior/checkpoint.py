"""Safe files for priors: a safetensors file of tensors beside a JSON file of metadata.

Nothing here unpickles: safetensors holds raw tensor bytes behind a JSON header, and the metadata is
plain JSON. A checkpoint is the pair ``<stem>.safetensors`` + ``<stem>.json``; the JSON records the
sha256 of the tensor file, so a truncated, swapped or edited tensor file is refused. Map ids (strings
of ``S``/``F``/``H``/``G``) travel as ``uint8`` tensors of their ASCII codes.

Loading is checked before anything is allocated, in this order: the JSON is read with a bounded size
and depth (:mod:`gan_transfer.jsonio`); the prior class turns its fields into the exact tensor names,
dtypes and shapes they imply (a :class:`TensorLayout`, refusing architectures over the caps of
:mod:`gan_transfer.prior.limits`); the safetensors header (an 8-byte little-endian length, then a
JSON header) is read alone, bounded, and must declare exactly that layout, with byte ranges that tile
the file; only then is the file read, hashed and parsed, and only then are networks built.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import struct
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
from safetensors import SafetensorError
from safetensors.torch import load as load_safetensors_bytes
from safetensors.torch import save as save_safetensors_bytes

from gan_transfer.jsonio import parse_json, read_json
from gan_transfer.outputs import atomic_write_all
from gan_transfer.prior.limits import MAX_MAP_ID_BYTES
from gan_transfer.prior.paths import METADATA_SUFFIX, TENSORS_SUFFIX, checkpoint_paths  # noqa: F401 (re-exported)

#: Larger metadata files are refused before parsing (a real one is a few kB).
MAX_METADATA_BYTES = 1 << 20
#: Larger tensor files are refused before reading (the 4x4 prior is under 4 MB; the caps of
#: :mod:`gan_transfer.prior.limits` admit networks of at most 400 MB): 1 GiB, so a load (the bytes, then the
#: tensors) stays under 4 GiB of resident memory.
MAX_TENSOR_BYTES = 1 << 30
#: Longer safetensors headers are refused before reading (a prior's is a few kB).
MAX_HEADER_BYTES = 1 << 20
#: Bytes per element of the safetensors dtypes.
DTYPE_BYTES = {
    "BOOL": 1, "U8": 1, "I8": 1, "F8_E5M2": 1, "F8_E4M3": 1, "I16": 2, "U16": 2, "F16": 2, "BF16": 2,
    "I32": 4, "U32": 4, "F32": 4, "I64": 8, "U64": 8, "F64": 8,
}  # fmt: skip
_TORCH_DTYPES = {torch.uint8: "U8", torch.int64: "I64", torch.float32: "F32", torch.float64: "F64"}
#: one tensor's name -> (safetensors dtype, shape)
TensorSpecs = dict[str, tuple[str, tuple[int, ...]]]


@dataclass(frozen=True)
class TensorLayout:
    """The tensors a checkpoint's metadata implies: exactly these, plus optional map-id tensors.

    :param tensors: name -> ``(dtype, shape)`` of every tensor the prior needs.
    :param id_tensors: names of optional ``U8`` map-id tensors, ``[n, id_length]`` (or ``[0, 0]``: none).
    :param id_length: characters of one map id (the map's number of states).
    """

    tensors: TensorSpecs
    id_tensors: tuple[str, ...] = field(default=())
    id_length: int = 0


def tensor_specs(tensors: Mapping[str, torch.Tensor]) -> TensorSpecs:
    """The ``(dtype, shape)`` of tensors already in memory, in safetensors' dtype names."""
    return {k: (_TORCH_DTYPES.get(t.dtype, str(t.dtype)), tuple(t.shape)) for k, t in tensors.items()}


def check_layout(layout: TensorLayout, found: TensorSpecs, source: str) -> None:
    """Refuse tensors that are not exactly those ``layout`` names, with its dtypes and shapes.

    :param layout: what the metadata implies.
    :param found: what the file (or a dict of tensors) holds.
    :param source: the file, named in every error.
    :raises ValueError: naming the first missing, extra or misshapen tensor.
    """
    for name, (dtype, shape) in layout.tensors.items():
        if name not in found:
            raise ValueError(f"{source} lacks tensor {name!r} that the metadata's architecture needs")
        if found[name] != (dtype, shape):
            got_dtype, got_shape = found[name]
            raise ValueError(
                f"{source}: tensor {name!r} has shape {list(got_shape)} {got_dtype}; the metadata's "
                f"architecture needs shape {list(shape)} {dtype}"
            )
    for name in layout.id_tensors:
        if name not in found:
            continue
        dtype, shape = found[name]
        empty = shape == (0, 0)
        if dtype != "U8" or len(shape) != 2 or not (empty or (shape[1] == layout.id_length and shape[0] > 0)):
            raise ValueError(
                f"{source}: tensor {name!r} is {dtype} {list(shape)}; map ids are U8 [n, {layout.id_length}]"
            )
        if shape[0] * shape[1] > MAX_MAP_ID_BYTES:
            cap = MAX_MAP_ID_BYTES
            raise ValueError(f"{source}: tensor {name!r} holds {shape[0]:,} map ids, over the {cap:,}-byte cap")
    unknown = sorted(set(found) - set(layout.tensors) - set(layout.id_tensors))
    if unknown:
        raise ValueError(f"{source} has unexpected tensors that the metadata does not declare: {unknown[:5]}")


def read_tensor_header(path: str | os.PathLike) -> TensorSpecs:
    """Read a safetensors file's header alone and check that its byte ranges tile the file exactly.

    Nothing but the first ``8 + header length`` bytes is read, so a header that declares a huge tensor
    in a tiny file (or a file that is not safetensors, such as a pickle) is refused without allocating.

    :param path: the ``.safetensors`` file.
    :return: name -> ``(dtype, shape)`` of every tensor it declares.
    :raises ValueError: naming the file and what is wrong.
    """
    path = Path(path)
    size = path.stat().st_size
    if size > MAX_TENSOR_BYTES:
        raise ValueError(f"{path} is {size} bytes, over the {MAX_TENSOR_BYTES}-byte limit")
    with open(path, "rb") as fh:
        head = fh.read(8)
        if len(head) < 8:
            raise ValueError(f"{path} is not a safetensors file: {size} bytes, shorter than its 8-byte header length")
        (n_header,) = struct.unpack("<Q", head)
        if n_header > min(MAX_HEADER_BYTES, size - 8):
            raise ValueError(
                f"{path} is not a valid safetensors file: it declares a {n_header}-byte header "
                f"(the file has {size} bytes; the limit is {MAX_HEADER_BYTES})"
            )
        text = fh.read(n_header)
    header = parse_json(text, f"safetensors header of {path}", max_depth=4)
    if not isinstance(header, dict):
        raise ValueError(f"{path} is not a valid safetensors file: its header is not a JSON object")
    specs: TensorSpecs = {}
    ranges: list[tuple[int, int, str]] = []
    for name, entry in header.items():
        if name == "__metadata__":
            continue
        specs[name] = _header_entry(path, name, entry)
        begin, end = entry["data_offsets"]
        ranges.append((begin, end, name))
    # the data must be contiguous from the header's end to the file's end, without gaps or overlaps
    data_bytes, expected = size - 8 - n_header, 0
    for begin, end, name in sorted(ranges):
        if begin != expected:
            raise ValueError(f"{path}: tensor {name!r} starts at byte {begin}, expected {expected}")
        expected = end
    if expected != data_bytes:
        raise ValueError(
            f"{path} is truncated or padded: its header declares {expected} bytes of tensors, "
            f"the file holds {data_bytes}"
        )
    return specs


def _header_entry(path: Path, name: str, entry: Any) -> tuple[str, tuple[int, ...]]:
    """One header entry ``{"dtype", "shape", "data_offsets"}`` as ``(dtype, shape)``, its byte count checked."""
    where = f"{path}: header entry {name!r}"
    if not isinstance(entry, dict) or set(entry) != {"dtype", "shape", "data_offsets"}:
        raise ValueError(f"{where} must have exactly 'dtype', 'shape' and 'data_offsets'")
    dtype, shape, offsets = entry["dtype"], entry["shape"], entry["data_offsets"]
    if dtype not in DTYPE_BYTES:
        raise ValueError(f"{where} has unknown dtype {dtype!r}")
    ints = lambda v: isinstance(v, list) and all(isinstance(x, int) and not isinstance(x, bool) and x >= 0 for x in v)  # noqa: E731
    if not ints(shape) or len(shape) > 8:
        raise ValueError(f"{where} has shape {shape!r}; expected a list of at most 8 non-negative integers")
    if not ints(offsets) or len(offsets) != 2 or offsets[1] < offsets[0]:
        raise ValueError(f"{where} has data_offsets {offsets!r}; expected [begin, end] with begin <= end")
    n_bytes = math.prod(shape) * DTYPE_BYTES[dtype]
    if offsets[1] - offsets[0] != n_bytes:
        raise ValueError(
            f"{where} declares {dtype} {shape} ({n_bytes} bytes) in a range of {offsets[1] - offsets[0]} bytes"
        )
    return dtype, tuple(shape)


def read_metadata(path: str | os.PathLike) -> tuple[Path, dict[str, Any]]:
    """A checkpoint's JSON, read with a bounded size and nesting (no tensor is touched).

    :param path: the checkpoint's stem or either of its file names.
    :return: ``(metadata path, metadata)``.
    :raises FileNotFoundError: the JSON file does not exist.
    :raises ValueError: the file is too large, not JSON, nested too deeply or not an object.
    """
    meta_path = checkpoint_paths(path)[1]
    return meta_path, read_json(meta_path, "prior metadata", max_bytes=MAX_METADATA_BYTES)


def checkpoint_format(path: str | os.PathLike) -> str:
    """The ``format`` a checkpoint's JSON declares (which class reads it), read safely.

    :param path: the checkpoint's stem or either of its file names.
    :return: the format name.
    :raises ValueError: the JSON is unreadable or has no string ``format``.
    """
    meta_path, metadata = read_metadata(path)
    fmt = metadata.get("format")
    if not isinstance(fmt, str):
        raise ValueError(f"prior metadata {meta_path}: field 'format' is {fmt!r}; expected a format name")
    return fmt


def find_checkpoint(folder: Path, accept: Callable[[Path], bool] | None = None, what: str = "prior") -> Path:
    """The one checkpoint in ``folder`` (a ``.json`` beside a ``.safetensors``), optionally filtered by ``accept``."""
    pairs = (p for p in folder.glob("*.json") if checkpoint_paths(p)[0].is_file())
    found = sorted(p for p in pairs if accept is None or accept(p))
    if len(found) != 1:
        raise ValueError(f"folder {folder} holds {len(found)} {what} checkpoints; name one of them")
    return found[0]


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


#: the bytes a stored map id may hold: the tiles ``S``, ``F``, ``H``, ``G``
_TILE_BYTES = np.frombuffer(b"SFHG", dtype=np.uint8)


def decode_ids(codes: torch.Tensor, source: str = "map ids tensor") -> list[str]:
    """Inverse of :func:`encode_ids`, every byte checked to be a tile letter first.

    :param codes: ``uint8 [n, len]``.
    :param source: the file and tensor, named in the error.
    :raises ValueError: a byte that is not ``S``, ``F``, ``H`` or ``G`` (a non-ASCII byte included).
    """
    if codes.dtype != torch.uint8 or codes.ndim != 2:
        raise ValueError(f"{source}: map ids must be uint8 [n, len], got {codes.dtype} {tuple(codes.shape)}")
    arr = codes.numpy()
    bad = ~np.isin(arr, _TILE_BYTES)
    if bad.any():
        row = int(np.argwhere(bad)[0][0])
        raise ValueError(f"{source}: map id {row} holds bytes that are not tiles S, F, H or G "
                         f"({bytes(arr[row][:16])!r}...)")
    return [bytes(row).decode("ascii") for row in arr]


def save_checkpoint(tensors: dict[str, torch.Tensor], metadata: dict, path: str | os.PathLike) -> tuple[Path, Path]:
    """Write ``tensors`` and ``metadata`` (plus the tensor file's sha256) atomically, both or neither
    (:func:`gan_transfer.outputs.atomic_write_all`).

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
    data = text.encode()
    # both files complete before either replaces anything: a full disk leaves neither (never tensors without JSON);
    # the JSON, which vouches for the tensors by their sha256, is renamed last
    atomic_write_all([(tensor_path, lambda fh: fh.write(blob)), (meta_path, lambda fh: fh.write(data))])
    return tensor_path, meta_path


def load_checkpoint(
    path: str | os.PathLike, layout: Callable[[dict[str, Any], str], TensorLayout] | None = None
) -> tuple[dict[str, torch.Tensor], dict]:
    """Read a checkpoint without unpickling anything; every failure is a ValueError naming the file.

    :param path: the checkpoint's stem or either of its file names (other suffixes are refused).
    :param layout: the prior class's ``tensor_layout(metadata, source)``: it checks the metadata's
        fields and returns the tensors they imply, which the file's header must declare exactly
        before the file is read (``None``: only the header's own consistency is checked).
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
    _, metadata = read_metadata(meta_path)
    expected = metadata.get("tensors_sha256")
    if not isinstance(expected, str):
        raise ValueError(f"{meta_path} has no 'tensors_sha256'; it is not a checkpoint written by save_checkpoint")
    declared = layout(metadata, str(meta_path)) if layout is not None else None
    specs = read_tensor_header(tensor_path)
    if declared is not None:
        check_layout(declared, specs, str(tensor_path))
    # read once (never more than the header implied), then hash and parse the same bytes: the file cannot change
    expected_size = tensor_path.stat().st_size
    with open(tensor_path, "rb") as fh:
        blob = fh.read(min(expected_size, MAX_TENSOR_BYTES) + 1)
    if len(blob) != expected_size or len(blob) > MAX_TENSOR_BYTES:
        raise ValueError(f"{tensor_path} changed while it was read ({len(blob)} bytes, {expected_size} expected)")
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


def check_format(metadata: object, fmt: str, version: int, what: str, source: str = "prior metadata") -> None:
    """Refuse metadata that is not a ``what`` checkpoint of format ``fmt``, version ``version``.

    :param source: the file, named in the error.
    """
    if not isinstance(metadata, dict):
        raise ValueError(f"{source} is not a {what} checkpoint: the metadata is not a JSON object")
    if metadata.get("format") != fmt:
        raise ValueError(
            f"{source} is not a {what} checkpoint: field 'format' is {metadata.get('format')!r}, not {fmt!r}"
        )
    found = metadata.get("format_version")
    if isinstance(found, bool) or not isinstance(found, int) or found != version:
        raise ValueError(
            f"{source}: {what} checkpoint format version {metadata.get('format_version')!r}; "
            f"this package reads version {version}"
        )
