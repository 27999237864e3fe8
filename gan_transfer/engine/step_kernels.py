"""The lockstep engine's step, compiled (numba): draws, epsilon-greedy action, the world's outcome, the TD step.

Each kernel does for every run, in one pass, what the engine's numpy expressions do for the batch, with the same
arithmetic in the same order, so the results are bit for bit those of the expressions they replace:

- draw ``j`` of step ``t`` of a run is :func:`gan_transfer.engine.streams.stream_uniforms`'s (SplitMix64 of
  ``key + (3 t + j + 1) * GOLDEN``, its top 53 bits times ``2**-53``);
- the action is :func:`gan_transfer.updates.epsilon_greedy`'s: a uniform action ``floor(u1 * n_actions)`` where
  ``u0 < epsilon``, else the first index of the largest entry of ``Q[s]`` (a NaN counts as the largest, as numpy's
  ``argmax``);
- the outcome is :class:`~gan_transfer.engine.dynamics.MapDynamics`' (slip ``floor(3 u2)``) or
  :class:`~gan_transfer.engine.dynamics.SparseDynamics`' (the number of cumulative probabilities ``<= u2``);
- the TD step is :func:`~gan_transfer.updates.td_target` and :func:`~gan_transfer.updates.td_update` (with the
  failure penalty, :func:`~gan_transfer.updates.failure_penalty`), the next state's largest entry propagating a
  NaN as numpy's ``max``.
"""

from __future__ import annotations

import numba
import numpy as np

from gan_transfer.rng import GOLDEN, MIX1, MIX2

_SHIFT = np.uint64(11)
_ONE = np.uint64(1)
_S30, _S27, _S31 = np.uint64(30), np.uint64(27), np.uint64(31)
_UNIT = 1.0 / (1 << 53)


@numba.njit(inline="always")
def _uniform(key, j):  # pragma: no cover - compiled
    z = key + (j + _ONE) * GOLDEN
    z = (z ^ (z >> _S30)) * MIX1
    z = (z ^ (z >> _S27)) * MIX2
    z = z ^ (z >> _S31)
    return np.float64(z >> _SHIFT) * _UNIT


@numba.njit(inline="always")
def _act(q, r, s, key, counter, epsilon, n_actions):  # pragma: no cover - compiled
    """The run's action and its outcome draw ``u2``."""
    u0 = _uniform(key, counter)
    u1 = _uniform(key, counter + _ONE)
    u2 = _uniform(key, counter + np.uint64(2))
    if u0 < epsilon:
        return np.int64(u1 * n_actions), u2
    best = 0
    top = q[r, s, 0]
    if top != top:
        return np.int64(0), u2
    for a in range(1, q.shape[2]):
        v = q[r, s, a]
        if v != v:
            return np.int64(a), u2
        if v > top:
            best, top = a, v
    return np.int64(best), u2


@numba.njit(cache=True)
def _map_step(keys, counter, q, state, epsilon, ep_t, max_steps, outcomes, goal, terminal, goal_reward,
             action, nxt, reward, term, at_goal, ended):  # pragma: no cover - compiled
    """FrozenLake's step of every run (``ep_t`` already counts it); the outputs are written in place."""
    n_actions = np.float64(q.shape[2])
    for r in range(q.shape[0]):
        s = state[r]
        a, u2 = _act(q, r, s, keys[r], counter, epsilon, n_actions)
        s2 = outcomes[r, s, a, np.int64(u2 * 3.0)]
        g = goal[r, s2]
        action[r], nxt[r], at_goal[r], term[r] = a, s2, g, terminal[r, s2]
        reward[r] = goal_reward[ep_t[r] - 1] if g else 0.0
        ended[r] = term[r] or ep_t[r] >= max_steps


@numba.njit(cache=True)
def _sparse_step(keys, counter, q, state, epsilon, ep_t, max_steps, next_states, cumulative, single, rewards,
                step_scale, terminal, success, action, nxt, reward, term, at_goal, ended):  # pragma: no cover
    """A task family's step of every run (``ep_t`` already counts it); the outputs are written in place."""
    n_actions = np.float64(q.shape[2])
    n_out = cumulative.shape[3]
    for r in range(q.shape[0]):
        s = state[r]
        a, u2 = _act(q, r, s, keys[r], counter, epsilon, n_actions)
        k = 0
        if not single:
            for j in range(n_out):
                if u2 >= cumulative[r, s, a, j]:
                    k += 1
        s2 = next_states[r, s, a, k]
        action[r], nxt[r] = a, s2
        reward[r] = rewards[r, s, a, k] * step_scale[ep_t[r] - 1]
        term[r], at_goal[r] = terminal[r, s2], success[r, s2]
        ended[r] = term[r] or ep_t[r] >= max_steps


@numba.njit(cache=True)
def _td_step(q, state, action, nxt, reward, term, ended, at_goal, gamma, learning_rate,
            penalty):  # pragma: no cover - compiled
    """Every run's TD step (and failure penalty when ``penalty`` is not 0), in place."""
    for r in range(q.shape[0]):
        s2 = nxt[r]
        top = q[r, s2, 0]
        for a in range(1, q.shape[2]):
            v = q[r, s2, a]
            if v > top or v != v:
                top = v
            if top != top:
                break
        bootstrap = 1.0 - 1.0 * term[r]
        target = reward[r] + gamma * top * bootstrap
        q_sa = q[r, state[r], action[r]]
        q_sa = q_sa + learning_rate * (target - q_sa)
        if penalty != 0.0:
            q_sa = q_sa - penalty * (1.0 * ended[r]) * (1.0 - 1.0 * at_goal[r])
        q[r, state[r], action[r]] = q_sa


@numba.njit(cache=True)
def _end_step(ended, reward, ep_ret, ep_t, episodes, recent, start, nxt, state, done):  # pragma: no cover
    """The episodes' bookkeeping after the components' step, in place: each run's return adds the step's reward;
    a run whose episode ended records its return in its ring ``recent`` (slot ``episodes % window``), counts the
    episode, restarts its return and step count, and starts again at ``start``. ``state`` gets every run's next
    state (``nxt``, or ``start`` where the episode ended); ``done`` the ended runs in order. Returns how many."""
    window = recent.shape[1]
    n_done = 0
    for r in range(ended.shape[0]):
        ep_ret[r] += reward[r]
        if ended[r]:
            recent[r, episodes[r] % window] = ep_ret[r]
            episodes[r] += 1
            ep_ret[r] = 0.0
            ep_t[r] = 0
            state[r] = start[r]
            done[n_done] = r
            n_done += 1
        else:
            state[r] = nxt[r]
    return n_done


@numba.njit(cache=True)
def _knowledge_changes(codes, before, learnt, free, changed, found):  # pragma: no cover - compiled
    """Which runs' knowledge codes changed since ``before`` (``changed``), and which of the runs that ``learnt`` now
    hold a changed cell whose code is not free (``found``; ``free[code + 128]`` says which int8 codes are free)."""
    n = codes.shape[1]
    for r in range(codes.shape[0]):
        diff = 0
        for j in range(n):  # no early exit: the loop vectorises
            diff |= codes[r, j] ^ before[r, j]
        c, f = diff != 0, False
        if c and learnt[r]:
            for j in range(n):
                if codes[r, j] != before[r, j] and not free[np.int64(codes[r, j]) + 128]:
                    f = True
                    break
        changed[r], found[r] = c, f


@numba.njit(cache=True)
def _ucb_td_step(q, counts, state, action, nxt, reward, term, ended, at_goal, gamma, horizon, bonus_scale, bound,
                 penalty):  # pragma: no cover - compiled
    """Every run's UCB TD step in place (:class:`~gan_transfer.engine.exploration.UCBExploration`'s rules): the
    visit counted, :func:`~gan_transfer.updates.ucb_step`'s ``alpha_k`` and ``b_k`` (``x ** 0.5`` is numpy's
    ``sqrt``), the bootstrapped value bounded by ``bound`` (a NaN propagating as numpy's ``minimum``)."""
    for r in range(q.shape[0]):
        s, a, s2 = state[r], action[r], nxt[r]
        counts[r, s, a] += 1
        visits = np.float64(counts[r, s, a])
        alpha = (horizon + 1.0) / (horizon + visits)
        bonus = bonus_scale * np.sqrt(horizon / visits)
        top = q[r, s2, 0]
        for b in range(1, q.shape[2]):
            v = q[r, s2, b]
            if v > top or v != v:
                top = v
            if top != top:
                break
        if top == top and not top < bound:
            top = bound
        bootstrap = 1.0 - 1.0 * term[r]
        target = (reward[r] + bonus) + gamma * top * bootstrap
        q_sa = q[r, s, a]
        q_sa = q_sa + alpha * (target - q_sa)
        if penalty != 0.0:
            q_sa = q_sa - penalty * (1.0 * ended[r]) * (1.0 - 1.0 * at_goal[r])
        q[r, s, a] = q_sa


@numba.njit(cache=True)
def _replan_due(ended, stale, codes, planned, due):  # pragma: no cover - compiled
    """``due[r]``: run ``r``'s episode ended and its codes differ from its planned ones (compared only where they
    changed since the plan, ``stale``)."""
    for r in range(ended.shape[0]):
        d = False
        if ended[r] and stale[r]:
            for j in range(codes.shape[1]):
                if codes[r, j] != planned[r, j]:
                    d = True
                    break
        due[r] = d
