"""The any-size conditional prior's training data: discounted Q* of maps of several sizes and knowledge masks.

- 4x4: the maps a shipped-style 4x4 conditional prior was fitted on (the dataset's train split less its
  validation maps); its validation and test maps are recorded as held out.
- 5x5 and up: the first ``n_maps`` distinct maps of the ``"train"`` set of :mod:`gan_transfer.envs.map_sets`
  (a documented seed range of the env's generator, deduplicated by content).
- With ``family`` (a task family on FrozenLake's grid, :mod:`gan_transfer.families.lake_grid`), every size, 4x4
  included: the family's first ``n_maps`` training layouts (:func:`~gan_transfer.families.lake_grid.train_layouts`),
  and ``config["family"]`` records its ``describe()``.

Each map's table is its exact discounted Q* (:func:`gan_transfer.envs.model.optimal_q_tables`) at
``gamma`` (0.99 by default: at the dataset's 0.95 the greedy policy of Q* reaches only 0.80 of the
optimum on 8x8 within 200 steps). :func:`build_training_set` records, per size, how close the greedy
policy of those tables comes to the exact optimum within the size's step limit (``25 * n``), so the
discount's adequacy is on record. Knowledge masks come from simulated exploring agents
(:func:`gan_transfer.prior.conditional_gan.simulate_knowledge`), with exploration budgets growing with
the map's area.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from gan_transfer.envs.map_sets import SALT, SEED_STARTS, map_set
from gan_transfer.envs.maps import Map, as_map, map_id
from gan_transfer.envs.model import build_model, evaluate_greedy, optimal_q_tables, optimal_value
from gan_transfer.prior.checkpoint import ids_sha256
from gan_transfer.prior.conditional_gan import simulate_knowledge, true_codes
from gan_transfer.prior.defaults import ANY_SIZE_TRAIN_SIZES
from gan_transfer.progress import progress_log

#: The training sizes of the shipped prior: 4x4 (the enumerated train split) and generated 5x5 to 8x8.
TRAIN_SIZES = ANY_SIZE_TRAIN_SIZES
#: The simulated explorations' longest budget on a 4x4 map; it grows with the map's area.
EXPLORE_TIMESTEPS_4X4 = 5000


def step_limit(size: int) -> int:
    """The step limit of a ``size x size`` map: ``25 * size`` (gymnasium's 100 for 4x4 and 200 for 8x8)."""
    return 25 * int(size)


@dataclass
class GridTrainingSet:
    """Tables, true tile codes and knowledge masks of the training maps, per size.

    :param gamma: discount of the tables.
    :param maps: per size, the training maps.
    :param tables: per size, ``[N, n * n, 4]`` float32 Q*.
    :param truth: per size, ``[N, n * n]`` int8 true tile codes.
    :param masks: per size, ``[N, per_map, n * n]`` int8 simulated knowledge.
    :param held_out: ``{"val": {size: ids}, "test": {size: ids}}``: maps held out of training.
    :param config: how the set was built (sources, seeds, counts, timings, the discount check).
    """

    gamma: float
    maps: dict[int, list[Map]]
    tables: dict[int, np.ndarray]
    truth: dict[int, np.ndarray]
    masks: dict[int, np.ndarray]
    held_out: dict[str, dict[int, list[str]]] = field(default_factory=dict)
    config: dict[str, Any] = field(default_factory=dict)

    @property
    def sizes(self) -> list[int]:
        """The map sides present."""
        return sorted(self.tables)

    def ids(self, group: str) -> dict[int, list[str]]:
        """Map ids by size of ``"train"`` (the maps here), ``"val"`` or ``"test"`` (held out)."""
        if group == "train":
            return {n: [map_id(m) for m in self.maps[n]] for n in self.sizes}
        return {int(n): list(v) for n, v in self.held_out.get(group, {}).items()}

    def info(self) -> dict[str, Any]:
        """The checkpoint's ``dataset`` record: counts, id hashes and the build configuration."""
        train = sorted(i for v in self.ids("train").values() for i in v)
        info = {
            "gamma": self.gamma,
            "n_train_by_size": {str(n): len(self.maps[n]) for n in self.sizes},
            "train_ids_sha256": ids_sha256(train),
            "config": self.config,
        }
        if self.config.get("family") is not None:  # a family's layouts: its identity (FrozenLake's: none, as ever)
            info["family"] = self.config["family"]
        return info


def _four_by_four(source: Any) -> tuple[list[Map], dict[str, list[str]]]:
    """The 4x4 maps a conditional prior was fitted on, and its validation and test ids."""
    from gan_transfer.prior.conditional_gan import load_conditional_prior

    prior = load_conditional_prior(source) if isinstance(source, str) or hasattr(source, "__fspath__") else source
    if prior.size != 4:
        raise ValueError(f"the 4x4 maps come from a 4x4 conditional prior; this one is {prior.size}x{prior.size}")
    maps = [as_map(i) for i in prior.train_map_ids]
    return maps, {"val": list(prior.val_map_ids), "test": list(prior.test_map_ids)}


def build_training_set(
    sizes: Sequence[int] = TRAIN_SIZES,
    n_maps: int = 1500,
    gamma: float = 0.99,
    masks_per_map: int = 8,
    seed: int = 0,
    four_by_four: Any = "conditional",
    check_maps: int = 200,
    log: Any = None,
    family: Any = None,
) -> GridTrainingSet:
    """Build the any-size prior's training set.

    :param sizes: map sides (4 takes the 4x4 maps of ``four_by_four``; others are generated).
    :param n_maps: maps per generated size.
    :param gamma: discount of the tables.
    :param masks_per_map: simulated knowledge masks per map.
    :param seed: seed of the masks.
    :param four_by_four: the 4x4 conditional prior (or its path; ``"conditional"``: the shipped one) whose
        fitted maps are the 4x4 training maps and whose validation and test maps are held out.
    :param check_maps: maps per size on which the tables' greedy policy is compared with the optimum.
    :param log: ``print``-like callable for a line per size and part (:class:`~gan_transfer.progress.ProgressLog`),
        or ``None``.
    :param family: a task family on FrozenLake's grid whose training layouts are the maps of every size
        (``None`` or the built-in FrozenLake: the maps above).
    :return: the set; its ``config`` holds the timings and the discount check.
    """
    sizes = sorted({int(n) for n in sizes})
    if not sizes or min(sizes) < 2:
        raise ValueError(f"sizes are {sizes}; expected map sides >= 2")
    if isinstance(n_maps, bool) or not isinstance(n_maps, int) or n_maps < 2:
        raise ValueError(f"n_maps is {n_maps!r}; expected an integer >= 2")
    if not 0.0 < float(gamma) < 1.0:
        raise ValueError(f"gamma is {gamma}; expected a discount in (0, 1)")
    maps: dict[int, list[Map]] = {}
    tables: dict[int, np.ndarray] = {}
    truth: dict[int, np.ndarray] = {}
    masks: dict[int, np.ndarray] = {}
    held: dict[str, dict[int, list[str]]] = {"val": {}, "test": {}}
    config: dict[str, Any] = {"gamma": float(gamma), "masks_per_map": int(masks_per_map), "seed": int(seed),
                              "map_sets": {"salt": SALT, "train_seed_start": SEED_STARTS["train"]},
                              "sizes": {}}
    from gan_transfer.families.lake_grid import check_lake_grid, identity, is_builtin_frozen_lake, train_layouts

    family = None if is_builtin_frozen_lake(family) else family
    if family is not None:  # every size on the family's grid, before any map is drawn
        for n in sizes:
            check_lake_grid(family, n, "family (the any-size prior)")
        config["family"] = identity(family)
    say = progress_log(log)
    for k_size, n in enumerate(sizes, 1):
        t0 = time.perf_counter()
        say(f"training set {n}x{n} (size {k_size} of {len(sizes)}): maps")
        if family is not None:
            maps[n] = [as_map(m) for m in train_layouts(family, n, n_maps)]
            source = (f"the first {n_maps} training layouts of task family {family.name!r} (less its first test "
                      "layouts: gan_transfer.families.lake_grid.train_layouts)")
        elif n == 4:
            maps[n], ids = _four_by_four(four_by_four)
            held["val"][n], held["test"][n] = ids["val"], ids["test"]
            source = "the 4x4 conditional prior's fitted maps (the dataset's train split less its validation maps)"
        else:
            maps[n] = map_set(n, "train", n_maps)
            source = f"map_set({n}, 'train', {n_maps}): the first {n_maps} distinct maps of the train seed range"
        t_maps = time.perf_counter() - t0
        say(f"training set {n}x{n}: optimal tables of {len(maps[n]):,} maps ({t_maps:.1f} s for the maps)")
        t0 = time.perf_counter()
        q = np.concatenate([optimal_q_tables(maps[n][i : i + 256], gamma=float(gamma))
                            for i in range(0, len(maps[n]), 256)])
        t_tables = time.perf_counter() - t0
        k = min(int(check_maps), len(maps[n]))
        model = build_model(maps[n][:k])
        greedy = evaluate_greedy(model, q[:k], reward="sparse", max_steps=step_limit(n))
        best = optimal_value(model, reward="sparse", max_steps=step_limit(n))
        ratio = float(greedy.sum() / max(best.sum(), 1e-12))
        t0 = time.perf_counter()
        explore = int(EXPLORE_TIMESTEPS_4X4 * (n / 4) ** 2)
        say(f"training set {n}x{n}: {masks_per_map} knowledge masks per map ({t_tables:.1f} s for the tables)")
        pool, _ = simulate_knowledge(maps[n], q, masks_per_map, seed + n, explore, True, step_limit(n))
        t_masks = time.perf_counter() - t0
        tables[n] = q.astype(np.float32)
        truth[n] = true_codes(maps[n])
        masks[n] = pool.reshape(len(maps[n]), masks_per_map, n * n)
        config["sizes"][str(n)] = {
            "n_maps": len(maps[n]), "source": source, "max_explore_timesteps": explore,
            "step_limit": step_limit(n),
            "greedy_over_optimum": round(ratio, 4), "greedy_over_optimum_maps": k,
            "seconds": {"maps": round(t_maps, 2), "tables": round(t_tables, 2), "masks": round(t_masks, 2)},
        }
    return GridTrainingSet(float(gamma), maps, tables, truth, masks, held, config)
