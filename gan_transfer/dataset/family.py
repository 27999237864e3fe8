"""A task family's dataset: its layouts, their exact Q*, and simulated knowledge masks, saved and checked.

``gan-transfer dataset --family NAME --size N --n-layouts K`` builds one (FrozenLake's own datasets, made by
:func:`gan_transfer.dataset.build.build_dataset`, are unchanged). It holds:

- the first ``K`` layouts of the family's set ``"train"`` at the size (an unsplit family: all of its layouts,
  set ``"all"``), in seed order (:meth:`~gan_transfer.families.base.TaskFamily.layout_set`);
- each layout's discounted Q* (:func:`gan_transfer.families.exact.optimal_q_tables`, the outcomes' rewards
  unscaled where the family's reward depends on the step, as MiniGrid's does), and the exact return and success
  probability of its greedy policy and of the optimum within the step limit;
- ``masks_per_layout`` knowledge masks per layout, of simulated agents learning with the family's own rule
  (:meth:`~gan_transfer.families.base.TaskFamily.knowledge`): half act uniformly at random, half epsilon-greedily
  on the layout's Q* (epsilon uniform in [0.05, 1]), for a log-uniform number of steps up to
  ``mask_max_timesteps``, on the exact model's draws;
- a train / test split of the layouts (``test_fraction``, ``split_seed``), as today's datasets have.

Files as :func:`~gan_transfer.dataset.build.build_dataset` writes them: ``dataset.npz`` (fixed zip timestamps,
so the same config gives the same bytes) and ``dataset.json`` (the resolved config, the family's
:meth:`~gan_transfer.families.base.TaskFamily.describe`, the data's SHA-256), each written atomically, one
builder per folder. :func:`load_family_dataset` checks the SHA-256, every array's header against the config
before reading it, the family against the one that built it, and the values; nothing is unpickled.
"""

from __future__ import annotations

import json
import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from gan_transfer.dataset.build import (
    DATA_FILE,
    MAX_LOAD_BYTES,
    META_FILE,
    _check_sha256,
    _sha256,
    _write_json,
    write_npz,
)
from gan_transfer.dataset.safe_npz import NpzReader
from gan_transfer.families import exact
from gan_transfer.families.base import ALL, Layout, TaskFamily, layout_id
from gan_transfer.families.sparse_model import SparseModel
from gan_transfer.jsonio import parse_json, read_json
from gan_transfer.locking import lock_folder
from gan_transfer.version import __version__

#: version of the family dataset's layout; :func:`load_family_dataset` refuses others
FAMILY_FORMAT_VERSION = 1
#: what ``config["kind"]`` says of a family dataset
KIND = "task_family"
#: most states (layouts x states) a family dataset may hold
MAX_STATES = 50_000_000
_FIELDS = ("layout_ids", "q_tables", "greedy_return", "greedy_success", "optimal_return", "optimal_success",
           "knowledge", "knowledge_layout", "train_idx", "test_idx", "format_version", "config_json")


@dataclass(frozen=True)
class FamilyDataset:
    """A loaded family dataset; rows are layouts, in the order of ``layout_ids``.

    :param family: the task family.
    :param layout_ids: the layouts' ids.
    :param layouts: the layouts.
    :param q_tables: ``[n, n_states, n_actions]`` each layout's discounted Q*.
    :param greedy_return: ``[n]`` exact return of each table's greedy policy within the step limit.
    :param greedy_success: ``[n]`` its exact success probability.
    :param optimal_return: ``[n]`` the exact best return within the step limit.
    :param optimal_success: ``[n]`` the exact best success probability.
    :param knowledge: ``[n_masks, n_cells]`` int8 simulated knowledge codes.
    :param knowledge_layout: ``[n_masks]`` the layout of each mask.
    :param train_idx: rows of the train split, ascending.
    :param test_idx: rows of the test split, ascending.
    :param config: the resolved configuration.
    :param meta: what ``dataset.json`` holds.
    :param path: the folder.
    """

    family: TaskFamily
    layout_ids: list[str]
    layouts: list[Layout]
    q_tables: np.ndarray
    greedy_return: np.ndarray
    greedy_success: np.ndarray
    optimal_return: np.ndarray
    optimal_success: np.ndarray
    knowledge: np.ndarray
    knowledge_layout: np.ndarray
    train_idx: np.ndarray
    test_idx: np.ndarray
    config: dict[str, Any]
    meta: dict[str, Any] = field(default_factory=dict)
    path: Path | None = None

    @property
    def n_layouts(self) -> int:
        return len(self.layout_ids)

    @property
    def size(self) -> int:
        return int(self.config["size"])


def _count(value: Any, name: str, low: int, high: int) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or not low <= value <= high:
        raise ValueError(f"{name} is {value!r}; expected an integer in {low:,}..{high:,}")
    return int(value)


def resolve_family_config(family: TaskFamily, size: int, n_layouts: int | None = None, gamma: float = 0.95,
                          seed: int = 0, masks_per_layout: int = 4, mask_max_timesteps: int = 2000,
                          split_seed: int = 0, test_fraction: float = 0.2) -> dict[str, Any]:
    """The checked configuration of a family dataset (what its bytes depend on)."""
    if not isinstance(family, TaskFamily):
        raise ValueError(f"family must be a TaskFamily, got {type(family).__name__}")
    size = family.check_size(size)
    split = family.is_split(size)
    if split and n_layouts is None:
        raise ValueError(f"task family {family.name!r} has many layouts at size {size}: pass n_layouts (--n-layouts)")
    if not split:
        n = len(family.all_layouts(size))
        if n_layouts is not None and n_layouts != n:
            raise ValueError(f"task family {family.name!r} is unsplit at size {size}: its dataset holds all of its "
                             f"{n} layouts (n_layouts {n_layouts!r})")
        n_layouts = n
    n_layouts = _count(n_layouts, "n_layouts", 1, 10_000_000)
    if split:
        from gan_transfer.families.layout_bounds import check_wanted

        check_wanted(family, size, "train", n_layouts)  # counted before any layout is drawn
    if n_layouts * family.n_states(size) > MAX_STATES:
        raise ValueError(f"{n_layouts:,} layouts of size {size} hold {n_layouts * family.n_states(size):,} states; "
                         f"at most {MAX_STATES:,} fit")
    if isinstance(gamma, bool) or not isinstance(gamma, (int, float)) or not 0.0 < gamma < 1.0:
        raise ValueError(f"gamma is {gamma!r}; expected a number in (0, 1)")
    if isinstance(test_fraction, bool) or not isinstance(test_fraction, (int, float)) or not 0 <= test_fraction < 1:
        raise ValueError(f"test_fraction is {test_fraction!r}; expected a number in [0, 1)")
    return {
        "kind": KIND, "family": family.describe(), "size": size, "set": "train" if split else ALL,
        "n_layouts": n_layouts, "gamma": float(gamma), "seed": _count(seed, "seed", 0, 2**63 - 1),
        "masks_per_layout": _count(masks_per_layout, "masks_per_layout", 0, 1000),
        "mask_max_timesteps": _count(mask_max_timesteps, "mask_max_timesteps", 1, 10_000_000),
        "split_seed": _count(split_seed, "split_seed", 0, 2**63 - 1), "test_fraction": float(test_fraction),
    }


def _layouts(family: TaskFamily, config: dict[str, Any]) -> list[Layout]:
    size = config["size"]
    if config["set"] == ALL:
        return family.all_layouts(size)
    return family.layout_set(size, config["set"], config["n_layouts"])


def simulate_family_knowledge(family: TaskFamily, model: SparseModel, q_tables: np.ndarray, per_layout: int,
                              seed: int, max_timesteps: int) -> tuple[np.ndarray, np.ndarray]:
    """Knowledge masks of exploring agents, ``per_layout`` on every layout, learnt by the family's own rule.

    :param family: the family (its knowledge tracker).
    :param model: the layouts' exact model.
    :param q_tables: ``[n_layouts, n_states, n_actions]`` their tables (the greedy half's policy).
    :param per_layout: agents per layout.
    :param seed: seed of every draw.
    :param max_timesteps: the longest exploration.
    :return: ``(codes [n_layouts * per_layout, n_cells] int8, layout index [n_layouts * per_layout])``.
    """
    size = int(round(len(model.layout_ids[0]) ** 0.5))
    n = model.n_layouts * per_layout
    lay = np.repeat(np.arange(model.n_layouts), per_layout)
    tracker = family.knowledge(size, max(n, 1))
    if n == 0:
        return np.zeros((0, size * size), dtype=np.int8), lay
    rng = np.random.default_rng([int(seed), 4243])
    eps = np.where(rng.random(n) < 0.5, 1.0, rng.uniform(0.05, 1.0, n))
    budget = np.floor(np.exp(rng.uniform(0.0, np.log(max_timesteps + 1.0), n))).astype(np.int64) - 1
    policy = np.argmax(q_tables, axis=-1)[lay]
    cum = np.cumsum(model.probs, axis=-1)
    state = model.start[lay].copy()
    ep_t = np.zeros(n, dtype=np.int64)
    for t in range(int(budget.max(initial=0))):
        act = np.flatnonzero(budget > t)
        if act.size == 0:
            break
        s, m = state[act], lay[act]
        a = np.where(rng.random(act.size) < eps[act], rng.integers(0, model.n_actions, act.size), policy[act, s])
        k = np.minimum(np.count_nonzero(rng.random(act.size)[:, None] >= cum[m, s, a], axis=1),
                       model.probs.shape[-1] - 1)
        nxt = model.next_states[m, s, a, k]
        ep_t[act] += 1
        r = model.rewards[m, s, a, k] * model.step_scale[ep_t[act] - 1]
        term = model.terminal[m, nxt]
        tracker.observe(s, nxt, r, term, runs=act)
        ended = term | (ep_t[act] >= model.max_steps)
        state[act] = np.where(ended, model.start[m], nxt)
        ep_t[act[ended]] = 0
    return tracker.codes.astype(np.int8).copy(), lay


def _compute(family: TaskFamily, config: dict[str, Any]) -> dict[str, np.ndarray]:
    layouts = _layouts(family, config)
    model = family.exact_model(layouts)
    stationary = not np.all(model.step_scale == model.step_scale[0])
    q = exact.optimal_q_tables(model, config["gamma"], stationary_reward=stationary)
    greedy = exact.evaluate_greedy(model, q)
    codes, lay = simulate_family_knowledge(family, model, q, config["masks_per_layout"], config["seed"],
                                           config["mask_max_timesteps"])
    ids = [layout_id(x) for x in layouts]
    n_test = int(np.floor(config["test_fraction"] * len(ids)))  # as split_maps counts them
    held_out = np.random.default_rng([config["split_seed"], 4244]).permutation(len(ids))[:n_test]
    test_idx = np.sort(held_out)
    train_idx = np.setdiff1d(np.arange(len(ids)), test_idx)
    n_cells = config["size"] ** 2
    return {
        "layout_ids": np.array(ids, dtype=f"<U{n_cells}"), "q_tables": q,
        "greedy_return": greedy.returns, "greedy_success": greedy.success,
        "optimal_return": exact.optimal_value(model), "optimal_success": exact.optimal_value(model, "success"),
        "knowledge": codes, "knowledge_layout": lay.astype(np.int64),
        "train_idx": np.asarray(train_idx, dtype=np.int64), "test_idx": np.asarray(test_idx, dtype=np.int64),
        "format_version": np.array(FAMILY_FORMAT_VERSION, dtype=np.int64),
        "config_json": np.array(json.dumps(config, sort_keys=True)),
    }


def build_family_dataset(out_dir: str | os.PathLike, family: TaskFamily, size: int, n_layouts: int | None = None,
                         gamma: float = 0.95, seed: int = 0, masks_per_layout: int = 4,
                         mask_max_timesteps: int = 2000, split_seed: int = 0, test_fraction: float = 0.2,
                         overwrite: bool = False) -> FamilyDataset:
    """Build (or find, when the folder holds the same config) a family dataset and return it loaded.

    :param out_dir: the output folder (``dataset.npz`` + ``dataset.json``).
    :param family: the task family.
    :param size: the layouts' side.
    :param n_layouts: layouts of the family's train set (an unsplit family: ``None``, all of them).
    :param gamma: discount of Q*.
    :param seed: seed of the simulated knowledge.
    :param masks_per_layout: simulated agents per layout.
    :param mask_max_timesteps: their longest exploration.
    :param split_seed: seed of the train / test split.
    :param test_fraction: share of the layouts held out.
    :param overwrite: replace a dataset of another configuration.
    :raises ValueError: for bad arguments, or a folder holding another dataset without ``overwrite``.
    """
    from gan_transfer.families.limits import check_dataset_size

    config = resolve_family_config(family, size, n_layouts, gamma, seed, masks_per_layout, mask_max_timesteps,
                                   split_seed, test_fraction)
    check_dataset_size(family, config["size"], config["n_layouts"], config["masks_per_layout"])  # before any work
    out = Path(out_dir)
    # the lock makes the folder (and its missing parents) and removes them again if the build fails before writing
    with lock_folder(out, "dataset folder"):
        meta_path = out / META_FILE
        if meta_path.is_file():
            old = read_json(meta_path, "dataset description")
            if old.get("config") == config and (out / DATA_FILE).is_file():
                return load_family_dataset(out, family)
            if not overwrite:
                raise ValueError(f"{out} holds a dataset of another configuration; pass overwrite=True "
                                 "(--overwrite) to replace it, or choose another folder")
        t0 = time.perf_counter()
        arrays = _compute(family, config)
        write_npz(out / DATA_FILE, arrays)
        _write_json(meta_path, {
            "config": config, "format_version": FAMILY_FORMAT_VERSION, "package_version": __version__,
            "n_layouts": config["n_layouts"], "data_sha256": _sha256(out / DATA_FILE),
            "timings": {"total_s": round(time.perf_counter() - t0, 3)},
        })
    return load_family_dataset(out, family)


def _expected(family: TaskFamily, config: dict[str, Any], n_masks: int) -> dict[str, tuple[np.dtype, tuple]]:
    size, n = config["size"], config["n_layouts"]
    n_states, n_actions, n_cells = family.n_states(size), family.n_actions, size * size
    n_test = int(np.floor(config["test_fraction"] * n))
    f8, i8 = np.dtype(np.float64), np.dtype(np.int64)
    return {
        "layout_ids": (np.dtype(f"<U{n_cells}"), (n,)), "q_tables": (f8, (n, n_states, n_actions)),
        **{name: (f8, (n,)) for name in ("greedy_return", "greedy_success", "optimal_return", "optimal_success")},
        "knowledge": (np.dtype(np.int8), (n_masks, n_cells)), "knowledge_layout": (i8, (n_masks,)),
        "train_idx": (i8, (n - n_test,)), "test_idx": (i8, (n_test,)),
    }


def load_family_dataset(path: str | os.PathLike, family: TaskFamily) -> FamilyDataset:
    """Load a family dataset, checked: the data's SHA-256, the family, every header before its data, the values.

    :param path: the folder :func:`build_family_dataset` wrote (or one of its files).
    :param family: the family it must have been built with (its identity, or a legacy identity of it).
    :raises FileNotFoundError: no ``dataset.npz`` there.
    :raises ValueError: naming the file and what is damaged or inconsistent.
    """
    path = Path(path)
    folder = path.parent if path.suffix in (".npz", ".json") else path
    data_path, meta_path = folder / DATA_FILE, folder / META_FILE
    if not data_path.exists():
        raise FileNotFoundError(f"no dataset at {str(path)!r}: {str(data_path)!r} does not exist")
    if not meta_path.exists():
        raise ValueError(f"{folder}: a family dataset needs its {META_FILE} (the family and the data's sha256)")
    meta = read_json(meta_path, "dataset description")
    _check_sha256(data_path, meta, meta_path)
    src = str(data_path)
    with NpzReader(data_path, max_bytes=MAX_LOAD_BYTES) as npz:
        missing = set(_FIELDS) - npz.names
        if missing:
            raise ValueError(f"{src}: not a family dataset (missing {sorted(missing)})")
        for name, dtype in (("format_version", np.dtype(np.int64)), ("config_json", None)):
            header = npz.header(name)
            if header.shape != () or (dtype is not None and header.dtype != dtype) or \
                    (dtype is None and (header.dtype.kind != "U" or header.n_bytes > 1 << 20)):
                raise ValueError(f"{src}: array {name!r} has dtype {header.dtype} shape {header.shape}")
        version = int(npz.read("format_version"))
        if version != FAMILY_FORMAT_VERSION:
            raise ValueError(f"{src}: family dataset format {version}; this package reads {FAMILY_FORMAT_VERSION}")
        config = parse_json(str(npz.read("config_json")), f"{src} config_json")
        if not isinstance(config, dict) or config.get("kind") != KIND or config != meta.get("config"):
            raise ValueError(f"{src}: its config is not a family dataset's, or differs from {meta_path.name}'s")
        from gan_transfer.families.identity import check_identity

        check_identity(config.get("family"), family, f"the family dataset {src}")
        try:
            recheck = resolve_family_config(family, config.get("size"), config.get("n_layouts"),
                                            config.get("gamma"), config.get("seed"), config.get("masks_per_layout"),
                                            config.get("mask_max_timesteps"), config.get("split_seed"),
                                            config.get("test_fraction"))
        except ValueError as err:
            raise ValueError(f"{src}: config: {err}") from None
        if recheck != config:
            raise ValueError(f"{src}: its config is not one a build writes")
        n_masks = config["n_layouts"] * config["masks_per_layout"]
        arrays = {}
        for name, (dtype, shape) in _expected(family, config, n_masks).items():
            header = npz.header(name)
            if header.dtype != dtype or header.shape != shape:
                raise ValueError(f"{src}: array {name!r} has dtype {header.dtype} shape {header.shape}; the config "
                                 f"implies {dtype} {shape}")
            arrays[name] = npz.read(name)
    ids = [str(x) for x in arrays["layout_ids"].tolist()]
    try:
        layouts = [family.check_layout(x) for x in ids]
    except ValueError as err:
        raise ValueError(f"{src}: layout_ids: {err}") from None
    _check_values(arrays, len(family.knowledge_codes), src)
    return FamilyDataset(
        family=family, layout_ids=ids, layouts=layouts, q_tables=arrays["q_tables"],
        greedy_return=arrays["greedy_return"], greedy_success=arrays["greedy_success"],
        optimal_return=arrays["optimal_return"], optimal_success=arrays["optimal_success"],
        knowledge=arrays["knowledge"], knowledge_layout=arrays["knowledge_layout"], train_idx=arrays["train_idx"],
        test_idx=arrays["test_idx"], config=config, meta=meta, path=folder)


def _check_values(arrays: dict[str, np.ndarray], n_codes: int, src: str) -> None:
    n = len(arrays["layout_ids"])
    for name in ("q_tables", "greedy_return", "greedy_success", "optimal_return", "optimal_success"):
        if not np.all(np.isfinite(arrays[name])):
            raise ValueError(f"{src}: {name} holds NaN or infinite values")
    for name in ("greedy_success", "optimal_success"):
        if arrays[name].min(initial=0.0) < 0 or arrays[name].max(initial=0.0) > 1 + 1e-9:
            raise ValueError(f"{src}: {name} lies outside [0, 1]")
    if np.any(arrays["greedy_return"] > arrays["optimal_return"] + 1e-9):
        raise ValueError(f"{src}: a greedy return exceeds its layout's optimum")
    codes, lay = arrays["knowledge"], arrays["knowledge_layout"]
    if codes.size and (codes.min() < 0 or codes.max() >= n_codes):
        raise ValueError(f"{src}: knowledge codes lie outside 0..{n_codes - 1}")
    if lay.size and (lay.min() < 0 or lay.max() >= n):
        raise ValueError(f"{src}: knowledge_layout indexes no layout")
    split = np.concatenate([arrays["train_idx"], arrays["test_idx"]])
    if not np.array_equal(np.sort(split), np.arange(n)) or np.any(np.diff(arrays["train_idx"]) <= 0) or \
            np.any(np.diff(arrays["test_idx"]) <= 0):
        raise ValueError(f"{src}: train_idx and test_idx are not an ascending partition of the layouts")
