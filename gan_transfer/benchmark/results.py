"""The benchmark's raw per-run files: one compressed ``.npz`` per (method, seed), atomic, read without pickles.

``<out>/runs/<method>__seed<k>.npz`` holds the row's configuration hash, the content hash of the prior
it used (``""`` for none), the map ids, the evaluation grid, and per map the exact success and
shaped-return curves and the online reward, plus what the row measures besides (episodes, search
figures, knowledge, re-queries, ...).
"""

from __future__ import annotations

import warnings
import zipfile
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from gan_transfer.outputs import atomic_write

#: the layout version, hashed into every configuration (a new layout never mixes with an old one)
RESULT_FORMAT = 2
#: arrays every result file holds, whatever the method
RESULT_KEYS = ("config_hash", "prior_id", "map_ids", "grid", "success", "shaped", "online")
_CURVES = ("success", "shaped", "online")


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


def read_result(path: Path) -> dict[str, np.ndarray]:
    """Every array of one result file, read in full (no pickles).

    :param path: a ``<method>__seed<k>.npz`` file.
    :return: ``{name: array}``.
    :raises ValueError: the file is not a readable result file (truncated, not a zip, a damaged member,
        a pickled array, or a missing or misshapen array); the message names the file.
    """
    try:
        with np.load(path, allow_pickle=False) as f:
            arrays = {k: f[k] for k in f.files}
    except (OSError, EOFError, ValueError, zipfile.BadZipFile, KeyError) as err:
        raise ValueError(f"result file {str(path)!r} is damaged ({type(err).__name__}: {err})") from None
    missing = [k for k in RESULT_KEYS if k not in arrays]
    if missing:
        raise ValueError(f"result file {str(path)!r} is damaged: it lacks {missing}")
    n_maps, n_points = len(arrays["map_ids"]), len(arrays["grid"])
    bad = [k for k in _CURVES if arrays[k].shape != (n_maps, n_points)]
    scalars = [k for k in ("config_hash", "prior_id") if arrays[k].ndim != 0]
    if scalars or arrays["map_ids"].ndim != 1 or bad:
        raise ValueError(f"result file {str(path)!r} is damaged: arrays of the wrong shape "
                         f"({bad or scalars or ['map_ids']})")
    return arrays


def reusable_result(path: Path, config_hash: str, what: str) -> dict[str, np.ndarray] | None:
    """A finished result to reuse on a rerun, or ``None`` when it must be computed.

    :param path: the result file.
    :param config_hash: the configuration hash the result must carry.
    :param what: what differs when the hash does not match, for the error (``"method settings"``).
    :return: its arrays; ``None`` when the file is missing, or damaged (named in a warning: a file cut
        short by a crash, or damaged on disk, is recomputed, never reused).
    :raises ValueError: the file holds a result of another configuration (never silently mixed).
    """
    if not path.exists():
        return None
    try:
        stored = read_result(path)
    except ValueError as err:
        warnings.warn(f"{err}; recomputing it", RuntimeWarning, stacklevel=3)
        return None
    if str(stored["config_hash"]) != config_hash:
        raise ValueError(f"{path} was made with another configuration (maps, prior, budget or {what}); use "
                         "another output folder or delete it")
    return stored


def load_results(out: str | Path, methods: Sequence[str], seeds: Sequence[int], ids: Sequence[str]) -> dict[str, dict]:
    """Stack the per-seed files of each method: ``{method: {key: [M, S, ...]}}`` plus ``grid`` and ``prior_id``.

    :param out: the results folder.
    :param methods: the rows.
    :param seeds: the seeds.
    :param ids: the maps every file must hold, in order.
    :raises FileNotFoundError: a result file is missing.
    :raises ValueError: a result file is damaged or holds other maps (the message names it).
    """
    data: dict[str, dict] = {}
    for name in methods:
        per = []
        for s in seeds:
            path = result_path(out, name, s)
            if not path.is_file():
                raise FileNotFoundError(f"result file {str(path)!r} is missing; rerun the benchmark to compute it")
            arrays = read_result(path)
            if list(arrays["map_ids"]) != list(ids):
                raise ValueError(f"result file {str(path)!r} holds other maps than this run's")
            per.append(arrays)
        keys = [k for k in per[0] if k not in ("config_hash", "prior_id", "map_ids", "grid")]
        d = {k: np.stack([p[k] for p in per], axis=1) if np.ndim(per[0][k]) >= 1 else np.array([p[k] for p in per])
             for k in keys}
        d["grid"] = per[0]["grid"]
        d["prior_id"] = str(per[0]["prior_id"])
        data[name] = d
    return data
