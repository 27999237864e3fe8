"""The families benchmark's run files and ``config.json``, read as untrusted input and checked as strictly as
FrozenLake's (:mod:`gan_transfer.benchmark.results`).

A run file ``<folder>/runs/<row>__seed<k>.npz`` holds ``config_hash``, ``layout_ids``, ``grid``, ``success`` and
``returns`` ``[M, T]``, ``episodes`` ``[M]`` and ``seconds``. :func:`read_row_result` reads it with
:class:`~gan_transfer.dataset.safe_npz.NpzReader` (bounded, no pickles), checks every member's dtype and shape
from its header before its data is read, then its values: the layout ids and the grid those of the run
(:class:`RowExpect`), success probabilities in ``[0, optimum]`` of their layout, returns between the least a
policy can collect and the optimum, finite, counts and seconds non-negative. A file that fails is named; a run
recomputes it (:func:`reusable_row_result`), a report refuses it.

:func:`check_family_config` checks a family folder's ``config.json`` before any work: a damaged one, or one of
another family, size, budget, grid or layouts, is refused naming the file (its earlier rows are never dropped).
"""

from __future__ import annotations

import os
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from gan_transfer.outputs import atomic_write
from gan_transfer.provenance import write_provenance

#: most bytes a run file may declare (the published ones are a few kB)
MAX_RESULT_BYTES = 64 * 2**20
#: most layouts and grid points a run file may declare
MAX_RESULT_LAYOUTS = 100_000
MAX_GRID_POINTS = 100_000
#: how far above its layout's optimum (or below its least return) a value may lie: rounding only
TOLERANCE = 1e-9
#: the arrays of a run file, each with its dtype kinds (numpy's ``dtype.kind``)
_KINDS: Mapping[str, str] = {"config_hash": "U", "layout_ids": "U", "grid": "iu", "success": "f", "returns": "f",
                             "episodes": "iu", "seconds": "f"}
_MAX_TEXT = 256  # characters of the configuration hash
_MAX_ID = 4096  # characters of a layout id (a 64 x 64 layout's cells and separators)
#: the most bytes of a ``config.json`` read
MAX_CONFIG_BYTES = 16 << 20


@dataclass(frozen=True)
class RowExpect:
    """What a run's files must hold: its layouts, grid and each layout's bounds.

    :param layout_ids: the layouts, in order.
    :param grid: ``[T]`` the evaluation grid.
    :param success_max: ``[M]`` each layout's optimal success probability (``None``: 1).
    :param return_max: ``[M]`` each layout's optimal return (``None``: not bounded above).
    :param return_min: ``[M]`` the least return a policy can collect on each layout (``None``: 0).
    """

    layout_ids: tuple[str, ...]
    grid: np.ndarray
    success_max: np.ndarray | None = None
    return_max: np.ndarray | None = None
    return_min: np.ndarray | None = None


def row_expect(family: Any, layouts: Sequence[Sequence[str]], ids: Sequence[str], grid: np.ndarray) -> RowExpect:
    """The bounds of a run's files, from the family's exact model of its layouts.

    :param family: the :class:`~gan_transfer.families.base.TaskFamily`.
    :param layouts: the run's layouts.
    :param ids: their ids.
    :param grid: the evaluation grid.
    """
    from gan_transfer.families import exact

    model = family.exact_model(list(layouts))
    # the least return: the most negative reward at every step of the limit (0 for a family of non-negative rewards)
    worst = np.minimum(model.rewards.reshape(model.n_layouts, -1).min(axis=1), 0.0)
    low = worst * float(np.abs(model.step_scale).sum())
    return RowExpect(tuple(ids), np.asarray(grid, dtype=np.int64), exact.optimal_value(model, "success"),
                     exact.optimal_value(model, "return"), low)


def result_path(folder: str | os.PathLike, row: str, seed: int) -> Path:
    """Where ``(row, seed)``'s result lives in a family's folder."""
    return Path(folder) / "runs" / f"{row}__seed{int(seed)}.npz"


def write_row_result(path: Path, chash: str, ids: Sequence[str], grid: np.ndarray, arrays: Mapping[str, Any]) -> None:
    """One result file, atomically (a kill leaves no partial file)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write(path, lambda fh: np.savez_compressed(
        fh, config_hash=np.array(chash), layout_ids=np.array(list(ids)), grid=np.asarray(grid, dtype=np.int64),
        success=np.asarray(arrays["success"], dtype=np.float64), returns=np.asarray(arrays["returns"], np.float64),
        episodes=np.asarray(arrays["episodes"], dtype=np.int64), seconds=np.asarray(arrays["seconds"], np.float64)))
    write_provenance(path)  # what made it: versions, CPU, kernels (gan_transfer.provenance)


def _check_headers(npz: Any, source: str) -> None:
    """Every member present, of its dtype and of the shape the layout count and grid length imply."""
    if npz.names != set(_KINDS):
        missing, extra = sorted(set(_KINDS) - npz.names), sorted(npz.names - set(_KINDS))
        raise ValueError(f"{source} is damaged: it lacks {missing or 'no'} and holds unexpected {extra[:5] or 'no'} "
                         "arrays")
    ids, grid = npz.header("layout_ids"), npz.header("grid")
    if len(ids.shape) != 1 or not 1 <= ids.shape[0] <= MAX_RESULT_LAYOUTS:
        raise ValueError(f"{source} is damaged: layout_ids has shape {list(ids.shape)}; expected 1 to "
                         f"{MAX_RESULT_LAYOUTS:,} ids")
    if len(grid.shape) != 1 or not 1 <= grid.shape[0] <= MAX_GRID_POINTS:
        raise ValueError(f"{source} is damaged: grid has shape {list(grid.shape)}; expected 1 to "
                         f"{MAX_GRID_POINTS:,} timesteps")
    m, t = ids.shape[0], grid.shape[0]
    shapes = {"config_hash": (), "layout_ids": (m,), "grid": (t,), "success": (m, t), "returns": (m, t),
              "episodes": (m,), "seconds": ()}
    for name, kinds in _KINDS.items():
        head = npz.header(name)
        if head.dtype.kind not in kinds or head.shape != shapes[name]:
            raise ValueError(f"{source} is damaged: array {name!r} is {head.dtype.str} {list(head.shape)}; expected "
                             f"{'text' if kinds == 'U' else 'float' if kinds == 'f' else 'integer'} "
                             f"{list(shapes[name])}")
    for name, most in (("config_hash", _MAX_TEXT), ("layout_ids", _MAX_ID)):
        if npz.header(name).dtype.itemsize > 4 * most:
            raise ValueError(f"{source} is damaged: {name} holds strings over {most} characters")


def _check_values(out: Mapping[str, np.ndarray], source: str, expect: RowExpect | None) -> None:
    """Values a run can produce, and the layouts and grid of the run when ``expect`` is given."""
    grid = out["grid"]
    if grid[0] < 0 or np.any(np.diff(grid) <= 0):
        raise ValueError(f"{source} is damaged: grid is not ascending non-negative timesteps")
    ids = [str(x) for x in out["layout_ids"].tolist()]
    m = len(ids)
    if expect is not None:
        if ids != list(expect.layout_ids):
            raise ValueError(f"{source} holds other layouts than this run's ({m} ids, expected "
                             f"{len(expect.layout_ids)}; replaced or reordered)")
        if len(grid) != len(expect.grid) or np.any(grid != expect.grid):
            raise ValueError(f"{source} holds another evaluation grid than this run's")
    for name in ("success", "returns", "seconds"):
        if not np.all(np.isfinite(out[name])):
            raise ValueError(f"{source} is damaged: {name} holds NaN or infinite values")
    success, returns = out["success"], out["returns"]
    top = expect.success_max if expect is not None and expect.success_max is not None else np.ones(m)
    if success.min() < 0 or np.any(success > top[:, None] + TOLERANCE):
        raise ValueError(f"{source} is damaged: success holds values outside [0, the layout's optimum]")
    low = expect.return_min if expect is not None and expect.return_min is not None else np.zeros(m)
    high = expect.return_max if expect is not None and expect.return_max is not None else np.full(m, np.inf)
    if np.any(returns < low[:, None] - TOLERANCE) or np.any(returns > high[:, None] + TOLERANCE):
        raise ValueError(f"{source} is damaged: returns holds values outside [the least return, the layout's "
                         "optimum]")
    if np.any(out["episodes"] < 0) or float(out["seconds"]) < 0:
        raise ValueError(f"{source} is damaged: episodes or seconds are negative")


def read_row_result(path: str | os.PathLike, chash: str | None = None,
                    expect: RowExpect | None = None) -> dict[str, np.ndarray] | None:
    """A result file, checked (no pickles, bounded, dtypes, shapes and values); ``None`` when missing.

    :param path: the file.
    :param chash: the configuration hash it must carry (``None``: not compared).
    :param expect: the run's layouts, grid and bounds (:func:`row_expect`; ``None``: only what any run can hold).
    :return: ``{name: array}``.
    :raises ValueError: naming the file: damaged (a member missing or extra, of another dtype or shape, values out
        of range, other layouts or grid), or of another configuration (never silently mixed).
    """
    from gan_transfer.dataset.safe_npz import NpzReader

    path = Path(path)
    if not path.exists():
        return None
    source = f"result file {str(path)!r}"
    try:
        with NpzReader(path, max_bytes=MAX_RESULT_BYTES) as npz:
            _check_headers(npz, source)
            out = {name: npz.read(name) for name in _KINDS}
    except ValueError as err:
        text = str(err)
        raise ValueError(text if text.startswith(source) else f"{source} is damaged: {text}") from None
    if chash is not None and str(out["config_hash"]) != chash:
        raise ValueError(f"{source} was made with another configuration (hash {str(out['config_hash'])[:32]}, "
                         f"expected {chash}); use another folder or remove it")
    _check_values(out, source, expect)
    return out


def reusable_row_result(path: str | os.PathLike, chash: str,
                        expect: RowExpect | None = None) -> dict[str, np.ndarray] | None:
    """A finished result to reuse, or ``None`` when it must be computed (missing, or damaged: named in a warning).

    :param path: the file.
    :param chash: the configuration hash it must carry.
    :param expect: the run's layouts, grid and bounds.
    :raises ValueError: the file holds a result of another configuration (never silently replaced).
    """
    try:
        return read_row_result(path, chash, expect)
    except ValueError as err:
        if "another configuration" in str(err):
            raise
        warnings.warn(f"{err}; recomputing it", RuntimeWarning, stacklevel=2)
        return None


def _config_problem(config: Any) -> str | None:
    """What is wrong with a parsed ``config.json`` (``None``: nothing)."""
    if not isinstance(config, dict):
        return "it is not a JSON object"
    checks = (("family", dict), ("size", int), ("timesteps", int), ("layout_ids", list), ("grid", list),
              ("rows", dict))
    for key, kind in checks:
        value = config.get(key)
        if not isinstance(value, kind) or isinstance(value, bool):
            return f"{key!r} is missing or not a {kind.__name__}"
    if not all(isinstance(x, str) for x in config["layout_ids"]):
        return "'layout_ids' holds a non-string"
    if not all(isinstance(x, int) and not isinstance(x, bool) for x in config["grid"]):
        return "'grid' holds a non-integer"
    for name, row in config["rows"].items():
        if not isinstance(row, dict) or not isinstance(row.get("config_hash"), str) \
                or not isinstance(row.get("label"), str):
            return f"row {name[:40]!r} lacks its label or config_hash"
        seeds = row.get("seeds")
        if not isinstance(seeds, int) or isinstance(seeds, bool) or seeds < 1:
            return f"row {name[:40]!r} has seeds {seeds!r}; expected a positive integer"
    return None


def check_family_config(path: str | os.PathLike, config: Mapping[str, Any]) -> dict[str, Any]:
    """A family folder's earlier ``config.json``, checked before any work: its rows, to keep beside this call's.

    :param path: the file (missing: no earlier rows).
    :param config: this call's ``family``, ``size``, ``timesteps``, ``layout_ids`` and ``grid``.
    :return: the earlier rows (``{}`` when the file is missing).
    :raises ValueError: naming the file: damaged, or written for another family, size, budget, grid or layouts.
    """
    from gan_transfer.jsonio import read_json

    path = Path(path)
    if not path.exists():
        return {}
    fix = "delete it (the run files keep their results) or choose another --out"
    try:
        old = read_json(path, "families config", max_bytes=MAX_CONFIG_BYTES, expect=None)
    except (ValueError, FileNotFoundError) as err:
        raise ValueError(f"{err}; {fix}") from None
    problem = _config_problem(old)
    if problem is not None:
        raise ValueError(f"families config {str(path)!r} is damaged: {problem}; {fix}")
    differ = [k for k in ("family", "size", "timesteps", "layout_ids", "grid") if old[k] != config[k]]
    if differ:
        import json

        named = (f" (written for task family identity {json.dumps(old['family'], sort_keys=True)}; this run's is "
                 f"{json.dumps(config['family'], sort_keys=True)})" if "family" in differ else "")
        raise ValueError(f"families config {str(path)!r} is of another run (its {', '.join(differ)} differ){named}; "
                         "use another --out, or delete the folder to start again")
    return dict(old["rows"])


def rehash_row_result(path: str | os.PathLike, old: Sequence[str], new: str) -> bool:
    """Give a result file made under a family's legacy identity its configuration hash today (the migration).

    Every array but ``config_hash`` is written back as read (checked first, :func:`read_row_result`); the file is
    replaced atomically and its provenance record is kept (what made the result has not changed).

    :param path: the file.
    :param old: the hashes it may carry (the row's legacy ones).
    :param new: the row's hash today.
    :return: whether the file was rewritten (``False``: it already carries ``new``).
    :raises ValueError: a missing or damaged file, or one carrying another hash than ``old`` or ``new``.
    """
    path = Path(path)
    out = read_row_result(path)
    if out is None:
        raise ValueError(f"result file {str(path)!r} does not exist")
    stored = str(out["config_hash"])
    if stored == new:
        return False
    if stored not in old:
        raise ValueError(f"result file {str(path)!r} carries configuration hash {stored}, neither its row's hash "
                         f"today ({new}) nor a legacy one ({', '.join(old) or 'none'}): it is of another "
                         "configuration")
    arrays = {**out, "config_hash": np.array(new)}
    atomic_write(path, lambda fh: np.savez_compressed(fh, **{name: arrays[name] for name in _KINDS}))
    return True
