"""Exact evaluation over a :class:`~gan_transfer.families.sparse_model.SparseModel`, for any task family.

- :func:`evaluate_greedy`: each Q-table's greedy policy (``np.argmax``, the first index among ties), its
  exact expected return and success probability within the step limit, by propagating probability mass over
  (state, step); only the states that hold mass are visited, so a deterministic world costs one state a step,
  and a policy whose mass comes back to a state it stood on alone, with the same mass and nothing earned in
  between, stops there (the dynamics do not depend on the step: it would cycle without reward to the limit).
- :func:`optimal_value`: the exact best expected return (or success probability) from the start within the
  step limit, by finite-horizon dynamic programming over (state, step): the optimum may depend on the step
  (and the reward may, through the model's ``step_scale``), so it bounds every stationary policy. At step
  ``t`` only the states reachable from the start within ``t`` steps are swept.

- :func:`optimal_q_tables`: the discounted Q* of each layout by value iteration (no step limit), the table a
  dataset of the family's tasks holds.

They run many layouts at once in compiled loops (numba), one table per layout or every table on every layout.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np

from gan_transfer.families.sparse_model import SparseModel
from gan_transfer.ties import settle_ties

OBJECTIVES = ("return", "success")


@dataclass(frozen=True)
class GreedyValues:
    """Exact values of greedy policies.

    :param returns: expected return within the step limit, ``[n_layouts]`` (or ``[n_layouts, n_tables]``).
    :param success: probability of reaching a success state within the step limit, same shape.
    """

    returns: np.ndarray
    success: np.ndarray


@numba.njit(cache=True)
def _greedy_kernel(next_states, probs, rewards, terminal, success, start, scale, layouts, tables, policies,
                   out_return, out_success):  # pragma: no cover - compiled
    n_pairs, n_states = layouts.shape[0], policies.shape[1]
    n_out = next_states.shape[3]
    dist = np.zeros(n_states)
    new = np.zeros(n_states)
    active = np.empty(n_states, np.int64)
    new_active = np.empty(n_states, np.int64)
    # the last time (pair, mass, unscaled reward and success so far) that all mass stood on one state
    stamp_pair = np.full(n_states, -1, np.int64)
    stamp_mass = np.zeros(n_states)
    stamp_raw = np.zeros(n_states)
    stamp_reached = np.zeros(n_states)
    for p in range(n_pairs):
        lay, table = layouts[p], tables[p]
        dist[start[lay]] = 1.0
        active[0] = start[lay]
        n_active = 1
        total, raw, reached = 0.0, 0.0, 0.0
        for t in range(scale.shape[0]):
            if n_active == 1:
                s = active[0]
                if stamp_pair[s] == p and stamp_mass[s] == dist[s] and stamp_raw[s] == raw \
                        and stamp_reached[s] == reached:
                    # the distribution is back where it was, and nothing was earned since: the dynamics do not
                    # depend on the step, so it cycles without reward or success until the step limit
                    break
                stamp_pair[s], stamp_mass[s], stamp_raw[s], stamp_reached[s] = p, dist[s], raw, reached
            n_new = 0
            for i in range(n_active):
                s = active[i]
                mass = dist[s]
                dist[s] = 0.0
                a = policies[table, s]
                for k in range(n_out):
                    q = probs[lay, s, a, k]
                    if q == 0.0:
                        continue
                    m = mass * q
                    if m == 0.0:  # underflow: nothing arrives
                        continue
                    s2 = next_states[lay, s, a, k]
                    total += m * rewards[lay, s, a, k] * scale[t]
                    raw += m * abs(rewards[lay, s, a, k])
                    if success[lay, s2]:
                        reached += m
                    if not terminal[lay, s2]:
                        if new[s2] == 0.0:
                            new_active[n_new] = s2
                            n_new += 1
                        new[s2] += m
            if n_new == 0:
                break
            dist, new = new, dist
            active, new_active = new_active, active
            n_active = n_new
        for i in range(n_active):  # mass left when the step limit truncates
            dist[active[i]] = 0.0
        out_return[p] = total
        out_success[p] = reached


@numba.njit(cache=True)
def _optimum_kernel(next_states, probs, rewards, terminal, start, scale, out):  # pragma: no cover - compiled
    n_layouts, n_states, n_actions, n_out = next_states.shape
    value = np.zeros(n_states)
    new = np.zeros(n_states)
    order = np.empty(n_states, np.int64)  # the live states in breadth-first order from the start
    depth = np.empty(n_states, np.int64)
    horizon = scale.shape[0]
    for lay in range(n_layouts):
        value[:] = 0.0
        new[:] = 0.0
        depth[:] = -1
        depth[start[lay]] = 0
        order[0] = start[lay]
        head, tail = 0, 1
        while head < tail:
            s = order[head]
            head += 1
            for a in range(n_actions):
                for k in range(n_out):
                    if probs[lay, s, a, k] > 0.0:
                        s2 = next_states[lay, s, a, k]
                        if depth[s2] < 0 and not terminal[lay, s2]:
                            depth[s2] = depth[s] + 1
                            order[tail] = s2
                            tail += 1
        # at step t only the live states reachable within t steps matter: a prefix of the breadth-first order
        n_live = tail
        for t in range(horizon - 1, -1, -1):
            while n_live > 0 and depth[order[n_live - 1]] > t:
                n_live -= 1
            for i in range(n_live):
                s = order[i]
                best = -np.inf
                for a in range(n_actions):
                    q = 0.0
                    for k in range(n_out):
                        pr = probs[lay, s, a, k]
                        if pr == 0.0:
                            continue
                        s2 = next_states[lay, s, a, k]
                        gain = rewards[lay, s, a, k] * scale[t]
                        if not terminal[lay, s2]:
                            gain += value[s2]
                        q += pr * gain
                    if q > best:
                        best = q
                new[s] = best
            value, new = new, value
        out[lay] = value[start[lay]]


@numba.njit(cache=True)
def _reachable_kernel(next_states, probs, terminal, success, start, out):  # pragma: no cover - compiled
    n_layouts, n_states, n_actions, n_out = next_states.shape
    seen = np.zeros(n_states, np.bool_)
    stack = np.empty(n_states, np.int64)
    for lay in range(n_layouts):
        seen[:] = False
        seen[start[lay]] = True
        stack[0] = start[lay]
        top = 1
        found = False
        while top > 0 and not found:
            top -= 1
            s = stack[top]
            if success[lay, s]:
                found = True
                break
            if terminal[lay, s]:
                continue
            for a in range(n_actions):
                for k in range(n_out):
                    if probs[lay, s, a, k] > 0.0:
                        s2 = next_states[lay, s, a, k]
                        if not seen[s2]:
                            seen[s2] = True
                            stack[top] = s2
                            top += 1
        out[lay] = found


def reachable_success(model: SparseModel) -> np.ndarray:
    """Whether some success state can be reached from the start with positive probability, per layout.

    :param model: the model (not checked: :meth:`SparseModel.check` calls this).
    :return: ``[n_layouts]`` bool.
    """
    out = np.zeros(model.n_layouts, dtype=np.bool_)
    _reachable_kernel(np.ascontiguousarray(model.next_states, dtype=np.int64),
                      np.ascontiguousarray(model.probs, dtype=np.float64),
                      np.ascontiguousarray(model.terminal), np.ascontiguousarray(model.success),
                      np.ascontiguousarray(model.start, dtype=np.int64), out)
    return out


def _arrays(model: SparseModel, objective: str) -> tuple[np.ndarray, ...]:
    if not isinstance(model, SparseModel):
        raise ValueError(f"exact evaluation needs a SparseModel (a family's exact_model); got {type(model).__name__}")
    if objective not in OBJECTIVES:
        raise ValueError(f"unknown objective {objective!r}; expected one of {OBJECTIVES}")
    next_states = np.ascontiguousarray(model.next_states, dtype=np.int64)
    probs = np.ascontiguousarray(model.probs, dtype=np.float64)
    if objective == "return":
        rewards, scale = np.ascontiguousarray(model.rewards, dtype=np.float64), model.step_scale.astype(np.float64)
    else:  # reaching a success state is worth 1, whenever it happens
        lay = np.arange(model.n_layouts)[:, None, None, None]
        rewards = model.success[lay, next_states].astype(np.float64) * (probs > 0)
        scale = np.ones(model.max_steps)
    return next_states, probs, rewards, np.ascontiguousarray(model.terminal), np.ascontiguousarray(model.success), \
        np.ascontiguousarray(model.start, dtype=np.int64), np.ascontiguousarray(scale)


def greedy_policies(model: SparseModel, q_tables: np.ndarray) -> np.ndarray:
    """Greedy actions ``[n, n_states]`` of Q-tables ``[n, n_states, n_actions]`` (or one table), checked."""
    q = np.asarray(q_tables, dtype=np.float64)
    if q.ndim == 2:
        q = q[None]
    if q.ndim != 3 or q.shape[1:] != (model.n_states, model.n_actions):
        raise ValueError(f"Q-tables have shape {np.shape(q_tables)}; task family {model.family!r} needs "
                         f"(n, {model.n_states}, {model.n_actions}) or ({model.n_states}, {model.n_actions})")
    if not np.all(np.isfinite(q)):
        raise ValueError("Q-tables contain NaN or infinite values")
    return np.argmax(q, axis=-1).astype(np.int64)


def evaluate_greedy(model: SparseModel, q_tables: np.ndarray, cross: bool = False) -> GreedyValues:
    """Exact return and success probability of each table's greedy policy within the step limit.

    :param model: the layouts' model (``family.exact_model(layouts)``).
    :param q_tables: ``[n, n_states, n_actions]``: with ``cross=False`` one per layout (table i on layout i).
    :param cross: every table on every layout.
    :return: values of shape ``[n_layouts]``, or ``[n_layouts, n_tables]`` with ``cross=True``.
    """
    next_states, probs, rewards, terminal, success, start, scale = _arrays(model, "return")
    policies = greedy_policies(model, q_tables)
    n_layouts, n_tables = model.n_layouts, len(policies)
    if cross:
        layouts = np.repeat(np.arange(n_layouts), n_tables)
        pairs = np.tile(np.arange(n_tables), n_layouts)
        shape: tuple[int, ...] = (n_layouts, n_tables)
    else:
        if n_tables != n_layouts:
            raise ValueError(f"got {n_tables} Q-tables for {n_layouts} layouts; pass cross=True to evaluate "
                             "every pair")
        layouts = pairs = np.arange(n_layouts)
        shape = (n_layouts,)
    returns, reached = np.empty(len(layouts)), np.empty(len(layouts))
    _greedy_kernel(next_states, probs, rewards, terminal, success, start, scale, layouts, pairs,
                   np.ascontiguousarray(policies), returns, reached)
    return GreedyValues(returns.reshape(shape), reached.reshape(shape))


def optimal_value(model: SparseModel, objective: str = "return") -> np.ndarray:
    """Exact best expected return (or success probability) from the start within the step limit, per layout.

    :param model: the layouts' model.
    :param objective: ``"return"`` (the model's rewards and step scale) or ``"success"`` (the probability of
        reaching a success state within the step limit).
    :return: ``[n_layouts]``.
    """
    next_states, probs, rewards, terminal, _, start, scale = _arrays(model, objective)
    out = np.empty(model.n_layouts)
    _optimum_kernel(next_states, probs, rewards, terminal, start, scale, out)
    return out


@numba.njit(cache=True)
def _value_iteration_kernel(next_states, probs, rewards, terminal, gamma, tol, max_iterations,
                            out):  # pragma: no cover - compiled
    n_layouts, n_states, n_actions, n_out = next_states.shape
    value = np.zeros(n_states)
    for lay in range(n_layouts):
        value[:] = 0.0
        for _ in range(max_iterations):
            change = 0.0
            for s in range(n_states):
                if terminal[lay, s]:
                    for a in range(n_actions):
                        out[lay, s, a] = 0.0
                    continue
                best = -np.inf
                for a in range(n_actions):
                    q = 0.0
                    for k in range(n_out):
                        pr = probs[lay, s, a, k]
                        if pr == 0.0:
                            continue
                        s2 = next_states[lay, s, a, k]
                        gain = rewards[lay, s, a, k]
                        if not terminal[lay, s2]:
                            gain += gamma * value[s2]
                        q += pr * gain
                    out[lay, s, a] = q
                    if q > best:
                        best = q
                change = max(change, abs(best - value[s]))
                value[s] = best
            if change < tol:
                break


def optimal_q_tables(model: SparseModel, gamma: float = 0.95, tol: float = 1e-10, max_iterations: int = 100_000,
                     stationary_reward: bool = False) -> np.ndarray:
    """The discounted Q* of each layout by value iteration (no step limit; terminal rows are zero).

    A stationary table cannot see the step count, so the model's rewards must not depend on it: a constant
    ``step_scale`` is applied; a varying one (MiniGrid's ``1 - 0.9 t / max_steps``, FrozenLake's inverse-steps)
    is refused unless ``stationary_reward=True``, which uses the outcomes' rewards unscaled.

    :param model: the layouts' model.
    :param gamma: discount, in [0, 1).
    :param tol: the sweeps stop when no state's value changes by more than this.
    :param max_iterations: sweeps at most.
    :param stationary_reward: use the unscaled rewards when the scale varies with the step.
    :return: ``[n_layouts, n_states, n_actions]``, ties settled (:mod:`gan_transfer.ties`).
    """
    if not 0.0 <= float(gamma) < 1.0:
        raise ValueError(f"discount is {gamma}; value iteration needs 0 <= gamma < 1")
    if not float(tol) > 0.0 or int(max_iterations) < 1:
        raise ValueError(f"tol must be positive and max_iterations at least 1; got {tol}, {max_iterations}")
    next_states, probs, rewards, terminal, _, _, scale = _arrays(model, "return")
    if np.all(scale == scale[0]):
        rewards = rewards * scale[0]
    elif not stationary_reward:
        raise ValueError(f"task family {model.family!r}: the reward depends on the step count, which a Q-table "
                         "cannot see; pass stationary_reward=True to use the rewards unscaled")
    out = np.zeros((model.n_layouts, model.n_states, model.n_actions))
    _value_iteration_kernel(next_states, probs, np.ascontiguousarray(rewards), terminal, float(gamma), float(tol),
                            int(max_iterations), out)
    return settle_ties(out)
