"""Reading an ``.npz`` from an untrusted file: each array's header first, its data only when asked, never a pickle.

An ``.npz`` is a zip of ``.npy`` members; each member starts with a small header (dtype, shape,
order) and then the raw data. :class:`NpzReader` reads a member's header alone, so the caller can
compare the declared dtype and shape with what it expects before a byte of data is allocated, and it
checks that the header's data size is exactly the member's size in the zip directory (a header that
declares a huge array in a tiny member is refused). Object arrays, the only ones that need pickle,
are refused: nothing is ever unpickled.
"""

from __future__ import annotations

import math
import os
import zipfile
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType

import numpy as np
from numpy.lib import format as npy_format

#: most members an archive may list
MAX_MEMBERS = 256
#: longest ``.npy`` header accepted (numpy's own default)
MAX_NPY_HEADER_BYTES = 10_000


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
    :raises ValueError: the file is not a zip archive, or lists more than :data:`MAX_MEMBERS` members.
    """

    def __init__(self, path: str | os.PathLike) -> None:
        self.path = Path(path)
        try:
            self._zip = zipfile.ZipFile(self.path)
        except (zipfile.BadZipFile, OSError) as err:
            raise ValueError(f"{self.path} is not an .npz archive: {err}") from None
        infos = self._zip.infolist()
        if len(infos) > MAX_MEMBERS:
            self._zip.close()
            raise ValueError(f"{self.path} lists {len(infos)} members, over the limit of {MAX_MEMBERS}")
        self._members = {i.filename[: -len(".npy")]: i for i in infos if i.filename.endswith(".npy")}
        self._headers: dict[str, NpyHeader] = {}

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
        except (ValueError, OSError, EOFError, zipfile.BadZipFile, SyntaxError) as err:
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
        except (ValueError, OSError, EOFError, zipfile.BadZipFile) as err:
            raise ValueError(f"{self.path}: array {name!r} is damaged: {err}") from None
