"""Batched tabular Q-learning over many maps at once: the dataset's hot loop, compiled by numba.

Every (map, restart) run is independent and gets its own random stream (SplitMix64,
:mod:`gan_transfer.rng`, seeded with the 64-bit ``blake2b(f"{seed}:{restart}:{map_id}")``), so a
run's result depends only on its map, the seed and the hyperparameters, never on how many threads or
processes share the work or how maps are chunked.
The dynamics are the env's (``gan_transfer.envs.model.build_model``): each step draws one of the
three equally likely outcomes of the action (gymnasium's slippery rule; a non-slippery model has
three identical outcomes). The TD step, the bootstrap convention and the failure penalty are the
package's one definition of each (:mod:`gan_transfer.updates`), compiled here with numba; the
defaults are the thesis author's settings (:data:`gan_transfer.presets.THESIS_Q`).
"""

from __future__ import annotations

import hashlib
from collections.abc import Sequence
from dataclasses import dataclass

import numba
import numpy as np

from gan_transfer import rng, updates
from gan_transfer.dataset.numba_cache import configure_cache
from gan_transfer.envs.model import REWARDS, MapModel, build_model, step_rewards
from gan_transfer.hyperparameters import check_epsilon, check_gamma, check_learning_rate
from gan_transfer.presets import THESIS_FAILURE_PENALTY, THESIS_Q
from gan_transfer.rng import GOLDEN, splitmix64_mix
from gan_transfer.updates import bootstrap_weight, failure_penalty, td_target, td_update

# a read-only install with no writable home would otherwise fail here, at import (numba finds no cache folder)
_CACHE = configure_cache([__file__, updates.__file__, rng.__file__])

# numba's cache is invalidated by changes to this file only: after editing gan_transfer/updates.py or
# gan_transfer/rng.py, touch this file (or clear __pycache__) so the cached kernels are recompiled.
_td_target = numba.njit(cache=_CACHE)(td_target)
_td_update = numba.njit(cache=_CACHE)(td_update)
_bootstrap_weight = numba.njit(cache=_CACHE)(bootstrap_weight)
_failure_penalty = numba.njit(cache=_CACHE)(failure_penalty)
_mix = numba.njit(cache=_CACHE)(splitmix64_mix)


@dataclass(frozen=True)
class QLearningResult:
    """What :func:`train_q_learning` returns, one row per map.

    :param q_tables: ``[n_maps, n_states, 4]`` the kept run's final Q-table.
    :param train_scores: ``[n_maps]`` the kept run's mean reward over its completed training episodes.
    :param timesteps: ``[n_maps]`` environment steps the kept run took.
    :param episodes: ``[n_maps]`` training episodes the kept run completed.
    :param restart: ``[n_maps]`` index of the kept restart (the first among equal scores).
    :param all_scores: ``[n_maps, restarts]`` training score of every restart.
    :param episode_rewards: ``[n_maps, restarts, episodes]`` reward of every training episode of every
        restart, or ``None`` unless asked for.
    """

    q_tables: np.ndarray
    train_scores: np.ndarray
    timesteps: np.ndarray
    episodes: np.ndarray
    restart: np.ndarray
    all_scores: np.ndarray
    episode_rewards: np.ndarray | None = None


def run_seed(seed: int, restart: int, map_id: str) -> int:
    """The 64-bit seed of one run's random stream, a stable hash of ``(seed, restart, map id)``."""
    digest = hashlib.blake2b(f"{seed}:{restart}:{map_id}".encode(), digest_size=8).digest()
    return int.from_bytes(digest, "little")


# SplitMix64 (gan_transfer.rng): one word of state per run, advanced by GOLDEN and mixed.
_U32, _U62 = np.uint64(32), np.uint64(62)
_LOW32 = np.uint64(0xFFFFFFFF)
_THREE = np.uint64(3)


@numba.njit(cache=_CACHE)
def _splitmix64(state: np.uint64) -> tuple[np.uint64, np.uint64]:
    """Advance the stream: ``(new state, 64 random bits)``."""
    state = state + GOLDEN
    return state, _mix(state)


@numba.njit(cache=_CACHE)
def _greedy_action(q: np.ndarray, s: int) -> int:
    """``np.argmax(q[s])`` for 4 actions: the first index among ties."""
    # selects rather than branches: the comparisons are unpredictable
    b01 = 1 if q[s, 1] > q[s, 0] else 0
    v01 = max(q[s, 0], q[s, 1])
    b23 = 3 if q[s, 3] > q[s, 2] else 2
    v23 = max(q[s, 2], q[s, 3])
    return b23 if v23 > v01 else b01


@numba.njit(cache=_CACHE)
def _run(
    outcomes: np.ndarray,
    terminal: np.ndarray,
    goal: np.ndarray,
    start: int,
    goal_reward: np.ndarray,
    seed: int,
    episodes: int,
    timesteps: int,
    learning_rate: float,
    gamma: float,
    epsilon: float,
    max_steps: int,
    penalty: float,
    q: np.ndarray,
    curve: np.ndarray,
) -> tuple[float, int, int]:
    """One Q-learning run on one map; fills ``q`` (and ``curve`` if it has room); returns
    ``(training score, timesteps, completed episodes)``. ``episodes`` or ``timesteps`` is -1: no such limit."""
    state = np.uint64(seed)
    # explore when the high 32 bits of a draw fall below epsilon * 2**32
    explore_below = np.uint64(min(int(round(epsilon * 4294967296.0)), 4294967296))
    q[:, :] = 0.0
    total_reward = 0.0
    done_episodes = 0
    steps = 0
    record = curve.shape[0] > 0
    while (episodes < 0 or done_episodes < episodes) and (timesteps < 0 or steps < timesteps):
        s = start
        episode_reward = 0.0
        completed = False
        for t in range(max_steps):
            state, bits = _splitmix64(state)
            if (bits >> _U32) < explore_below:
                state, extra = _splitmix64(state)
                a = np.int64(extra >> _U62)  # uniform over the 4 actions
            else:
                a = np.int64(_greedy_action(q, s))
            # the low 32 bits pick one of the 3 equally likely outcomes (multiply-shift, bias < 1e-9)
            s_next = outcomes[s, a, np.int64(((bits & _LOW32) * _THREE) >> _U32)]
            steps += 1
            reward = goal_reward[t] if goal[s_next] else 0.0
            best_next = max(max(q[s_next, 0], q[s_next, 1]), max(q[s_next, 2], q[s_next, 3]))
            # terminal next states do not bootstrap; a time limit does (the state is not terminal)
            bootstrap = _bootstrap_weight(terminal[s_next])
            q[s, a] = _td_update(q[s, a], _td_target(reward, best_next, gamma, bootstrap), learning_rate)
            episode_reward += reward
            if terminal[s_next] or t == max_steps - 1:
                # the thesis author's extra penalty: the episode ended in a hole or at the time limit
                q[s, a] = _failure_penalty(q[s, a], penalty, True, goal[s_next])
                completed = True
                break
            s = s_next
            if timesteps >= 0 and steps >= timesteps:
                break
        if not completed:
            break
        if record and done_episodes < curve.shape[0]:
            curve[done_episodes] = episode_reward
        total_reward += episode_reward
        done_episodes += 1
    score = total_reward / done_episodes if done_episodes > 0 else 0.0
    return score, steps, done_episodes


@numba.njit(parallel=True, cache=_CACHE)
def _run_all(
    outcomes: np.ndarray,
    terminal: np.ndarray,
    goal: np.ndarray,
    start: np.ndarray,
    goal_reward: np.ndarray,
    seeds: np.ndarray,
    episodes: int,
    timesteps: int,
    learning_rate: float,
    gamma: float,
    epsilon: float,
    max_steps: int,
    penalty: float,
    q_out: np.ndarray,
    scores: np.ndarray,
    steps: np.ndarray,
    done: np.ndarray,
    curves: np.ndarray,
) -> None:
    """Every (map, restart) run, spread over numba's threads; each run carries its own random stream."""
    n_maps, n_restarts = seeds.shape
    for k in numba.prange(n_maps * n_restarts):
        i = k // n_restarts
        r = k % n_restarts
        score, n_steps, n_done = _run(
            outcomes[i],
            terminal[i],
            goal[i],
            start[i],
            goal_reward,
            seeds[i, r],
            episodes,
            timesteps,
            learning_rate,
            gamma,
            epsilon,
            max_steps,
            penalty,
            q_out[i, r],
            curves[i, r],
        )
        scores[i, r] = score
        steps[i, r] = n_steps
        done[i, r] = n_done


def _check_positive_int(name: str, value: int) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
        raise ValueError(f"{name} is {value!r}; expected a positive integer")
    return int(value)


def resolve_penalty(failure_penalty: bool | float) -> float:
    """The failure penalty as a number: ``True`` is the thesis author's 0.01, ``False`` is 0."""
    if isinstance(failure_penalty, (bool, np.bool_)):
        return THESIS_FAILURE_PENALTY if failure_penalty else 0.0
    value = float(failure_penalty)
    if not np.isfinite(value) or value < 0:
        raise ValueError(f"failure_penalty is {failure_penalty!r}; expected a bool or a non-negative number")
    return value


def check_q_learning_config(
    episodes: int | None,
    timesteps: int | None,
    learning_rate: float,
    gamma: float,
    epsilon: float,
    max_steps: int,
    reward: str,
    restarts: int,
) -> None:
    """Raise a ValueError naming the first bad hyperparameter of :func:`train_q_learning`."""
    if timesteps is None:
        if episodes is None:
            raise ValueError("give a budget: episodes or timesteps")
        _check_positive_int("episodes", episodes)
    else:
        _check_positive_int("timesteps", timesteps)
    check_learning_rate(learning_rate)
    check_gamma(gamma)
    check_epsilon(epsilon)
    _check_positive_int("max_steps", max_steps)
    if reward not in REWARDS:
        raise ValueError(f"unknown reward {reward!r}; expected one of {REWARDS}")
    _check_positive_int("restarts", restarts)


def train_q_learning(
    maps_or_model: Sequence[Sequence[str] | str] | MapModel,
    episodes: int | None = 10_000,
    timesteps: int | None = None,
    learning_rate: float = THESIS_Q["learning_rate"],
    gamma: float = THESIS_Q["gamma"],
    epsilon: float = THESIS_Q["exploration_initial_eps"],
    max_steps: int = 100,
    reward: str = "sparse",
    failure_penalty: bool | float = True,
    restarts: int = 6,
    seed: int = 0,
    n_threads: int | None = None,
    return_episode_rewards: bool = False,
) -> QLearningResult:
    """Tabular Q-learning on every map, ``restarts`` independent runs each, the best run kept.

    Defaults are the thesis author's: Q0 = 0, learning rate 0.8, discount 0.95, constant epsilon 0.1
    (a uniformly random action, else the greedy one with the first index among ties), 10,000 episodes
    of at most 100 steps, reward 1 at G, and ``Q[s,a] -= 0.01`` after the TD step on the last step of
    an episode that did not reach G (a hole or the time limit). At the time limit the TD target
    bootstraps (the state is not terminal). The run kept is the one with the best training score,
    the first among equal scores.

    :param maps_or_model: maps of one size (rows or ids), or their :class:`MapModel`.
    :param episodes: training episodes per run (ignored when ``timesteps`` is given).
    :param timesteps: environment steps per run; an episode the budget cuts short is not counted in
        the training score and gets no failure penalty.
    :param learning_rate: TD step size, in (0, 1].
    :param gamma: discount, in [0, 1].
    :param epsilon: exploration probability, in [0, 1].
    :param max_steps: the episode's step limit (100 on 4x4, 200 on 8x8 as in gymnasium).
    :param reward: ``"sparse"`` (1 at G) or ``"inverse_steps"`` (``2(size-1)/t`` at G on step t).
    :param failure_penalty: ``True`` (the author's 0.01), ``False``, or another non-negative number.
    :param restarts: independent runs per map; the best by training score is kept.
    :param seed: the seed; run ``r`` on map ``m`` uses the stream of ``run_seed(seed, r, map_id(m))``.
    :param n_threads: numba threads for this call (``None``: numba's current setting). Results do
        not depend on it.
    :param return_episode_rewards: also return every episode's reward (episode budgets only).
    :return: a :class:`QLearningResult`.
    """
    check_q_learning_config(episodes, timesteps, learning_rate, gamma, epsilon, max_steps, reward, restarts)
    penalty = resolve_penalty(failure_penalty)
    if return_episode_rewards and timesteps is not None:
        raise ValueError("return_episode_rewards needs an episode budget (timesteps=None)")
    if n_threads is not None:
        _check_positive_int("n_threads", n_threads)
        if n_threads > numba.config.NUMBA_NUM_THREADS:
            raise ValueError(f"n_threads is {n_threads}; numba has {numba.config.NUMBA_NUM_THREADS} threads at most")
    model = build_model(maps_or_model)
    n, n_states = model.n_maps, model.n_states
    seeds = np.array([[run_seed(seed, r, mid) for r in range(restarts)] for mid in model.map_ids], dtype=np.uint64)
    goal_reward = step_rewards(reward, model.size, int(max_steps))
    q_out = np.zeros((n, restarts, n_states, 4))
    scores = np.zeros((n, restarts))
    steps = np.zeros((n, restarts), dtype=np.int64)
    done = np.zeros((n, restarts), dtype=np.int64)
    n_curve = int(episodes) if return_episode_rewards else 0
    curves = np.zeros((n, restarts, n_curve))
    previous_threads = numba.get_num_threads()
    if n_threads is not None:
        numba.set_num_threads(int(n_threads))
    try:
        _run_all(
            np.ascontiguousarray(model.outcomes, dtype=np.int64),
            np.ascontiguousarray(model.terminal, dtype=np.bool_),
            np.ascontiguousarray(model.goal, dtype=np.bool_),
            np.ascontiguousarray(model.start, dtype=np.int64),
            goal_reward,
            seeds,
            -1 if timesteps is not None else int(episodes),
            -1 if timesteps is None else int(timesteps),
            float(learning_rate),
            float(gamma),
            float(epsilon),
            int(max_steps),
            penalty,
            q_out,
            scores,
            steps,
            done,
            curves,
        )
    finally:
        numba.set_num_threads(previous_threads)
    best = np.argmax(scores, axis=1)
    rows = np.arange(n)
    return QLearningResult(
        q_tables=q_out[rows, best],
        train_scores=scores[rows, best],
        timesteps=steps[rows, best],
        episodes=done[rows, best],
        restart=best,
        all_scores=scores,
        episode_rewards=curves if return_episode_rewards else None,
    )
