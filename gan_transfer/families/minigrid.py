"""MiniGrid's generated families (``minigrid==3.3.0``): LavaCrossing, SimpleCrossing and LavaGap.

Each MiniGrid id is one family (:data:`MINIGRID_IDS`). A layout is drawn by MiniGrid's own generator:
``generate(size, seed)`` resets MiniGrid's env with that seed and reads its grid, so a layout is exactly what
``gym.make("MiniGrid-LavaCrossingS9N2-v0").reset(seed=seed)`` draws (set ``name``'s draw ``i`` is seed
``SET_STARTS[name] + i``). Its tiles: ``W`` wall, ``F`` floor, ``L`` lava, ``G`` goal, ``S`` the start cell
(floor; the agent starts there facing east). Rows are MiniGrid's ``y``, columns its ``x``.

The tabular task (:mod:`gan_transfer.families.minigrid_env` is its env): a state is the agent's cell and
direction, ``(y * size + x) * 4 + direction`` (MiniGrid's directions: 0 east, 1 south, 2 west, 3 north); the
actions are MiniGrid's first three, 0 turn left, 1 turn right, 2 forward. The exact model, read from the grid:
turning changes the direction; forward into a wall stays put; forward onto lava ends the episode with 0;
forward onto the goal ends it with MiniGrid's ``1 - 0.9 * step_count / max_steps`` (the model's reward 1 times
its ``step_scale``); MiniGrid truncates at its ``max_steps`` (``4 * size**2``). Every layout is deterministic.
The families have no symmetry (the agent always starts facing east). LavaGap S5/S6/S7 have 3, 8 and 15 layouts
and LavaCrossingS9N1/SimpleCrossingS9N1 42: unsplit; the rest are split.
"""

from __future__ import annotations

from collections.abc import Sequence
from types import MappingProxyType
from typing import Any

import gymnasium as gym
import numpy as np

from gan_transfer.families.base import ConditionalSampler, Layout, TaskFamily, layout_id
from gan_transfer.families.minigrid_knowledge import KNOWLEDGE_CODES, CellKnowledge
from gan_transfer.families.sparse_model import SparseModel

#: family name -> (MiniGrid's id, grid side)
MINIGRID_IDS: MappingProxyType[str, tuple[str, int]] = MappingProxyType({
    **{f"LavaCrossing{v}": (f"MiniGrid-LavaCrossing{v}-v0", int(v[1:v.index("N")]))
       for v in ("S9N1", "S9N2", "S9N3", "S11N5")},
    **{f"SimpleCrossing{v}": (f"MiniGrid-SimpleCrossing{v}-v0", int(v[1:v.index("N")]))
       for v in ("S9N1", "S9N2", "S9N3", "S11N5")},
    **{f"LavaGapS{s}": (f"MiniGrid-LavaGapS{s}-v0", s) for s in (5, 6, 7)},
})
#: distinct layouts of the families that have few (the rest have hundreds or more); checked by the tests
N_LAYOUTS: MappingProxyType[str, int] = MappingProxyType({
    "LavaGapS5": 3, "LavaGapS6": 8, "LavaGapS7": 15, "LavaCrossingS9N1": 42, "SimpleCrossingS9N1": 42})
#: MiniGrid's direction vectors (dx, dy): east, south, west, north
DIRECTIONS = np.array([(1, 0), (0, 1), (-1, 0), (0, -1)])
LEFT, RIGHT, FORWARD = 0, 1, 2
N_DIRECTIONS = 4
_LETTERS = {"wall": "W", "lava": "L", "goal": "G"}


def state_of(x: int, y: int, direction: int, size: int) -> int:
    """The tabular state of an agent at MiniGrid's ``(x, y)`` facing ``direction``."""
    return (int(y) * size + int(x)) * N_DIRECTIONS + int(direction)


class MiniGridFamily(TaskFamily):
    """One of MiniGrid's generated families, by name (a key of :data:`MINIGRID_IDS`).

    :param name: e.g. ``"LavaCrossingS9N2"``.
    """

    tiles = MappingProxyType({"S": "start (floor)", "F": "floor", "W": "wall", "L": "lava", "G": "goal"})
    n_actions = 3
    knowledge_codes = KNOWLEDGE_CODES
    tile_knowledge = MappingProxyType({"S": "floor", "F": "floor", "W": "wall", "L": "lava", "G": "goal"})
    free_tile = "F"
    #: bumped when the layouts read from MiniGrid, the rules, the knowledge rule or minigrid_sampler.py change
    version = 1

    def __init__(self, name: str) -> None:
        if name not in MINIGRID_IDS:
            raise ValueError(f"unknown MiniGrid family {name!r}; expected one of {sorted(MINIGRID_IDS)}")
        self.name = name
        self.minigrid_id, size = MINIGRID_IDS[name]
        self.sizes = (size,)
        self.env_ids = (f"gan_transfer/{name}-v0",)
        self._generator: Any = None  # MiniGrid's env, made when the first layout is drawn
        self._seeds: dict[str, int] = {}  # layout id -> a seed that draws it

    def params(self) -> dict[str, Any]:
        import minigrid

        return {"minigrid_id": self.minigrid_id, "minigrid_version": minigrid.__version__}

    def _minigrid_env(self) -> Any:
        if self._generator is None:
            import minigrid  # noqa: F401  (registers MiniGrid's ids)

            self._generator = gym.make(self.minigrid_id).unwrapped
        return self._generator

    # --- layouts -----------------------------------------------------------------------------------------
    def generate(self, size: int, seed: int | Sequence[int]) -> Layout:
        self.check_size(size)
        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
            raise ValueError(f"task family {self.name!r}: MiniGrid seeds are non-negative integers; got {seed!r}")
        env = self._minigrid_env()
        env.reset(seed=int(seed))
        layout = read_layout(env)
        self._seeds.setdefault(layout_id(layout), int(seed))
        return layout

    def n_layouts(self, size: int) -> int | None:
        self.check_size(size)
        return N_LAYOUTS.get(self.name)

    def seed_of(self, layout: Sequence[str] | str) -> int:
        """A seed that draws the layout (one this family object drew, or found by :meth:`layout_set`)."""
        key = layout_id(self.check_layout(layout))
        if key not in self._seeds:
            raise ValueError(f"task family {self.name!r}: this layout was not drawn by this family object; "
                             "MiniGrid's env is built from a seed: pass seed=")
        return self._seeds[key]

    # --- rules --------------------------------------------------------------------------------------------
    def n_states(self, size: int) -> int:
        return self.check_size(size) ** 2 * N_DIRECTIONS

    def max_steps(self, size: int) -> int:
        self.check_size(size)
        return int(self._minigrid_env().max_steps)

    def _build_model(self, layouts: list[Layout]) -> SparseModel:
        size = len(layouts[0])
        for rows in layouts:
            if rows[1][1] != "S" or "".join(rows).count("S") != 1:
                raise ValueError(f"task family {self.name!r}: a layout needs one start S at x=1, y=1")
        cells = np.array([[list(r) for r in rows] for rows in layouts])  # [L, y, x]
        n_layouts = len(layouts)
        y, x, d = np.meshgrid(np.arange(size), np.arange(size), np.arange(N_DIRECTIONS), indexing="ij")
        here = (y * size + x) * N_DIRECTIONS
        fx, fy = x + DIRECTIONS[d, 0], y + DIRECTIONS[d, 1]
        inside = (fx >= 0) & (fx < size) & (fy >= 0) & (fy < size)
        front = cells[:, np.clip(fy, 0, size - 1), np.clip(fx, 0, size - 1)]  # [L, y, x, d]
        blocked = (front == "W") | ~inside
        moved = (np.clip(fy, 0, size - 1) * size + np.clip(fx, 0, size - 1)) * N_DIRECTIONS + d
        forward = np.where(blocked, here + d, moved)
        n_states = size * size * N_DIRECTIONS
        next_states = np.empty((n_layouts, n_states, self.n_actions, 1), dtype=np.int64)
        next_states[:, :, LEFT, 0] = np.broadcast_to((here + (d - 1) % N_DIRECTIONS).reshape(-1), (n_layouts, n_states))
        next_states[:, :, RIGHT, 0] = np.broadcast_to((here + (d + 1) % N_DIRECTIONS).reshape(-1),
                                                      (n_layouts, n_states))
        next_states[:, :, FORWARD, 0] = forward.reshape(n_layouts, n_states)
        cell_of_state = np.repeat(cells.reshape(n_layouts, size * size), N_DIRECTIONS, axis=1)
        terminal = np.isin(cell_of_state, ["L", "G"])
        success = cell_of_state == "G"
        rewards = np.zeros(next_states.shape)
        lay = np.arange(n_layouts)[:, None]
        rewards[:, :, FORWARD, 0] = success[lay, next_states[:, :, FORWARD, 0]] & ~terminal
        max_steps = self.max_steps(size)
        t = np.arange(1, max_steps + 1, dtype=np.float64)
        return SparseModel(
            family=self.name, layout_ids=tuple(layout_id(r) for r in layouts), next_states=next_states,
            probs=np.ones(next_states.shape), rewards=rewards, terminal=terminal, success=success,
            start=np.full(n_layouts, state_of(1, 1, 0, size), dtype=np.int64),
            step_scale=1 - 0.9 * (t / max_steps))

    def knowledge(self, size: int, n_runs: int = 1) -> CellKnowledge:
        return CellKnowledge(self.check_size(size), n_runs)

    def conditional_sampler(self, size: int) -> ConditionalSampler | None:
        """The exact sampler of :mod:`gan_transfer.families.minigrid_sampler` (an enumeration of the generator).

        Its ``marginals(codes)`` gives the exact posterior marginals of the cells.
        """
        from gan_transfer.families.minigrid_sampler import minigrid_sampler

        return minigrid_sampler(self.name, self.check_size(size))

    def assumed_layout(self, codes: np.ndarray, size: int) -> Layout:
        """The grid of known cells with unknown ones empty floor (S on the start cell), as the yardstick plans on it."""
        size = self.check_size(size)
        codes = np.asarray(codes)
        if codes.shape != (size * size,) or codes.min() < 0 or codes.max() >= len(KNOWLEDGE_CODES):
            raise ValueError(f"task family {self.name!r}: knowledge codes must be [{size * size}] in "
                             f"0..{len(KNOWLEDGE_CODES) - 1}; got shape {codes.shape}")
        letters = np.array(list("FWLGF"))[codes.astype(np.int64)]  # floor, wall, lava, goal, unknown -> floor
        letters[size + 1] = "S"
        return tuple("".join(letters[i * size:(i + 1) * size]) for i in range(size))

    # --- envs ---------------------------------------------------------------------------------------------
    def make_env(self, layout: Sequence[str] | str, seed: int | None = None, **kwargs: Any) -> gym.Env:
        """The wrapped MiniGrid env of a layout, pinned to it (``gym.make(env_ids[0], layout_seed=...)``).

        :param layout: the layout.
        :param seed: a seed that draws it (default: the one this family object drew it with).
        :param kwargs: more arguments of ``gym.make`` (``render_mode``).
        """
        rows = self.check_layout(layout)
        seed = self.seed_of(rows) if seed is None else int(seed)
        if self.generate(len(rows), seed) != rows:
            raise ValueError(f"task family {self.name!r}: seed {seed} draws another layout than the one given")
        from gan_transfer.families.registration import register_envs

        register_envs()
        return gym.make(self.env_ids[0], layout_seed=seed, **kwargs)


def read_layout(env: Any) -> Layout:
    """The layout of a reset MiniGrid env: its grid's walls, lava and goal, ``S`` where the agent starts.

    :param env: MiniGrid's env (``.unwrapped``), just reset.
    :raises ValueError: for a tile type outside walls, lava, goal and floor, or an agent not facing east.
    """
    grid = env.grid
    rows = []
    for y in range(grid.height):
        row = []
        for x in range(grid.width):
            cell = grid.get(x, y)
            if cell is None:
                row.append("F")
            elif cell.type in _LETTERS:
                row.append(_LETTERS[cell.type])
            else:
                raise ValueError(f"MiniGrid tile {cell.type!r} at x={x}, y={y} is not a tile of these families")
        rows.append(row)
    ax, ay = (int(v) for v in env.agent_pos)
    if int(env.agent_dir) != 0 or rows[ay][ax] != "F":
        raise ValueError("MiniGrid's agent must start on a floor cell facing east")
    rows[ay][ax] = "S"
    return tuple("".join(r) for r in rows)
