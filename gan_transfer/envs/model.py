"""The known-MDP view of FrozenLake maps: transition tensors, exact evaluation, exact optimum.

Transitions follow gymnasium's ``FrozenLakeEnv`` rules exactly (slippery: the intended move and
each perpendicular move with probability 1/3; moves into a wall stay put; H and G are absorbing and
end the episode). Every quantity here is computed exactly by propagating probability mass over
(state, step), never by sampling. All functions take many maps at once (one size per call).
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from gan_transfer.envs.maps import Map, map_id, validate_map
from gan_transfer.ties import settle_ties

N_ACTIONS = 4
LEFT, DOWN, RIGHT, UP = 0, 1, 2, 3
REWARDS = ("sparse", "inverse_steps")
#: Steps per map side in the default step limit (:func:`default_max_steps`).
STEPS_PER_SIDE = 25


def default_max_steps(size: int) -> int:
    """The default step limit of an ``n x n`` map: ``25 n`` steps.

    100 on 4x4 and 200 on 8x8 (gymnasium's ``FrozenLake-v1`` and ``FrozenLake8x8-v1``), 300 on 12x12. It is
    the limit of ``gym.make("RandomisedFrozenLake-v0", size=n)`` and of every exact evaluation, dataset and
    benchmark that is not given one.

    :param size: the map's side.
    :return: the step limit.
    """
    if isinstance(size, bool) or not isinstance(size, (int, np.integer)) or size < 2:
        raise ValueError(f"map size is {size!r}; expected an integer of at least 2")
    return STEPS_PER_SIDE * int(size)


@dataclass(frozen=True)
class MapModel:
    """Transition tensors of a batch of maps of one size.

    :param maps: the maps, in order.
    :param size: side of every map.
    :param is_slippery: whether moves slip.
    :param outcomes: ``[n_maps, n_states, 4, 3]`` the next state of each of the three equally likely
        outcomes of an action (all three equal when not slippery, or in a terminal state).
    :param transitions: ``[n_maps, n_states, 4, n_states]`` transition probabilities.
    :param terminal: ``[n_maps, n_states]`` whether a state is H or G.
    :param goal: ``[n_maps, n_states]`` whether a state is G.
    :param start: ``[n_maps]`` index of the S state.
    """

    maps: tuple[Map, ...]
    size: int
    is_slippery: bool
    outcomes: np.ndarray
    transitions: np.ndarray
    terminal: np.ndarray
    goal: np.ndarray
    start: np.ndarray

    @property
    def n_maps(self) -> int:
        return len(self.maps)

    @property
    def n_states(self) -> int:
        return self.size * self.size

    @property
    def map_ids(self) -> list[str]:
        return ["".join(m) for m in self.maps]


def _move(row: int, col: int, action: int, size: int) -> int:
    if action == LEFT:
        col = max(col - 1, 0)
    elif action == DOWN:
        row = min(row + 1, size - 1)
    elif action == RIGHT:
        col = min(col + 1, size - 1)
    else:
        row = max(row - 1, 0)
    return row * size + col


def _single_map_outcomes(rows: Map, is_slippery: bool) -> np.ndarray:
    size = len(rows)
    out = np.empty((size * size, N_ACTIONS, 3), dtype=np.int64)
    for row in range(size):
        for col in range(size):
            s = row * size + col
            for a in range(N_ACTIONS):
                if rows[row][col] in "HG":
                    out[s, a, :] = s
                elif is_slippery:
                    out[s, a, :] = [_move(row, col, b % 4, size) for b in (a - 1, a, a + 1)]
                else:
                    out[s, a, :] = _move(row, col, a, size)
    return out


_CACHE: OrderedDict[tuple, MapModel] = OrderedDict()
_CACHE_SIZE = 16


def build_model(maps: Sequence[Sequence[str] | str] | MapModel, is_slippery: bool = True) -> MapModel:
    """Build (or fetch from a small cache) the transition tensors of a list of maps.

    :param maps: maps of one size (rows or ids), or an already built :class:`MapModel`.
    :param is_slippery: slippery dynamics, as the env's ``is_slippery``.
    :return: the model; build it once and pass it in to skip validation and construction.
    """
    if isinstance(maps, MapModel):
        return maps
    if isinstance(maps, (str, bytes)) or (len(maps) > 0 and isinstance(maps[0], str) and len(maps[0]) == 1):
        raise ValueError("maps must be a list of maps; wrap a single map in a list")
    key = (tuple(map_id(m) for m in maps), bool(is_slippery))
    if key in _CACHE:
        _CACHE.move_to_end(key)
        return _CACHE[key]
    rows = tuple(validate_map(m) for m in maps)
    if not rows:
        raise ValueError("no maps given")
    sizes = {len(r) for r in rows}
    if len(sizes) != 1:
        raise ValueError(f"maps of several sizes in one call: {sorted(sizes)}; pass one size at a time")
    size = sizes.pop()
    n_states = size * size
    outcomes = np.stack([_single_map_outcomes(r, is_slippery) for r in rows])
    transitions = np.zeros((len(rows), n_states, N_ACTIONS, n_states))
    idx_m, idx_s, idx_a, _ = np.indices(outcomes.shape)
    np.add.at(transitions, (idx_m, idx_s, idx_a, outcomes), 1.0 / 3.0)
    letters = np.array([list("".join(r)) for r in rows])
    model = MapModel(
        maps=rows,
        size=size,
        is_slippery=bool(is_slippery),
        outcomes=outcomes,
        transitions=transitions,
        terminal=np.isin(letters, ["H", "G"]),
        goal=letters == "G",
        start=np.argmax(letters == "S", axis=1),
    )
    _CACHE[key] = model
    if len(_CACHE) > _CACHE_SIZE:
        _CACHE.popitem(last=False)
    return model


def step_rewards(reward: str, size: int, max_steps: int) -> np.ndarray:
    """Reward for reaching G at step t = 1 .. max_steps (index t-1): 1, or ``2(size-1)/t``."""
    if reward not in REWARDS:
        raise ValueError(f"unknown reward {reward!r}; expected one of {REWARDS}")
    t = np.arange(1, max_steps + 1, dtype=np.float64)
    if reward == "sparse":
        return np.ones_like(t)
    return 2.0 * (size - 1) / t


def _resolve_max_steps(max_steps: int | None, size: int) -> int:
    """The step limit given, checked, or the default of the size."""
    if max_steps is None:
        return default_max_steps(size)
    if int(max_steps) < 1:
        raise ValueError(f"max_steps is {max_steps}; expected at least 1")
    return int(max_steps)


def check_q_tables(q_tables: np.ndarray, n_states: int, n_tables: int | None = None) -> np.ndarray:
    """Validate Q-tables: float ``[n, n_states, 4]`` (or one ``[n_states, 4]``), finite."""
    q = np.asarray(q_tables, dtype=np.float64)
    if q.ndim == 2:
        q = q[None]
    if q.ndim != 3 or q.shape[1:] != (n_states, N_ACTIONS):
        raise ValueError(
            f"Q-tables have shape {np.shape(q_tables)}, expected (n, {n_states}, {N_ACTIONS}) "
            f"or ({n_states}, {N_ACTIONS})"
        )
    if n_tables is not None and q.shape[0] != n_tables:
        raise ValueError(f"got {q.shape[0]} Q-tables for {n_tables} maps; pass cross=True to evaluate every pair")
    if not np.all(np.isfinite(q)):
        raise ValueError("Q-tables contain NaN or infinite values")
    return q


def _greedy_return(
    model: MapModel, map_index: np.ndarray, policies: np.ndarray, rewards: np.ndarray
) -> np.ndarray:
    """Exact expected return of deterministic policies ``[k, n_states]`` on maps ``map_index[k]``."""
    k = len(map_index)
    s_idx = np.arange(model.n_states)
    p_pi = model.transitions[map_index[:, None], s_idx[None, :], policies]  # [k, S, S]
    p_pi = p_pi * (~model.terminal[map_index])[:, :, None]  # mass that reached H or G stops
    goal = model.goal[map_index].astype(np.float64)
    dist = np.zeros((k, 1, model.n_states))
    dist[np.arange(k), 0, model.start[map_index]] = 1.0
    total = np.zeros(k)
    for r_t in rewards:
        dist = dist @ p_pi
        total += r_t * (dist[:, 0, :] * goal).sum(axis=1)
    return total


def evaluate_greedy(
    maps: Sequence[Sequence[str] | str] | MapModel,
    q_tables: np.ndarray,
    reward: str = "sparse",
    max_steps: int | None = None,
    cross: bool = False,
    is_slippery: bool = True,
) -> np.ndarray:
    """Exact expected return of each table's greedy policy within the step limit.

    The greedy action is ``np.argmax`` (the first index among ties), as everywhere in the package.

    :param maps: the maps, or their :class:`MapModel`.
    :param q_tables: ``[n, n_states, 4]``.
    :param reward: ``"sparse"`` (the return is the success probability) or ``"inverse_steps"``.
    :param max_steps: the episode's step limit (``None``: :func:`default_max_steps` of the maps' size).
    :param cross: ``False``: table i on map i, one float each; ``True``: every table on every map.
    :param is_slippery: the dynamics.
    :return: ``[n_maps]``, or ``[n_maps, n_tables]`` with ``cross=True``.
    """
    model = build_model(maps, is_slippery)
    max_steps = _resolve_max_steps(max_steps, model.size)
    q = check_q_tables(q_tables, model.n_states, None if cross else model.n_maps)
    rewards = step_rewards(reward, model.size, int(max_steps))
    policies = np.argmax(q, axis=-1)
    if not cross:
        return _greedy_return(model, np.arange(model.n_maps), policies, rewards)
    out = np.empty((model.n_maps, len(q)))
    chunk = max(1, 20_000 // model.n_maps)
    for lo in range(0, len(q), chunk):
        pol = policies[lo : lo + chunk]
        m_idx = np.repeat(np.arange(model.n_maps), len(pol))
        p_idx = np.tile(np.arange(len(pol)), model.n_maps)
        out[:, lo : lo + len(pol)] = _greedy_return(model, m_idx, pol[p_idx], rewards).reshape(model.n_maps, len(pol))
    return out


def optimal_value(
    maps: Sequence[Sequence[str] | str] | MapModel,
    reward: str = "sparse",
    max_steps: int | None = None,
    is_slippery: bool = True,
) -> np.ndarray:
    """Exact best expected return from the start within the step limit, per map.

    Finite-horizon dynamic programming over (state, step): the optimum may depend on the step, so
    this is an upper bound on every stationary policy, greedy Q-table policies included.

    :param maps: the maps, or their :class:`MapModel`.
    :param reward: ``"sparse"`` or ``"inverse_steps"``.
    :param max_steps: the episode's step limit (``None``: :func:`default_max_steps` of the maps' size).
    :param is_slippery: the dynamics.
    :return: ``[n_maps]``; under ``"sparse"`` the best success probability.
    """
    model = build_model(maps, is_slippery)
    max_steps = _resolve_max_steps(max_steps, model.size)
    rewards = step_rewards(reward, model.size, int(max_steps))
    nonterminal = (~model.terminal).astype(np.float64)[:, None, None, :]
    goal = model.goal.astype(np.float64)[:, None, None, :]
    value = np.zeros((model.n_maps, model.n_states))
    for t in range(int(max_steps) - 1, -1, -1):
        # reaching s' at step t+1: its reward if it is G, plus what remains from s' if it is not terminal
        gain = rewards[t] * goal + value[:, None, None, :] * nonterminal
        q = (model.transitions * gain).sum(axis=-1)
        value = q.max(axis=-1) * (~model.terminal)
    return value[np.arange(model.n_maps), model.start]


def optimal_q_tables(
    maps: Sequence[Sequence[str] | str] | MapModel,
    gamma: float = 0.95,
    reward: str = "sparse",
    tol: float = 1e-10,
    max_iterations: int = 100_000,
    is_slippery: bool = True,
) -> np.ndarray:
    """Exact discounted Q* of each map by value iteration (no step limit; terminal rows are zero).

    Only ``"sparse"`` is supported: the inverse-steps reward depends on the step count, which a
    stationary Q-table cannot see.

    :return: ``[n_maps, n_states, 4]``, ties settled (:mod:`gan_transfer.ties`).
    """
    if reward != "sparse":
        raise ValueError(
            f"value iteration needs a stationary reward; got {reward!r}, use 'sparse' "
            "(the inverse-steps reward depends on the step count, which a Q-table cannot see)"
        )
    if not (0.0 <= gamma < 1.0):
        raise ValueError(f"discount is {gamma}; value iteration needs 0 <= gamma < 1")
    model = build_model(maps, is_slippery)
    nonterminal = (~model.terminal).astype(np.float64)[:, None, None, :]
    goal = model.goal.astype(np.float64)[:, None, None, :]
    value = np.zeros((model.n_maps, model.n_states))
    for _ in range(max_iterations):
        q = (model.transitions * (goal + gamma * value[:, None, None, :] * nonterminal)).sum(axis=-1)
        q *= (~model.terminal)[:, :, None]
        new_value = q.max(axis=-1)
        if np.max(np.abs(new_value - value)) < tol:
            return settle_ties(q)
        value = new_value
    return settle_ties(q)
