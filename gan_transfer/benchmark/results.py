"""The benchmark's raw per-run files: one compressed ``.npz`` per (method, seed), atomic, read without pickles.

``<out>/runs/<method>__seed<k>.npz`` holds the row's configuration hash, the content hash of the prior
it used (``""`` for none), the map ids, the evaluation grid, and per map the exact success and
shaped-return curves and the online reward, plus what the row measures besides (episodes, search
figures, knowledge, re-queries, ...).

A run file is read as untrusted input (:class:`~gan_transfer.dataset.safe_npz.NpzReader`): the zip
directory is bounded first (:data:`MAX_RESULT_BYTES` declared, and the compression ratio), every
member must be one of a known layout (:data:`LAYOUTS`) with the dtype and shape its map count and
grid imply, checked from its header before its data is read, and every value must be one the
benchmark can produce: finite where it must be, a success probability in ``[0, optimum + 1e-9]``
of its map, counts non-negative. A file that fails is named; on a rerun it is recomputed, never
reused.
"""

from __future__ import annotations

import functools
import warnings
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from gan_transfer.dataset.safe_npz import NpzReader
from gan_transfer.outputs import atomic_write
from gan_transfer.provenance import write_provenance

#: the layout version, hashed into every configuration (a new layout never mixes with an old one)
RESULT_FORMAT = 2
#: arrays every result file holds, whatever the method
RESULT_KEYS = ("config_hash", "prior_id", "map_ids", "grid", "success", "shaped", "online")
_CURVES = ("success", "shaped", "online")
_LEARNING = frozenset((*RESULT_KEYS, "seconds", "episodes", "search_steps", "nonfinite", "prior_step_max"))
_SEARCH = frozenset((*RESULT_KEYS, "seconds", "chosen", "search_success", "search_shaped", "search_steps",
                     "search_exact_success"))
#: the member sets a result file may hold: a learning row (plus the knowledge of a model-based row, plus the
#: re-queries of a proposal row) or a global-search row
LAYOUTS = {
    "learning": _LEARNING,
    "model_based": _LEARNING | {"known"},
    "proposal": _LEARNING | {"known", "requeries"},
    "search": _SEARCH,
}
#: most bytes a result file may declare (the published ones are under 200 kB)
MAX_RESULT_BYTES = 256 << 20
#: most maps and evaluation points a result file may declare
MAX_RESULT_MAPS = 100_000
MAX_GRID_POINTS = 100_000
#: most search sample sizes a search row may declare
MAX_SEARCH_SIZES = 1_000
#: how far above its map's optimum a success probability (or shaped return) may lie: rounding only
OPTIMUM_TOLERANCE = 1e-9
_MAX_TEXT = 256  # characters of the hash and id strings
_MAX_SIDE = 64


def row_layout(spec: Any) -> str:
    """The :data:`LAYOUTS` key of the files a row writes: from its kind and whether it re-queries a proposal.

    :param spec: a :class:`~gan_transfer.benchmark.specs.MethodSpec` (its ``kind`` and ``proposal``).
    """
    if spec.kind == "search":
        return "search"
    if spec.proposal:
        return "proposal"
    return "model_based" if spec.kind == "model_based" else "learning"


def result_path(out: str | Path, method: str, seed: int) -> Path:
    """Where the result of ``(method, seed)`` lives in a results folder."""
    return Path(out) / "runs" / f"{method}__seed{int(seed)}.npz"


def write_result(path: Path, config_hash: str, prior_id: str, map_ids: Sequence[str], grid: np.ndarray,
                 arrays: dict[str, np.ndarray]) -> None:
    """Write one result file atomically (a kill leaves no partial file), compressed.

    :param path: the file.
    :param config_hash: the row's configuration hash.
    :param prior_id: the content hash of the row's prior (``""``: none).
    :param map_ids: the maps, in the order of the arrays' first axis.
    :param grid: ``[T]`` the evaluation grid.
    :param arrays: ``success``, ``shaped``, ``online`` ``[M, T]`` and the row's other arrays.
    """
    atomic_write(path, lambda fh: np.savez_compressed(fh, config_hash=np.array(config_hash),
                                                      prior_id=np.array(prior_id), map_ids=np.array(list(map_ids)),
                                                      grid=np.asarray(grid), **arrays))
    write_provenance(path)  # what made it: versions, CPU, kernels (gan_transfer.provenance)


def _expected_shapes(npz: NpzReader, source: str, names: frozenset[str]) -> dict[str, tuple[str, tuple[int, ...]]]:
    """Each member's dtype kind(s) and shape, from the map count and grid its headers declare."""
    ids, grid = npz.header("map_ids"), npz.header("grid")
    if ids.dtype.kind != "U" or len(ids.shape) != 1 or not 1 <= ids.shape[0] <= MAX_RESULT_MAPS:
        raise ValueError(f"{source}: map_ids is {ids.dtype.str} {list(ids.shape)}; expected 1 to "
                         f"{MAX_RESULT_MAPS:,} map ids")
    if not 4 <= ids.dtype.itemsize // 4 <= _MAX_SIDE**2:
        raise ValueError(f"{source}: map_ids are strings of {ids.dtype.itemsize // 4} characters; not map ids")
    if grid.dtype.kind not in "iu" or len(grid.shape) != 1 or not 1 <= grid.shape[0] <= MAX_GRID_POINTS:
        raise ValueError(f"{source}: grid is {grid.dtype.str} {list(grid.shape)}; expected 1 to "
                         f"{MAX_GRID_POINTS:,} integer timesteps")
    m, t = ids.shape[0], grid.shape[0]
    shapes: dict[str, tuple[str, tuple[int, ...]]] = {
        "config_hash": ("U", ()), "prior_id": ("U", ()), "map_ids": ("U", (m,)), "grid": ("iu", (t,)),
        "success": ("f", (m, t)), "shaped": ("f", (m, t)), "online": ("f", (m, t)), "seconds": ("f", ()),
        "episodes": ("iu", (m,)), "nonfinite": ("b", (m,)), "prior_step_max": ("f", ()), "known": ("f", (m, t)),
        "requeries": ("iu", (m,)),
    }
    if "chosen" in names:  # a search row: its figures per search size
        head = npz.header("chosen")
        n = head.shape[1] if len(head.shape) == 2 else -1
        if not 1 <= n <= MAX_SEARCH_SIZES:
            raise ValueError(f"{source}: chosen is {head.dtype.str} {list(head.shape)}; expected [{m}, n sizes]")
        shapes.update(chosen=("iu", (m, n)), search_success=("f", (m, n)), search_shaped=("f", (m, n)),
                      search_steps=("f", (m, n)), search_exact_success=("f", (m, n)))
    else:
        shapes["search_steps"] = ("iu", (m,))
    return shapes


def _check_headers(npz: NpzReader, source: str) -> None:
    """The member set is one layout, and every header has the dtype and shape that layout implies."""
    names = frozenset(npz.names)
    if names not in LAYOUTS.values():
        missing = sorted(set(RESULT_KEYS) - names)
        known = frozenset().union(*LAYOUTS.values())
        unexpected = sorted(names - known)
        detail = (f"it lacks {missing}" if missing else f"it holds unexpected arrays {unexpected[:5]}" if unexpected
                  else f"its arrays {sorted(names)} are no row's layout")
        raise ValueError(f"{source} is damaged: {detail}")
    for name, (kinds, shape) in _expected_shapes(npz, source, names).items():
        if name not in names:
            continue
        head = npz.header(name)
        if head.dtype.kind not in kinds or head.shape != shape:
            raise ValueError(f"{source}: array {name!r} is {head.dtype.str} {list(head.shape)}; expected "
                             f"shape {list(shape)}")
        if kinds == "U" and head.dtype.itemsize > 4 * _MAX_TEXT and name != "map_ids":
            raise ValueError(f"{source}: array {name!r} is a string of {head.dtype.itemsize // 4} characters")


@functools.lru_cache(maxsize=64)
def _optimum(map_ids: tuple[str, ...], max_steps: int) -> tuple[np.ndarray, np.ndarray]:
    """The best success probability and the best shaped return of each map within ``max_steps``."""
    from gan_transfer.envs.model import optimal_value

    return optimal_value(list(map_ids), "sparse", max_steps), optimal_value(list(map_ids), "inverse_steps", max_steps)


def check_values(arrays: dict[str, np.ndarray], source: str, max_steps: int | None = None) -> None:
    """Refuse values a run cannot produce: non-finite figures, probabilities outside ``[0, optimum]``, negative counts.

    :param arrays: a result file's arrays (shapes already checked).
    :param source: the file, named in the error.
    :param max_steps: the run's step limit; given, each map's success (and shaped return) is bounded by its exact
        optimum within that limit, otherwise by 1.
    :raises ValueError: naming the file and the first array that is out of range.
    """
    ids = [str(m) for m in arrays["map_ids"].tolist()]
    side = int(round(len(ids[0]) ** 0.5))
    if side * side != len(ids[0]) or any(len(i) != side * side or set(i) - set("SFHG") for i in ids):
        raise ValueError(f"{source}: map_ids are not map ids of one size (tiles S, F, H, G)")
    grid = arrays["grid"]
    if grid[0] < 0 or np.any(np.diff(grid) <= 0):
        raise ValueError(f"{source}: grid must be ascending non-negative timesteps")
    n = len(ids)
    top = {"sparse": np.ones(n), "inverse_steps": np.ones(n)}
    if max_steps is not None:
        try:
            top["sparse"], top["inverse_steps"] = _optimum(tuple(ids), int(max_steps))
        except ValueError as err:
            raise ValueError(f"{source}: map_ids are not valid maps ({err})") from None
    bounded = {"success": "sparse", "shaped": "inverse_steps", "search_success": "sparse",
               "search_shaped": "inverse_steps", "search_exact_success": "sparse"}
    for name, reward in bounded.items():
        if name not in arrays:
            continue
        values = arrays[name]
        allow_nan = name == "search_exact_success"  # NaN where the search was too large to score exactly
        finite = np.isfinite(values) | (np.isnan(values) if allow_nan else False)
        if not finite.all():
            raise ValueError(f"{source}: array {name!r} holds NaN or infinite values")
        high = top[reward].reshape((n,) + (1,) * (values.ndim - 1)) + OPTIMUM_TOLERANCE
        with np.errstate(invalid="ignore"):
            if np.any(values < 0) or np.any(values > high):
                raise ValueError(f"{source}: array {name!r} holds values outside [0, the map's optimum "
                                 f"{'within the step limit' if max_steps is not None else '1'}]")
    online = arrays["online"]
    if np.isinf(online).any() or np.nanmin(online, initial=0.0) < -1.0 or np.nanmax(online, initial=0.0) > 1.0:
        raise ValueError(f"{source}: array 'online' holds values outside [-1, 1]")
    for name in ("seconds", "prior_step_max", "known", "search_steps"):
        if name in arrays and (not np.all(np.isfinite(arrays[name])) or np.any(arrays[name] < 0)):
            raise ValueError(f"{source}: array {name!r} holds negative, NaN or infinite values")
    if "known" in arrays and np.any(arrays["known"] > 1.0):
        raise ValueError(f"{source}: array 'known' holds shares above 1")
    for name in ("episodes", "requeries", "chosen"):
        if name in arrays and np.any(arrays[name] < 0):
            raise ValueError(f"{source}: array {name!r} holds negative counts")


def read_result(path: Path, max_steps: int | None = None) -> dict[str, np.ndarray]:
    """Every array of one result file, each header checked before its data is read, then its values (no pickles).

    :param path: a ``<method>__seed<k>.npz`` file.
    :param max_steps: the run's step limit, to bound each map's success by its optimum (see :func:`check_values`).
    :return: ``{name: array}``.
    :raises ValueError: the file is not a readable result file (truncated, not a zip, a bomb, a damaged member,
        a pickled array, a missing, unexpected or misshapen array, or values out of range); the message names
        the file.
    """
    source = f"result file {str(path)!r}"
    try:
        with NpzReader(path, max_bytes=MAX_RESULT_BYTES) as npz:
            _check_headers(npz, source)
            arrays = {k: npz.read(k) for k in sorted(npz.names)}
        check_values(arrays, source, max_steps)
    except ValueError as err:
        text = str(err)
        for prefix in (f"{source} is damaged", source, str(path)):
            if text.startswith(prefix):
                text = text[len(prefix):].lstrip(":, ")
                break
        raise ValueError(f"{source} is damaged: {text}") from None
    return arrays


def reusable_result(path: Path, config_hash: str, what: str, map_ids: Sequence[str] | None = None,
                    max_steps: int | None = None, layout: str | None = None) -> dict[str, np.ndarray] | None:
    """A finished result to reuse on a rerun, or ``None`` when it must be computed.

    :param path: the result file.
    :param config_hash: the configuration hash the result must carry.
    :param what: what differs when the hash does not match, for the error (``"method settings"``).
    :param map_ids: the maps the result must hold, in order (``None``: not compared).
    :param max_steps: the run's step limit (bounds each map's success by its optimum).
    :param layout: the :data:`LAYOUTS` key the row's files have (:func:`row_layout`; ``None``: any layout).
    :return: its arrays; ``None`` when the file is missing, or damaged, edited or crafted (named in a warning:
        such a file is recomputed, never reused).
    :raises ValueError: the file holds a result of another configuration (never silently mixed).
    """
    if not path.exists():
        return None
    try:
        stored = read_result(path, max_steps)
    except ValueError as err:
        warnings.warn(f"{err}; recomputing it", RuntimeWarning, stacklevel=3)
        return None
    if str(stored["config_hash"]) != config_hash:
        raise ValueError(f"{path} was made with another configuration (maps, prior, budget or {what}); use "
                         "another output folder or delete it")
    if layout is not None and frozenset(stored) != LAYOUTS[layout]:
        extra, lacking = sorted(set(stored) - LAYOUTS[layout]), sorted(LAYOUTS[layout] - set(stored))
        warnings.warn(f"result file {str(path)!r} is damaged: a {layout} row's file, it holds {extra or 'no'} extra "
                      f"and lacks {lacking or 'no'} arrays; recomputing it", RuntimeWarning, stacklevel=3)
        return None
    if map_ids is not None and [str(m) for m in stored["map_ids"].tolist()] != list(map_ids):
        warnings.warn(f"result file {str(path)!r} carries this configuration's hash but other maps; recomputing it",
                      RuntimeWarning, stacklevel=3)
        return None
    return stored


def load_results(out: str | Path, methods: Sequence[str], seeds: Sequence[int], ids: Sequence[str],
                 max_steps: int | None = None) -> dict[str, dict]:
    """Stack the per-seed files of each method: ``{method: {key: [M, S, ...]}}`` plus ``grid`` and ``prior_id``.

    :param out: the results folder.
    :param methods: the rows.
    :param seeds: the seeds.
    :param ids: the maps every file must hold, in order.
    :param max_steps: the runs' step limit (bounds each map's success by its optimum).
    :raises FileNotFoundError: a result file is missing.
    :raises ValueError: a result file is damaged, holds other maps or other arrays than the row's other seeds
        (the message names it).
    """
    data: dict[str, dict] = {}
    for name in methods:
        per = []
        for s in seeds:
            path = result_path(out, name, s)
            if not path.is_file():
                raise FileNotFoundError(f"result file {str(path)!r} is missing; rerun the benchmark to compute it")
            arrays = read_result(path, max_steps)
            if list(arrays["map_ids"]) != list(ids):
                raise ValueError(f"result file {str(path)!r} holds other maps than this run's")
            if per and (set(arrays) != set(per[0]) or len(arrays["grid"]) != len(per[0]["grid"])):
                first = result_path(out, name, seeds[0])
                raise ValueError(f"result file {str(path)!r} holds other arrays than {str(first)!r} of the same "
                                 "row; delete the damaged one and rerun to recompute it")
            per.append(arrays)
        keys = [k for k in per[0] if k not in ("config_hash", "prior_id", "map_ids", "grid")]
        d = {k: np.stack([p[k] for p in per], axis=1) if np.ndim(per[0][k]) >= 1 else np.array([p[k] for p in per])
             for k in keys}
        d["grid"] = per[0]["grid"]
        d["prior_id"] = str(per[0]["prior_id"])
        data[name] = d
    return data
