"""FrozenLake through the task-family contract: the package's own maps, model, knowledge and env, unchanged.

Every part delegates to :mod:`gan_transfer.envs`: layouts are :func:`~gan_transfer.envs.maps.generate_map`'s
maps, the sets ``"train"``, ``"validation"`` and ``"test"`` are :func:`~gan_transfer.envs.map_sets.map_set`'s
(same seeds, same contents, deduplicated by content only), the model is
:func:`~gan_transfer.envs.model.build_model`'s slip model, the knowledge rule is
:class:`~gan_transfer.envs.knowledge.KnowledgeTracker` and the env is ``RandomisedFrozenLake-v0``.

The family's symmetry is transposition (S and G lie on the diagonal and the slip is symmetric, so a map and
its transpose have the same values with LEFT/UP and DOWN/RIGHT swapped). The sets deduplicated by it are new
sets with new names: ``"train_sym"``, ``"validation_sym"``, ``"test_sym"`` (the seeds of the set without the
suffix, each transposition class once). Sizes 2 and 3 have 2 and 27 maps up to transposition (4x4: 1,925): unsplit.

A subclass that overrides :meth:`FrozenLakeFamily.generate` (a family of other maps on the same rules, as
``examples/clustered_lake.py``) keeps the model, knowledge rule and env, and gets the generic sets of its own
draws (seeds ``[SALT, size, start + i]``), no enumeration and no conditional sampler.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from functools import lru_cache
from types import MappingProxyType
from typing import Any

import gymnasium as gym
import numpy as np

from gan_transfer.envs.knowledge import FROZEN, GOAL, HOLE, TILE_CODES, UNKNOWN, KnowledgeTracker
from gan_transfer.envs.map_sets import SALT, SEED_STARTS, map_set
from gan_transfer.envs.maps import MAX_ENUMERATION_SIZE, all_valid_maps, generate_map, is_valid_map, validate_map
from gan_transfer.envs.model import REWARDS, build_model, default_max_steps, step_rewards
from gan_transfer.families.base import ALL, ConditionalSampler, Layout, TaskFamily, layout_id
from gan_transfer.families.sparse_model import SparseModel

#: The map sets of :mod:`gan_transfer.envs.map_sets` (content-deduplicated), then their symmetric versions.
PLAIN_SETS = tuple(SEED_STARTS)
SYMMETRIC_SETS = tuple(f"{name}_sym" for name in PLAIN_SETS)
#: Sizes whose every valid map is counted here (up to transposition): the rest have too many to list.
COUNTED_UP_TO = 4
#: Rejected draws of the conditional sampler before a run gets its "unknown = frozen" map.
MAX_TRIES = 1000


def transpose(layout: Sequence[str]) -> Layout:
    """A map's transpose (row ``i`` becomes column ``i``)."""
    return tuple("".join(col) for col in zip(*layout))


@lru_cache(maxsize=8)
def _classes(size: int) -> tuple[Layout, ...]:
    """One map per transposition class of every valid map of a size, in enumeration order."""
    seen: set[str] = set()
    out = []
    for m in all_valid_maps(size):
        key = min(layout_id(m), layout_id(transpose(m)))
        if key not in seen:
            seen.add(key)
            out.append(m)
    return tuple(out)


class FrozenLakeFamily(TaskFamily):
    """FrozenLake maps whose inner tiles are frozen with probability ``p`` independently (the thesis's family).

    :param p: probability that a tile is frozen.
    :param schedule: ``"thesis"`` (``p *= 1.05`` after a rejected draw) or ``"fixed"``.
    :param reward: ``"sparse"`` or ``"inverse_steps"``.
    :param is_slippery: slippery moves (the intended one and each perpendicular one with probability 1/3).
    :param max_steps: the step limit (``None``: ``25 n`` on an ``n x n`` map).
    """

    name = "FrozenLake"
    tiles = MappingProxyType({"S": "start", "F": "frozen", "H": "hole", "G": "goal"})
    sizes = tuple(range(2, 65))
    n_actions = 4
    knowledge_codes = TILE_CODES
    tile_knowledge = MappingProxyType({"S": "frozen", "F": "frozen", "H": "hole", "G": "goal"})
    env_ids = ("RandomisedFrozenLake-v0",)
    free_tile = "F"
    set_names = PLAIN_SETS + SYMMETRIC_SETS
    #: bumped when the generator, the rules, the knowledge rule or the conditional sampler change
    version = 1

    def __init__(self, p: float = 0.8, schedule: str = "thesis", reward: str = "sparse", is_slippery: bool = True,
                 max_steps: int | None = None) -> None:
        if not 0.0 < float(p) <= 1.0:
            raise ValueError(f"p is {p}; the probability of a frozen tile must be in (0, 1]")
        if schedule not in ("thesis", "fixed"):
            raise ValueError(f"unknown schedule {schedule!r}; expected 'thesis' or 'fixed'")
        if reward not in REWARDS:
            raise ValueError(f"unknown reward {reward!r}; expected one of {REWARDS}")
        if max_steps is not None and (isinstance(max_steps, bool) or int(max_steps) < 1):
            raise ValueError(f"max_steps is {max_steps!r}; expected None or at least 1")
        self.p, self.schedule, self.reward = float(p), schedule, reward
        self.is_slippery = bool(is_slippery)
        self._max_steps = None if max_steps is None else int(max_steps)

    def params(self) -> dict[str, Any]:
        return {"p": self.p, "schedule": self.schedule, "reward": self.reward, "is_slippery": self.is_slippery,
                "max_steps": self._max_steps}

    # --- layouts -----------------------------------------------------------------------------------------
    def generate(self, size: int, seed: int | Sequence[int]) -> Layout:
        return generate_map(self.check_size(size), self.p, np.random.default_rng(seed), self.schedule)

    def check_layout(self, layout: Sequence[str] | str) -> Layout:
        rows = super().check_layout(layout)
        try:
            return validate_map(rows)
        except ValueError as err:
            raise ValueError(f"task family {self.name!r}: {err}") from None

    def symmetries(self, layout: Layout) -> tuple[Layout, ...]:
        return (layout, transpose(layout))

    def _own_generator(self) -> bool:
        """Whether layouts come from this class's generator (a subclass with its own has other sets and counts)."""
        return type(self).generate is FrozenLakeFamily.generate

    def n_layouts(self, size: int) -> int | None:
        size = self.check_size(size)
        if not self._own_generator():
            return super().n_layouts(size)
        return len(_classes(size)) if size <= COUNTED_UP_TO else None

    def all_layouts(self, size: int) -> list[Layout]:
        size = self.check_size(size)
        if size > MAX_ENUMERATION_SIZE or not self._own_generator():
            return super().all_layouts(size)
        return list(_classes(size)) if size <= COUNTED_UP_TO else [
            m for m in all_valid_maps(size) if layout_id(m) <= layout_id(transpose(m))]

    def set_key(self, name: str) -> Callable[[Layout], str]:
        return self.canonical_id if name in SYMMETRIC_SETS else layout_id

    def set_seed(self, size: int, name: str, index: int) -> int | Sequence[int]:
        if name == ALL:
            return int(index)
        return [SALT, int(size), SEED_STARTS[name.removesuffix("_sym")] + int(index)]

    def layout_set(self, size: int, name: str, n: int, exclude=()) -> list[Layout]:
        if name in PLAIN_SETS and self._own_generator() and (self.p, self.schedule) == (0.8, "thesis") \
                and self.is_split(size):
            # the published sets, as envs.map_sets names them
            return map_set(size, name, n, exclude=[layout_id(self.check_layout(x)) for x in exclude])
        return super().layout_set(size, name, n, exclude)

    # --- rules --------------------------------------------------------------------------------------------
    def max_steps(self, size: int) -> int:
        return default_max_steps(self.check_size(size)) if self._max_steps is None else self._max_steps

    def _build_model(self, layouts: list[Layout]) -> SparseModel:
        m = build_model(layouts, self.is_slippery)
        lay = np.arange(m.n_maps)[:, None, None, None]
        reach_goal = m.goal[lay, m.outcomes] & ~m.terminal[:, :, None, None]
        return SparseModel(
            family=self.name, layout_ids=tuple(m.map_ids), next_states=m.outcomes,
            probs=np.full(m.outcomes.shape, 1.0 / 3.0), rewards=reach_goal.astype(np.float64),
            terminal=m.terminal, success=m.goal, start=m.start.astype(np.int64),
            step_scale=step_rewards(self.reward, m.size, self.max_steps(m.size)))

    def knowledge(self, size: int, n_runs: int = 1) -> KnowledgeTracker:
        return KnowledgeTracker(self.check_size(size) ** 2, n_runs, assume_goal=True, start=0)

    def assumed_layout(self, codes: np.ndarray, size: int) -> Layout:
        """The map of known tiles with unknown ones frozen (S on cell 0), as the yardstick plans on it."""
        size = self.check_size(size)
        codes = np.asarray(codes)
        if codes.shape != (size * size,) or codes.min() < 0 or codes.max() > UNKNOWN:
            raise ValueError(f"task family {self.name!r}: knowledge codes must be [{size * size}] in 0..{UNKNOWN}; "
                             f"got shape {codes.shape}")
        return _letters(np.where(codes == UNKNOWN, FROZEN, codes), size, check=False)

    # --- envs ---------------------------------------------------------------------------------------------
    def make_env(self, layout: Sequence[str] | str, **kwargs: Any) -> gym.Env:
        """``gym.make("RandomisedFrozenLake-v0", desc=layout, ...)`` with the family's reward, slip and limit.

        The env carries the family as its ``family`` attribute (the id is FrozenLake's for every subclass), so
        ``GANQLearning(env, prior=<path>)`` finds a subclass's family from the env.

        :param layout: the map.
        :param kwargs: more arguments of ``gym.make`` (``render_mode``, ...).
        """
        import gan_transfer  # noqa: F401  (registers the id)

        rows = self.check_layout(layout)
        kwargs.setdefault("max_episode_steps", self.max_steps(len(rows)))
        env = gym.make(self.env_ids[0], desc=list(rows), reward=self.reward, is_slippery=self.is_slippery, **kwargs)
        env.family = self
        return env

    def conditional_sampler(self, size: int) -> ConditionalSampler | None:
        """Posterior draws of maps: known tiles kept, unknown ones frozen with ``p``, redrawn until connected.

        ``None`` for a subclass with its own generator (independent tiles are not its prior).

        Exact for ``schedule="fixed"`` (independent tiles conditioned on connectivity); for ``"thesis"`` it
        ignores the schedule's rise of ``p`` (see :mod:`gan_transfer.engine.posterior_sampling`). After
        :data:`MAX_TRIES` rejected draws a run gets its "unknown = frozen" map.
        """
        size = self.check_size(size)
        if not self._own_generator():
            return None
        n_cells, p = size * size, self.p

        def sample(codes: np.ndarray, rng: np.random.Generator) -> list[Layout]:
            codes = np.asarray(codes)
            if codes.ndim != 2 or codes.shape[1] != n_cells or codes.min() < 0 or codes.max() > UNKNOWN:
                raise ValueError(f"knowledge codes must be [n, {n_cells}] in 0..{UNKNOWN}; got {codes.shape}")
            out = []
            for row in codes:
                known = row.astype(np.int8).copy()
                known[0] = FROZEN
                known[-1] = GOAL if known[-1] == UNKNOWN else known[-1]
                unknown = known == UNKNOWN
                rows = None
                for _ in range(MAX_TRIES):
                    rows = _letters(np.where(unknown, np.where(rng.random(n_cells) < p, FROZEN, HOLE), known), size)
                    if rows is not None:
                        break
                out.append(rows or _letters(np.where(unknown, FROZEN, known), size, check=False))
            return out

        return sample


def _letters(board: np.ndarray, size: int, check: bool = True) -> Layout | None:
    """The map of tile codes (S on cell 0), or ``None`` if it is not a valid map."""
    letters = np.where(board == HOLE, "H", np.where(board == GOAL, "G", "F"))
    letters[0] = "S"
    rows = tuple("".join(letters[i * size:(i + 1) * size]) for i in range(size))
    return rows if not check or is_valid_map(rows) else None
