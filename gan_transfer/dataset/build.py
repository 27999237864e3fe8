"""Build, save and load a policy dataset: one solved Q-table per map, with exact values and a split.

A build trains every map (all valid maps of a size, or ``n_maps`` sampled distinct ones) in chunks.
Each finished chunk is written atomically to a work folder inside the output folder, so a rerun
after a crash or Ctrl-C skips it; the data file ``dataset.npz`` and its description
``dataset.json`` appear only when every chunk is done. The data file is byte-for-byte the same
whatever the executor, the worker count or the chunk size (fixed zip timestamps), so its SHA-256
identifies the data; :func:`load_dataset` verifies it against ``dataset.json``. Loading never unpickles.

One process builds into a folder at a time (:func:`gan_transfer.locking.lock_folder`: a second one
fails at once, naming the first). A chunk found on a rerun is read as untrusted input: its arrays'
dtypes and shapes, its maps, finite tables and values, and its exact greedy and optimal values
(recomputed from its tables) are checked before it is merged; one that fails is named in a warning
and computed again. Every file is written atomically; a failed write (a full disk) leaves no
temporary file behind.
"""

from __future__ import annotations

import hashlib
import io
import json
import os
import shutil
import tempfile
import time
import warnings
import zipfile
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import dataclass, field
from multiprocessing import get_context
from pathlib import Path
from typing import Any

import numpy as np

from gan_transfer.dataset.engine import check_q_learning_config, resolve_penalty, train_q_learning
from gan_transfer.dataset.safe_npz import NpzReader
from gan_transfer.envs.maps import MAX_ENUMERATION_SIZE, Map, all_valid_maps, as_map, generate_map, split_maps
from gan_transfer.envs.model import (
    REWARDS,
    build_model,
    default_max_steps,
    evaluate_greedy,
    optimal_q_tables,
    optimal_value,
)
from gan_transfer.hyperparameters import check_fraction, check_range
from gan_transfer.jsonio import parse_json, read_json
from gan_transfer.locking import lock_folder
from gan_transfer.outputs import atomic_write
from gan_transfer.version import __version__

#: Version of the file layout below; :func:`load_dataset` refuses others.
FORMAT_VERSION = 1
SOLVERS = ("q-learning", "value-iteration")
EXECUTORS = ("process", "ray")
DATA_FILE = "dataset.npz"
META_FILE = "dataset.json"
DEFAULT_CHUNK_SIZE = 128
_FIXED_ZIP_TIME = (1980, 1, 1, 0, 0, 0)
_CHUNK_FIELDS = (
    "map_ids",
    "q_tables",
    "train_scores",
    "timesteps",
    "greedy_value_sparse",
    "greedy_value_inverse_steps",
    "optimal_value_sparse",
    "optimal_value_inverse_steps",
)


@dataclass(frozen=True)
class Dataset:
    """A loaded policy dataset; rows are maps, in the order of ``map_ids``.

    :param map_ids: the maps' ids (rows joined).
    :param maps: the maps as tuples of row strings.
    :param q_tables: ``[n, n_states, 4]`` float64, the solved table of each map.
    :param train_scores: ``[n]`` mean reward over the kept run's training episodes (NaN for value iteration,
        which has no training episodes).
    :param greedy_value: ``{"sparse": [n], "inverse_steps": [n]}`` exact expected return of each table's greedy
        policy within the step limit (under ``"sparse"``: its success probability).
    :param optimal_value: the same keys, the exact best return within the step limit of each map.
    :param timesteps: ``[n]`` environment steps the kept run took (0 for value iteration).
    :param train_idx: row indices of the train split (the prior's input), ascending.
    :param test_idx: row indices of the test split (unseen tasks), ascending.
    :param config: the resolved configuration that determined the data.
    :param meta: everything ``dataset.json`` holds (config, versions, timings, data hash).
    :param path: the folder it was loaded from.
    """

    map_ids: list[str]
    maps: list[Map]
    q_tables: np.ndarray
    train_scores: np.ndarray
    greedy_value: dict[str, np.ndarray]
    optimal_value: dict[str, np.ndarray]
    timesteps: np.ndarray
    train_idx: np.ndarray
    test_idx: np.ndarray
    config: dict[str, Any]
    meta: dict[str, Any] = field(default_factory=dict)
    path: Path | None = None

    @property
    def n_maps(self) -> int:
        return len(self.map_ids)

    @property
    def size(self) -> int:
        return len(self.maps[0])

    @property
    def family(self) -> dict[str, Any] | None:
        """The task family whose layouts the maps are (its recorded ``describe()``); ``None``: FrozenLake's maps."""
        maps = self.config.get("maps")
        return maps.get("family") if isinstance(maps, dict) else None

    @property
    def train_maps(self) -> list[Map]:
        return [self.maps[i] for i in self.train_idx]

    @property
    def test_maps(self) -> list[Map]:
        return [self.maps[i] for i in self.test_idx]

    def index(self, map_id: str) -> int:
        """Row of a map id (raises ValueError if the map is not in the dataset)."""
        if "_rows" not in self.__dict__:
            object.__setattr__(self, "_rows", {m: i for i, m in enumerate(self.map_ids)})
        try:
            return self.__dict__["_rows"][map_id]
        except KeyError:
            raise ValueError(f"map {map_id!r} is not in this dataset") from None


# ----------------------------------------------------------------------------- configuration


def _positive_int(name: str, value: Any, allow_none: bool = False) -> int | None:
    if value is None and allow_none:
        return None
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
        raise ValueError(f"{name} is {value!r}; expected a positive integer")
    return int(value)


def resolve_config(
    size: int = 4,
    episodes: int | None = 10_000,
    timesteps: int | None = None,
    restarts: int = 6,
    reward: str = "sparse",
    solver: str = "q-learning",
    learning_rate: float = 0.8,
    gamma: float = 0.95,
    epsilon: float = 0.1,
    max_steps: int | None = None,
    failure_penalty: bool | float = True,
    seed: int = 0,
    split_seed: int = 0,
    test_fraction: float = 0.2,
    n_maps: int | None = None,
    p: float = 0.8,
    schedule: str = "thesis",
    map_seed: int | None = None,
    family: Any = None,
) -> dict[str, Any]:
    """Check every setting and return the configuration that determines a dataset, as plain JSON types.

    Execution settings (executor, workers, chunk size) are not part of it: they do not change the data.
    With ``family`` (a task family on FrozenLake's grid other than the built-in FrozenLake,
    :func:`gan_transfer.families.lake_grid.check_lake_grid`), the maps are the family's ``n_maps`` training
    layouts (:func:`gan_transfer.families.lake_grid.train_layouts`; an unsplit family: the first ``n_maps`` of its
    distinct layouts, every one of which its benchmark evaluates on) and ``maps`` records the family's
    ``describe()``; ``p``, ``schedule`` and ``map_seed`` are FrozenLake's and are refused with it.
    Raises a ValueError naming the first bad setting.
    """
    if isinstance(size, bool) or not isinstance(size, (int, np.integer)) or size < 2:
        raise ValueError(f"size is {size!r}; the smallest map size is 2")
    size = int(size)
    if solver not in SOLVERS:
        raise ValueError(f"unknown solver {solver!r}; expected one of {SOLVERS}")
    if reward not in REWARDS:
        raise ValueError(f"unknown reward {reward!r}; expected one of {REWARDS}")
    max_steps = default_max_steps(size) if max_steps is None else _positive_int("max_steps", max_steps)
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)):
        raise ValueError(f"seed is {seed!r}; expected an integer")
    if isinstance(split_seed, bool) or not isinstance(split_seed, (int, np.integer)):
        raise ValueError(f"split_seed is {split_seed!r}; expected an integer")
    check_range(test_fraction, "test_fraction", 0.0, 1.0, high_open=True)
    n_maps = _positive_int("n_maps", n_maps, allow_none=True)
    if n_maps is None and size > MAX_ENUMERATION_SIZE:
        raise ValueError(
            f"size {size} maps cannot all be enumerated (the limit is {MAX_ENUMERATION_SIZE}); "
            "pass n_maps to sample that many distinct maps"
        )
    maps_cfg: dict[str, Any] = {"source": "all_valid"}
    from gan_transfer.families.lake_grid import HELD_OUT, check_lake_grid, identity, is_builtin_frozen_lake

    if family is not None and not is_builtin_frozen_lake(family):
        check_lake_grid(family, size, "family")
        if n_maps is None:
            raise ValueError(f"task family {family.name!r}: give n_maps, the training layouts to draw")
        if (float(p), schedule, map_seed) != (0.8, "thesis", None):
            raise ValueError(f"p, schedule and map_seed draw FrozenLake's maps; task family {family.name!r} draws "
                             "its own layouts")
        # a split family: its training layouts, its test set held out; an unsplit one: its distinct layouts, all
        split = family.is_split(size)
        maps_cfg = {"source": "family", "family": identity(family), "set": "train" if split else "all",
                    "n_maps": n_maps, **({"excluded_test_layouts": HELD_OUT} if split else {})}
    elif n_maps is not None:
        check_fraction(p, "p (the probability of a frozen tile)")
        if schedule not in ("thesis", "fixed"):
            raise ValueError(f"unknown schedule {schedule!r}; expected 'thesis' or 'fixed'")
        if size <= 4 and n_maps > (n_valid := len(all_valid_maps(size))):
            raise ValueError(f"n_maps is {n_maps}, but there are only {n_valid} valid {size}x{size} maps")
        maps_cfg = {
            "source": "sampled",
            "n_maps": n_maps,
            "p": float(p),
            "schedule": schedule,
            "map_seed": int(seed if map_seed is None else map_seed),
        }
    config: dict[str, Any] = {
        "size": size,
        "solver": solver,
        "reward": reward,
        "gamma": float(gamma),
        "max_steps": int(max_steps),
        "is_slippery": True,
        "seed": int(seed),
        "split_seed": int(split_seed),
        "test_fraction": float(test_fraction),
        "maps": maps_cfg,
    }
    if solver == "q-learning":
        check_q_learning_config(episodes, timesteps, learning_rate, gamma, epsilon, max_steps, reward, restarts)
        config.update(
            episodes=None if timesteps is not None else int(episodes),
            timesteps=None if timesteps is None else int(timesteps),
            restarts=int(restarts),
            learning_rate=float(learning_rate),
            epsilon=float(epsilon),
            failure_penalty=resolve_penalty(failure_penalty),
        )
    else:
        if reward != "sparse":
            raise ValueError(
                f"value iteration needs the stationary 'sparse' reward, got {reward!r} "
                "(the inverse-steps reward depends on the step count, which a Q-table cannot see)"
            )
        check_range(gamma, "gamma (value iteration needs a discount below 1)", 0.0, 1.0, high_open=True)
        # no training: these settings do not apply, and saying so beats recording unused values
        unused = ("episodes", "timesteps", "restarts", "learning_rate", "epsilon", "failure_penalty")
        config.update(dict.fromkeys(unused))
    return config


def _check_out_dir(out_dir: Path) -> None:
    """Create the output folder and prove that a file can be written in it."""
    if out_dir.exists() and not out_dir.is_dir():
        raise ValueError(f"output path {str(out_dir)!r} exists and is not a folder")
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=out_dir, prefix=".probe-"):
            pass
    except OSError as err:
        raise ValueError(f"output folder {str(out_dir)!r} is not writable: {err}") from None


def select_maps(config: dict[str, Any], family: Any = None) -> list[Map]:
    """The maps a configuration names: every valid map, ``n_maps`` distinct draws of ``generate_map``, or a task
    family's ``n_maps`` training layouts (``family``: the family the configuration records)."""
    maps_cfg = config["maps"]
    if maps_cfg["source"] == "all_valid":
        return all_valid_maps(config["size"])
    if maps_cfg["source"] == "family":
        from gan_transfer.families.lake_grid import check_same_family, train_layouts

        if family is None:
            raise ValueError("this configuration draws a task family's layouts: give the family")
        check_same_family(maps_cfg["family"], family, "the configuration")
        if maps_cfg["set"] == "all":  # an unsplit family: the first n_maps of its distinct layouts
            layouts = family.all_layouts(config["size"])
            if len(layouts) < maps_cfg["n_maps"]:
                raise ValueError(f"task family {family.name!r} has {len(layouts)} distinct layouts at size "
                                 f"{config['size']}; n_maps is {maps_cfg['n_maps']}")
            return [as_map(m) for m in layouts[:maps_cfg["n_maps"]]]
        return [as_map(m) for m in train_layouts(family, config["size"], maps_cfg["n_maps"])]
    rng = np.random.default_rng(maps_cfg["map_seed"])
    wanted = maps_cfg["n_maps"]
    chosen: dict[str, Map] = {}
    attempts = 0
    max_attempts = 100 * wanted + 10_000
    while len(chosen) < wanted:
        if attempts >= max_attempts:
            raise ValueError(
                f"found only {len(chosen)} distinct maps in {attempts} draws; ask for fewer maps or a lower p"
            )
        rows = generate_map(config["size"], maps_cfg["p"], rng, maps_cfg["schedule"])
        chosen.setdefault("".join(rows), rows)
        attempts += 1
    return list(chosen.values())


# ----------------------------------------------------------------------------- the work of one chunk


def compute_chunk(map_ids: Sequence[str], config: dict[str, Any], n_threads: int = 1) -> dict[str, np.ndarray]:
    """Solve a chunk of maps and evaluate the tables exactly: the unit of work every executor runs.

    :param map_ids: the chunk's maps.
    :param config: a configuration from :func:`resolve_config`.
    :param n_threads: numba threads to use.
    :return: arrays keyed as the chunk files (``map_ids``, ``q_tables``, ``train_scores``, ...).
    """
    model = build_model(list(map_ids))
    if config["solver"] == "q-learning":
        result = train_q_learning(
            model,
            episodes=config["episodes"],
            timesteps=config["timesteps"],
            learning_rate=config["learning_rate"],
            gamma=config["gamma"],
            epsilon=config["epsilon"],
            max_steps=config["max_steps"],
            reward=config["reward"],
            failure_penalty=config["failure_penalty"],
            restarts=config["restarts"],
            seed=config["seed"],
            n_threads=n_threads,
        )
        q_tables, train_scores, timesteps = result.q_tables, result.train_scores, result.timesteps.astype(np.int64)
    else:
        q_tables = optimal_q_tables(model, gamma=config["gamma"])
        train_scores = np.full(model.n_maps, np.nan)
        timesteps = np.zeros(model.n_maps, dtype=np.int64)
    out = {
        "map_ids": np.array(model.map_ids),
        "q_tables": np.ascontiguousarray(q_tables, dtype=np.float64),
        "train_scores": np.asarray(train_scores, dtype=np.float64),
        "timesteps": timesteps,
    }
    for reward in REWARDS:
        out[f"greedy_value_{reward}"] = evaluate_greedy(model, q_tables, reward=reward, max_steps=config["max_steps"])
        out[f"optimal_value_{reward}"] = optimal_value(model, reward=reward, max_steps=config["max_steps"])
    return out


def _worker_init() -> None:
    """Pool workers run one numba thread and one BLAS thread each: the pool, not the libraries, spreads
    the work (spinning BLAS threads of several workers on the same cores slow every one of them)."""
    import numba

    numba.set_num_threads(1)
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:
        return
    threadpool_limits(1)


# ----------------------------------------------------------------------------- files


def write_npz(path: Path, arrays: dict[str, np.ndarray]) -> None:
    """Write arrays as an ``.npz`` atomically (:func:`gan_transfer.outputs.atomic_write`: a failed write leaves
    the old file or none, and no temporary file), with fixed zip timestamps so that the same arrays always
    give the same bytes. Object arrays are refused."""

    def fill(fh: Any) -> None:
        with zipfile.ZipFile(fh, "w", compression=zipfile.ZIP_DEFLATED) as zf:
            for name, value in arrays.items():
                info = zipfile.ZipInfo(f"{name}.npy", date_time=_FIXED_ZIP_TIME)
                info.compress_type = zipfile.ZIP_DEFLATED
                buffer = io.BytesIO()
                np.lib.format.write_array(buffer, np.asanyarray(value), allow_pickle=False)
                zf.writestr(info, buffer.getvalue())

    atomic_write(path, fill)


def _write_json(path: Path, payload: dict[str, Any]) -> None:
    data = (json.dumps(payload, indent=2, sort_keys=True) + "\n").encode()
    atomic_write(path, lambda fh: fh.write(data))


def _sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def _config_key(config: dict[str, Any], map_ids: Sequence[str], chunk_size: int) -> str:
    """Names the work folder: chunks from another configuration, map list or chunking are never reused."""
    text = json.dumps({"config": config, "maps": list(map_ids), "chunk_size": chunk_size}, sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def _chunk_layout(config: dict[str, Any], n: int) -> dict[str, tuple[np.dtype, tuple[int, ...]]]:
    """The dtype and shape of every array of a chunk of ``n`` maps."""
    n_states = int(config["size"]) ** 2
    f8, i8 = np.dtype(np.float64), np.dtype(np.int64)
    layout = {"map_ids": (np.dtype(f"<U{n_states}"), (n,)), "q_tables": (f8, (n, n_states, 4)),
              "train_scores": (f8, (n,)), "timesteps": (i8, (n,))}
    for reward in REWARDS:
        layout[f"greedy_value_{reward}"] = (f8, (n,))
        layout[f"optimal_value_{reward}"] = (f8, (n,))
    return layout


def check_chunk(chunk: dict[str, np.ndarray], config: dict[str, Any], source: str, exact: bool = True) -> None:
    """Refuse a chunk whose values a build cannot produce: non-finite tables or scores, negative step counts,
    values outside ``[0, 1]``, a greedy value above its map's optimum, and (``exact``) greedy or optimal values
    that differ from the ones its tables and maps give exactly.

    :param chunk: the arrays of one chunk (dtypes and shapes already checked).
    :param config: the dataset's configuration.
    :param source: the file, named in the error.
    :param exact: recompute the exact values (an edited table or value is found; costs one evaluation).
    :raises ValueError: naming the file and the array.
    """
    if not np.isfinite(chunk["q_tables"]).all():
        raise ValueError(f"{source}: q_tables hold NaN or infinite values")
    scores = chunk["train_scores"]
    if config["solver"] == "q-learning" and not np.isfinite(scores).all():
        raise ValueError(f"{source}: train_scores hold NaN or infinite values")
    if config["solver"] != "q-learning" and not np.isnan(scores).all():
        raise ValueError(f"{source}: train_scores must be NaN for value iteration (no training episodes)")
    if np.any(chunk["timesteps"] < 0):
        raise ValueError(f"{source}: timesteps hold negative counts")
    for reward in REWARDS:
        greedy, best = chunk[f"greedy_value_{reward}"], chunk[f"optimal_value_{reward}"]
        if not (np.isfinite(greedy).all() and np.isfinite(best).all()):
            raise ValueError(f"{source}: the {reward} values hold NaN or infinite values")
        if np.any(best < 0) or np.any(best > 1 + 1e-9) or np.any(greedy < 0) or np.any(greedy > best + 1e-9):
            raise ValueError(f"{source}: the {reward} values lie outside [0, the map's optimum]")
    if exact:
        ids = [str(m) for m in chunk["map_ids"].tolist()]
        model = build_model(ids)
        for reward in REWARDS:
            greedy = evaluate_greedy(model, chunk["q_tables"], reward=reward, max_steps=config["max_steps"])
            best = optimal_value(model, reward=reward, max_steps=config["max_steps"])
            if not (np.allclose(greedy, chunk[f"greedy_value_{reward}"], rtol=0, atol=1e-9)
                    and np.allclose(best, chunk[f"optimal_value_{reward}"], rtol=0, atol=1e-9)):
                raise ValueError(f"{source}: the stored {reward} values are not those of its tables and maps")


def _load_chunk(path: Path, expected_ids: Sequence[str], config: dict[str, Any]) -> dict[str, np.ndarray] | None:
    """A finished chunk, checked as untrusted input (:func:`check_chunk`), or None if it is missing; a chunk
    that is damaged, edited or of other maps is named in a warning and None is returned (it is computed again)."""
    if not path.exists():
        return None
    source = f"dataset chunk {str(path)!r}"
    try:
        with NpzReader(path) as npz:
            if npz.names != set(_CHUNK_FIELDS):
                raise ValueError(f"{source} holds arrays {sorted(npz.names)}, expected {sorted(_CHUNK_FIELDS)}")
            for name, (dtype, shape) in _chunk_layout(config, len(expected_ids)).items():
                head = npz.header(name)
                if head.dtype != dtype or head.shape != shape:
                    raise ValueError(f"{source}: array {name!r} is {head.dtype.str} {list(head.shape)}; a chunk of "
                                     f"{len(expected_ids)} maps has {dtype.str} {list(shape)}")
            chunk = {name: npz.read(name) for name in _CHUNK_FIELDS}
        if chunk["map_ids"].tolist() != list(expected_ids):
            raise ValueError(f"{source} holds other maps than its place in this build")
        check_chunk(chunk, config, source)
    except ValueError as err:
        warnings.warn(f"{err}; computing it again", RuntimeWarning, stacklevel=3)
        return None
    return chunk


# ----------------------------------------------------------------------------- executors

ChunkJob = tuple[int, list[str]]


def _run_inline(jobs: list[ChunkJob], config: dict[str, Any]) -> Iterator[tuple[int, dict[str, np.ndarray]]]:
    for index, ids in jobs:
        yield index, compute_chunk(ids, config, n_threads=1)


def _run_process_pool(
    jobs: list[ChunkJob], config: dict[str, Any], workers: int
) -> Iterator[tuple[int, dict[str, np.ndarray]]]:
    # spawn, not fork: the parent may already run numba, torch or Ray threads, which fork does not copy safely
    pool = ProcessPoolExecutor(max_workers=workers, mp_context=get_context("spawn"), initializer=_worker_init)
    try:
        pending = {pool.submit(compute_chunk, ids, config, 1): index for index, ids in jobs}
        while pending:
            finished, _ = wait(pending, return_when=FIRST_COMPLETED)
            for future in finished:
                index = pending.pop(future)
                yield index, future.result()
    finally:
        pool.shutdown(wait=True, cancel_futures=True)


def _run_ray(
    jobs: list[ChunkJob], config: dict[str, Any], workers: int | None, address: str | None
) -> Iterator[tuple[int, dict[str, np.ndarray]]]:
    from gan_transfer.distributed import init_ray

    # a cluster address connects to it (a dead one fails within a minute); none starts a local Ray of `workers` CPUs
    started_here = init_ray(address, num_cpus=workers)
    import ray

    try:
        remote = ray.remote(num_cpus=1)(compute_chunk)
        pending = {remote.remote(ids, config, 1): index for index, ids in jobs}
        while pending:
            finished, _ = ray.wait(list(pending), num_returns=1)
            for ref in finished:
                index = pending.pop(ref)
                yield index, ray.get(ref)
    finally:
        if started_here:
            ray.shutdown()


# ----------------------------------------------------------------------------- build and load


def build_dataset(
    out_dir: str | os.PathLike,
    size: int = 4,
    episodes: int | None = 10_000,
    restarts: int = 6,
    reward: str = "sparse",
    solver: str = "q-learning",
    gamma: float = 0.95,
    seed: int = 0,
    split_seed: int = 0,
    test_fraction: float = 0.2,
    n_maps: int | None = None,
    workers: int | None = None,
    executor: str = "process",
    address: str | None = None,
    chunk_size: int = DEFAULT_CHUNK_SIZE,
    progress: bool = True,
    timesteps: int | None = None,
    learning_rate: float = 0.8,
    epsilon: float = 0.1,
    max_steps: int | None = None,
    failure_penalty: bool | float = True,
    p: float = 0.8,
    schedule: str = "thesis",
    map_seed: int | None = None,
    overwrite: bool = False,
    family: Any = None,
) -> Dataset:
    """Solve every map of a size and save the dataset to ``out_dir/dataset.npz`` + ``dataset.json``.

    Defaults are the thesis author's (see :func:`gan_transfer.dataset.train_q_learning`). Rerunning
    with the same configuration resumes from the finished chunks, or returns the finished dataset.
    The process pool starts its workers with ``spawn``: a script that calls this with several workers
    needs the usual ``if __name__ == "__main__":`` guard.

    :param out_dir: the output folder (created).
    :param size: map side; sizes up to 5 enumerate every valid map, larger ones need ``n_maps``.
    :param episodes: training episodes per run (ignored when ``timesteps`` is given).
    :param restarts: independent Q-learning runs per map; the best by training score is kept.
    :param reward: ``"sparse"`` or ``"inverse_steps"`` (value iteration: ``"sparse"`` only).
    :param solver: ``"q-learning"`` (the thesis's data) or ``"value-iteration"`` (exact discounted Q*).
    :param gamma: discount of either solver.
    :param seed: seed of every run's stream (and of the sampled maps unless ``map_seed`` is given).
    :param split_seed: seed of the train/test split (``gan_transfer.envs.split_maps``).
    :param test_fraction: share of maps in the test split.
    :param n_maps: sample this many distinct maps with ``generate_map`` instead of enumerating.
    :param workers: parallel workers (``None``: every CPU; 1: in this process).
    :param executor: ``"process"`` (a local process pool) or ``"ray"``.
    :param address: Ray cluster address (``None``: reuse an initialised Ray, else start a local one).
    :param chunk_size: maps per unit of work and per resumable chunk file.
    :param progress: show a progress bar.
    :param timesteps: a budget of environment steps per run instead of episodes.
    :param learning_rate: Q-learning step size.
    :param epsilon: Q-learning exploration probability.
    :param max_steps: episode step limit (``None``: ``25 * size``, :func:`~gan_transfer.envs.model.default_max_steps`).
    :param failure_penalty: the author's extra -0.01 on failed episodes' last step (True), off, or a number.
    :param p: frozen-tile probability of sampled maps.
    :param schedule: ``generate_map`` schedule of sampled maps.
    :param map_seed: seed of the sampled maps (``None``: ``seed``).
    :param overwrite: replace a finished dataset of another configuration in ``out_dir``.
    :param family: a task family on FrozenLake's grid whose ``n_maps`` training layouts replace FrozenLake's maps
        (:func:`resolve_config`); ``None`` or the built-in FrozenLake: FrozenLake's maps, as without it.
    :return: the dataset, as :func:`load_dataset` would return it.
    """
    started = time.perf_counter()
    config = resolve_config(
        size=size, episodes=episodes, timesteps=timesteps, restarts=restarts, reward=reward, solver=solver,
        learning_rate=learning_rate, gamma=gamma, epsilon=epsilon, max_steps=max_steps,
        failure_penalty=failure_penalty, seed=seed, split_seed=split_seed, test_fraction=test_fraction,
        n_maps=n_maps, p=p, schedule=schedule, map_seed=map_seed, family=family,
    )  # fmt: skip
    if executor not in EXECUTORS:
        raise ValueError(f"unknown executor {executor!r}; expected one of {EXECUTORS}")
    workers = _positive_int("workers", workers, allow_none=True)
    chunk_size = int(_positive_int("chunk_size", chunk_size))
    if address is not None and executor != "ray":
        raise ValueError("address is a Ray cluster address; pass executor='ray' with it")
    out = Path(out_dir)
    _check_out_dir(out)
    with lock_folder(out, "dataset folder"):  # one builder per folder: a second process fails here, naming this one
        return _build_locked(out, config, workers, executor, address, chunk_size, progress, overwrite, started,
                             family)


def _remove_stale_temporaries(folder: Path) -> None:
    """Temporary files a killed build left in ``folder`` (only a lock holder calls this: no writer is running)."""
    for pattern in (".*.tmp", ".*.tmp-*"):
        for stale in folder.glob(pattern):
            if stale.is_file():
                stale.unlink(missing_ok=True)


def _build_locked(out: Path, config: dict[str, Any], workers: int | None, executor: str, address: str | None,
                  chunk_size: int, progress: bool, overwrite: bool, started: float, family: Any = None) -> Dataset:
    """:func:`build_dataset`'s work, with the folder locked and every setting checked."""
    meta_path, data_path = out / META_FILE, out / DATA_FILE
    _remove_stale_temporaries(out)
    if meta_path.exists() and data_path.exists() and not overwrite:
        existing = read_json(meta_path, "dataset metadata")
        if existing.get("config") == config:
            return load_dataset(out)
        raise FileExistsError(
            f"{str(out)!r} holds a dataset of another configuration; choose another folder or pass overwrite=True"
        )

    maps = select_maps(config, family)
    map_ids = ["".join(m) for m in maps]
    workers_used = workers or os.cpu_count() or 1
    work = out / f".work-{_config_key(config, map_ids, chunk_size)}"
    work.mkdir(exist_ok=True)
    _remove_stale_temporaries(work)
    chunks = [map_ids[lo : lo + chunk_size] for lo in range(0, len(map_ids), chunk_size)]
    chunk_path: Callable[[int], Path] = lambda i: work / f"chunk_{i:06d}.npz"  # noqa: E731
    parts: dict[int, dict[str, np.ndarray]] = {}
    for i, ids in enumerate(chunks):
        chunk = _load_chunk(chunk_path(i), ids, config)  # checked before it is merged; a bad one is redone
        if chunk is not None:
            parts[i] = chunk
    resumed = sorted(parts)
    jobs = [(i, ids) for i, ids in enumerate(chunks) if i not in parts]

    compute_started = time.perf_counter()
    if executor == "ray":
        results = _run_ray(jobs, config, workers, address)
    elif workers_used == 1 or len(jobs) <= 1:
        results = _run_inline(jobs, config)
    else:
        results = _run_process_pool(jobs, config, min(workers_used, len(jobs)))
    from tqdm.auto import tqdm

    done_maps = sum(len(chunks[i]) for i in resumed)
    with tqdm(total=len(map_ids), initial=done_maps, unit="map", disable=not progress, desc="dataset") as bar:
        for index, chunk in results:
            check_chunk(chunk, config, f"chunk {index} just computed", exact=False)  # NaN never reaches the data
            write_npz(chunk_path(index), chunk)
            parts[index] = chunk
            bar.update(len(chunks[index]))
    compute_s = time.perf_counter() - compute_started

    arrays = {name: np.concatenate([parts[i][name] for i in range(len(chunks))]) for name in _CHUNK_FIELDS}
    train_maps, test_maps = split_maps(maps, config["test_fraction"], config["split_seed"])
    row = {m: i for i, m in enumerate(map_ids)}
    arrays["train_idx"] = np.sort(np.array([row["".join(m)] for m in train_maps], dtype=np.int64))
    arrays["test_idx"] = np.sort(np.array([row["".join(m)] for m in test_maps], dtype=np.int64))
    arrays["format_version"] = np.array(FORMAT_VERSION, dtype=np.int64)
    arrays["config_json"] = np.array(json.dumps(config, sort_keys=True))
    write_npz(data_path, arrays)
    meta = {
        "format_version": FORMAT_VERSION,
        "package_version": __version__,
        "config": config,
        "n_maps": len(map_ids),
        "n_train": int(len(arrays["train_idx"])),
        "n_test": int(len(arrays["test_idx"])),
        "data_file": DATA_FILE,
        "data_sha256": _sha256(data_path),
        "execution": {
            "executor": executor,
            "workers": workers_used if executor == "process" else workers,
            "address": address,
            "chunk_size": chunk_size,
            "chunks": len(chunks),
            "chunks_resumed": len(resumed),
        },
        "timings": {"compute_s": round(compute_s, 3), "total_s": round(time.perf_counter() - started, 3)},
        "created": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
    }
    _write_json(meta_path, meta)  # written last: its presence marks a finished dataset
    shutil.rmtree(work, ignore_errors=True)
    return load_dataset(out)


# ----------------------------------------------------------------------------- loading

#: largest map side a dataset file may declare (the priors' cap: 64 x 64 = 4,096 states)
MAX_LOAD_MAP_SIZE = 64
#: most bytes of arrays a dataset file may declare (refused before any is allocated): 2 GiB, so that a load
#: stays under 4 GiB of resident memory (for example 2.2 M maps of 5 x 5, or 1 M maps of 8 x 8)
MAX_LOAD_BYTES = 1 << 31
#: longest ``config_json`` accepted, in characters
_MAX_CONFIG_CHARS = 1 << 18


def _config_count(config: dict[str, Any], field_path: str, source: str, low: int, high: int) -> int:
    """An integer setting of a stored config (``"maps.n_maps"``), or a ValueError naming the file and field."""
    value: Any = config
    for key in field_path.split("."):
        value = value.get(key) if isinstance(value, dict) else None
    if isinstance(value, bool) or not isinstance(value, int) or not low <= value <= high:
        raise ValueError(f"{source}: config field {field_path!r} is {value!r}; expected an integer in [{low}, {high}]")
    return value


def _expected_arrays(
    config: dict[str, Any], n_declared: int, meta: dict[str, Any], source: str
) -> dict[str, tuple[np.dtype, tuple[int, ...]]]:
    """The dtype and shape of every array a dataset of ``config`` holds, or a ValueError naming the field.

    :param n_declared: the rows ``map_ids``' header declares, checked against the config's map count.
    """
    size = _config_count(config, "size", source, 2, MAX_LOAD_MAP_SIZE)
    n_states = size * size
    fraction = config.get("test_fraction")
    if isinstance(fraction, bool) or not isinstance(fraction, (int, float)) or not 0.0 <= fraction < 1.0:
        raise ValueError(f"{source}: config field 'test_fraction' is {fraction!r}; expected a number in [0, 1)")
    maps_cfg = config.get("maps")
    source_kind = maps_cfg.get("source") if isinstance(maps_cfg, dict) else None
    if source_kind in ("sampled", "family"):
        n = _config_count(config, "maps.n_maps", source, 1, MAX_LOAD_BYTES)
    elif source_kind == "all_valid":
        _config_count(config, "size", source, 2, MAX_ENUMERATION_SIZE)
        n = n_declared  # every valid map: at most one per board of free inner tiles
        if not 1 <= n <= 2 ** (n_states - 2):
            raise ValueError(f"{source}: {n} maps declared; {size}x{size} has at most {2 ** (n_states - 2)} boards")
    else:
        raise ValueError(f"{source}: config field 'maps.source' is {source_kind!r}; expected 'all_valid', 'sampled' or "
                         "'family'")
    if "n_maps" in meta and meta["n_maps"] != n:
        raise ValueError(f"{source}: dataset.json says {meta['n_maps']!r} maps, the config {n}")
    n_test = int(np.floor(fraction * n))  # split_maps' count
    f8, i8 = np.dtype(np.float64), np.dtype(np.int64)
    expected = {
        "map_ids": (np.dtype(f"<U{n_states}"), (n,)),
        "q_tables": (f8, (n, n_states, 4)),
        "train_scores": (f8, (n,)),
        "timesteps": (i8, (n,)),
        "train_idx": (i8, (n - n_test,)),
        "test_idx": (i8, (n_test,)),
    }
    for reward in REWARDS:
        expected[f"greedy_value_{reward}"] = (f8, (n,))
        expected[f"optimal_value_{reward}"] = (f8, (n,))
    total = sum(dtype.itemsize * int(np.prod(shape, dtype=object)) for dtype, shape in expected.values())
    if total > MAX_LOAD_BYTES:
        cap = MAX_LOAD_BYTES
        raise ValueError(f"{source}: the config declares {total:,} bytes of arrays, over the {cap:,}-byte cap")
    return expected


def _read_checked(npz: NpzReader, source: str, meta: dict[str, Any]) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """Every array of a dataset file, each header compared with what the stored config implies before reading."""
    required = set(_CHUNK_FIELDS) | {"train_idx", "test_idx", "format_version", "config_json"}
    missing = required - npz.names
    if missing:
        raise ValueError(f"{source} is not a gan_transfer dataset: missing {sorted(missing)}")
    unexpected = npz.names - required
    if unexpected:
        raise ValueError(f"{source} holds unexpected arrays {sorted(unexpected)[:5]}: it is not a dataset this "
                         "package wrote")
    head = npz.header("format_version")
    if head.dtype != np.int64 or head.shape != ():
        raise ValueError(f"{source}: format_version is {head.dtype.str} {list(head.shape)}; expected an int64 scalar")
    version = int(npz.read("format_version"))
    if version != FORMAT_VERSION:
        raise ValueError(f"{source} has format version {version}; this package reads {FORMAT_VERSION}")
    head = npz.header("config_json")
    if head.dtype.kind != "U" or head.shape != () or head.dtype.itemsize > 4 * _MAX_CONFIG_CHARS:
        raise ValueError(f"{source}: config_json is {head.dtype.str} {list(head.shape)}; expected a short string")
    config = parse_json(str(npz.read("config_json")), f"{source}: config_json")
    if not isinstance(config, dict):
        raise ValueError(f"{source}: config_json must hold a JSON object, got {type(config).__name__}")
    ids_head = npz.header("map_ids")
    n_declared = ids_head.shape[0] if len(ids_head.shape) == 1 else -1
    expected = _expected_arrays(config, n_declared, meta, source)
    for name, (dtype, shape) in expected.items():
        head = npz.header(name)
        if head.dtype != dtype or head.shape != shape:
            raise ValueError(
                f"{source}: array {name!r} is {head.dtype.str} {list(head.shape)}; its config implies "
                f"{dtype.str} {list(shape)}"
            )
    arrays = {name: npz.read(name) for name in expected}
    n, n_states = len(arrays["map_ids"]), int(config["size"]) ** 2
    for name in ("train_idx", "test_idx"):
        idx = arrays[name]
        if idx.size and (idx.min() < 0 or idx.max() >= n or np.any(np.diff(idx) <= 0)):
            raise ValueError(f"{source}: {name} must be ascending row indices in [0, {n})")
    if np.intersect1d(arrays["train_idx"], arrays["test_idx"]).size:
        raise ValueError(f"{source}: train_idx and test_idx share rows")
    if any(len(m) != n_states for m in arrays["map_ids"].tolist()):
        raise ValueError(f"{source}: map_ids must all have {n_states} tiles")
    bad = next((m for m in arrays["map_ids"].tolist() if set(m) - set("SFHG")), None)
    if bad is not None:
        raise ValueError(f"{source}: map id {bad[:64]!r} holds letters other than the tiles S, F, H, G")
    if config.get("solver") not in SOLVERS:
        raise ValueError(f"{source}: config field 'solver' is {config.get('solver')!r}; expected one of {SOLVERS}")
    check_chunk({k: arrays[k] for k in _CHUNK_FIELDS}, config, source, exact=False)
    return arrays, config


def _check_sha256(data_path: Path, meta: dict[str, Any], meta_path: Path) -> None:
    """The data file's SHA-256 against the one ``dataset.json`` records (read in blocks: bounded memory)."""
    recorded = meta.get("data_sha256")
    if not isinstance(recorded, str) or len(recorded) != 64:
        raise ValueError(f"{meta_path}: field 'data_sha256' is {str(recorded)[:80]!r}; expected a SHA-256 hex digest")
    size = data_path.stat().st_size
    if size > MAX_LOAD_BYTES:
        raise ValueError(f"{data_path} is {size:,} bytes, over the {MAX_LOAD_BYTES:,}-byte cap")
    if _sha256(data_path) != recorded.lower():
        raise ValueError(f"{data_path} does not match {meta_path.name}'s data_sha256: the data file is damaged, "
                         "edited or belongs to another dataset")


def load_dataset(path: str | os.PathLike) -> Dataset:
    """Load a dataset from its folder (or its ``dataset.npz`` / ``dataset.json``), checked before allocating.

    Nothing is unpickled (object arrays are refused); ``dataset.json`` and the stored config are read
    with a bounded size and nesting (:mod:`gan_transfer.jsonio`); the data file's SHA-256 must be the
    one ``dataset.json`` records; every array's ``.npy`` header is compared with the dtype and shape
    the stored config implies (map size, map count, split) before its data is read, the whole
    declared data is capped at :data:`MAX_LOAD_BYTES` (and its compression ratio bounded), and the
    values must be ones a build produces (finite tables, values in ``[0, optimum]``).

    :param path: the folder :func:`build_dataset` wrote, or one of its two files.
    :return: the :class:`Dataset`.
    :raises FileNotFoundError: no ``dataset.npz`` there.
    :raises ValueError: naming the file and the array or field that is damaged, crafted or inconsistent.
    """
    path = Path(path)
    folder = path.parent if path.suffix in (".npz", ".json") else path
    data_path = path if path.suffix == ".npz" else folder / DATA_FILE
    meta_path = folder / META_FILE
    if not data_path.exists():
        raise FileNotFoundError(f"no dataset at {str(path)!r}: {str(data_path)!r} does not exist")
    meta = read_json(meta_path, "dataset description") if meta_path.exists() else None
    if meta is not None:
        _check_sha256(data_path, meta, meta_path)
    with NpzReader(data_path, max_bytes=MAX_LOAD_BYTES) as npz:
        arrays, config = _read_checked(npz, str(data_path), meta or {})
    map_ids = [str(m) for m in arrays["map_ids"].tolist()]
    try:
        maps = [as_map(m) for m in map_ids]
    except ValueError as err:
        raise ValueError(f"{data_path}: map_ids hold a map that is not valid ({err})") from None
    return Dataset(
        map_ids=map_ids,
        maps=maps,
        q_tables=arrays["q_tables"],
        train_scores=arrays["train_scores"],
        greedy_value={r: arrays[f"greedy_value_{r}"] for r in REWARDS},
        optimal_value={r: arrays[f"optimal_value_{r}"] for r in REWARDS},
        timesteps=arrays["timesteps"],
        train_idx=arrays["train_idx"],
        test_idx=arrays["test_idx"],
        config=config,
        meta=meta if meta is not None else {"config": config},
        path=folder,
    )
