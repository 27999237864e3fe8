"""The task-family contract: what every stage of the package needs from a family of tasks.

A *task family* is a generator of layouts with its parameters (FrozenLake maps of independent holes is one;
MiniGrid's ``LavaCrossingS9N2`` and ``LavaCrossingS9N3`` are two). A family:

- draws a *layout* (a square grid of the family's tile letters, a tuple of row strings whose id is the rows
  joined) from a seed, at each size it supports (:meth:`TaskFamily.generate`);
- names train / validation / test sets of layouts (:meth:`TaskFamily.layout_set`): set ``name`` at a size is
  the distinct layouts of a documented seed range, deduplicated by content and by the family's symmetries
  (:meth:`TaskFamily.symmetries`). A family with fewer than :data:`MIN_SPLIT_LAYOUTS` distinct layouts at a
  size is *unsplit* there: it has no three sets, and is evaluated on all of its layouts (set ``"all"``);
- gives the rules of the world for a list of layouts, as a sparse exact tabular model
  (:meth:`TaskFamily.exact_model`, a :class:`~gan_transfer.families.sparse_model.SparseModel`, checked), which
  :mod:`gan_transfer.families.exact` evaluates exactly for every family;
- says what an agent learns of its layout from one of its own transitions, never by reading the layout
  (:meth:`TaskFamily.knowledge`, a :class:`Knowledge` tracker);
- makes a gymnasium env for a layout (:meth:`TaskFamily.make_env`) and names its registered ids;
- optionally, draws layouts consistent with what an agent knows (:meth:`TaskFamily.conditional_sampler`);
- declares a :attr:`TaskFamily.version`, and is named everywhere by :meth:`TaskFamily.describe`, its identity
  (:mod:`gan_transfer.families.identity`): never by the bytes of its source file.

A family that breaks the contract (a layout of the wrong shape, an unknown tile, an unsupported size, a model
whose rows do not sum to 1, a start that cannot reach a goal) gets a ``ValueError`` naming the family and the
broken rule, before any work.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable, Iterable, Mapping, Sequence
from types import MappingProxyType
from typing import Any, Protocol, runtime_checkable

import gymnasium as gym
import numpy as np

from gan_transfer.families.sparse_model import SparseModel

Layout = tuple[str, ...]

#: Seeds available to one set.
SET_RANGE = 1_000_000
#: Start of each set's seed range (disjoint: training, validation where settings are chosen, test where
#: results are reported).
SET_STARTS: MappingProxyType[str, int] = MappingProxyType({"train": 0, "validation": SET_RANGE, "test": 2 * SET_RANGE})
#: Fewest distinct layouts at a size for a family to be split into three sets (20 each at least).
MIN_SPLIT_LAYOUTS = 60
#: Name of the one set of an unsplit family: every distinct layout.
ALL = "all"
#: Draws per wanted layout after which :meth:`TaskFamily.layout_set` gives up on a small family.
_DRAWS_PER_LAYOUT = 50

#: A conditional sampler: ``(knowledge codes [n, n_cells], rng) -> n layouts`` consistent with the knowledge.
ConditionalSampler = Callable[[np.ndarray, np.random.Generator], list[Layout]]


@runtime_checkable
class Knowledge(Protocol):
    """What ``n_runs`` agents know of their layouts' cells, learnt from their own transitions only.

    ``codes[run, cell]`` is an index into the family's :attr:`TaskFamily.knowledge_codes` (the last one is
    ``"unknown"``). :class:`gan_transfer.envs.knowledge.KnowledgeTracker` is FrozenLake's.
    """

    codes: np.ndarray

    def reset(self, runs: np.ndarray | None = None) -> None:
        """Forget everything (of ``runs``, default all), keeping only the family's assumptions."""

    def observe(self, states: np.ndarray | int, next_states: np.ndarray | int, rewards: np.ndarray | float,
                terminated: np.ndarray | bool, runs: np.ndarray | None = None) -> np.ndarray:
        """Learn from one transition of each run; return ``[n]`` whether the run learnt something new."""

    def one_hot(self) -> np.ndarray:
        """``[n_runs, n_cells, n_codes]`` float32 one-hot knowledge."""


def layout_id(layout: Sequence[str]) -> str:
    """The id of a layout: its rows joined."""
    return "".join(layout)


class TaskFamily(ABC):
    """A family of tasks: layouts, their named sets, the exact rules, the knowledge rule, envs.

    Subclasses set the class attributes and implement :meth:`generate`, :meth:`_build_model`,
    :meth:`knowledge` and :meth:`make_env`; the rest has working defaults.

    :cvar name: the family's name (``"FrozenLake"``, ``"LavaCrossingS9N2"``).
    :cvar tiles: tile letter -> meaning.
    :cvar sizes: the layout sides the family supports.
    :cvar n_actions: actions of the tabular task.
    :cvar knowledge_codes: names of the knowledge codes, ``"unknown"`` last.
    :cvar tile_knowledge: tile letter -> the name of the knowledge code an agent that knew the cell holds (what
        :mod:`gan_transfer.families.sampling` checks every conditional draw against); empty: not stated.
    :cvar env_ids: the gymnasium ids registered for the family (``gym.make(id, ...)``).
    :cvar free_tile: the tile an unknown cell is assumed to be when planning on knowledge (the model-based
        yardstick's "free" tile: FrozenLake's frozen ``F``, MiniGrid's empty floor ``F``); empty: not stated.
    :cvar version: the family's version, a positive integer in its identity (:meth:`describe`). **Bump it when
        its generator, its rules (the exact model, the env, the step limit, the rewards), its knowledge rule or
        its conditional sampler change** what any stage computes; leave it when only comments, names or speed
        change. A bump changes every configuration hash of the family (its results are recomputed) and makes a
        tuned record, dataset or layout prior of the old version an error naming both identities; a generator
        change that is not declared still shows in the identity's digest of drawn layouts, the other changes
        do not.
    """

    name: str = ""
    tiles: Mapping[str, str] = MappingProxyType({})
    sizes: tuple[int, ...] = ()
    n_actions: int = 0
    knowledge_codes: tuple[str, ...] = ()
    tile_knowledge: Mapping[str, str] = MappingProxyType({})
    env_ids: tuple[str, ...] = ()
    free_tile: str = ""
    version: int = 1
    #: the sets :meth:`layout_set` names
    set_names: tuple[str, ...] = tuple(SET_STARTS)

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.name!r})"

    def params(self) -> dict[str, Any]:
        """The generator's and the task's parameters (JSON-serialisable); default none."""
        return {}

    def describe(self) -> dict[str, Any]:
        """The family's identity, what names it in a config, its hash, a tuned record, a dataset and a prior.

        Its name, class (``module.qualname``; ``file:qualname`` for a class of a family file), :meth:`params`,
        :attr:`version`, ``layouts_sha256`` (the sha256 of the layouts :meth:`generate` draws from seeds 0-3 at
        each supported size up to 16, its smallest size if none is) and ``sampler`` (which class's
        :meth:`conditional_sampler` it uses), as plain JSON data (:func:`gan_transfer.families.identity.identity`;
        computed once per object and parameters). No file's bytes: a comment changes nothing.
        """
        from gan_transfer.families.identity import identity

        return identity(self)

    # --- layouts -----------------------------------------------------------------------------------------
    def check_size(self, size: int) -> int:
        """The size, checked against :attr:`sizes`."""
        if isinstance(size, bool) or not isinstance(size, (int, np.integer)) or int(size) not in self.sizes:
            raise ValueError(f"task family {self.name!r} supports sizes {list(self.sizes)}; got {size!r}")
        return int(size)

    def check_layout(self, layout: Sequence[str] | str) -> Layout:
        """A layout (rows, or a square id string) checked and normalised to a tuple of rows.

        :raises ValueError: naming the family and the rule: not square, unsupported size, unknown tile.
        """
        if isinstance(layout, str):
            side = int(round(len(layout) ** 0.5))
            if side * side != len(layout):
                raise ValueError(f"task family {self.name!r}: layout id of length {len(layout)} is not square")
            layout = [layout[i * side:(i + 1) * side] for i in range(side)]
        rows = tuple(str(r) for r in layout)
        if not rows or any(len(r) != len(rows) for r in rows):
            raise ValueError(f"task family {self.name!r}: a layout must be a square grid of rows; got "
                             f"{len(rows)} rows of lengths {sorted({len(r) for r in rows})}")
        self.check_size(len(rows))
        bad = set("".join(rows)) - set(self.tiles)
        if bad:
            raise ValueError(f"task family {self.name!r}: unknown tile types {sorted(bad)}; "
                             f"the family's tiles are {sorted(self.tiles)}")
        return rows

    @abstractmethod
    def generate(self, size: int, seed: int | Sequence[int]) -> Layout:
        """Draw one layout of a size from a seed (the same seed gives the same layout)."""

    def n_layouts(self, size: int) -> int | None:
        """How many distinct layouts (up to symmetry) the family has at a size, when that is known and small.

        ``None`` (the default): many, or not counted. A family with a count below :data:`MIN_SPLIT_LAYOUTS` is
        unsplit at that size.
        """
        return None

    def is_split(self, size: int) -> bool:
        """Whether the family has train / validation / test sets at a size (else only :data:`ALL`)."""
        count = self.n_layouts(self.check_size(size))
        return count is None or count >= MIN_SPLIT_LAYOUTS

    def symmetries(self, layout: Layout) -> tuple[Layout, ...]:
        """The layout's images under the family's symmetries (identity first); default: none but identity.

        Two layouts related by a symmetry are one task for every stage (same values, same lessons).
        """
        return (layout,)

    def canonical_id(self, layout: Sequence[str] | str) -> str:
        """The id that represents the layout's symmetry class: the least id among its images."""
        return min(layout_id(img) for img in self.symmetries(self.check_layout(layout)))

    def set_key(self, name: str) -> Callable[[Layout], str]:
        """The key a set deduplicates by (default :meth:`canonical_id`: content and symmetry)."""
        return self.canonical_id

    def set_seed(self, size: int, name: str, index: int) -> int | Sequence[int]:
        """The seed of draw ``index`` of set ``name``: ``SET_STARTS[name] + index`` (``"all"``: ``index``)."""
        return (0 if name == ALL else SET_STARTS[name]) + int(index)

    def _check_set(self, size: int, name: str, n: int) -> None:
        size = self.check_size(size)
        split = self.is_split(size)
        if name == ALL:
            return
        if name not in self.set_names:
            raise ValueError(f"task family {self.name!r}: unknown set {name!r}; expected one of "
                             f"{[*self.set_names, ALL]}")
        if not split:
            raise ValueError(f"task family {self.name!r} has only {self.n_layouts(size)} distinct layouts at size "
                             f"{size}, too few for train / validation / test sets (fewer than {MIN_SPLIT_LAYOUTS}):"
                             f" it is unsplit, evaluated on set {ALL!r} (all_layouts)")
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or not 0 <= n <= SET_RANGE:
            raise ValueError(f"n is {n!r}; expected an integer in 0..{SET_RANGE}")

    def layout_set(self, size: int, name: str, n: int, exclude: Iterable[str | Sequence[str]] = ()) -> list[Layout]:
        """The first ``n`` distinct layouts of set ``name``, in seed order, deduplicated by content and symmetry.

        :param size: layout side.
        :param name: one of :attr:`set_names`, or ``"all"`` on an unsplit family (``n`` is then ignored).
        :param n: layouts wanted.
        :param exclude: layouts or ids never returned, nor any of their symmetric images (e.g. the training set
            when drawing a held-out one: seed ranges are disjoint, contents need not be).
        :return: ``n`` layouts with distinct canonical ids.
        :raises ValueError: if the set's seed range cannot give ``n`` distinct layouts.
        """
        from gan_transfer.families.layout_bounds import check_drawn, check_wanted, max_layouts

        self._check_set(size, name, n)
        if name == ALL:
            return self.all_layouts(size)
        check_wanted(self, size, name, n)  # counted before any draw
        dedupe = self.set_key(name)
        banned = {dedupe(self.check_layout(x)) for x in exclude}
        # once as many distinct layouts were met (kept or excluded) as the family has, no draw can add one: the hunt
        # stops there instead of drawing the whole seed range (minutes) before its error; results are unchanged
        bound = max_layouts(self, size) if dedupe == self.canonical_id else None
        seen: set[str] = set()
        met: set[str] = set()
        out: list[Layout] = []
        for i in range(SET_RANGE):
            if len(out) == n:
                return out
            seed = self.set_seed(size, name, i)
            layout = check_drawn(self, self.generate(size, seed), size, seed)
            key = dedupe(layout)
            met.add(key)
            if key not in seen and key not in banned:
                seen.add(key)
                out.append(layout)
            if i > _DRAWS_PER_LAYOUT * max(n, 1) and len(out) < n // 2:
                break
            if bound is not None and len(met) >= bound:
                break
        if len(out) < n:
            raise ValueError(f"task family {self.name!r}: set {name!r} at size {size} holds only {len(out)} "
                             f"distinct layouts (asked {n})")
        return out

    def all_layouts(self, size: int) -> list[Layout]:
        """Every distinct layout (up to symmetry) of a family whose :meth:`n_layouts` is known, in seed order.

        :raises ValueError: when the count is not known, or the generator does not reach it (a broken count).
        """
        size = self.check_size(size)
        count = self.n_layouts(size)
        if count is None:
            raise ValueError(f"task family {self.name!r} does not count its layouts at size {size}; "
                             "draw named sets with layout_set instead")
        seen: set[str] = set()
        out: list[Layout] = []
        from gan_transfer.families.layout_bounds import check_drawn

        for i in range(_DRAWS_PER_LAYOUT * count * 4):
            seed = self.set_seed(size, ALL, i)
            layout = check_drawn(self, self.generate(size, seed), size, seed)
            key = self.canonical_id(layout)
            if key not in seen:
                seen.add(key)
                out.append(layout)
                if len(out) == count:
                    return out
        raise ValueError(f"task family {self.name!r} claims {count} distinct layouts at size {size}, "
                         f"but its generator gave {len(out)}")

    # --- rules --------------------------------------------------------------------------------------------
    def n_states(self, size: int) -> int:
        """States of the tabular task at a size (default: cells, ``size * size``)."""
        return self.check_size(size) ** 2

    @abstractmethod
    def max_steps(self, size: int) -> int:
        """The episode's step limit at a size."""

    @abstractmethod
    def _build_model(self, layouts: list[Layout]) -> SparseModel:
        """The model of checked layouts of one size (checked by :meth:`exact_model`)."""

    def exact_model(self, layouts: Sequence[Sequence[str] | str]) -> SparseModel:
        """The checked sparse exact model of layouts of one size.

        :param layouts: the layouts (rows or ids), one size.
        :return: the model; :mod:`gan_transfer.families.exact` evaluates it.
        """
        if isinstance(layouts, str) or not len(layouts):
            raise ValueError(f"task family {self.name!r}: give a non-empty list of layouts")
        rows = [self.check_layout(x) for x in layouts]
        sizes = sorted({len(r) for r in rows})
        if len(sizes) != 1:
            raise ValueError(f"task family {self.name!r}: layouts of several sizes {sizes} in one model")
        model = self._build_model(rows)
        if model.family != self.name:
            raise ValueError(f"task family {self.name!r}: its model names the family {model.family!r}")
        return model.check()

    @abstractmethod
    def knowledge(self, size: int, n_runs: int = 1) -> Knowledge:
        """A fresh knowledge tracker for ``n_runs`` agents on layouts of a size."""

    def assumed_layout(self, codes: np.ndarray, size: int) -> Layout:
        """The layout an agent plans on from its knowledge: known cells as known, unknown ones :attr:`free_tile`.

        What the model-based yardstick plans on (the family's rules on this layout).

        :param codes: ``[size * size]`` one agent's knowledge codes (:attr:`knowledge_codes`).
        :param size: the layout's side.
        :raises ValueError: the default: the family does not say how to plan on knowledge (override this and
            set :attr:`free_tile`).
        """
        raise ValueError(f"task family {self.name!r} does not say what an unknown cell is assumed to be: the "
                         "model-based planner needs its free_tile and assumed_layout")

    # --- envs ---------------------------------------------------------------------------------------------
    @abstractmethod
    def make_env(self, layout: Sequence[str] | str, **kwargs: Any) -> gym.Env:
        """A gymnasium env of one layout, its observations the model's states and its actions the model's."""

    def conditional_sampler(self, size: int) -> ConditionalSampler | None:
        """Draws of layouts consistent with knowledge codes (posterior sampling's prior), or ``None``."""
        return None
