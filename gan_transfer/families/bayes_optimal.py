"""The Bayes-optimal limit of a task family with few layouts: an exact solution of its belief MDP.

The objective: the expected number of steps until the agent first reaches a goal, over the family's layouts
weighted by a prior (the generator's exact probabilities, :meth:`~gan_transfer.families.minigrid_sampler.
EnumeratedSampler.layout_probabilities`). An episode that ends elsewhere (lava) puts the agent back on the start
state with its knowledge kept, and the step that ended it counts. The episode's step limit plays no part (the
optimal policy's episodes are far shorter on the families solved here; :meth:`BayesOptimal.policy_steps` says
how long its longest one is).

The agent knows what the family's knowledge rule (:meth:`~gan_transfer.families.base.TaskFamily.knowledge`, the
package's tracker, run on every layout's transitions) teaches it. Its belief is the set ``B`` of layouts
consistent with that knowledge, the prior restricted to ``B``: a sufficient statistic, since the future depends on
the layout alone. A step from agent state ``s`` with action ``a`` splits ``B`` by what the tracker learns in each
layout of ``B``; a step that teaches the same thing in every layout keeps ``B``. So a belief only shrinks, and the
values of one belief, ``V_B(s) = min_a Q_B(s, a)``, are a shortest-path problem over the agent states it reaches:
unit-cost moves inside ``B`` (turns, steps onto cells every layout of ``B`` agrees on, a step into lava that every
layout of ``B`` has, which returns to the start), and exits of known cost ``1 + sum_g P(g | B) V_g(s'_g)`` into
the smaller beliefs ``g`` a split makes, solved first. Each belief is solved exactly by Dijkstra's algorithm
(compiled): no discount, no horizon, no approximation.

Two passes over the beliefs reachable from the prior's support at the start state: from the largest down, the
agent states at which each belief is entered (its *entries*) and those it reaches from them (its *positions*);
then from the smallest up, each belief's values at its positions, keeping those at its entries for its parents.
Beliefs are bit masks of the layouts (at most :data:`MAX_LAYOUTS`). The model must be deterministic (MiniGrid's
families are; FrozenLake's slippery one is not).
"""

from __future__ import annotations

import heapq
import time
from collections.abc import Sequence
from dataclasses import dataclass, field

import numba
import numpy as np

from gan_transfer.families.base import TaskFamily, layout_id

#: layouts a belief can hold (one bit each of a uint64 mask)
MAX_LAYOUTS = 64
#: outcome kinds of a step in one layout
MOVE, FAIL, GOAL = 0, 1, 2
#: ``det_next`` codes: the step splits the belief / reaches the goal in every layout of it
SPLIT, REACHED = -2, -1


@dataclass(frozen=True)
class BeliefModel:
    """The per-layout step table the solver reads, built by :func:`belief_model`.

    :param layout_ids: the layouts, in mask-bit order.
    :param prior: ``[L]`` their prior probabilities (summing to 1).
    :param next_states: ``[L, S, A]`` the state each step reaches (for a failure: the state entered).
    :param kind: ``[L, S, A]`` int8, :data:`MOVE`, :data:`FAIL` (a terminal state that is no goal) or :data:`GOAL`.
    :param observation: ``[S, A, L]`` int64, an id of what the knowledge tracker learns from the step in each
        layout (equal ids: the same knowledge).
    :param start: the start state (every layout's).
    :param max_steps: the family's episode step limit (beside the longest episode of :meth:`BayesOptimal.policy_steps`).
    """

    layout_ids: tuple[str, ...]
    prior: np.ndarray
    next_states: np.ndarray
    kind: np.ndarray
    observation: np.ndarray
    start: int
    max_steps: int

    @property
    def n_layouts(self) -> int:
        return int(self.next_states.shape[0])


def belief_model(family: TaskFamily, layouts: Sequence[Sequence[str] | str], prior: Sequence[float]) -> BeliefModel:
    """The step table of ``layouts`` under the family's rules and knowledge rule.

    :param family: the task family (its exact model and its knowledge tracker).
    :param layouts: the layouts of one size (rows or ids), at most :data:`MAX_LAYOUTS`, distinct.
    :param prior: their prior probabilities (positive, summing to 1 within 1e-9).
    :return: a :class:`BeliefModel`.
    :raises ValueError: for too many or repeated layouts, a bad prior, a stochastic model, layouts with different
        starts, or a knowledge rule that teaches the same in two layouts whose steps differ (then its knowledge is
        not what the agent observes).
    """
    if isinstance(layouts, str) or not 1 <= len(layouts) <= MAX_LAYOUTS:
        raise ValueError(f"give 1..{MAX_LAYOUTS} layouts (one bit each of a belief's mask); got "
                         f"{'a string' if isinstance(layouts, str) else len(layouts)}")
    rows = [family.check_layout(x) for x in layouts]
    ids = tuple(layout_id(r) for r in rows)
    if len(set(ids)) != len(ids):
        raise ValueError("the layouts must be distinct (a repeated layout is one layout: add its probabilities)")
    p = np.asarray(prior, dtype=np.float64)
    if p.shape != (len(rows),) or not np.all(np.isfinite(p)) or p.min() <= 0 or abs(p.sum() - 1.0) > 1e-9:
        raise ValueError(f"prior must hold {len(rows)} positive probabilities summing to 1; got {p.tolist()[:8]}")
    model = family.exact_model(rows)
    n_l, n_s, n_a, n_out = model.next_states.shape
    if n_out != 1 and not np.all(np.sort(model.probs, axis=-1)[..., :-1] == 0):
        raise ValueError(f"task family {family.name!r}: its model is stochastic; the solver needs one outcome per "
                         "step")
    if np.any(model.start != model.start[0]):
        raise ValueError("the layouts must share their start state")
    pick = np.argmax(model.probs, axis=-1)[..., None]
    nxt = np.take_along_axis(model.next_states, pick, axis=-1)[..., 0]  # [L, S, A]
    reward = np.take_along_axis(model.rewards, pick, axis=-1)[..., 0]
    lay = np.arange(n_l)[:, None, None]
    terminal, success = model.terminal[lay, nxt], model.success[lay, nxt]
    kind = np.where(success, GOAL, np.where(terminal, FAIL, MOVE)).astype(np.int8)
    # what the package's tracker learns from each (layout, state, action) step, from its start knowledge
    tracker = family.knowledge(len(rows[0]), n_l * n_s * n_a)
    tracker.observe(np.broadcast_to(np.arange(n_s)[None, :, None], nxt.shape).reshape(-1), nxt.reshape(-1),
                    reward.reshape(-1), terminal.reshape(-1))
    codes = np.asarray(tracker.codes).reshape(n_l, n_s, n_a, -1).transpose(1, 2, 0, 3)  # [S, A, L, cells]
    _, observation = np.unique(codes.reshape(n_s * n_a * n_l, -1), axis=0, return_inverse=True)
    observation = observation.reshape(n_s, n_a, n_l).astype(np.int64)
    # one knowledge, one outcome: within each (s, a), layouts the tracker cannot tell apart must step alike
    # (checked where the state is one an agent can act in: not terminal in that layout)
    outcome = (nxt * 3 + kind).transpose(1, 2, 0).reshape(-1)  # [S * A * L]
    acting = ~np.broadcast_to(model.terminal[:, :, None], (n_l, n_s, n_a)).transpose(1, 2, 0).reshape(-1)
    key = (np.arange(n_s * n_a).repeat(n_l) * (int(observation.max()) + 1) + observation.reshape(-1))[acting]
    order = np.argsort(key, kind="stable")
    key, outcome = key[order], outcome[acting][order]
    if np.any((key[1:] == key[:-1]) & (outcome[1:] != outcome[:-1])):
        raise ValueError(f"task family {family.name!r}: its knowledge rule teaches the same in two layouts whose "
                         "steps differ; the belief would not be what the agent observes")
    return BeliefModel(ids, p, nxt.astype(np.int64), kind, observation, int(model.start[0]),
                       int(family.max_steps(len(rows[0]))))


@numba.njit(cache=True)
def _expand(mask, entries, nxt, kind, obs, start):  # pragma: no cover - compiled
    """A belief's positions (closure of its entries) and its moves: ``det_next [S, A]`` (a state, REACHED, SPLIT)."""
    n_l, n_s, n_a = nxt.shape
    members = np.empty(n_l, dtype=np.int64)
    m = 0
    for lay in range(n_l):
        if (mask >> np.uint64(lay)) & np.uint64(1):
            members[m] = lay
            m += 1
    members = members[:m]
    det_next = np.full((n_s, n_a), SPLIT, dtype=np.int64)
    positions = np.zeros(n_s, dtype=np.bool_)
    stack = np.empty(n_s, dtype=np.int64)
    top = 0
    for s in range(n_s):
        if entries[s]:
            positions[s] = True
            stack[top] = s
            top += 1
    while top > 0:
        top -= 1
        s = stack[top]
        for a in range(n_a):
            first = members[0]
            same = True
            for i in range(1, m):
                if obs[s, a, members[i]] != obs[s, a, first]:
                    same = False
                    break
            if not same:
                continue
            k = kind[first, s, a]
            if k == GOAL:
                det_next[s, a] = REACHED
                continue
            t = start if k == FAIL else nxt[first, s, a]
            det_next[s, a] = t
            if not positions[t]:
                positions[t] = True
                stack[top] = t
                top += 1
    return positions, det_next, members


@numba.njit(cache=True)
def _splits(mask, positions, det_next, members, nxt, kind, obs, prior, start):  # pragma: no cover - compiled
    """Every split step of a belief: ``(state, action, child mask, child state or REACHED, weight)`` rows."""
    n_s, n_a = det_next.shape
    m = members.shape[0]
    total = 0.0
    for i in range(m):
        total += prior[members[i]]
    cap = 16
    states = np.empty(cap, dtype=np.int64)
    actions = np.empty(cap, dtype=np.int64)
    child = np.empty(cap, dtype=np.uint64)
    child_state = np.empty(cap, dtype=np.int64)
    weight = np.empty(cap, dtype=np.float64)
    n = 0
    done = np.zeros(m, dtype=np.bool_)
    for s in range(n_s):
        if not positions[s]:
            continue
        for a in range(n_a):
            if det_next[s, a] != SPLIT:
                continue
            done[:] = False
            for i in range(m):
                if done[i]:
                    continue
                o = obs[s, a, members[i]]
                cmask = np.uint64(0)
                w = 0.0
                for j in range(i, m):
                    if not done[j] and obs[s, a, members[j]] == o:
                        done[j] = True
                        cmask |= np.uint64(1) << np.uint64(members[j])
                        w += prior[members[j]]
                lay = members[i]
                k = kind[lay, s, a]
                if n == cap:
                    cap *= 2
                    states = np.concatenate((states, np.empty(cap - n, dtype=np.int64)))
                    actions = np.concatenate((actions, np.empty(cap - n, dtype=np.int64)))
                    child = np.concatenate((child, np.empty(cap - n, dtype=np.uint64)))
                    child_state = np.concatenate((child_state, np.empty(cap - n, dtype=np.int64)))
                    weight = np.concatenate((weight, np.empty(cap - n, dtype=np.float64)))
                states[n], actions[n], child[n], weight[n] = s, a, cmask, w / total
                child_state[n] = REACHED if k == GOAL else (start if k == FAIL else nxt[lay, s, a])
                n += 1
    return states[:n], actions[:n], child[:n], child_state[:n], weight[:n]


@numba.njit(cache=True)
def _solve_belief(positions, det_next, exit_cost):  # pragma: no cover - compiled
    """``V [S]`` and ``Q [S, A]`` of one belief: Dijkstra over its unit-cost moves from the exits' known costs."""
    n_s, n_a = det_next.shape
    value = np.full(n_s, np.inf)
    # predecessors of each state by an in-belief move (CSR)
    count = np.zeros(n_s + 1, dtype=np.int64)
    for s in range(n_s):
        if positions[s]:
            for a in range(n_a):
                t = det_next[s, a]
                if t >= 0:
                    count[t + 1] += 1
    for s in range(n_s):
        count[s + 1] += count[s]
    preds = np.empty(count[n_s], dtype=np.int64)
    fill = count[:n_s].copy()
    heap = [(0.0, np.int64(0))]
    heap.pop()
    for s in range(n_s):
        if not positions[s]:
            continue
        for a in range(n_a):
            t = det_next[s, a]
            if t >= 0:
                preds[fill[t]] = s
                fill[t] += 1
            cost = 1.0 if t == REACHED else (exit_cost[s, a] if t == SPLIT else np.inf)
            if cost < value[s]:
                value[s] = cost
        if value[s] < np.inf:
            heapq.heappush(heap, (value[s], np.int64(s)))
    final = np.zeros(n_s, dtype=np.bool_)
    while len(heap) > 0:
        v, s = heapq.heappop(heap)
        if final[s] or v > value[s]:
            continue
        final[s] = True
        for i in range(count[s], count[s + 1]):
            p = preds[i]
            if not final[p] and v + 1.0 < value[p]:
                value[p] = v + 1.0
                heapq.heappush(heap, (value[p], p))
    q = np.full((n_s, n_a), np.inf)
    for s in range(n_s):
        if not positions[s]:
            continue
        for a in range(n_a):
            t = det_next[s, a]
            q[s, a] = 1.0 if t == REACHED else (exit_cost[s, a] if t == SPLIT else 1.0 + value[t])
    return value, q


@dataclass
class BayesOptimal:
    """The solved belief MDP (:func:`solve_bayes_optimal`).

    :param model: the step table solved.
    :param value: the Bayes-optimal expected steps to the first goal from the start, under the prior.
    :param n_beliefs: beliefs (consistent layout sets) reachable.
    :param n_pairs: reachable (belief, agent state) pairs (each belief's positions).
    :param seconds: wall-clock seconds of the two passes (the model excluded).
    :param entry_values: ``{(mask, state): value}`` at every belief's entries (its parents' lookups).
    :param entries: ``{mask: entry states}``.
    """

    model: BeliefModel
    value: float
    n_beliefs: int
    n_pairs: int
    seconds: float
    entry_values: dict[tuple[int, int], float] = field(repr=False)
    entries: dict[int, list[int]] = field(repr=False)

    def belief_q(self, mask: int) -> tuple[np.ndarray, np.ndarray]:
        """``(positions [S], Q [S, A])`` of one reachable belief (its exits read from the solved children)."""
        if mask not in self.entries:
            raise ValueError(f"belief {mask:#x} is not reachable from the start")
        positions, det_next, exit_cost = _belief_exits(self.model, mask, self.entries[mask], self.entry_values)
        return positions, _solve_belief(positions, det_next, exit_cost)[1]

    def policy_steps(self) -> tuple[np.ndarray, int]:
        """Follow a Bayes-optimal policy (ties: the lowest action) on each layout.

        :return: ``([L] steps to the first goal per layout, longest episode)``; the prior's mean of the first is
            :attr:`value`.
        """
        m = self.model
        steps = np.zeros(m.n_layouts, dtype=np.int64)
        longest = 0
        cache: dict[int, np.ndarray] = {}
        for lay in range(m.n_layouts):
            mask, s, t, episode = (1 << m.n_layouts) - 1, m.start, 0, 0
            while True:
                if mask not in cache:
                    cache[mask] = self.belief_q(mask)[1]
                a = int(np.argmin(cache[mask][s]))
                t, episode = t + 1, episode + 1
                longest = max(longest, episode)
                obs = m.observation[s, a]
                mask &= int(sum(1 << j for j in np.flatnonzero(obs == obs[lay]).tolist()))
                k = int(m.kind[lay, s, a])
                if k == GOAL:
                    break
                s, episode = (m.start, 0) if k == FAIL else (int(m.next_states[lay, s, a]), episode)
                if t > 100 * m.max_steps:
                    raise RuntimeError("the Bayes-optimal policy does not reach the goal (a bug)")
            steps[lay] = t
        return steps, longest


def _belief_exits(model: BeliefModel, mask: int, entries: list[int],
                  values: dict[tuple[int, int], float]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A belief's positions, moves and exit costs (children's values looked up)."""
    n_s = model.next_states.shape[1]
    seed = np.zeros(n_s, dtype=np.bool_)
    seed[entries] = True
    positions, det_next, members = _expand(np.uint64(mask), seed, model.next_states, model.kind, model.observation,
                                           model.start)
    s, a, child, child_state, w = _splits(np.uint64(mask), positions, det_next, members, model.next_states,
                                          model.kind, model.observation, model.prior, model.start)
    exit_cost = np.ones(det_next.shape)
    for i, (c, cs) in enumerate(zip(child.tolist(), child_state.tolist())):
        if cs != REACHED:
            exit_cost[s[i], a[i]] += w[i] * values[(c, cs)]
    return positions, det_next, exit_cost


def solve_bayes_optimal(model: BeliefModel, max_beliefs: int = 2_000_000) -> BayesOptimal:
    """Solve the belief MDP of a :class:`BeliefModel` exactly (module docs).

    :param model: from :func:`belief_model`.
    :param max_beliefs: refuse (ValueError) once more beliefs than this are reachable.
    :return: a :class:`BayesOptimal`.
    """
    t0 = time.perf_counter()
    n_l, n_s, _ = model.next_states.shape
    root = (1 << n_l) - 1
    entries: dict[int, set[int]] = {root: {model.start}}
    buckets: dict[int, list[int]] = {n_l: [root]}
    n_pairs = 0
    # pass 1, largest beliefs first (every parent is larger than its children): entries and positions
    for size in range(n_l, 0, -1):
        for mask in sorted(buckets.get(size, [])):
            seed = np.zeros(n_s, dtype=np.bool_)
            seed[list(entries[mask])] = True
            positions, det_next, members = _expand(np.uint64(mask), seed, model.next_states, model.kind,
                                                   model.observation, model.start)
            n_pairs += int(positions.sum())
            _, _, child, child_state, _ = _splits(np.uint64(mask), positions, det_next, members, model.next_states,
                                                  model.kind, model.observation, model.prior, model.start)
            for c, cs in zip(child.tolist(), child_state.tolist()):
                if cs == REACHED:
                    continue
                if c not in entries:
                    entries[c] = set()
                    buckets.setdefault(c.bit_count(), []).append(c)
                    if len(entries) > max_beliefs:
                        raise ValueError(f"more than {max_beliefs:,} beliefs reachable: out of this solver's reach")
                entries[c].add(cs)
    # pass 2, smallest first: values at the positions, kept at the entries
    sorted_entries = {mask: sorted(e) for mask, e in entries.items()}
    values: dict[tuple[int, int], float] = {}
    for size in range(1, n_l + 1):
        for mask in sorted(buckets.get(size, [])):
            positions, det_next, exit_cost = _belief_exits(model, mask, sorted_entries[mask], values)
            v, _ = _solve_belief(positions, det_next, exit_cost)
            for e in sorted_entries[mask]:
                values[(mask, e)] = float(v[e])
    return BayesOptimal(model, values[(root, model.start)], len(entries), n_pairs, time.perf_counter() - t0, values,
                        sorted_entries)
