"""Planning with a task family's rules on a belief over its unknown cells (the layout prior's planner).

A belief gives each unknown cell a probability of each tile type (``classes``: knowledge codes, e.g. MiniGrid's
floor, wall, lava). :func:`plan_on_belief` plans exactly on the *per-cell marginals*: a transition's outcome is
taken to depend only on the tile of the cell it enters (MiniGrid's moves, FrozenLake's slip), so

``Q(s, a) = sum_j sum_k b_c(k) p_k(s, a, j) (r_k(s, a, j) + gamma [s'_k not terminal] V(s'_k))``

where ``c`` is the cell outcome ``j`` enters when unknown cells are the family's free tile, and row ``k`` is read
from the family's own model builder on the layout with unknown cells free except ``c``, of tile ``k`` (the acting
state's own cell is never ``c``: an agent acts only on a cell it stands on, and an outcome that stays in it, or
enters a known cell, is the same for every ``k``). A tile the family's rules refuse at ``c`` whatever the other
unknown cells are (FrozenLake's: a hole that cuts every way to the goal) gets no weight. Rewards are the
outcomes' own, unscaled, as the yardstick's (the discount makes the plan take the shortest way). With a belief
one-hot on the free tile this is the yardstick's plan (:class:`~gan_transfer.engine.components.ModelBasedPlanner` on
a MiniGrid family).

:class:`BeliefPlanner` is the engine component: it plans each run on the belief its ``belief`` callable gives for
the run's knowledge, and replans a run at an episode end after it learnt a cell, and at once when it learns a cell
that is not the free tile (as the yardstick does).

A state is taken to lie in cell ``state // (n_states // n_cells)`` (MiniGrid's ``cell * 4 + direction``,
FrozenLake's ``cell``).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, ClassVar

import numba
import numpy as np

from gan_transfer.engine import step_kernels
from gan_transfer.engine.components import Component
from gan_transfer.engine.state import RunState
from gan_transfer.engine.tie_order import TieOrder
from gan_transfer.families.base import TaskFamily
from gan_transfer.hyperparameters import check_range
from gan_transfer.ties import settle_ties

#: a belief callable: knowledge codes ``[n, n_cells]`` -> ``[n, n_cells, n_classes]`` probabilities
BeliefFn = Callable[[np.ndarray], np.ndarray]


def class_letters(family: TaskFamily, classes: tuple[str, ...]) -> list[str]:
    """The tile letter of each belief class (the family's free tile for its own code; never the start ``S``).

    :raises ValueError: for a class no tile of the family gives.
    """
    by_code: dict[str, str] = {}
    for letter, code in family.tile_knowledge.items():
        if letter != "S":
            by_code.setdefault(code, letter)
    free_code = family.tile_knowledge.get(family.free_tile)
    if free_code is not None:
        by_code[free_code] = family.free_tile
    missing = [c for c in classes if c not in by_code]
    if missing:
        raise ValueError(f"task family {family.name!r}: no tile gives the belief classes {missing}")
    return [by_code[c] for c in classes]


@numba.njit(cache=True)
def _belief_kernel(next_states, probs, rewards, next_terminal, weights, gamma, tol, max_iterations, value,
                   out):  # pragma: no cover - compiled
    n_states, n_actions, n_out, n_classes = next_states.shape
    for _ in range(max_iterations):
        change = 0.0
        for s in range(n_states):
            best = -np.inf
            for a in range(n_actions):
                q = 0.0
                for j in range(n_out):
                    for k in range(n_classes):
                        pr = probs[s, a, j, k] * weights[s, a, j, k]
                        if pr == 0.0:
                            continue
                        gain = rewards[s, a, j, k]
                        if not next_terminal[s, a, j, k]:
                            gain += gamma * value[next_states[s, a, j, k]]
                        q += pr * gain
                out[s, a] = q
                if q > best:
                    best = q
            change = max(change, abs(best - value[s]))
            value[s] = best
        if change < tol:
            break


def _basis_model(family: TaskFamily, layouts: list[tuple[str, ...]]) -> tuple[Any, np.ndarray]:
    """The model of the basis layouts by the family's own builder, and which of them its rules admit.

    A basis layout the builder refuses (FrozenLake's: one whose holes cut every way to the goal) holds a tile no
    layout of the family can hold there, whatever the unknown cells are: it gets no weight (its rows are layout
    0's).
    """
    try:
        return family._build_model(layouts), np.ones(len(layouts), dtype=bool)
    except ValueError:
        pass
    possible = np.ones(len(layouts), dtype=bool)
    for i, rows in enumerate(layouts):
        try:
            family._build_model([rows])
        except ValueError:
            if i == 0:
                raise
            possible[i] = False
    kept = [rows if ok else layouts[0] for rows, ok in zip(layouts, possible)]
    return family._build_model(kept), possible


def plan_on_belief(family: TaskFamily, size: int, codes: np.ndarray, belief: np.ndarray, classes: tuple[str, ...],
                   gamma: float = 0.99, value: np.ndarray | None = None, tol: float = 1e-8,
                   max_iterations: int = 100_000) -> np.ndarray:
    """The discounted Q* of the per-cell-marginal model of a belief (module docs).

    :param family: the task family (its rules).
    :param size: the layout's side.
    :param codes: ``[n_cells]`` one agent's knowledge codes.
    :param belief: ``[n_cells, n_classes]`` probabilities of ``classes`` per cell (read on unknown cells only).
    :param classes: the knowledge-code names of the belief's classes.
    :param gamma: discount, in [0, 1).
    :param value: ``[n_states]`` a value function to start from (a warm start).
    :param tol: the sweeps stop when no state's value changes by more than this.
    :param max_iterations: sweeps at most.
    :return: ``[n_states, n_actions]``.
    :raises ValueError: for codes or a belief of the wrong shape, or a belief that is not a distribution.
    """
    gamma = check_range(gamma, "gamma", 0.0, 1.0, high_open=True)
    size = family.check_size(size)
    n_cells = size * size
    codes = np.asarray(codes)
    belief = np.asarray(belief, dtype=np.float64)
    if belief.shape != (n_cells, len(classes)):
        raise ValueError(f"belief has shape {belief.shape}; expected ({n_cells}, {len(classes)})")
    if not np.all(np.isfinite(belief)) or belief.min() < -1e-9 or not np.allclose(belief.sum(axis=1), 1.0, atol=1e-4):
        raise ValueError("belief must hold finite non-negative probabilities summing to 1 per cell")
    belief = np.clip(belief, 0.0, None)  # an estimate's rounding (-1e-17) is no probability
    base = np.array(list("".join(family.assumed_layout(codes, size))))  # known as known, unknown free
    unknown_code = len(family.knowledge_codes) - 1
    unknown = np.flatnonzero((codes == unknown_code) & (base != "S"))
    letters = class_letters(family, classes)
    n_classes = len(letters)

    def rows_of(cells: np.ndarray) -> tuple[str, ...]:
        return tuple("".join(cells[i * size:(i + 1) * size]) for i in range(size))

    # layout 0: unknown cells free; then one layout per (class, unknown cell): that cell of that class
    basis = [rows_of(base)]
    index = np.zeros((n_classes, n_cells), dtype=np.int64)
    for k, letter in enumerate(letters):
        if letter == family.free_tile:
            continue
        for c in unknown.tolist():
            cells = base.copy()
            cells[c] = letter
            index[k, c] = len(basis)
            basis.append(rows_of(cells))
    model, possible = _basis_model(family, basis)
    n_states, n_actions = model.n_states, model.n_actions
    cell_of_state = np.arange(n_states) // (n_states // n_cells)
    n_out = model.next_states.shape[-1]
    entered = cell_of_state[model.next_states[0]]  # [S, A, J] the cell each outcome enters, unknown cells free
    is_unknown = np.zeros(n_cells, dtype=bool)
    is_unknown[unknown] = True
    varies = is_unknown[entered] & (entered != cell_of_state[:, None, None])  # its tile decides the outcome
    lay = np.where(varies[..., None], index[:, entered].transpose(1, 2, 3, 0), 0)  # [S, A, J, K]
    s_i = np.arange(n_states)[:, None, None, None]
    a_i = np.arange(n_actions)[None, :, None, None]
    j_i = np.arange(n_out)[None, None, :, None]
    ns = model.next_states[lay, s_i, a_i, j_i]
    pr = model.probs[lay, s_i, a_i, j_i]
    rw = model.rewards[lay, s_i, a_i, j_i]
    term = model.terminal[lay, ns]
    weights = np.where(varies[..., None], belief[entered], 0.0) * possible[lay]  # impossible tiles: no weight
    total = weights.sum(axis=-1, keepdims=True)
    fixed = np.zeros(n_classes)
    fixed[0] = 1.0  # an outcome that does not vary reads layout 0 in every class: any one weight
    weights = np.where(total > 0, weights / np.where(total > 0, total, 1.0), fixed)
    v = np.zeros(n_states) if value is None else np.array(value, dtype=np.float64)
    out = np.zeros((n_states, n_actions))
    _belief_kernel(np.ascontiguousarray(ns, dtype=np.int64), np.ascontiguousarray(pr, dtype=np.float64),
                   np.ascontiguousarray(rw, dtype=np.float64), np.ascontiguousarray(term),
                   np.ascontiguousarray(weights),
                   float(gamma), float(tol), int(max_iterations), v, out)
    return settle_ties(out)


class BeliefPlanner(Component):
    """The family's rules planned on a learnt belief: each run's table is :func:`plan_on_belief`'s Q*.

    Put it after a :class:`~gan_transfer.engine.components.KnowledgeTracking` and run the engine with a family
    and ``td=False``.

    :param belief: knowledge codes ``[n, n_cells]`` -> beliefs ``[n, n_cells, n_classes]`` (e.g.
        :meth:`gan_transfer.prior.family_prior.FamilyPrior.belief`).
    :param classes: the belief's classes (knowledge-code names).
    :param gamma: discount of the plans, in [0, 1).
    :param ties: the order among tied actions (:data:`~gan_transfer.engine.tie_order.TIE_ORDERS`).
    """

    needs_knowledge: ClassVar[bool] = True

    def __init__(self, belief: BeliefFn, classes: tuple[str, ...], gamma: float = 0.99, ties: str = "first") -> None:
        self.belief = belief
        self.classes = tuple(classes)
        self.gamma = check_range(gamma, "gamma", 0.0, 1.0, high_open=True)
        self.ties = TieOrder(ties)

    def start(self, run: RunState) -> None:
        if run.family is None:
            raise ValueError("BeliefPlanner runs on a task family (run_lockstep(..., family=...))")
        self.ties.start(run)
        self.plans = np.zeros(run.n_runs, dtype=np.int64)
        self._planned = np.array(run.knowledge.codes, copy=True)
        self._stale = np.zeros(run.n_runs, dtype=bool)  # the codes may differ from the planned ones
        self._replan(run, run.rows)

    def _replan(self, run: RunState, runs: np.ndarray) -> None:
        codes = np.asarray(run.knowledge.codes)[runs]
        beliefs = self.belief(codes)
        for j, i in enumerate(runs.tolist()):
            start = run.q[i].max(axis=1) if self.plans[i] else None
            plan = plan_on_belief(run.family, run.size, codes[j], beliefs[j], self.classes, self.gamma, start)
            run.q[i] = self.ties.apply(np.array([i]), plan[None])[0]
            self.plans[i] += 1
        self._planned[runs] = codes
        self._stale[runs] = False

    def step(self, run: RunState) -> None:
        if run.changed is None:  # the tracker does not say which runs' codes changed: compare them all
            self._stale[:] = True
        else:
            self._stale |= run.changed
        found = run.found_hole is not None and bool(run.found_hole.any())
        if not found and not run.ended.any():  # no episode ended and no cell found: no replan is due
            return
        codes = run.knowledge.codes
        if isinstance(codes, np.ndarray) and codes.dtype == self._planned.dtype and codes.shape == self._planned.shape \
                and codes.flags.c_contiguous and run.ended.dtype == np.bool_:
            due = np.empty(run.n_runs, dtype=bool)  # the comparison below, compiled
            step_kernels._replan_due(run.ended, self._stale, codes, self._planned, due)
        else:
            due = run.ended.copy()
            if due.any():
                ended = np.flatnonzero(due)
                stale = ended[self._stale[ended]]  # a run whose codes did not change since its plan: not due
                due[ended] = False
                if stale.size:
                    codes = np.asarray(codes)
                    due[stale] = (codes[stale] != self._planned[stale]).any(axis=1)
        if found:
            due |= run.found_hole
        runs = np.flatnonzero(due)
        if runs.size:
            self._replan(run, runs)

    def outputs(self) -> dict[str, Any]:
        return {"belief_plans": self.plans.copy()}
