"""The per-step terms of the lockstep engine: each method of transfer is a list of these.

A component sees the whole batch (:class:`~gan_transfer.engine.state.RunState`) and acts on every run
at once, so no term adds Python work per run. The engine calls, in the order the components are
given: :meth:`Component.start` once, :meth:`Component.step` after every TD step (and failure penalty),
:meth:`Component.end_episodes` for the runs whose episode just ended, and :meth:`Component.evaluate` at
every evaluation point; :meth:`Component.outputs` says what each adds to the result.

- :class:`PriorTerm`: a prior's gradient (the discriminator's, the mixture's, or the L2 pull toward a
  fixed table, :func:`l2_pull`), with warm-up, bound and refresh; conditioned on knowledge when asked.
- :class:`KnowledgeTracking`: what each run has learnt of its map (needed by the next two).
- :class:`ProposalPull`: a conditional prior's proposal, re-queried every few episodes under the run's
  knowledge, the table started from it, pulled toward it, or replaced by it.
- :class:`ModelBasedPlanner`: the model-based yardstick's plan on the discovered map (on a task family: the
  family's rules on the layout of what the run knows, unknown cells the family's free tile).

The engine imports no prior: every term that needs one takes a function handed in by its caller.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from functools import partial
from typing import Any, ClassVar

import numpy as np

from gan_transfer.engine import step_kernels
from gan_transfer.engine.state import RunState
from gan_transfer.engine.streams import noise_seed
from gan_transfer.engine.tie_order import TieOrder
from gan_transfer.envs.knowledge import FROZEN, GOAL, HOLE, UNKNOWN, KnowledgeTracker
from gan_transfer.hyperparameters import (
    MAX_EPISODES,
    check_gamma,
    check_int,
    check_positive,
    check_prior_beta,
    check_prior_max_step,
    check_pull_step,
)
from gan_transfer.updates import PRIOR_UPDATES, apply_prior_step, check_prior_update, l2_gradient, warmed_up

#: ``grad_fn(Q [n, n_states, 4]) -> dL/dQ``, or with knowledge ``grad_fn(Q, codes [n, n_states])``
GradFn = Callable[..., np.ndarray]
#: ``propose(codes [n, n_states], seed, previous) -> tables [n, n_states, 4]``: a conditional prior's best
#: sample; ``previous`` is each run's latest proposal (``None`` at the first query), which a prior may use
#: to start its planning from
ProposeFn = Callable[[np.ndarray, int, "np.ndarray | None"], np.ndarray]


class Component:
    """Base of the engine's per-step terms: every hook does nothing.

    :cvar needs_knowledge: the component reads ``run.knowledge``, so a :class:`KnowledgeTracking`
        must come before it.
    """

    needs_knowledge: ClassVar[bool] = False

    def start(self, run: RunState) -> None:
        """Reset the component's state for a new batch (``run.q`` holds the initial tables)."""

    def step(self, run: RunState) -> None:
        """Act after the TD step of timestep ``run.t`` (the transition is in ``run``)."""

    def end_episodes(self, run: RunState, done: np.ndarray) -> None:
        """Act for the runs ``done`` whose episode ended at this step (``run.episodes`` already counts it)."""

    def evaluate(self, run: RunState, k: int) -> None:
        """Record what the component measures at evaluation point ``k``."""

    def outputs(self) -> dict[str, Any]:
        """Arrays (``[R, ...]``) and figures the component adds to the result's ``extra``."""
        return {}


def _prior_step(q: np.ndarray, grad: np.ndarray, states: np.ndarray, actions: np.ndarray, term: PriorTerm) -> float:
    """Apply the prior step in place (``updates.apply_prior_step``); return the largest change it made."""
    rows = np.arange(len(q))
    if term.mode == "pair":
        touched = lambda: q[rows, states, actions]  # noqa: E731
    elif term.mode == "row":
        touched = lambda: q[rows, states]  # noqa: E731
    else:
        touched = lambda: q.copy()  # noqa: E731
    before = touched()
    apply_prior_step(q, grad, states, actions, term.beta, term.mode, term.max_step)
    return float(np.max(np.abs(touched() - before)))


@dataclass(eq=False)
class PriorTerm(Component):
    """A prior term applied after every TD step: ``Q -= beta * dL/dQ`` on the whole table, pair or row.

    :param grad_fn: ``Q [n, n_states, 4] -> dL/dQ`` of the same shape (Q scale), batched; with
        ``condition``, ``grad_fn(Q, codes [n, n_states])``.
    :param mode: ``"whole"``, ``"pair"`` or ``"row"``.
    :param beta: step size.
    :param max_step: bound on each entry of the step (``None``: unbounded, the thesis).
    :param warmup_episodes: episodes a run completes before its prior term switches on.
    :param refresh_every: the gradient is recomputed every this many steps and reused in between.
    :param condition: a :class:`ProposalPull` earlier in the list: the gradient is conditioned on the
        knowledge of its latest query (as ``GANQLearning`` conditions its discriminator).
    :ivar calls: how many times the gradient was computed in the last batch.
    :ivar step_max: the largest absolute change of any entry by one step (after bounding).
    """

    grad_fn: GradFn
    mode: str = "pair"
    beta: float = 0.5
    max_step: float | None = None
    warmup_episodes: int = 0
    refresh_every: int = 1
    condition: ProposalPull | None = None
    calls: int = field(default=0, init=False)
    step_max: float = field(default=0.0, init=False)
    _grad: np.ndarray | None = field(default=None, init=False, repr=False)

    def __post_init__(self) -> None:
        if not callable(self.grad_fn):
            raise ValueError("prior grad_fn must be callable: Q [n, n_states, 4] -> dL/dQ")
        if self.mode not in PRIOR_UPDATES:
            raise ValueError(f"unknown prior update {self.mode!r}; expected one of {PRIOR_UPDATES}")
        check_prior_beta(self.beta, "prior beta")
        if self.max_step is not None:
            check_prior_max_step(self.max_step, "prior max_step")
        check_int(self.warmup_episodes, "warmup_episodes", 0, MAX_EPISODES)
        check_int(self.refresh_every, "refresh_every", 1, MAX_EPISODES)
        if self.condition is not None and not isinstance(self.condition, ProposalPull):
            raise ValueError("a prior term's condition must be a ProposalPull (it reads its latest query's knowledge)")

    def start(self, run: RunState) -> None:
        if self.condition is not None and self.condition.queried is None:
            raise ValueError("a conditioned PriorTerm must come after its ProposalPull in the components")
        self.calls, self.step_max = 0, 0.0
        self._grad = np.zeros_like(run.q)

    def _gradient(self, q: np.ndarray, runs: np.ndarray | None) -> np.ndarray:
        if self.condition is None:
            return self.grad_fn(q)
        codes = self.condition.queried
        return self.grad_fn(q, codes if runs is None else codes[runs])

    def step(self, run: RunState) -> None:
        q, grad = run.q, self._grad
        active = np.flatnonzero(warmed_up(run.episodes, self.warmup_episodes))
        refresh = run.t % self.refresh_every == 0
        if active.size == run.n_runs:  # every run past its warm-up: work in place, no gathers
            if refresh:
                grad[:] = self._gradient(q, None)
                self.calls += 1
            self.step_max = max(self.step_max, _prior_step(q, grad, run.state, run.action, self))
        elif active.size:
            if refresh:
                grad[active] = self._gradient(q[active], active)
                self.calls += 1
            sub = q[active]
            self.step_max = max(self.step_max, _prior_step(sub, grad[active], run.state[active], run.action[active],
                                                           self))
            q[active] = sub

    def outputs(self) -> dict[str, Any]:
        return {"prior_calls": self.calls, "prior_step_max": self.step_max}


def l2_pull(target: np.ndarray, mode: str = "pair", beta: float = 0.5, warmup_episodes: int = 0,
            refresh_every: int = 1) -> PriorTerm:
    """The L2 baseline: a :class:`PriorTerm` whose gradient is ``Q - target`` (``updates.l2_gradient``).

    :param target: ``[n_states, 4]`` the fixed table (e.g. a prior's mean training table).
    :param mode: ``"whole"``, ``"pair"`` or ``"row"``.
    :param beta: step size.
    :param warmup_episodes: episodes before the pull starts.
    :param refresh_every: gradient recomputed every this many steps.
    :return: the term.
    """
    table = np.asarray(target, dtype=np.float64)
    if table.ndim != 2 or table.shape[1] != 4 or not np.all(np.isfinite(table)):
        raise ValueError(f"the L2 target must be a finite [n_states, 4] table, got shape {table.shape}")
    check_pull_step(beta, "l2_beta")
    return PriorTerm(partial(l2_gradient, target=table), mode, beta, None, warmup_episodes, refresh_every)


class KnowledgeTracking(Component):
    """Each run's tile knowledge, learnt from its own transitions only.

    A :class:`~gan_transfer.envs.knowledge.KnowledgeTracker` for the batch.

    Sets ``run.knowledge`` and, at every step, ``run.found_hole`` and ``run.learnt``; records the known fraction
    of the tiles at each evaluation (output ``known``, ``[R, T]``). On a task family the tracker is the
    family's own (:meth:`~gan_transfer.families.base.TaskFamily.knowledge`, with the family's assumptions:
    FrozenLake's goal corner, MiniGrid's frame), and ``found_hole`` marks a newly learnt cell that is not the
    family's free tile (a wall, lava, a hole: what changes the yardstick's plan).

    :param assume_goal: the goal is known to be the bottom-right tile (as on every generated map; FrozenLake maps
        only: a family's tracker makes its own assumptions).
    """

    def __init__(self, assume_goal: bool = True) -> None:
        self.assume_goal = bool(assume_goal)
        self.known: np.ndarray | None = None

    def start(self, run: RunState) -> None:
        run.found_hole = np.zeros(run.n_runs, dtype=bool)
        run.learnt = np.zeros(run.n_runs, dtype=bool)
        self.known = np.zeros((run.n_runs, run.n_evals))
        if run.family is not None:
            run.knowledge = run.family.knowledge(run.size, run.n_runs)
            self._free = _free_codes(run.family)
            self._before = np.empty_like(np.asarray(run.knowledge.codes))
            # int8 codes: the compiled comparison (free_mask[code + 128]: the code plans as the free tile)
            self._free_mask = np.zeros(256, dtype=bool)
            self._free_mask[self._free[(self._free >= -128) & (self._free < 128)] + 128] = True
            return
        starts = np.unique(run.model.start)
        start = int(starts[0]) if len(starts) == 1 else None
        run.knowledge = KnowledgeTracker(run.n_states, run.n_runs, assume_goal=self.assume_goal, start=start)

    def step(self, run: RunState) -> None:
        if run.family is not None:
            before = self._before
            np.copyto(before, run.knowledge.codes)
            run.learnt = learnt = np.asarray(run.knowledge.observe(run.state, run.next_state, run.reward,
                                                                   run.terminated), dtype=bool)
            run.found_hole = found = np.zeros(learnt.shape, dtype=bool)
            codes = run.knowledge.codes
            if isinstance(codes, np.ndarray) and codes.dtype == np.int8 and codes.flags.c_contiguous \
                    and learnt.shape == (run.n_runs,):
                run.changed = np.empty(run.n_runs, dtype=bool)
                step_kernels._knowledge_changes(codes, before, learnt, self._free_mask, run.changed, found)
                return
            run.changed = None  # not known: a planner compares the codes themselves
            if learnt.any():  # a run that learnt nothing found nothing: compare only the runs that learnt
                runs = np.flatnonzero(learnt)
                codes = np.asarray(codes)[runs]
                found[runs] = ((codes != before[runs]) & ~np.isin(codes, self._free)).any(axis=1)
            return
        codes, rows, nxt = run.knowledge.codes, run.rows, run.next_state
        before = codes[rows, nxt]
        run.learnt = run.knowledge.observe(run.state, nxt, run.reward, run.terminated)
        run.found_hole = (codes[rows, nxt] == HOLE) & (before != HOLE)

    def evaluate(self, run: RunState, k: int) -> None:
        self.known[:, k] = (run.knowledge.codes != len(run.family.knowledge_codes) - 1).mean(axis=1) \
            if run.family is not None else run.knowledge.known_fraction()

    def outputs(self) -> dict[str, Any]:
        return {"known": self.known}


def _free_codes(family: Any) -> np.ndarray:
    """The knowledge codes that plan as the family's free tile (the free tile's own code, and ``unknown``)."""
    names = list(family.knowledge_codes)
    free = {names[-1]}
    tile_knowledge = getattr(family, "tile_knowledge", {})
    if family.free_tile in tile_knowledge:  # a family that does not say: every new cell may change the plan
        free.add(tile_knowledge[family.free_tile])
    return np.array([names.index(n) for n in sorted(free)], dtype=np.int64)


class ProposalPull(Component):
    """A conditional prior's proposal: queried under each run's knowledge, then every ``requery_every`` episodes.

    The runs of one seed are queried together, with noise seeded by ``(salt, seed, timestep)``, so a
    run's proposals do not depend on which other seeds share the batch.

    :param propose: ``propose(codes [n, n_states], seed, previous) -> tables [n, n_states, 4]`` (e.g. a
        conditional prior's best of N samples by its discriminator; ``previous``: the runs' latest proposals,
        ``None`` at the first query).
    :param beta: step of the pull toward the proposal after each TD step, ``Q -= beta (Q - proposal)``
        (0: off).
    :param mode: the pull's ``"whole"`` table, visited ``"pair"`` or ``"row"``.
    :param requery_every: episodes between two queries.
    :param init: start each table from its first proposal (else the engine's initial table).
    :param replace_table: the table *is* the latest proposal (with the engine's ``td=False``: what the
        prior alone knows).
    :param salt: names the noise stream (runs with the same salt and seed share their first proposal).
    :param requery_on_change: skip a due query when the run has learnt nothing since its last one (its
        proposal would be another sample under the same knowledge); the next one waits for new knowledge.
    :ivar queried: ``[R, n_states]`` the knowledge codes of each run's latest query.
    :ivar proposal: ``[R, n_states, 4]`` each run's latest proposal.
    """

    needs_knowledge = True

    def __init__(self, propose: ProposeFn, beta: float = 0.1, mode: str = "whole", requery_every: int = 10,
                 init: bool = True, replace_table: bool = False, salt: str = "proposal",
                 requery_on_change: bool = False) -> None:
        if not callable(propose):
            raise ValueError("propose must be callable: (codes [n, n_states], seed, previous) -> tables "
                             "[n, n_states, 4]")
        self.propose = propose
        self.beta = check_pull_step(beta, "proposal_beta")
        self.mode = check_prior_update(mode)
        self.requery_every = check_int(requery_every, "requery_every", 1, MAX_EPISODES)
        self.init, self.replace_table, self.salt = bool(init), bool(replace_table), str(salt)
        self.requery_on_change = bool(requery_on_change)
        self.queried: np.ndarray | None = None
        self.proposal: np.ndarray | None = None
        self.requeries: np.ndarray | None = None

    def _query(self, run: RunState, runs: np.ndarray, when: int | str) -> None:
        codes = run.knowledge.codes
        seeds = run.seeds[runs]
        for s in np.unique(seeds):
            sel = runs[seeds == s]
            seed = noise_seed(self.salt, int(s), when)
            # after the first query a run's latest proposal can start the prior's planning (fewer steps)
            warm = None if when == "start" else self.proposal[sel]
            tables = np.asarray(self.propose(codes[sel].copy(), seed, warm), dtype=np.float64)
            if tables.shape != (len(sel),) + run.q.shape[1:]:
                raise ValueError(f"propose returned shape {tables.shape}; expected {(len(sel),) + run.q.shape[1:]}")
            self.proposal[sel] = tables
            self.queried[sel] = codes[sel]
            self.requeries[sel] += 1

    def start(self, run: RunState) -> None:
        self.proposal = np.zeros_like(run.q)
        self.queried = run.knowledge.codes.copy()
        self.requeries = np.zeros(run.n_runs, dtype=np.int64)
        self._query(run, run.rows, "start")
        if self.init or self.replace_table:
            run.q[:] = self.proposal

    def step(self, run: RunState) -> None:
        if self.beta:
            apply_prior_step(run.q, l2_gradient(run.q, self.proposal), run.state, run.action, self.beta, self.mode)

    def end_episodes(self, run: RunState, done: np.ndarray) -> None:
        due = done[run.episodes[done] % self.requery_every == 0]
        if due.size and self.requery_on_change:
            due = due[np.any(run.knowledge.codes[due] != self.queried[due], axis=1)]
        if due.size:
            self._query(run, due, run.t)
            if self.replace_table:
                run.q[due] = self.proposal[due]

    def outputs(self) -> dict[str, Any]:
        return {"requeries": self.requeries}


class ModelBasedPlanner(Component):
    """The model-based yardstick: the table is the discounted Q* of the discovered map, replanned on each new hole.

    Unknown tiles are assumed frozen (:meth:`~gan_transfer.envs.knowledge.KnowledgeTracker.assumed_map`).
    It uses the known transition rules, which no learning method does: a yardstick, not a competitor.
    Run it with the engine's ``td=False``.

    On a task family (``run_lockstep(..., family=...)``) it plans with the family's rules
    (:meth:`~gan_transfer.families.base.TaskFamily.exact_model`) on the layout of what each run knows, unknown
    cells the family's free tile (:meth:`~gan_transfer.families.base.TaskFamily.assumed_layout`: FrozenLake's
    frozen, MiniGrid's empty floor), by value iteration (:func:`gan_transfer.families.exact.optimal_q_tables`,
    the outcomes' rewards unscaled: the discount makes the plan take the shortest way); it replans a run when it
    learns a cell that is not free. A FrozenLake family (its rules are FrozenLake's slip model, whatever its
    generator) is planned as FrozenLake maps are, exactly (policy iteration), so its yardstick is the maps path's.

    :param gamma: discount of the plan.
    :param tol: kept for callers (the plan is exact: policy iteration).
    :param ties: the order among tied actions (:data:`~gan_transfer.engine.tie_order.TIE_ORDERS`; ``"first"``, the
        lowest index, as before the setting existed).
    """

    needs_knowledge = True

    def __init__(self, gamma: float = 0.99, tol: float = 1e-8, ties: str = "first") -> None:
        self.gamma = check_gamma(gamma)
        self.tol = check_positive(tol, "tol")  # kept for callers; policy iteration needs no tolerance
        self.ties = TieOrder(ties)
        self._outcomes = np.zeros((0, 4, 3), dtype=np.int64)
        self._policy = np.zeros((0, 0), dtype=np.int64)
        self._family_plan = False

    def _plan(self, run: RunState, runs: np.ndarray) -> np.ndarray:
        # batched policy iteration (exact solves) on the assumed maps: the Q* of optimal_q_tables without
        # its value iteration's tolerance, and many times faster on large maps
        from gan_transfer.engine.posterior_sampling import plan_q_tables

        codes = run.knowledge.codes[runs]
        if not np.all(np.any(codes == GOAL, axis=1)):
            raise ValueError("the goal is not known yet; pass assume_goal=True or wait until it is reached")
        boards = np.where(codes == UNKNOWN, FROZEN, codes)
        q, self._policy[runs], _ = plan_q_tables(boards, self._outcomes, self.gamma, self._policy[runs])
        return q

    def _plan_family(self, run: RunState, runs: np.ndarray) -> np.ndarray:
        from gan_transfer.families.exact import optimal_q_tables

        family, codes = run.family, run.knowledge.codes
        layouts = [family.assumed_layout(codes[i], run.size) for i in runs]
        ids = ["".join(rows) for rows in layouts]
        distinct = list(dict.fromkeys(ids))
        first = [ids.index(i) for i in distinct]
        try:
            model = family.exact_model([layouts[i] for i in first])
        except ValueError as err:
            raise ValueError(f"the model-based planner cannot plan on what a run knows: {err}") from None
        tables = optimal_q_tables(model, self.gamma, tol=min(self.tol, 1e-10), stationary_reward=True)
        where = {key: j for j, key in enumerate(distinct)}
        return tables[[where[i] for i in ids]]

    def _exact_lake(self, run: RunState) -> bool:
        """Whether the runs' rules are FrozenLake's slip model (any FrozenLake family): plan exactly, as on maps."""
        from gan_transfer.families.frozen_lake import FrozenLakeFamily

        return run.family is None or isinstance(run.family, FrozenLakeFamily)

    def start(self, run: RunState) -> None:
        from gan_transfer.engine.posterior_sampling import slip_outcomes

        self.ties.start(run)
        self._family_plan = not self._exact_lake(run)
        if self._family_plan:
            run.q[:] = self.ties.apply(run.rows, self._plan_family(run, run.rows))
            return
        slippery = True if run.family is None else run.family.is_slippery
        self._outcomes = slip_outcomes(run.size or run.model.size, slippery)
        self._policy = np.zeros((run.n_runs, run.n_states), dtype=np.int64)  # each run's plan starts the next
        run.q[:] = self.ties.apply(run.rows, self._plan(run, run.rows))

    def step(self, run: RunState) -> None:
        if not run.found_hole.any():  # nothing found this step: the plans stand
            return
        found = np.flatnonzero(run.found_hole)
        if found.size:
            plan = self._plan_family(run, found) if self._family_plan else self._plan(run, found)
            run.q[found] = self.ties.apply(found, plan)
