"""Planning on a task family's posterior: PSRL with the family's conditional sampler, and the marginals' planners.

Both are yardsticks of the families benchmark (:mod:`gan_transfer.benchmark.families`): like the model-based
planner (:class:`~gan_transfer.engine.components.ModelBasedPlanner`) they are handed the family's rules
(:meth:`~gan_transfer.families.base.TaskFamily.exact_model`), which no learner is, and act epsilon-greedily on
their plan (the engine's ``td=False``). What they add is the family's *distribution* of layouts, conditioned on
what each run knows (:func:`gan_transfer.families.sampling.conditional_sampler`: the family's own sampler, or
the package's generic rejection sampler; every draw is checked against the run's knowledge, and an inconsistent
one is a ``ValueError``, never used).

- :class:`FamilyPosteriorSampling` (PSRL, Osband, Russo & Van Roy 2013): each run holds one layout drawn from
  the posterior and plans on it (discounted Q* by value iteration, :func:`~gan_transfer.families.exact.
  optimal_q_tables`, the outcomes' rewards unscaled as the yardstick's). It redraws at an episode end when it
  learnt a cell since its last draw (``resample="on_new_knowledge"``, the lazy PSRL of FrozenLake's
  :class:`~gan_transfer.engine.posterior_sampling.PosteriorSampling`) or at every episode end
  (``"every_episode"``), and at once when a cell it just learnt contradicts its sample.
- :class:`PosteriorMeanPlanner`: the yardstick's planner on the conditional marginals of the unknown cells. It
  plans on the *mean model* of ``n_draws`` posterior draws: ``Q(s, a) = mean_l sum_k p_l(k) (r_l(k) + gamma
  [s'_l(k) not terminal in l] V(s'_l(k)))`` with one value function ``V`` shared by the draws, a draw in which
  ``s`` itself is terminal adding nothing to ``Q(s, .)`` while its weight stays ``1 / n_draws``. So a state's value
  is scaled down by the share of draws in which its cell is not terminal (a lava cell), on top of the share of
  draws that survive entering it: even with infinitely many draws this is *not* the plan on the per-cell
  marginals (:func:`~gan_transfer.engine.belief_planner.plan_on_belief`, which :class:`ExactPosteriorPlanner`
  runs on the exact ones); it is warier of uncertain lava cells (on LavaGapS6's start knowledge, 0.10 against
  0.37 for the best first action). Where cells cannot be terminal (SimpleCrossing's walls) the two agree in the
  limit, the draws' marginals carrying a Monte Carlo error (standard error at most ``0.5 / sqrt(n_draws)``).
  It replans a run at
  an episode end after it learnt a cell, and at once when it learns a cell that is not the family's free tile; at
  a replan it keeps the draws that agree with the new knowledge (a draw of the earlier posterior that agrees with
  the new knowledge is a draw of the new posterior, the likelihood being an indicator) and draws afresh only in
  place of the others.
- :class:`ExactPosteriorPlanner`: the same planner on the *exact* conditional marginals, where the family's
  sampler computes them (``marginals_exact``: the MiniGrid enumerations), i.e. the limit of
  :class:`PosteriorMeanPlanner` as ``n_draws`` grows; no draws, so no Monte Carlo error. A family whose sampler
  only estimates its marginals is refused.

Draws are deterministic and independent of the batch layout: draw ``d`` of a run reads a numpy generator seeded
by ``(salt, the run's stream key, d)``, and each run's sampler call is its own.
"""

from __future__ import annotations

import hashlib
import math
from typing import Any, ClassVar

import numba
import numpy as np

from gan_transfer.engine import step_kernels
from gan_transfer.engine.belief_planner import BeliefPlanner
from gan_transfer.engine.components import Component
from gan_transfer.engine.state import RunState
from gan_transfer.engine.tie_order import TieOrder
from gan_transfer.hyperparameters import check_choice, check_int, check_range
from gan_transfer.ties import settle_ties

#: when a run redraws (or replans) at an episode end
RESAMPLE_RULES = ("on_new_knowledge", "every_episode")


def _salted(keys: np.ndarray, salt: str) -> list[int]:
    """Each run's draw key: a stable hash of the salt and the run's stream key."""
    out = []
    for key in np.asarray(keys, dtype=np.uint64).tolist():
        out.append(int.from_bytes(hashlib.blake2b(f"{salt}:{key}".encode(), digest_size=8).digest(), "little"))
    return out


def _needs(run: RunState, row: str) -> Any:
    """The family's conditional sampler at the runs' size, or a ValueError naming the row and the missing piece."""
    from gan_transfer.families.sampling import conditional_sampler

    if run.family is None:
        raise ValueError(f"{row} runs on a task family (run_lockstep(..., family=...)); FrozenLake maps without a "
                         "family have PosteriorSampling")
    try:
        return conditional_sampler(run.family, run.size)
    except ValueError as err:
        raise ValueError(f"{row} needs a conditional sampler of task family {run.family.name!r}: {err}") from None


def check_family_posterior(family: Any, size: int, row: str) -> None:
    """Check, before any work, that a family has what the posterior rows need (its knowledge codes and rules).

    :param family: the task family.
    :param size: the layouts' side.
    :param row: the row's name, for the error.
    :raises ValueError: naming the row and the missing piece.
    """
    from gan_transfer.families.sampling import tile_codes

    try:
        family.check_size(size)
        tile_codes(family)
    except ValueError as err:
        raise ValueError(f"row {row!r} needs a conditional sampler of task family {family.name!r}: {err}") from None


#: layouts whose model (and plan) a component keeps, for draws that repeat
CACHE_LAYOUTS = 2_000


class _LayoutCache:
    """The family's model arrays (and a value per layout) of the layouts drawn so far, at most ``limit`` of them."""

    def __init__(self, family: Any, limit: int = CACHE_LAYOUTS) -> None:
        self.family, self.limit = family, int(limit)
        self.arrays: dict[str, tuple[np.ndarray, ...]] = {}
        self.values: dict[str, np.ndarray] = {}

    def model(self, layouts: list[tuple[str, ...]]) -> Any:
        """One :class:`~gan_transfer.families.sparse_model.SparseModel` of the layouts (built once per layout)."""
        from gan_transfer.families.sparse_model import SparseModel

        ids = ["".join(x) for x in layouts]
        missing = list(dict.fromkeys(i for i in ids if i not in self.arrays))
        if missing:
            first = [ids.index(i) for i in missing]
            built = self.family.exact_model([layouts[j] for j in first])
            self.template = built
            if len(self.arrays) + len(missing) > self.limit:  # full: keep only the layouts of this call
                self.arrays = {i: self.arrays[i] for i in ids if i in self.arrays}
                self.values = {i: self.values[i] for i in ids if i in self.values}
            for j, key in enumerate(missing):
                self.arrays[key] = (built.next_states[j], built.probs[j], built.rewards[j], built.terminal[j],
                                    built.success[j], built.start[j])
        parts = [self.arrays[i] for i in ids]
        return SparseModel(family=self.family.name, layout_ids=tuple(ids),
                           next_states=np.stack([p[0] for p in parts]), probs=np.stack([p[1] for p in parts]),
                           rewards=np.stack([p[2] for p in parts]), terminal=np.stack([p[3] for p in parts]),
                           success=np.stack([p[4] for p in parts]), start=np.array([p[5] for p in parts]),
                           step_scale=self.template.step_scale)


class _FamilyPlanner(Component):
    """Shared parts: the sampler, per-run draw streams, the resample rule, the layouts' cache."""

    needs_knowledge: ClassVar[bool] = True
    row = "posterior planning"

    def __init__(self, gamma: float, resample: str, salt: str, ties: str = "first") -> None:
        self.gamma = check_range(gamma, "gamma", 0.0, 1.0, high_open=True)
        self.resample = check_choice(resample, "resample", RESAMPLE_RULES)
        self.salt = str(salt)
        self.ties = TieOrder(ties)

    def _start(self, run: RunState) -> None:
        self.ties.start(run)
        self.sampler = _needs(run, self.row)
        self._keys = _salted(run.keys, self.salt)
        self.samples = np.zeros(run.n_runs, dtype=np.int64)
        self._planned_codes = np.array(run.knowledge.codes, copy=True)
        self._stale = np.zeros(run.n_runs, dtype=bool)  # the codes may differ from the planned ones
        self.cache = _LayoutCache(run.family)

    def _draw(self, run: RunState, i: int, n: int) -> list[tuple[str, ...]]:
        rng = np.random.default_rng([self._keys[i], int(self.samples[i])])
        self.samples[i] += 1
        codes = np.repeat(np.asarray(run.knowledge.codes[i : i + 1]), n, axis=0)
        return self.sampler(codes, rng)

    def _track(self, run: RunState) -> None:
        """Note the runs whose codes changed at this step (all of them when the tracker does not say)."""
        if run.changed is None:
            self._stale[:] = True
        else:
            self._stale |= run.changed

    def _due(self, run: RunState) -> np.ndarray:
        codes, planned = run.knowledge.codes, self._planned_codes
        if self.resample == "on_new_knowledge" and isinstance(codes, np.ndarray) and codes.dtype == planned.dtype \
                and codes.shape == planned.shape and codes.flags.c_contiguous and run.ended.dtype == np.bool_:
            due = np.empty(run.n_runs, dtype=bool)  # the comparison below, compiled
            step_kernels._replan_due(run.ended, self._stale, codes, planned, due)
            return due
        due = run.ended.copy()
        if self.resample == "on_new_knowledge" and due.any():
            ended = np.flatnonzero(due)
            stale = ended[self._stale[ended]]  # a run whose codes did not change since its plan: not due
            due[ended] = False
            if stale.size:
                codes = np.asarray(run.knowledge.codes)
                due[stale] = (codes[stale] != self._planned_codes[stale]).any(axis=1)
        return due


class FamilyPosteriorSampling(_FamilyPlanner):
    """PSRL on a task family: each run plans on a layout drawn from the family's posterior (module docs).

    Put it after a :class:`~gan_transfer.engine.components.KnowledgeTracking` and run the engine with a family and
    ``td=False``.

    :param gamma: discount of the plans, in [0, 1).
    :param resample: ``"on_new_knowledge"`` or ``"every_episode"`` (:data:`RESAMPLE_RULES`).
    :param salt: names the draws' streams.
    :param ties: the order among tied actions (:data:`~gan_transfer.engine.tie_order.TIE_ORDERS`).
    :ivar layouts: each run's current sample.
    """

    row = "PSRL on a task family"

    def __init__(self, gamma: float = 0.99, resample: str = "on_new_knowledge", salt: str = "family_psrl",
                 ties: str = "first") -> None:
        super().__init__(gamma, resample, salt, ties)
        self.layouts: list[tuple[str, ...]] = []

    def start(self, run: RunState) -> None:
        self._start(run)
        self.layouts = [()] * run.n_runs
        self.contradictions = np.zeros(run.n_runs, dtype=np.int64)
        self._sample_codes = np.zeros_like(np.asarray(run.knowledge.codes))
        self._redraw(run, run.rows)

    def _redraw(self, run: RunState, runs: np.ndarray) -> None:
        from gan_transfer.families.exact import optimal_q_tables
        from gan_transfer.families.sampling import layout_knowledge

        drawn = [self._draw(run, int(i), 1)[0] for i in runs]
        ids = ["".join(x) for x in drawn]
        distinct = [i for i in dict.fromkeys(ids) if i not in self.cache.values]
        if distinct:
            model = self.cache.model([drawn[ids.index(i)] for i in distinct])
            tables = optimal_q_tables(model, self.gamma, tol=1e-10, stationary_reward=True)
            for j, key in enumerate(distinct):
                self.cache.values[key] = tables[j]
        run.q[runs] = self.ties.apply(runs, np.stack([self.cache.values[i] for i in ids]))
        full = layout_knowledge(run.family, drawn)
        for j, i in enumerate(runs):
            self.layouts[int(i)] = drawn[j]
        self._sample_codes[runs] = full
        self._planned_codes[runs] = np.asarray(run.knowledge.codes)[runs]
        self._stale[runs] = False

    def step(self, run: RunState) -> None:
        self._track(run)
        learnt = run.learnt is not None and bool(run.learnt.any())
        if not learnt and not run.ended.any():  # no episode ended and nothing learnt: no redraw is due
            return
        due = self._due(run)
        if learnt:
            learnt = np.flatnonzero(run.learnt)
            codes = np.asarray(run.knowledge.codes)[learnt]
            unknown = len(run.family.knowledge_codes) - 1
            wrong = ((codes != unknown) & (codes != self._sample_codes[learnt])).any(axis=1)
            self.contradictions[learnt[wrong]] += 1
            due[learnt[wrong]] = True
        runs = np.flatnonzero(due)
        if runs.size:
            self._redraw(run, runs)

    def outputs(self) -> dict[str, Any]:
        return {"psrl_samples": self.samples.copy(), "psrl_contradictions": self.contradictions.copy()}


@numba.njit(cache=True)
def _mean_model_terms(next_states, probs, rewards, terminal, ptr, factor, reward, target, bootstrap,
                      count):  # pragma: no cover - compiled
    """The mean model's terms of each ``(s, a)``, in the sweep's order (draw, then outcome), compacted.

    A draw terminal at ``s`` and an outcome of probability 0 add nothing: they are left out. A term is
    ``factor * (reward + [bootstrap] gamma V(target))`` with ``factor = pr / n_draws`` as the sweep computes it
    (``weight * pr``); consecutive equal terms are stored once with their ``count`` (the sweep adds the same value
    ``count`` times, in order). Returns the number of terms; ``ptr[s * n_actions + a]`` starts each pair's.
    """
    n_draws, n_states, n_actions, n_out = next_states.shape
    weight = 1.0 / n_draws
    n = 0
    for s in range(n_states):
        for a in range(n_actions):
            ptr[s * n_actions + a] = n
            first = n
            for lay in range(n_draws):
                if terminal[lay, s]:
                    continue
                for k in range(n_out):
                    pr = probs[lay, s, a, k]
                    if pr == 0.0:
                        continue
                    f = weight * pr
                    s2 = next_states[lay, s, a, k]
                    r = rewards[lay, s, a, k]
                    boot = not terminal[lay, s2]
                    same = n > first and factor[n - 1] == f and reward[n - 1] == r and target[n - 1] == s2
                    if same and bootstrap[n - 1] == boot and math.copysign(1.0, r) == math.copysign(1.0, reward[n - 1]):
                        count[n - 1] += 1
                        continue
                    factor[n], reward[n], target[n], bootstrap[n], count[n] = f, r, s2, boot, 1
                    n += 1
    ptr[n_states * n_actions] = n
    return n


@numba.njit(cache=True)
def _mean_model_kernel(ptr, factor, reward, target, bootstrap, count, n_actions, gamma, tol, max_iterations,
                       value, out):  # pragma: no cover - compiled
    """Gauss-Seidel value iteration on the compacted terms: the sums of the original sweep, term for term."""
    n_states = value.shape[0]
    for _ in range(max_iterations):
        change = 0.0
        for s in range(n_states):
            best = -np.inf
            for a in range(n_actions):
                q = 0.0
                for j in range(ptr[s * n_actions + a], ptr[s * n_actions + a + 1]):
                    gain = reward[j]
                    if bootstrap[j]:
                        gain += gamma * value[target[j]]
                    term = factor[j] * gain
                    for _repeat in range(count[j]):
                        q += term
                out[s, a] = q
                if q > best:
                    best = q
            change = max(change, abs(best - value[s]))
            value[s] = best
        if change < tol:
            break


def mean_model_q(model: Any, gamma: float, value: np.ndarray | None = None, tol: float = 1e-8,
                 max_iterations: int = 100_000) -> np.ndarray:
    """The discounted Q* of the mean model of a model's layouts (one value function shared by all of them).

    :param model: a :class:`~gan_transfer.families.sparse_model.SparseModel` of the draws (rewards unscaled).
    :param gamma: discount, in [0, 1).
    :param value: ``[n_states]`` a value function to start from (a warm start; default zeros).
    :param tol: the sweeps stop when no state's value changes by more than this.
    :param max_iterations: sweeps at most.
    :return: ``[n_states, n_actions]``.
    """
    gamma = check_range(gamma, "gamma", 0.0, 1.0, high_open=True)
    v = np.zeros(model.n_states) if value is None else np.array(value, dtype=np.float64)
    out = np.zeros((model.n_states, model.n_actions))
    next_states = np.ascontiguousarray(model.next_states, dtype=np.int64)
    size = next_states.size
    ptr = np.empty(model.n_states * model.n_actions + 1, dtype=np.int64)
    factor, reward = np.empty(size), np.empty(size)
    target, bootstrap, count = np.empty(size, dtype=np.int64), np.empty(size, dtype=np.bool_), np.empty(size, np.int64)
    _mean_model_terms(next_states, np.ascontiguousarray(model.probs, dtype=np.float64),
                      np.ascontiguousarray(model.rewards, dtype=np.float64),
                      np.ascontiguousarray(model.terminal, dtype=np.bool_), ptr, factor, reward, target, bootstrap,
                      count)
    _mean_model_kernel(ptr, factor, reward, target, bootstrap, count, int(model.n_actions), float(gamma), float(tol),
                       int(max_iterations), v, out)
    return settle_ties(out)


class PosteriorMeanPlanner(_FamilyPlanner):
    """The yardstick's planner on a task family's conditional marginals: the mean model of posterior draws (Monte
    Carlo; :class:`ExactPosteriorPlanner` plans on the exact marginals where the family's sampler gives them).

    Put it after a :class:`~gan_transfer.engine.components.KnowledgeTracking` and run the engine with a family and
    ``td=False``.

    :param gamma: discount of the plans, in [0, 1).
    :param n_draws: posterior draws behind each plan (the marginals' Monte Carlo sample).
    :param resample: ``"on_new_knowledge"`` or ``"every_episode"`` (:data:`RESAMPLE_RULES`).
    :param salt: names the draws' streams.
    :param ties: the order among tied actions (:data:`~gan_transfer.engine.tie_order.TIE_ORDERS`).
    """

    row = "the posterior planner on draws"

    def __init__(self, gamma: float = 0.99, n_draws: int = 32, resample: str = "on_new_knowledge",
                 salt: str = "family_marginals", ties: str = "first") -> None:
        super().__init__(gamma, resample, salt, ties)
        self.n_draws = check_int(n_draws, "n_draws", 1, 10_000)

    def start(self, run: RunState) -> None:
        self._start(run)
        self.plans = np.zeros(run.n_runs, dtype=np.int64)
        self.redrawn = np.zeros(run.n_runs, dtype=np.int64)
        self._draws: list[list[tuple[str, ...]]] = [[()] * self.n_draws for _ in range(run.n_runs)]
        self._draw_codes = np.zeros((run.n_runs, self.n_draws, run.size * run.size), dtype=np.int8)
        self._replan(run, run.rows)

    def _replan(self, run: RunState, runs: np.ndarray) -> None:
        from gan_transfer.families.sampling import layout_knowledge

        codes, unknown = np.asarray(run.knowledge.codes), len(run.family.knowledge_codes) - 1
        for i in runs.tolist():
            # a draw of the earlier posterior that agrees with the new knowledge is a draw of the new posterior
            # (the likelihood is an indicator): keep those, draw afresh only in place of the others
            keep = ((codes[i] == unknown) | (codes[i] == self._draw_codes[i])).all(axis=1) if self.plans[i] else \
                np.zeros(self.n_draws, dtype=bool)
            redo = np.flatnonzero(~keep)
            if redo.size:
                fresh = self._draw(run, i, int(redo.size))
                for j, layout in zip(redo.tolist(), fresh):
                    self._draws[i][j] = layout
                self._draw_codes[i][redo] = layout_knowledge(run.family, fresh)
                self.redrawn[i] += redo.size
            model = self.cache.model(self._draws[i])
            start = run.q[i].max(axis=1) if self.plans[i] else None  # warm start from the previous plan
            run.q[i] = self.ties.apply(np.array([i]), mean_model_q(model, self.gamma, start)[None])[0]
            self.plans[i] += 1
        self._planned_codes[runs] = np.asarray(run.knowledge.codes)[runs]
        self._stale[runs] = False

    def step(self, run: RunState) -> None:
        self._track(run)
        found = run.found_hole is not None and bool(run.found_hole.any())
        if not found and not run.ended.any():  # no episode ended and no cell found: no replan is due
            return
        due = self._due(run)
        if found:
            due |= run.found_hole
        runs = np.flatnonzero(due)
        if runs.size:
            self._replan(run, runs)

    def outputs(self) -> dict[str, Any]:
        return {"mean_plans": self.plans.copy(), "mean_redrawn": self.redrawn.copy()}



class ExactPosteriorPlanner(BeliefPlanner):
    """The yardstick's planner on a task family's *exact* conditional marginals (no draws).

    The limit of :class:`PosteriorMeanPlanner` as its draws grow: each run plans on the per-cell marginals that the
    family's sampler computes exactly (``marginals_exact``, e.g. the enumerations of
    :mod:`gan_transfer.families.minigrid_sampler`), by :func:`~gan_transfer.engine.belief_planner.plan_on_belief`
    (the layout prior's planner, :class:`~gan_transfer.engine.belief_planner.BeliefPlanner`, whose replan rule is
    :class:`PosteriorMeanPlanner`'s: at an episode end after it learnt a cell, and at once when it learns a cell that
    is not the family's free tile). A family whose sampler only estimates its marginals (the example's particle
    filter) is refused: the row's name promises exact ones.

    The belief's classes are the knowledge codes that some unknown cell can hold at the start, the free tile's
    first (a posterior's support only shrinks as knowledge grows, so they serve every later plan; a plan that finds
    mass outside them is a ``ValueError``). Put it after a :class:`~gan_transfer.engine.components.KnowledgeTracking`
    and run the engine with a family and ``td=False``.

    :param gamma: discount of the plans, in [0, 1).
    :param ties: the order among tied actions (:data:`~gan_transfer.engine.tie_order.TIE_ORDERS`).
    """

    row = "the exact posterior planner"

    def __init__(self, gamma: float = 0.99, ties: str = "first") -> None:
        super().__init__(self.exact_belief, (), gamma, ties)

    def start(self, run: RunState) -> None:
        self.sampler = _needs(run, self.row)
        if not self.sampler.exact_marginals:
            raise ValueError(f"{self.row} needs exact marginals: the {self.sampler.source} only estimates them")
        codes = np.asarray(run.knowledge.codes)
        n_known = len(run.family.knowledge_codes) - 1
        mass = np.where((codes == n_known)[:, :, None], self.sampler.marginals(codes), 0.0).max(axis=(0, 1))
        # the free tile's code first: plan_on_belief reads the first class where an outcome does not vary
        free = run.family.knowledge_codes.index(run.family.tile_knowledge[run.family.free_tile])
        order = [free, *(k for k in range(n_known) if k != free)]
        self.class_codes = np.array([k for k in order if mass[k] > 0 or k == free], dtype=np.int64)
        self.classes = tuple(run.family.knowledge_codes[k] for k in self.class_codes)
        super().start(run)

    def exact_belief(self, codes: np.ndarray) -> np.ndarray:
        """``[n, n_cells, n_classes]`` the exact marginals of the classes on unknown cells, one-hot on known ones.

        :param codes: ``[n, n_cells]`` knowledge codes.
        :raises ValueError: if an unknown cell has mass on a code outside the classes.
        """
        codes = np.asarray(codes)
        marginals = self.sampler.marginals(codes)
        unknown = codes == marginals.shape[2]  # the last code, "unknown", is no class of the marginals
        outside = np.delete(marginals, self.class_codes, axis=2)
        if outside.size and np.where(unknown[:, :, None], outside, 0.0).max() > 1e-12:
            raise ValueError(f"{self.row}: a posterior gives an unknown cell a tile outside the classes "
                             f"{list(self.classes)} chosen at the start")
        out = marginals[:, :, self.class_codes]
        known_class = np.zeros(codes.shape, dtype=np.int64)  # a known cell's outcome is known: any one class
        for k, code in enumerate(self.class_codes):
            known_class[codes == code] = k
        out[~unknown] = np.eye(len(self.class_codes))[known_class[~unknown]]
        return out

    def outputs(self) -> dict[str, Any]:
        return {"exact_plans": self.plans.copy()}
