"""Reading an ``.npz`` from an untrusted file: each array's header first, its data only when asked, never a pickle.

An ``.npz`` is a zip of ``.npy`` members; each member starts with a small header (dtype, shape,
order) and then the raw data. :class:`NpzReader` reads a member's header alone, so the caller can
compare the declared dtype and shape with what it expects before a byte of data is allocated, and it
checks that the header's data size is exactly the member's size in the zip directory (a header that
declares a huge array in a tiny member is refused). Before any member is opened, the zip directory
alone bounds the archive: its file size, the sum of its members' declared (decompressed) sizes, and,
past :data:`RATIO_FREE_BYTES`, the ratio of that sum to the compressed bytes (a zip bomb of zeros
compresses about 1,000 to 1; the package's own files stay far below :data:`MAX_RATIO`). Only stored
and deflated, unencrypted members are read, and a member never yields more than its declared size
(``zipfile`` stops there), so the declared sizes bound every allocation. Object arrays, the only
ones that need pickle, are refused: nothing is ever unpickled.
"""

from __future__ import annotations

import math
import os
import zipfile
import zlib
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType

import numpy as np
from numpy.lib import format as npy_format

#: most members an archive may list
MAX_MEMBERS = 256
#: longest ``.npy`` header accepted (numpy's own default)
MAX_NPY_HEADER_BYTES = 10_000
#: default cap on an archive's file size and on its members' declared sizes together (1 GiB)
MAX_ARCHIVE_BYTES = 1 << 30
#: largest ratio of declared to compressed bytes accepted, once the declared bytes pass RATIO_FREE_BYTES
MAX_RATIO = 200
#: archives declaring at most this many bytes are not ratio-checked (a small constant array compresses 1,000:1)
RATIO_FREE_BYTES = 64 << 20
_READABLE = (zipfile.ZIP_STORED, zipfile.ZIP_DEFLATED)


@dataclass(frozen=True)
class NpyHeader:
    """What a member's ``.npy`` header declares.

    :param shape: the array's shape.
    :param dtype: its dtype (never an object dtype).
    :param fortran_order: whether the data is in column-major order.
    :param n_bytes: bytes of data the shape and dtype imply.
    """

    shape: tuple[int, ...]
    dtype: np.dtype
    fortran_order: bool
    n_bytes: int


class NpzReader:
    """An ``.npz`` opened for checked reads; use as a context manager.

    :param path: the archive.
    :param max_bytes: the largest file, and the most bytes its members may declare together.
    :param max_ratio: the largest ratio of declared to compressed bytes (past :data:`RATIO_FREE_BYTES`).
    :raises ValueError: naming the file: not a zip archive, more than :data:`MAX_MEMBERS` members, a member
        that is not an ``.npy``, is listed twice, encrypted or compressed other than by deflate, or declared
        sizes over the caps.
    """

    def __init__(
        self, path: str | os.PathLike, max_bytes: int = MAX_ARCHIVE_BYTES, max_ratio: float = MAX_RATIO
    ) -> None:
        self.path = Path(path)
        try:
            size = self.path.stat().st_size
        except OSError as err:
            raise ValueError(f"{self.path} cannot be read: {err.strerror or err}") from None
        if size > max_bytes:
            raise ValueError(f"{self.path} is {size:,} bytes, over the {max_bytes:,}-byte cap")
        try:
            self._zip = zipfile.ZipFile(self.path)
        except (zipfile.BadZipFile, OSError, ValueError, EOFError) as err:
            raise ValueError(f"{self.path} is not an .npz archive: {err}") from None
        try:
            self._members = self._check_directory(max_bytes, max_ratio)
        except BaseException:
            self._zip.close()
            raise
        self._headers: dict[str, NpyHeader] = {}

    def _check_directory(self, max_bytes: int, max_ratio: float) -> dict[str, zipfile.ZipInfo]:
        """The ``.npy`` members by array name, after the zip directory's counts and sizes are checked."""
        infos = self._zip.infolist()
        if len(infos) > MAX_MEMBERS:
            raise ValueError(f"{self.path} lists {len(infos)} members, over the limit of {MAX_MEMBERS}")
        members: dict[str, zipfile.ZipInfo] = {}
        for info in infos:
            if not info.filename.endswith(".npy"):
                raise ValueError(f"{self.path} holds member {info.filename[:80]!r}, which is not an .npy array")
            name = info.filename[: -len(".npy")]
            if name in members:
                raise ValueError(f"{self.path} lists member {info.filename[:80]!r} twice")
            if info.flag_bits & 0x1 or info.compress_type not in _READABLE:
                raise ValueError(f"{self.path}: member {info.filename[:80]!r} is encrypted or not deflated")
            members[name] = info
        declared = sum(i.file_size for i in infos)
        packed = sum(i.compress_size for i in infos)
        if declared > max_bytes:
            raise ValueError(f"{self.path} declares {declared:,} bytes of arrays, over the {max_bytes:,}-byte cap")
        if declared > RATIO_FREE_BYTES and declared > max_ratio * max(packed, 1):
            raise ValueError(
                f"{self.path} declares {declared:,} bytes in {packed:,} compressed bytes (ratio "
                f"{declared / max(packed, 1):,.0f}, over {max_ratio:g}): a zip bomb, never decompressed"
            )
        return members

    def __enter__(self) -> NpzReader:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()

    def close(self) -> None:
        """Close the archive."""
        self._zip.close()

    @property
    def names(self) -> set[str]:
        """The arrays the archive holds (member names without ``.npy``)."""
        return set(self._members)

    def header(self, name: str) -> NpyHeader:
        """Read array ``name``'s header alone and check it against the member's size.

        :param name: the array (member name without ``.npy``).
        :return: the declared dtype and shape.
        :raises ValueError: naming the file and the member: a missing member, a damaged or object-dtype
            header, or a data size that differs from the member's.
        """
        if name in self._headers:
            return self._headers[name]
        where = f"{self.path}: array {name!r}"
        if name not in self._members:
            raise ValueError(f"{where} is missing")
        info = self._members[name]
        try:
            with self._zip.open(info) as f:
                version = npy_format.read_magic(f)
                if version == (1, 0):
                    shape, fortran, dtype = npy_format.read_array_header_1_0(f, max_header_size=MAX_NPY_HEADER_BYTES)
                elif version == (2, 0):
                    shape, fortran, dtype = npy_format.read_array_header_2_0(f, max_header_size=MAX_NPY_HEADER_BYTES)
                else:
                    raise ValueError(f".npy format version {version} is not read")
                offset = f.tell()
        except (ValueError, OSError, EOFError, zipfile.BadZipFile, SyntaxError, zlib.error) as err:
            raise ValueError(f"{where} has a damaged .npy header: {err}") from None
        if dtype.hasobject:
            raise ValueError(f"{where} is an object array, which only pickle can read; it is never loaded")
        n_bytes = math.prod(shape) * dtype.itemsize
        if info.file_size != offset + n_bytes:
            raise ValueError(
                f"{where} declares {dtype.str} {list(shape)} ({n_bytes} bytes of data), but its member holds "
                f"{info.file_size - offset} bytes after the header: the file is truncated or crafted"
            )
        header = NpyHeader(tuple(shape), dtype, bool(fortran), n_bytes)
        self._headers[name] = header
        return header

    def read(self, name: str) -> np.ndarray:
        """Read array ``name`` (its header checked first), with pickling off.

        :param name: the array.
        :return: the array.
        :raises ValueError: as :meth:`header`, or data that ends early or fails the zip's CRC.
        """
        self.header(name)
        try:
            with self._zip.open(self._members[name]) as f:
                return npy_format.read_array(f, allow_pickle=False, max_header_size=MAX_NPY_HEADER_BYTES)
        except (ValueError, OSError, EOFError, zipfile.BadZipFile, zlib.error) as err:
            raise ValueError(f"{self.path}: array {name!r} is damaged: {err}") from None
