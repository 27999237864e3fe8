"""Dataset files that cannot hijack ``load_dataset``: nothing unpickled, every array header checked first.

Each crafted file is made here from a real small dataset: a member whose ``.npy`` header declares a
huge shape, a config that declares billions of maps, an object (pickled) array, shapes and dtypes
the config does not imply, truncated and non-zip files, deeply nested JSON and NaN. A fresh
interpreter measures that refusing the bombs leaves its peak memory (``ru_maxrss``) within 100 MB.
"""

from __future__ import annotations

import hashlib
import io
import json
import shutil
import subprocess
import sys
import zipfile
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
from numpy.lib import format as npy_format
from peak_memory import PEAK_KB

from gan_transfer.dataset import build_dataset, load_dataset
from gan_transfer.dataset.build import MAX_LOAD_BYTES


@pytest.fixture(scope="module")
def reference(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """All 51 valid 3x3 maps solved by value iteration: a real dataset in well under a second."""
    out = tmp_path_factory.mktemp("ref")
    build_dataset(out, size=3, solver="value-iteration", workers=1, progress=False)
    return out


def _copy(reference: Path, tmp: Path, name: str = "ds") -> Path:
    out = tmp / name
    shutil.copytree(reference, out)
    return out


def _members(folder: Path) -> dict[str, bytes]:
    with zipfile.ZipFile(folder / "dataset.npz") as zf:
        return {i.filename: zf.read(i) for i in zf.infolist()}


def _write(folder: Path, members: dict[str, bytes], resign: bool = True) -> None:
    """Write a crafted ``dataset.npz``; ``resign``: record its sha256 in ``dataset.json`` (if any), so that the
    checks behind the hash are reached."""
    with zipfile.ZipFile(folder / "dataset.npz", "w", compression=zipfile.ZIP_DEFLATED) as zf:
        for name, data in members.items():
            zf.writestr(name, data)
    if resign:
        _resign(folder)


def _resign(folder: Path) -> None:
    meta_path = folder / "dataset.json"
    if meta_path.exists():
        meta = json.loads(meta_path.read_text())
        meta["data_sha256"] = hashlib.sha256((folder / "dataset.npz").read_bytes()).hexdigest()
        meta_path.write_text(json.dumps(meta))


def _npy(array: np.ndarray, allow_pickle: bool = False) -> bytes:
    buffer = io.BytesIO()
    npy_format.write_array(buffer, array, allow_pickle=allow_pickle)
    return buffer.getvalue()


def _npy_header(shape: tuple[int, ...], dtype: str, data: bytes = b"") -> bytes:
    """A ``.npy`` header declaring ``shape`` followed by ``data`` (as little as the test wants)."""
    buffer = io.BytesIO()
    npy_format.write_array_header_1_0(buffer, {"descr": dtype, "fortran_order": False, "shape": shape})
    return buffer.getvalue() + data


def _replace(folder: Path, name: str, data: bytes) -> None:
    members = _members(folder)
    members[f"{name}.npy"] = data
    _write(folder, members)


def _edit_config(folder: Path, edit: Callable[[dict], None]) -> None:
    members = _members(folder)
    config = json.loads(str(npy_format.read_array(io.BytesIO(members["config_json.npy"]))))
    edit(config)
    members["config_json.npy"] = _npy(np.array(json.dumps(config)))
    _write(folder, members)


# ------------------------------------------------------------------------------------ the bombs
def _bomb_header(folder: Path) -> None:
    """q_tables' header declares 10^9 tables (36 GB); the member holds a few bytes."""
    _replace(folder, "q_tables", _npy_header((10**9, 9, 4), "<f8", b"\0" * 64))


def _bomb_config(folder: Path) -> None:
    """A consistent-looking config of 10^9 sampled maps: refused by the cap before any header is trusted."""
    _edit_config(folder, lambda c: c.update(maps={"source": "sampled", "n_maps": 10**9, "p": 0.8,
                                                   "schedule": "thesis", "map_seed": 0}))
    (folder / "dataset.json").unlink()


def _bomb_ids(folder: Path) -> None:
    """map_ids' header declares 10^9 ids of an all-valid 3x3 dataset (which has at most 128 boards)."""
    _replace(folder, "map_ids", _npy_header((10**9,), "<U9", b"\0" * 64))


def _bomb_config_json(folder: Path) -> None:
    """config_json's header declares a 400 MB string."""
    _replace(folder, "config_json", _npy_header((), "<U100000000", b"\0" * 64))


def _bomb_header_text(folder: Path) -> None:
    """A header whose own length field claims 4 GB."""
    _replace(folder, "q_tables", b"\x93NUMPY\x02\x00" + b"\xff\xff\xff\xff" + b"{}")


BOMBS = {
    "q_tables header declares 10^9 tables": (_bomb_header, "truncated or crafted"),
    "config declares 10^9 maps": (_bomb_config, "cap"),
    "map_ids header declares 10^9 ids": (_bomb_ids, "map_ids|maps declared"),
    "config_json header declares a 400 MB string": (_bomb_config_json, "array 'config_json'"),
    "npy header length 4 GB": (_bomb_header_text, "damaged .npy header"),
}


@pytest.mark.parametrize("name", list(BOMBS))
def test_bombs_are_refused_naming_the_file(name: str, reference: Path, tmp_path: Path) -> None:
    make, message = BOMBS[name]
    folder = _copy(reference, tmp_path)
    make(folder)
    with pytest.raises(ValueError, match=message) as err:
        load_dataset(folder)
    assert "dataset.npz" in str(err.value)


_MEASURE = PEAK_KB + r"""
import json, resource, sys
from gan_transfer.dataset import load_dataset
load_dataset(sys.argv[1])  # a real dataset first: the lazy imports of a load are not counted
start = _peak_kb()
for path in sys.argv[2:]:
    try:
        load_dataset(path)
    except ValueError:
        pass
    else:
        sys.exit(f"{path} was loaded")
unit = 1 if sys.platform == "darwin" else 1024  # ru_maxrss is bytes on macOS, kB on Linux
print(json.dumps({"total_mb": (_peak_kb() - start) * unit / 2**20}))
"""


def test_refusing_the_bombs_keeps_peak_memory_within_100_mb(reference: Path, tmp_path: Path) -> None:
    """Peak RSS of a fresh interpreter before the first bomb and after the last: the raise bounds every bomb's."""
    bombs = []
    for i, (make, _) in enumerate(BOMBS.values()):
        folder = _copy(reference, tmp_path, f"bomb{i}")
        make(folder)
        bombs.append(str(folder))
    run = subprocess.run([sys.executable, "-c", _MEASURE, str(reference), *bombs], capture_output=True, text=True,
                         timeout=300)  # fmt: skip
    assert run.returncode == 0, run.stderr[-2000:]
    assert json.loads(run.stdout.strip().splitlines()[-1])["total_mb"] < 100


# --------------------------------------------------------------------------- crafted and damaged
class _CreatesFile:
    def __init__(self, path: Path) -> None:
        self.path = path

    def __reduce__(self) -> tuple:
        return (Path.touch, (self.path,))


def test_an_object_array_is_never_unpickled(reference: Path, tmp_path: Path) -> None:
    marker = tmp_path / "pwned"
    for name in ("q_tables", "map_ids", "config_json"):
        folder = _copy(reference, tmp_path, name)
        _replace(folder, name, _npy(np.array([_CreatesFile(marker)] * 51, dtype=object), allow_pickle=True))
        with pytest.raises(ValueError, match="object array"):
            load_dataset(folder)
    assert not marker.exists()


@pytest.mark.parametrize(
    ("name", "array", "message"),
    [
        ("q_tables", np.zeros((52, 9, 4)), "config implies"),
        ("q_tables", np.zeros((51, 16, 4)), "config implies"),
        ("q_tables", np.zeros((51, 9, 4), dtype=np.float32), "config implies"),
        ("timesteps", np.zeros(51), "config implies"),
        ("test_idx", np.arange(11), "config implies"),
        ("map_ids", np.array(["SFFFFFFFG"] * 200), "3x3 has at most 128 boards"),
        ("test_idx", np.arange(40, 50) * 2, r"in \[0, 51\)"),
        ("test_idx", np.arange(10)[::-1].copy(), "ascending"),
        ("format_version", np.array(2), "format version 2"),
        ("format_version", np.array([1]), "format_version"),
        ("config_json", np.array(7), "config_json"),
        ("config_json", np.array("[1, 2]"), "JSON object"),
    ],
)
def test_arrays_the_config_does_not_imply_are_refused(
    name: str, array: np.ndarray, message: str, reference: Path, tmp_path: Path
) -> None:
    folder = _copy(reference, tmp_path)
    _replace(folder, name, _npy(array))
    with pytest.raises(ValueError, match=message):
        load_dataset(folder)


@pytest.mark.parametrize(
    ("edit", "field"),
    [
        (lambda c: c.update(size=65), "'size'"),
        (lambda c: c.update(size="3"), "'size'"),
        (lambda c: c.update(test_fraction=1.5), "test_fraction"),
        (lambda c: c.update(maps={"source": "elsewhere"}), "maps.source"),
        (lambda c: c.update(maps={"source": "sampled", "n_maps": -1}), "maps.n_maps"),
        (lambda c: c.update(maps={"source": "sampled", "n_maps": 50}), "config implies"),
    ],
)
def test_stored_config_fields_are_checked(edit: Callable[[dict], None], field: str, reference: Path,
                                          tmp_path: Path) -> None:  # fmt: skip
    folder = _copy(reference, tmp_path)
    _edit_config(folder, edit)
    (folder / "dataset.json").unlink()  # its n_maps would disagree first
    with pytest.raises(ValueError, match=field):
        load_dataset(folder)


def test_truncated_missing_and_foreign_files_are_refused(reference: Path, tmp_path: Path) -> None:
    folder = _copy(reference, tmp_path)
    data = (folder / "dataset.npz").read_bytes()
    for cut in (10, len(data) // 2, len(data) - 30):
        (folder / "dataset.npz").write_bytes(data[:cut])
        with pytest.raises(ValueError, match="dataset.npz"):
            load_dataset(folder)
    (folder / "dataset.npz").write_bytes(b"not a zip at all")
    with pytest.raises(ValueError, match="does not match dataset.json's data_sha256"):
        load_dataset(folder)
    _resign(folder)
    with pytest.raises(ValueError, match="not an .npz archive"):
        load_dataset(folder)
    members = _members(reference)
    del members["train_scores.npy"]
    _write(folder, members)
    with pytest.raises(ValueError, match="missing \\['train_scores'\\]"):
        load_dataset(folder)


def test_nested_json_and_nan_are_refused(reference: Path, tmp_path: Path) -> None:
    folder = _copy(reference, tmp_path)
    meta_text = (folder / "dataset.json").read_text()
    (folder / "dataset.json").write_text('{"deep": ' + "[" * 100_000 + "]" * 100_000 + "}")
    with pytest.raises(ValueError, match="nests JSON"):
        load_dataset(folder)
    (folder / "dataset.json").write_text(meta_text.replace('"n_maps": 51', '"n_maps": NaN'))
    with pytest.raises(ValueError, match="non-standard JSON constant"):
        load_dataset(folder)
    (folder / "dataset.json").write_text(meta_text.replace('"n_maps": 51', '"n_maps": 52'))
    with pytest.raises(ValueError, match="52"):
        load_dataset(folder)
    (folder / "dataset.json").write_text(meta_text)
    config = str(npy_format.read_array(io.BytesIO(_members(reference)["config_json.npy"])))
    _replace(folder, "config_json", _npy(np.array(config.replace('"gamma": 0.95', '"gamma": NaN'))))
    with pytest.raises(ValueError, match="non-standard JSON constant"):
        load_dataset(folder)
    _replace(folder, "config_json", _npy(np.array("[" * 10_000 + "]" * 10_000)))
    with pytest.raises(ValueError, match="nests JSON"):
        load_dataset(folder)


def test_real_datasets_still_load(reference: Path, tmp_path: Path) -> None:
    ds = load_dataset(reference)
    assert ds.n_maps == 51 and ds.q_tables.shape == (51, 9, 4) and len(ds.test_idx) == 10
    assert load_dataset(reference / "dataset.npz").map_ids == ds.map_ids
    sampled = build_dataset(tmp_path / "sampled", size=3, n_maps=20, solver="value-iteration", workers=1,
                            progress=False)  # fmt: skip
    assert load_dataset(tmp_path / "sampled").map_ids == sampled.map_ids
    assert MAX_LOAD_BYTES == 1 << 31
