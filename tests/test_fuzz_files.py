"""Fuzzing the files the package reads: run files, datasets (and their chunks) and every prior format.

Each format gets at least 40 crafted or damaged files (truncations, flipped bytes, zip-directory
bombs, ratio bombs, header bombs, pickles, missing, extra and misshapen members, values a run or a
build cannot produce, every metadata field of the wrong type or range). Every case asserts the error
type (a ``ValueError`` naming the file, or ``FileNotFoundError``), that the file and its folder are
left exactly as they were (nothing written, nothing lost), and, for run files and chunks, that a
rerun recomputes the file rather than reusing it. The size cases are also loaded in a fresh
interpreter whose peak resident memory (its own ``VmHWM``, where Linux has it: ``ru_maxrss`` would
carry the parent's peak across ``exec``; else ``ru_maxrss``) must stay far below 4 GiB: they
*declare* gigabytes in files of a few kilobytes, so the suite stays cheap.
"""

from __future__ import annotations

import hashlib
import io
import json
import pickle
import shutil
import struct
import subprocess
import sys
import warnings
import zipfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from numpy.lib import format as npy_format

pytestmark = pytest.mark.usefixtures("one_torch_thread")

Mutation = Callable[[Path], None]
MAX_STEPS_4X4 = 100


# ------------------------------------------------------------------------------ generic .npz mutations
def _members(path: Path) -> dict[str, bytes]:
    with zipfile.ZipFile(path) as zf:
        return {i.filename: zf.read(i) for i in zf.infolist()}


def _write_members(path: Path, members: dict[str, bytes], method: int = zipfile.ZIP_DEFLATED) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # a duplicate name is the point of one case
        with zipfile.ZipFile(path, "w", compression=method) as zf:
            for name, data in members.items():
                zf.writestr(name, data)


def _npy(array: Any, allow_pickle: bool = False) -> bytes:
    buffer = io.BytesIO()
    npy_format.write_array(buffer, np.asanyarray(array), allow_pickle=allow_pickle)
    return buffer.getvalue()


def _npy_header(shape: tuple[int, ...], dtype: str) -> bytes:
    buffer = io.BytesIO()
    npy_format.write_array_header_1_0(buffer, {"descr": dtype, "fortran_order": False, "shape": shape})
    return buffer.getvalue()


def _arrays(path: Path) -> dict[str, np.ndarray]:
    with np.load(path, allow_pickle=False) as f:
        return {k: f[k] for k in f.files}


def _set_array(name: str, make: Callable[[np.ndarray], Any]) -> Mutation:
    """Replace one array by ``make(old)`` (a missing one: ``make(None)``), every other member kept byte for byte."""

    def mutate(path: Path) -> None:
        members = _members(path)
        old = _arrays(path).get(name)
        members[f"{name}.npy"] = _npy(make(old))
        _write_members(path, members)

    return mutate


def _drop(name: str) -> Mutation:
    def mutate(path: Path) -> None:
        members = _members(path)
        del members[f"{name}.npy"]
        _write_members(path, members)

    return mutate


def _add_member(name: str, data: bytes) -> Mutation:
    def mutate(path: Path) -> None:
        members = _members(path)
        members[name] = data
        _write_members(path, members)

    return mutate


def _duplicate(name: str) -> Mutation:
    def mutate(path: Path) -> None:
        members = list(_members(path).items())
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            with zipfile.ZipFile(path, "w", compression=zipfile.ZIP_DEFLATED) as zf:
                for member, data in [*members, (f"{name}.npy", next(d for m, d in members if m == f"{name}.npy"))]:
                    zf.writestr(member, data)

    return mutate


def _truncate(fraction: float) -> Mutation:
    def mutate(path: Path) -> None:
        data = path.read_bytes()
        path.write_bytes(data[: int(len(data) * fraction)])

    return mutate


def _replace_bytes(data: bytes) -> Mutation:
    return lambda path: path.write_bytes(data)


def _flip_in_member(name: str) -> Mutation:
    """Flip one byte in the middle of a member's compressed data: the zip's CRC (or deflate) must catch it."""

    def mutate(path: Path) -> None:
        with zipfile.ZipFile(path) as zf:
            info = zf.getinfo(f"{name}.npy")
        blob = bytearray(path.read_bytes())
        n_name, n_extra = struct.unpack("<HH", blob[info.header_offset + 26 : info.header_offset + 30])
        start = info.header_offset + 30 + n_name + n_extra
        blob[start + info.compress_size // 2] ^= 0xFF
        path.write_bytes(bytes(blob))

    return mutate


def _patch_directory(name: str, **fields: int) -> Mutation:
    """Patch a member's central-directory entry: ``usize`` (declared size), ``method``, ``flags``."""
    offsets = {"flags": (8, "<H"), "method": (10, "<H"), "usize": (24, "<I")}

    def mutate(path: Path) -> None:
        blob = bytearray(path.read_bytes())
        target = f"{name}.npy".encode()
        pos = 0
        while True:
            pos = blob.index(b"PK\x01\x02", pos)
            n_name = struct.unpack("<H", blob[pos + 28 : pos + 30])[0]
            if bytes(blob[pos + 46 : pos + 46 + n_name]) == target:
                break
            pos += 4
        for field, value in fields.items():
            off, fmt = offsets[field]
            struct.pack_into(fmt, blob, pos + off, value)
        path.write_bytes(bytes(blob))

    return mutate


def _ratio_bomb(name: str, n_bytes: int = 80 << 20) -> Mutation:
    """A real member of ``n_bytes`` of zeros (compressed about 1,000:1): refused from the directory alone."""

    def mutate(path: Path) -> None:
        members = _members(path)
        members[f"{name}.npy"] = _npy_header((n_bytes // 8,), "<f8") + bytes(n_bytes)
        _write_members(path, members)

    return mutate


def _sparse_file(n_bytes: int) -> Mutation:
    """The file becomes ``n_bytes`` long without writing them (a sparse file): refused by its size alone."""

    def mutate(path: Path) -> None:
        with open(path, "r+b") as fh:
            fh.truncate(n_bytes)

    return mutate


class _CreatesFile:
    """Unpickling this creates a file: the marker of code run from a file."""

    def __init__(self, path: str) -> None:
        self.path = path

    def __reduce__(self) -> tuple:
        return (Path.touch, (Path(self.path),))


MARKER = "/tmp/gan_transfer_fuzz_pwned"


def _pickled_member(name: str) -> Mutation:
    def mutate(path: Path) -> None:
        members = _members(path)
        members[f"{name}.npy"] = _npy(np.array([_CreatesFile(MARKER)] * 2, dtype=object), allow_pickle=True)
        _write_members(path, members)

    return mutate


def _generic_npz_cases(members: tuple[str, ...], curve: str) -> dict[str, tuple[Mutation, bool]]:
    """Damage every ``.npz`` format can suffer; ``(mutation, is a size case)``."""
    cases: dict[str, tuple[Mutation, bool]] = {
        "empty file": (_replace_bytes(b""), False),
        "garbage": (_replace_bytes(b"\x00not a zip at all" * 20), False),
        "a pickle": (_replace_bytes(pickle.dumps(_CreatesFile(MARKER))), False),
        "a zip of text": (lambda p: _write_members(p, {"readme.txt": b"hello"}), False),
        "an empty zip": (lambda p: _write_members(p, {}), False),
        "extra member junk": (_add_member("junk.npy", _npy(np.zeros(3))), False),
        "non-npy member": (_add_member("notes.txt", b"hello"), False),
        "duplicate member": (_duplicate(curve), False),
        "pickled member": (_pickled_member(curve), False),
        "flipped byte in a curve": (_flip_in_member(curve), False),
        "flipped byte in map_ids": (_flip_in_member("map_ids"), False),
        "header declares 10^12 values": (lambda p: _add_member(f"{curve}.npy", _npy_header((10**6, 10**6), "<f8")
                                                               + bytes(64))(p), True),
        "npy header length 4 GB": (lambda p: _add_member(f"{curve}.npy", b"\x93NUMPY\x02\x00\xff\xff\xff\xff{}")(p),
                                   False),
        "npy version 9": (lambda p: _add_member(f"{curve}.npy", b"\x93NUMPY\x09\x00" + bytes(64))(p), False),
        "directory declares 4 GiB": (_patch_directory(curve, usize=0xFFFFFFF0), True),
        "directory declares 1.5 GiB": (_patch_directory(curve, usize=3 << 29), True),
        "ratio bomb of zeros": (_ratio_bomb(curve), True),
        "encrypted flag": (_patch_directory(curve, flags=0x1), False),
        "bzip2 method": (_patch_directory(curve, method=12), False),
        "sparse 3 GiB file": (_sparse_file(3 << 30), True),
    }
    for fraction in (0.05, 0.3, 0.5, 0.8, 0.99):
        cases[f"truncated at {fraction:.0%}"] = (_truncate(fraction), False)
    for name in members:
        cases[f"missing {name}"] = (_drop(name), False)
    return cases


def _snapshot(folder: Path) -> dict[str, tuple[int, int, str]]:
    """Every file's size, modification time and content hash (a sparse multi-GB file: its first MB only)."""
    out = {}
    for p in sorted(folder.rglob("*")):
        if p.is_file():
            st = p.stat()
            with open(p, "rb") as fh:
                head = fh.read(1 << 20 if st.st_size > 64 << 20 else -1)
            out[str(p.relative_to(folder))] = (st.st_size, st.st_mtime_ns, hashlib.sha256(head).hexdigest())
    return out


_PEAK = r"""
import json, resource, sys, warnings
from pathlib import Path
warnings.simplefilter("ignore")
import importlib


def peak_kb():
    # this process's own peak (VmHWM, reset below): ru_maxrss would also carry the parent's peak across exec
    status = Path("/proc/self/status")
    if status.exists():
        return next(int(l.split()[1]) for l in status.read_text().splitlines() if l.startswith("VmHWM:"))
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss // (1024 if sys.platform == "darwin" else 1)


# groups "loader valid-file crafted-file..." separated by "--"
groups = [g.split("\n") for g in "\n".join(sys.argv[1:]).split("\n--\n")]
loads = []
for loader, valid, *crafted in groups:
    module, name = loader.rsplit(":", 1)
    load = getattr(importlib.import_module(module), name)
    load(valid)  # a valid file first: the lazy imports of a load are not counted
    loads.append((load, crafted))
if Path("/proc/self/clear_refs").exists():
    Path("/proc/self/clear_refs").write_text("5")  # the peak so far becomes the current size
start = peak_kb()
for load, crafted in loads:
    for path in crafted:
        try:
            load(path)
        except (ValueError, FileNotFoundError):
            pass
        else:
            sys.exit(f"{path} was accepted")
print(json.dumps({"delta_mb": (peak_kb() - start) / 1024, "peak_mb": peak_kb() / 1024}))
"""


def _peak_memory(*groups: tuple[str, Path, list[Path]]) -> dict[str, float]:
    """Peak memory of loading each group's crafted files in one fresh interpreter: ``(loader, valid, crafted)``."""
    args: list[str] = []
    for loader, valid, paths in groups:
        args += [*(["--"] if args else []), loader, str(valid), *map(str, paths)]
    run = subprocess.run([sys.executable, "-c", _PEAK, *args], capture_output=True, text=True,
                         timeout=300)  # fmt: skip
    assert run.returncode == 0, run.stderr[-2000:]
    return json.loads(run.stdout.strip().splitlines()[-1])


# ------------------------------------------------------------------------------------------- run files
RUN_KEYS = ("config_hash", "prior_id", "map_ids", "grid", "success", "shaped", "online", "seconds", "episodes",
            "search_steps", "nonfinite", "prior_step_max")


def _run_value_cases() -> dict[str, tuple[Mutation, bool]]:
    nan = lambda a: np.full_like(a, np.nan)  # noqa: E731
    return {
        "success all NaN": (_set_array("success", nan), False),
        "success all 1.0, above the optimum": (_set_array("success", lambda a: np.ones_like(a)), False),
        "success negative": (_set_array("success", lambda a: a - 0.1), False),
        "shaped infinite": (_set_array("shaped", lambda a: np.full_like(a, np.inf)), False),
        "shaped above 1": (_set_array("shaped", lambda a: a + 2.0), False),
        "online 5": (_set_array("online", lambda a: np.full_like(a, 5.0)), False),
        "seconds negative": (_set_array("seconds", lambda a: np.array(-1.0)), False),
        "seconds NaN": (_set_array("seconds", lambda a: np.array(np.nan)), False),
        "episodes negative": (_set_array("episodes", lambda a: a - 10**6), False),
        "grid descending": (_set_array("grid", lambda a: a[::-1].copy()), False),
        "grid of floats": (_set_array("grid", lambda a: a.astype(np.float64)), False),
        "map id with a bad tile": (_set_array("map_ids", lambda a: np.array(["SFFFFXFFFFFFFFFG"] * len(a))), False),
        "map ids of 3 tiles": (_set_array("map_ids", lambda a: np.array(["SFG"] * len(a))), False),
        "map ids 2-D": (_set_array("map_ids", lambda a: a.reshape(1, -1)), False),
        "no maps": (_set_array("map_ids", lambda a: a[:0]), False),
        "success float32": (_set_array("success", lambda a: a.astype(np.float32)), False),
        "success one column more": (_set_array("success", lambda a: np.zeros((a.shape[0], a.shape[1] + 1))), False),
        "success of other maps' count": (_set_array("success", lambda a: np.zeros((a.shape[0] + 1, a.shape[1]))),
                                         False),
        "config_hash an int": (_set_array("config_hash", lambda a: np.array(7)), False),
        "prior_id a 10,000-character string": (_set_array("prior_id", lambda a: np.array("x" * 10_000)), False),
        "nonfinite as floats": (_set_array("nonfinite", lambda a: a.astype(np.float64)), False),
        "known above 1 (a model-based layout)": (_set_array("known", lambda a: np.full((2, 3), 2.0)), False),
        "requeries without known": (_set_array("requeries", lambda a: np.zeros(2, dtype=np.int64)), False),
        "a search row's arrays in a learning file": (_set_array("chosen", lambda a: np.zeros((2, 3), np.int64)),
                                                     False),
    }


RUN_CASES = {**_generic_npz_cases(RUN_KEYS, "success"), **_run_value_cases()}


@pytest.fixture(scope="module")
def bench(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A real results folder: ``vanilla`` on 2 held-out 4x4 maps, seeds 0 and 1, 1,000 steps (grid of 3)."""
    from gan_transfer.benchmark import run_benchmark

    out = tmp_path_factory.mktemp("bench")
    run_benchmark("quick", out=out, methods=("vanilla",), n_maps=2, seeds=2, timesteps=1000, eval_every=500,
                  progress=False, report=False)  # fmt: skip
    return out


def test_the_run_file_suite_is_large_enough() -> None:
    assert len(RUN_CASES) >= 40


@pytest.mark.parametrize("case", list(RUN_CASES))
def test_a_crafted_run_file_is_refused_named_and_never_reused(case: str, bench: Path, tmp_path: Path) -> None:
    from gan_transfer.benchmark.results import read_result, reusable_result

    folder = tmp_path / "bench"
    shutil.copytree(bench, folder)
    victim = folder / "runs" / "vanilla__seed1.npz"
    stored = read_result(victim, MAX_STEPS_4X4)
    RUN_CASES[case][0](victim)
    before = _snapshot(folder)
    with pytest.raises(ValueError, match=r"vanilla__seed1\.npz") as err:
        read_result(victim, MAX_STEPS_4X4)
    assert "Traceback" not in str(err.value)
    ids = [str(m) for m in stored["map_ids"]]
    with pytest.warns(RuntimeWarning, match=r"vanilla__seed1\.npz.*recomputing"):
        assert reusable_result(victim, str(stored["config_hash"]), "settings", ids, MAX_STEPS_4X4) is None
    assert _snapshot(folder) == before  # reading wrote nothing and removed nothing
    assert not Path(MARKER).exists()


#: well-formed files of another row's layout: only the row's own layout tells them apart
OTHER_LAYOUT = {"a model-based row's arrays": _set_array("known", lambda a: np.zeros((2, 3)))}


@pytest.mark.slow
@pytest.mark.parametrize("case", ["extra member junk", "success all NaN", "success all 1.0, above the optimum",
                                  "ratio bomb of zeros", "missing episodes", *OTHER_LAYOUT])
def test_a_rerun_recomputes_the_crafted_run_file(case: str, bench: Path, tmp_path: Path) -> None:
    from gan_transfer.benchmark import run_benchmark
    from gan_transfer.benchmark.results import read_result

    folder = tmp_path / "bench"
    shutil.copytree(bench, folder)
    victim = folder / "runs" / "vanilla__seed1.npz"
    good = read_result(victim, MAX_STEPS_4X4)
    (OTHER_LAYOUT[case] if case in OTHER_LAYOUT else RUN_CASES[case][0])(victim)
    with pytest.warns(RuntimeWarning, match=r"vanilla__seed1\.npz.*recomputing"):
        again = run_benchmark("quick", out=folder, methods=("vanilla",), n_maps=2, seeds=2, timesteps=1000,
                              eval_every=500, progress=False, report=True)  # fmt: skip
    assert again.computed == [("vanilla", 1)] and again.reused == [("vanilla", 0)]
    after = read_result(victim, MAX_STEPS_4X4)
    np.testing.assert_array_equal(after["success"], good["success"])
    assert "nan" not in (folder / "summary.csv").read_text().lower()


def test_run_file_size_cases_keep_peak_memory_low(bench: Path, tmp_path: Path) -> None:
    paths = []
    for _case, (mutate, is_size) in RUN_CASES.items():
        if is_size:
            path = tmp_path / f"{len(paths)}.npz"
            shutil.copy(bench / "runs" / "vanilla__seed1.npz", path)
            mutate(path)
            paths.append(path)
    assert len(paths) >= 5
    peak = _peak_memory(("gan_transfer.benchmark.results:read_result", bench / "runs" / "vanilla__seed0.npz", paths))
    assert peak["delta_mb"] < 200 and peak["peak_mb"] < 4096  # nothing a file declares is allocated


# -------------------------------------------------------------------------------------------- datasets
DATASET_KEYS = ("map_ids", "q_tables", "train_scores", "timesteps", "greedy_value_sparse",
                "greedy_value_inverse_steps", "optimal_value_sparse", "optimal_value_inverse_steps", "train_idx",
                "test_idx", "format_version", "config_json")


def _resign(folder: Path) -> None:
    meta_path = folder / "dataset.json"
    meta = json.loads(meta_path.read_text())
    meta["data_sha256"] = hashlib.sha256((folder / "dataset.npz").read_bytes()).hexdigest()
    meta_path.write_text(json.dumps(meta))


def _edit_meta(edit: Callable[[dict], Any]) -> Callable[[Path], None]:
    def mutate(folder: Path) -> None:
        meta = json.loads((folder / "dataset.json").read_text())
        edit(meta)
        (folder / "dataset.json").write_text(json.dumps(meta))

    return mutate


def _on_data(mutation: Mutation, resign: bool = True) -> Callable[[Path], None]:
    def mutate(folder: Path) -> None:
        mutation(folder / "dataset.npz")
        if resign:
            _resign(folder)

    return mutate


def _dataset_cases() -> dict[str, tuple[Callable[[Path], None], bool]]:
    generic = _generic_npz_cases(DATASET_KEYS, "q_tables")
    # the sparse file is refused by its size before it is hashed, and hashing 3 GiB here would cost seconds
    cases = {f"data: {k}": (_on_data(m, resign="sparse" not in k), size) for k, (m, size) in generic.items()}
    values = {
        "q_tables NaN": _set_array("q_tables", lambda a: np.full_like(a, np.nan)),
        "q_tables infinite": _set_array("q_tables", lambda a: np.full_like(a, -np.inf)),
        "greedy value above the optimum": _set_array("greedy_value_sparse", lambda a: a + 0.5),
        "optimal value above 1": _set_array("optimal_value_inverse_steps", lambda a: a + 2.0),
        "negative greedy value": _set_array("greedy_value_inverse_steps", lambda a: a - 1.0),
        "train scores of value iteration": _set_array("train_scores", lambda a: np.zeros_like(a)),
        "negative timesteps": _set_array("timesteps", lambda a: a - 1),
        "a map id with a bad tile": _set_array("map_ids", lambda a: np.array(["SFFFXFFFG"] * len(a))),
        "train and test share rows": _set_array("train_idx", lambda a: np.arange(len(a), dtype=np.int64)),
        "q_tables of another size": _set_array("q_tables", lambda a: np.zeros((len(a), 16, 4))),
    }
    cases.update({f"value: {k}": (_on_data(m), False) for k, m in values.items()})
    cases.update({
        "sha256 of another file": (_on_data(_set_array("q_tables", lambda a: a + 0.0001), resign=False), False),
        "meta: data_sha256 missing": (_edit_meta(lambda m: m.pop("data_sha256")), False),
        "meta: data_sha256 a number": (_edit_meta(lambda m: m.update(data_sha256=7)), False),
        "meta: n_maps wrong": (_edit_meta(lambda m: m.update(n_maps=52)), False),
        "meta: not JSON": (lambda f: (f / "dataset.json").write_text("{not json"), False),
        "meta: a list": (lambda f: (f / "dataset.json").write_text("[1, 2]"), False),
        "meta: deep nesting": (lambda f: (f / "dataset.json").write_text("[" * 100_000 + "]" * 100_000), False),
        "meta: NaN": (lambda f: (f / "dataset.json").write_text('{"n_maps": NaN}'), False),
        "meta: sparse 1 GiB": (lambda f: _sparse_file(1 << 30)(f / "dataset.json"), True),
        "meta: not UTF-8": (lambda f: (f / "dataset.json").write_bytes(b'{"a": "\xff\xfe"}'), False),
        "data file missing": (lambda f: (f / "dataset.npz").unlink(), False),
    })
    return cases


DATASET_CASES = _dataset_cases()


@pytest.fixture(scope="module")
def dataset_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """All 51 valid 3x3 maps solved by value iteration: a real dataset in well under a second."""
    from gan_transfer.dataset import build_dataset

    out = tmp_path_factory.mktemp("dataset")
    build_dataset(out, size=3, solver="value-iteration", workers=1, progress=False)
    return out


def test_the_dataset_suite_is_large_enough() -> None:
    assert len(DATASET_CASES) >= 40


@pytest.mark.parametrize("case", list(DATASET_CASES))
def test_a_crafted_dataset_is_refused_naming_the_file(case: str, dataset_dir: Path, tmp_path: Path) -> None:
    from gan_transfer.dataset import load_dataset

    folder = tmp_path / "ds"
    shutil.copytree(dataset_dir, folder)
    DATASET_CASES[case][0](folder)
    before = _snapshot(folder)
    expected = FileNotFoundError if case == "data file missing" else ValueError
    with pytest.raises(expected, match=r"dataset\.(npz|json)"):
        load_dataset(folder)
    assert _snapshot(folder) == before and not Path(MARKER).exists()


def test_dataset_size_cases_keep_peak_memory_low(dataset_dir: Path, tmp_path: Path) -> None:
    paths = []
    for _case, (mutate, is_size) in DATASET_CASES.items():
        if is_size:
            folder = tmp_path / f"ds{len(paths)}"
            shutil.copytree(dataset_dir, folder)
            mutate(folder)
            paths.append(folder)
    assert len(paths) >= 5
    peak = _peak_memory(("gan_transfer.dataset:load_dataset", dataset_dir, paths))
    assert peak["delta_mb"] < 200 and peak["peak_mb"] < 4096  # nothing a file declares is allocated


CHUNK_CASES: dict[str, Mutation] = {
    "q_tables NaN": _set_array("q_tables", lambda a: np.full_like(a, np.nan)),
    "an edited table (its greedy values no longer match)": _set_array("q_tables", lambda a: -a),
    "an edited greedy value": _set_array("greedy_value_sparse", lambda a: a * 0.5),
    "an edited optimal value": _set_array("optimal_value_sparse", lambda a: np.minimum(a + 0.01, 1.0)),
    "other map ids": _set_array("map_ids", lambda a: a[::-1].copy()),
    "extra member": _add_member("junk.npy", _npy(np.zeros(3))),
    "missing member": _drop("timesteps"),
    "wrong dtype": _set_array("timesteps", lambda a: a.astype(np.float64)),
    "truncated": _truncate(0.5),
    "header bomb": _add_member("q_tables.npy", _npy_header((10**9, 9, 4), "<f8") + bytes(64)),
}


@pytest.mark.parametrize("case", list(CHUNK_CASES))
def test_a_crafted_chunk_is_named_and_computed_again_before_the_merge(case: str, tmp_path: Path,
                                                                       monkeypatch: pytest.MonkeyPatch) -> None:
    import gan_transfer.dataset.build as build
    from gan_transfer.dataset import build_dataset

    kwargs = dict(size=3, solver="value-iteration", workers=1, progress=False, chunk_size=10)
    clean = build_dataset(tmp_path / "clean", **kwargs)
    folder = tmp_path / "ds"
    real_write = build.write_npz

    def interrupted_before_the_data(path: Path, arrays: dict) -> None:
        if Path(path).name == "dataset.npz":
            raise KeyboardInterrupt  # every chunk is on disk, the dataset is not
        real_write(path, arrays)

    monkeypatch.setattr(build, "write_npz", interrupted_before_the_data)
    with pytest.raises(KeyboardInterrupt):
        build_dataset(folder, **kwargs)
    monkeypatch.undo()
    victim = next(folder.glob(".work-*")) / "chunk_000002.npz"
    CHUNK_CASES[case](victim)
    with pytest.warns(RuntimeWarning, match=r"chunk_000002\.npz.*computing it again"):
        rebuilt = build_dataset(folder, **kwargs)
    assert rebuilt.meta["execution"]["chunks_resumed"] == 5  # the other five were checked and merged
    digest = lambda f: hashlib.sha256((f / "dataset.npz").read_bytes()).hexdigest()  # noqa: E731
    assert digest(folder) == digest(tmp_path / "clean") and rebuilt.map_ids == clean.map_ids


# ---------------------------------------------------------------------------------------------- priors
def _small_prior(kind: str) -> Any:
    if kind == "policy_gan":
        from gan_transfer.prior import PolicyGAN

        prior = PolicyGAN(size=3, generator_hidden=(8, 6), discriminator_hidden=(8,), z_dim=4)
    elif kind == "conditional_gan":
        from gan_transfer.prior.conditional_gan import ConditionalPolicyGAN

        prior = ConditionalPolicyGAN(size=3, generator_hidden=(8,), discriminator_hidden=(6, 4), z_dim=4)
    elif kind == "mixture":
        from gan_transfer.prior.mixture import MixturePrior

        prior = MixturePrior(size=3, n_components=2)
    else:
        from gan_transfer.prior.grid_conditional import GridConditionalGAN

        prior = GridConditionalGAN(size=3, belief_hidden=(4,), discriminator_hidden=(4,), noise_channels=1)
        prior.map_ids = {"train": {3: ["SFFFHFFFG", "SFFFFFFFG"]}, "val": {}, "test": {}}
        return prior
    prior.train_map_ids = ["SFFFHFFFG", "SFFFFFFFG"]
    return prior


LOADERS = {
    "policy_gan": "gan_transfer.prior.policy_gan:load_prior",
    "conditional_gan": "gan_transfer.prior.conditional_gan:load_conditional_prior",
    "mixture": "gan_transfer.prior.mixture:load_mixture_prior",
    "grid_conditional": "gan_transfer.prior.grid_conditional:load_grid_prior",
}
ID_TENSOR = {"policy_gan": "train_map_ids", "conditional_gan": "train_map_ids", "mixture": "train_map_ids",
             "grid_conditional": "train_map_ids_3"}
FLOAT_TENSOR = {"policy_gan": "mean_table", "conditional_gan": "generator.0.weight", "mixture": "means",
                "grid_conditional": "planner.kernel_logits"}

NUMBER = ["0.2", None, [1], True, {}]
INT = ["3", None, 3.5, True, -1, 10**12]
WIDTHS = [[], [0], ["8"], 8, [10**9, 10**9], None, list(range(1, 40))]
TEXT = [None, ["x"], "x" * 5000, 7]
DICT = ["x", [1], 5]
BOOL = [None, "true", 1]
COMMON = {"format": ["x", None, 1], "format_version": [2, "1", None, True], "tensors_sha256": ["0" * 64, None, 5],
          "package_version": TEXT, "untrained": BOOL, "dataset": DICT, "training": DICT, "q_scale.mapping": TEXT}
FIELDS: dict[str, dict[str, list[Any]]] = {
    "policy_gan": {"size": INT + [65], "n_states": [10, "9", True], "n_actions": [5, "4"],
                   "architecture.generator_hidden": WIDTHS, "architecture.discriminator_hidden": WIDTHS,
                   "architecture.z_dim": INT + [0], "architecture.bn_momentum": NUMBER + [0, 1.5],
                   "architecture.leaky_slope": NUMBER, "q_scale.low": NUMBER + [2.0], "q_scale.high": NUMBER,
                   "architecture.bn_momentum_convention": TEXT},
    "conditional_gan": {"size": INT + [65], "n_states": [10, "9"], "architecture.generator_hidden": WIDTHS,
                        "architecture.discriminator_hidden": WIDTHS, "architecture.z_dim": INT + [0],
                        "architecture.leaky_slope": NUMBER, "q_scale.low": NUMBER, "q_scale.high": NUMBER + [-5.0],
                        "l1_weight": NUMBER + [-1.0], "conditional": [False, "true", None],
                        "knowledge_codes": [["a"], "frozen", None], "architecture.generator_input": TEXT},
    "mixture": {"size": INT + [65], "n_states": [10, "9"], "architecture.n_components": INT + [0, 10**8],
                "architecture.covariance_type": ["diag", None, 1, ["full"]], "architecture.reg_covar": NUMBER + [0, -1],
                "calibration.offset": NUMBER, "calibration.temperature": NUMBER + [0, -1.0], "q_scale.low": [0, "0"],
                "q_scale.high": [1.0], "architecture.precision_cholesky": TEXT},
    "grid_conditional": {"architecture.belief_hidden": WIDTHS, "architecture.discriminator_hidden": WIDTHS,
                         "architecture.noise_channels": INT + [0, 2000], "architecture.leaky_slope": NUMBER,
                         "gamma": NUMBER + [1.0, 0.0, 1.5], "l1_weight": NUMBER + [-1.0],
                         "q_scale.low": ["0", None, -1.0, [0]], "q_scale.high": ["1", 2.0],
                         "conditional": [False, None], "any_size": [False, "yes"], "n_actions": [5, "4"],
                         "knowledge_codes": [["a"], None], "map_id_counts": DICT + [None, {"train": {}}],
                         "map_id_counts.train": DICT + [{"3": -1}, {"3": "2"}, {"x": 2}, {"99": 1}],
                         "architecture.generator": TEXT},
}


_BASE_REQUIRED = ("format", "format_version", "tensors_sha256")
REQUIRED = {
    "policy_gan": (*_BASE_REQUIRED, "size", "architecture.generator_hidden", "architecture.discriminator_hidden",
                   "architecture.z_dim", "architecture.bn_momentum", "architecture.leaky_slope", "q_scale.low",
                   "q_scale.high"),
    "conditional_gan": (*_BASE_REQUIRED, "size", "architecture.generator_hidden", "architecture.discriminator_hidden",
                        "architecture.z_dim", "architecture.leaky_slope", "q_scale.low", "q_scale.high"),
    "mixture": (*_BASE_REQUIRED, "size", "architecture.n_components", "architecture.reg_covar", "calibration.offset",
                "calibration.temperature"),
    "grid_conditional": (*_BASE_REQUIRED, "architecture.belief_hidden", "architecture.discriminator_hidden",
                         "architecture.noise_channels", "architecture.leaky_slope", "gamma", "l1_weight",
                         "map_id_counts", "q_scale.low"),
}


def _set_field(path: str, value: Any) -> Callable[[dict], None]:
    keys = path.split(".")

    def edit(meta: dict) -> None:
        for key in keys[:-1]:
            meta = meta[key]
        meta[keys[-1]] = value

    return edit


def _delete_field(path: str) -> Callable[[dict], None]:
    keys = path.split(".")

    def edit(meta: dict) -> None:
        for key in keys[:-1]:
            meta = meta[key]
        del meta[keys[-1]]

    return edit


def _meta_case(edit: Callable[[dict], None]) -> Callable[[Path], None]:
    def mutate(stem: Path) -> None:
        path = stem.with_name(stem.name + ".json")
        meta = json.loads(path.read_text())
        edit(meta)
        path.write_text(json.dumps(meta))

    return mutate


def _tensor_case(edit: Callable[[dict], None]) -> Callable[[Path], None]:
    """Edit the tensors and record the new file's sha256, so that the checks behind the hash are reached."""

    def mutate(stem: Path) -> None:
        from safetensors.torch import load, save

        tensor_path = stem.with_name(stem.name + ".safetensors")
        tensors = load(tensor_path.read_bytes())
        edit(tensors)
        blob = save(tensors)
        tensor_path.write_bytes(blob)
        _meta_case(lambda m: m.update(tensors_sha256=hashlib.sha256(blob).hexdigest()))(stem)

    return mutate


def _raw_tensors(make: Callable[[bytes], bytes], resign: bool = True) -> Callable[[Path], None]:
    def mutate(stem: Path) -> None:
        tensor_path = stem.with_name(stem.name + ".safetensors")
        blob = make(tensor_path.read_bytes())
        tensor_path.write_bytes(blob)
        if resign:
            _meta_case(lambda m: m.update(tensors_sha256=hashlib.sha256(blob).hexdigest()))(stem)

    return mutate


def _header_bomb(blob: bytes) -> bytes:
    (n,) = struct.unpack("<Q", blob[:8])
    header = json.loads(blob[8 : 8 + n])
    name = next(k for k in header if k != "__metadata__")
    header[name]["shape"] = [10**6, 10**6]
    header[name]["data_offsets"] = [0, 4 * 10**12]
    text = json.dumps(header).encode()
    return struct.pack("<Q", len(text)) + text + blob[8 + n :]


def _prior_cases(kind: str) -> dict[str, tuple[Callable[[Path], None], bool]]:
    import torch

    ids, weights = ID_TENSOR[kind], FLOAT_TENSOR[kind]
    cases: dict[str, tuple[Callable[[Path], None], bool]] = {}
    for field, values in {**COMMON, **FIELDS[kind]}.items():
        for value in values:
            cases[f"{field} = {str(value)[:30]}"] = (_meta_case(_set_field(field, value)), False)
    for field in REQUIRED[kind]:
        cases[f"{field} missing"] = (_meta_case(_delete_field(field)), False)
    cases.update({
        "metadata not JSON": (lambda s: s.with_name(s.name + ".json").write_text("{"), False),
        "metadata a list": (lambda s: s.with_name(s.name + ".json").write_text("[]"), False),
        "metadata nested 100,000 deep": (lambda s: s.with_name(s.name + ".json").write_text("[" * 10**5 + "]" * 10**5),
                                         False),
        "metadata sparse 1 GiB": (lambda s: _sparse_file(1 << 30)(s.with_name(s.name + ".json")), True),
        "tensors sparse 3 GiB": (lambda s: _sparse_file(3 << 30)(s.with_name(s.name + ".safetensors")), True),
        "tensors truncated": (_raw_tensors(lambda b: b[: len(b) // 2], resign=False), False),
        "tensors edited (sha256 differs)": (_raw_tensors(lambda b: b[:-1] + bytes([b[-1] ^ 1]), resign=False), False),
        "tensors a pickle": (_raw_tensors(lambda b: pickle.dumps(_CreatesFile(MARKER))), False),
        "header length 2^60": (_raw_tensors(lambda b: struct.pack("<Q", 1 << 60) + b[8:]), True),
        "header declares 4 TB": (_raw_tensors(_header_bomb), True),
        "extra tensor": (_tensor_case(lambda t: t.update(junk=torch.zeros(3))), False),
        "missing tensor": (_tensor_case(lambda t: t.pop(weights)), False),
        "float64 for float32": (_tensor_case(lambda t: t.update({weights: t[weights].double()
                                                                  if t[weights].dtype == torch.float32
                                                                  else t[weights].float()})), False),
        "NaN weights": (_tensor_case(lambda t: t[weights].fill_(float("nan"))), False),
        "non-ASCII map ids": (_tensor_case(lambda t: t[ids].fill_(0xE9)), False),
        "map ids with a bad tile": (_tensor_case(lambda t: t[ids].fill_(ord("X"))), False),
        "map ids of another length": (
            _tensor_case(lambda t: t.update({ids: torch.full((2, 4), 70, dtype=torch.uint8)})), False),
        "tensor file missing": (lambda s: s.with_name(s.name + ".safetensors").unlink(), False),
    })
    return cases


PRIOR_KINDS = ("policy_gan", "conditional_gan", "mixture", "grid_conditional")
PRIOR_CASES = {kind: _prior_cases(kind) for kind in PRIOR_KINDS}


def _load(kind: str, stem: Path) -> Any:
    import importlib

    module, name = LOADERS[kind].split(":")
    loader = getattr(importlib.import_module(module), name)
    return loader(stem)


@pytest.fixture(scope="module")
def prior_stems(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    folder = tmp_path_factory.mktemp("priors")
    stems = {}
    for kind in PRIOR_KINDS:
        stems[kind] = folder / kind / "prior"
        _small_prior(kind).save(stems[kind])
        _load(kind, stems[kind])  # the valid file loads
    return stems


@pytest.mark.parametrize("kind", PRIOR_KINDS)
def test_each_prior_suite_is_large_enough(kind: str) -> None:
    assert len(PRIOR_CASES[kind]) >= 40


@pytest.mark.parametrize(("kind", "case"), [(k, c) for k in PRIOR_KINDS for c in PRIOR_CASES[k]])
def test_a_crafted_prior_is_refused_naming_the_file(kind: str, case: str, prior_stems: dict[str, Path],
                                                    tmp_path: Path) -> None:  # fmt: skip
    folder = tmp_path / kind
    shutil.copytree(prior_stems[kind].parent, folder)
    stem = folder / "prior"
    PRIOR_CASES[kind][case][0](stem)
    before = _snapshot(folder)
    expected = FileNotFoundError if case == "tensor file missing" else ValueError
    with pytest.raises(expected, match=r"prior\.(json|safetensors)"):
        _load(kind, stem)
    assert _snapshot(folder) == before and not Path(MARKER).exists()


@pytest.mark.slow
def test_prior_size_cases_keep_peak_memory_low(prior_stems: dict[str, Path], tmp_path: Path) -> None:
    groups = []
    for kind in PRIOR_KINDS:
        paths = []
        for _case, (mutate, is_size) in PRIOR_CASES[kind].items():
            if is_size:
                folder = tmp_path / f"{kind}{len(paths)}"
                shutil.copytree(prior_stems[kind].parent, folder)
                mutate(folder / "prior")
                paths.append(folder / "prior")
        assert len(paths) >= 4
        groups.append((LOADERS[kind], prior_stems[kind], paths))
    peak = _peak_memory(*groups)
    assert peak["delta_mb"] < 200 and peak["peak_mb"] < 4096  # nothing a file declares is allocated
