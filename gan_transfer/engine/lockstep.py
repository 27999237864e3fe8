"""Tabular Q-learning on many runs in lockstep: one environment step of every run per iteration.

A *run* is a (map, seed) pair. All runs advance together, vectorised with numpy over ``[R]``
states and ``[R, n_states, 4]`` Q-tables, so that a prior term can be evaluated for every run in
one batched call (the discriminator's gradient is one torch call per step for all runs). The
benchmark runs every method on this engine: a method is a list of components
(:mod:`gan_transfer.engine.components`) plugged into the one step loop, with TD learning on or off.

- Dynamics (:mod:`gan_transfer.engine.dynamics`; the loop is model-agnostic): on FrozenLake maps,
  :func:`gan_transfer.envs.model.build_model` (``outcomes``, ``terminal``, ``goal``, ``start``): each step
  picks one of the three equally likely outcomes of the action; on a task family
  (``run_lockstep(layouts, ..., family=family)``), the family's sparse exact model
  (:meth:`~gan_transfer.families.base.TaskFamily.exact_model`): each step draws the next state from the sparse
  row with the run's own uniform, rewards with the family's per-step factor (MiniGrid's ``1 - 0.9 t /
  max_steps``), ends the episode on the model's terminal states or at the family's ``max_steps``, and counts a
  success state as the goal. The FrozenLake maps path is the published results' own, unchanged.
- Update rules: only :mod:`gan_transfer.updates` (``epsilon_greedy``, ``td_target``,
  ``bootstrap_weight``, ``td_update``, ``failure_penalty``; the components use ``warmed_up``,
  ``apply_prior_step``, ``l2_gradient``). Each step: act, TD step and failure penalty (``td=True``),
  then every component's ``step`` in the order given, then the episode bookkeeping and the
  components' ``end_episodes`` (a component that keeps the base class's no-op hook is not called). The draws, the
  action, the outcome, the TD step and the bookkeeping run compiled (:mod:`gan_transfer.engine.step_kernels`), the
  rules' arithmetic in the same order, so the numbers are those of the numpy expressions (kept for tables of
  another dtype or layout).
- Random streams (:mod:`gan_transfer.engine.streams`): each run owns a splitmix64 counter stream
  keyed by ``(seed, map id)``; draw ``j`` of step ``t`` is a pure function of the key, ``t`` and ``j``.
  Results therefore do not depend on the batch layout except through the components' batched calls
  (a prior's float sums may differ in the last bits between layouts); for the same layout and seed
  they are identical.
- Evaluation: every ``eval_every`` timesteps (and at 0), the exact success probability and shaped
  return of every run's greedy policy (:func:`gan_transfer.envs.model.evaluate_greedy`; on a family
  :func:`gan_transfer.families.exact.evaluate_greedy`, ``shaped`` being the family's own return), and the
  thesis's online training reward: the mean return of each run's last ``window`` episodes.
- NaN guard: a table that holds NaN or infinite values at an evaluation (the thesis's unbounded
  discriminator step can diverge) stops the batch with a
  :class:`~gan_transfer.hyperparameters.DivergedError` naming the runs and the settings in play, so no
  result is ever computed from a diverged table (the searches mark such a candidate failed).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from gan_transfer.engine import step_kernels
from gan_transfer.engine.components import Component, KnowledgeTracking, PriorTerm
from gan_transfer.engine.dynamics import MapDynamics, SparseDynamics, run_model
from gan_transfer.engine.exploration import UCBExploration
from gan_transfer.engine.state import RunState
from gan_transfer.engine.streams import DRAWS_PER_STEP, run_key, stream_uniforms
from gan_transfer.envs.model import REWARDS, MapModel, build_model
from gan_transfer.families.base import TaskFamily
from gan_transfer.families.sparse_model import SparseModel
from gan_transfer.hyperparameters import (
    MAX_TIMESTEPS,
    check_epsilon,
    check_failure_penalty,
    check_finite_table,
    check_fraction,
    check_gamma,
    check_learning_rate,
    check_q_table_values,
    check_q_value,
)
from gan_transfer.updates import bootstrap_weight, epsilon_greedy, td_target, td_update
from gan_transfer.updates import failure_penalty as penalise_failure


@dataclass(frozen=True)
class EpsilonSchedule:
    """Epsilon from ``start`` to ``end`` linearly over the first ``fraction`` of the budget, then ``end``.

    :param start: value at timestep 0.
    :param end: value from ``fraction * budget`` on.
    :param fraction: share of the budget over which the value moves, in (0, 1].
    """

    start: float
    end: float
    fraction: float

    def __post_init__(self) -> None:
        for name in ("start", "end"):
            check_epsilon(getattr(self, name), f"epsilon schedule {name}")
        check_fraction(self.fraction, "epsilon schedule fraction")

    def __call__(self, step: int, budget: int) -> float:
        progress = min(1.0, step / (self.fraction * budget))
        return self.start + (self.end - self.start) * progress


@dataclass
class LockstepResult:
    """Curves of every run on the evaluation grid.

    :param timesteps: ``[T]`` the grid (0, eval_every, ..., the budget).
    :param success: ``[R, T]`` exact success probability of the greedy policy.
    :param shaped: ``[R, T]`` exact expected inverse-steps return of the greedy policy (on a task family: its
        exact expected return under the family's own reward, e.g. MiniGrid's).
    :param online: ``[R, T]`` mean return of each run's last ``window`` training episodes (0 before any).
    :param episodes: ``[R]`` training episodes completed.
    :param q_tables: ``[R, n_states, n_actions]`` final tables (4 actions on FrozenLake).
    :param prior_calls: how many times the prior terms' gradients were computed.
    :param prior_step_max: largest absolute change of any entry by one prior step (after bounding).
    :param extra: ``nonfinite_runs``: kept for the run files' format, always empty (a table that turns NaN
        or infinite stops the batch with a :class:`~gan_transfer.hyperparameters.DivergedError`); and what
        the components output
        (``known`` ``[R, T]``, ``requeries`` ``[R]``, ...).
    """

    timesteps: np.ndarray
    success: np.ndarray
    shaped: np.ndarray
    online: np.ndarray
    episodes: np.ndarray
    q_tables: np.ndarray
    prior_calls: int = 0
    prior_step_max: float = 0.0
    extra: dict = field(default_factory=dict)


def _check_config(timesteps, eval_every, learning_rate, gamma, epsilon, max_steps, reward, window, td) -> None:
    for name, v in (("timesteps", timesteps), ("eval_every", eval_every), ("max_steps", max_steps), ("window", window)):
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or not 1 <= v <= MAX_TIMESTEPS:
            raise ValueError(f"{name} is {v!r}; expected a positive integer <= {MAX_TIMESTEPS:,}")
    if timesteps % eval_every:
        raise ValueError(f"timesteps ({timesteps}) must be a multiple of eval_every ({eval_every})")
    check_learning_rate(learning_rate)
    check_gamma(gamma)
    if not isinstance(epsilon, EpsilonSchedule):
        check_epsilon(epsilon)
    if reward not in REWARDS:
        raise ValueError(f"unknown reward {reward!r}; expected one of {REWARDS}")
    if not isinstance(td, (bool, np.bool_)):
        raise ValueError(f"td is {td!r}; expected True or False")


def _check_components(components: Sequence[Component]) -> list[Component]:
    comps = list(components)
    tracked = False
    for c in comps:
        if not isinstance(c, Component):
            raise ValueError(f"components must be engine Components (gan_transfer.engine.components), got "
                             f"{type(c).__name__}")
        if c.needs_knowledge and not tracked:
            raise ValueError(f"{type(c).__name__} reads the runs' knowledge: put a KnowledgeTracking before it")
        tracked = tracked or isinstance(c, KnowledgeTracking)
    if len(set(map(id, comps))) != len(comps):
        raise ValueError("a component appears twice in the list (each keeps its own state)")
    return comps


def _check_exploration(exploration: UCBExploration | None, epsilon: float | EpsilonSchedule, q_init: Any,
                       td: bool) -> None:
    if exploration is None:
        return
    if not isinstance(exploration, UCBExploration):
        raise ValueError(f"exploration must be None or a UCBExploration, got {type(exploration).__name__}")
    greedy = epsilon == 0 if not isinstance(epsilon, EpsilonSchedule) else epsilon.start == epsilon.end == 0
    if not greedy:
        raise ValueError(f"UCB exploration acts greedily on its optimistic tables; pass epsilon=0 (got {epsilon!r})")
    if q_init is not None:
        raise ValueError("UCB exploration starts every table at its value_max; pass q_init=None")
    if not td:
        raise ValueError("UCB exploration is a TD rule; it needs td=True")


def _runs(model: MapModel | SparseModel, run_maps, seeds, q_init, timesteps: int, eval_every: int,
          family: TaskFamily | None = None, size: int = 0) -> RunState:
    """The batch's :class:`RunState`, its inputs checked (a number as ``q_init``: every entry starts there).

    ``model`` is FrozenLake's :class:`MapModel` of the maps, or (with ``family``) the family's sparse model of
    the layouts; the run's model holds one map (layout) per run.
    """
    run_maps = np.asarray(run_maps, dtype=np.int64)
    seeds = np.asarray(seeds, dtype=np.int64)
    if run_maps.ndim != 1 or run_maps.shape != seeds.shape or run_maps.size == 0:
        raise ValueError(f"run_maps {run_maps.shape} and seeds {seeds.shape} must be equal non-empty 1-D arrays")
    n_maps = model.n_layouts if family is not None else model.n_maps
    if run_maps.min() < 0 or run_maps.max() >= n_maps:
        raise ValueError(f"run_maps must index the {n_maps} maps")
    n_runs, n_states = run_maps.size, model.n_states
    n_actions = model.n_actions if family is not None else 4
    shape = (n_runs, n_states, n_actions)
    if q_init is None:
        q = np.zeros(shape)
    elif np.ndim(q_init) == 0:
        q = np.full(shape, check_q_value(q_init, "q_init"))
    else:
        q = np.array(q_init, dtype=np.float64)
        if q.shape != shape:
            raise ValueError(f"q_init must be finite with shape {shape}, got {np.shape(q_init)}")
        check_q_table_values(q, "q_init")
    if family is not None:
        ids = list(model.layout_ids)
        runs_model: MapModel | SparseModel = run_model(model, run_maps)
    else:
        ids = model.map_ids
        runs_model = build_model([model.maps[m] for m in run_maps], model.is_slippery)
        size = model.size
    keys = np.array([run_key(int(s), ids[m]) for m, s in zip(run_maps, seeds)], dtype=np.uint64)
    return RunState(model=runs_model, map_ids=[ids[m] for m in run_maps], seeds=seeds, keys=keys, q=q,
                    timesteps=int(timesteps), eval_every=int(eval_every), episodes=np.zeros(n_runs, dtype=np.int64),
                    state=runs_model.start.copy(), family=family, size=int(size))


class _Curves:
    """The evaluation grid's curves and the online reward's ring buffer."""

    def __init__(self, run: RunState, window: int, dynamics: MapDynamics | SparseDynamics,
                 settings: dict[str, Any]) -> None:
        self.run, self.window, self.dynamics, self.settings = run, window, dynamics, settings
        self.grid = np.arange(run.n_evals, dtype=np.int64) * run.eval_every
        self.success, self.shaped, self.online = (np.zeros((run.n_runs, run.n_evals)) for _ in range(3))
        self.recent = np.zeros((run.n_runs, window))  # the last `window` episode returns of each run
        self.nonfinite: set[int] = set()

    def record_episodes(self, done: np.ndarray, returns: np.ndarray) -> None:
        self.recent[done, self.run.episodes[done] % self.window] = returns

    def evaluate(self, k: int, components: Sequence[Component]) -> None:
        run = self.run
        q = run.q
        if not np.isfinite(q).all():  # an unbounded prior step can diverge: stop, naming the runs and settings
            bad = np.flatnonzero(~np.isfinite(q).all(axis=(1, 2)))
            named = ", ".join(f"(map {run.map_ids[i]}, seed {int(run.seeds[i])})" for i in bad[:3])
            check_finite_table(q, self.settings, f"in {bad.size} of {run.n_runs} runs of the lockstep engine "
                               f"at timestep {k * run.eval_every:,} ({named}{', ...' if bad.size > 3 else ''})")
        self.success[:, k], self.shaped[:, k] = self.dynamics.evaluate(q)
        filled = np.minimum(run.episodes, self.window)
        self.online[:, k] = np.where(filled > 0, self.recent.sum(axis=1) / np.maximum(filled, 1), 0.0)
        for c in components:
            c.evaluate(run, k)


def run_lockstep(
    maps_or_model: Sequence[Sequence[str] | str] | MapModel | SparseModel,
    run_maps: Sequence[int] | np.ndarray,
    seeds: Sequence[int] | np.ndarray,
    timesteps: int,
    eval_every: int,
    learning_rate: float = 0.8,
    gamma: float = 0.95,
    epsilon: float | EpsilonSchedule = 0.1,
    max_steps: int | None = None,
    reward: str = "sparse",
    failure_penalty: float = 0.0,
    q_init: np.ndarray | None = None,
    prior: PriorTerm | None = None,
    components: Sequence[Component] = (),
    td: bool = True,
    window: int = 20,
    progress: bool = False,
    progress_desc: str = "lockstep",
    exploration: UCBExploration | None = None,
    family: TaskFamily | None = None,
) -> LockstepResult:
    """Q-learning on ``R`` runs at once, run ``i`` on map ``run_maps[i]`` with seed ``seeds[i]``.

    :param maps_or_model: maps of one size (rows or ids), or their :class:`MapModel`; with ``family``, the
        family's layouts of one size (rows or ids), or their ``family.exact_model``.
    :param run_maps: ``[R]`` index of each run's map.
    :param seeds: ``[R]`` each run's seed (its stream is keyed by ``(seed, map id)``).
    :param timesteps: environment steps per run.
    :param eval_every: timesteps between exact evaluations (divides ``timesteps``).
    :param learning_rate: TD step size.
    :param gamma: discount.
    :param epsilon: exploration probability, constant or an :class:`EpsilonSchedule` over ``timesteps``.
    :param max_steps: episode step limit; at the limit the TD target bootstraps (not terminal). ``None``: 100
        on FrozenLake maps, the family's ``max_steps`` on a family (any other value is refused there).
    :param reward: the training reward, ``"sparse"`` or ``"inverse_steps"`` (on a family: the family's own
        reward, set on the family; only ``"sparse"``, the default, is accepted).
    :param failure_penalty: subtracted from ``Q[s,a]`` on the last step of an episode that did not reach G
        (the thesis author's 0.01; 0 for none).
    :param q_init: ``[R, n_states, 4]`` initial tables (default zeros), e.g. global search's best sample, or
        one number every entry starts at (optimistic initial values).
    :param prior: a :class:`~gan_transfer.engine.components.PriorTerm`, applied after ``components``.
    :param components: the method's per-step terms (:mod:`gan_transfer.engine.components`), in order.
    :param td: learn by TD (``False``: the table changes only through the components).
    :param window: episodes in the online reward's rolling mean (the thesis's 20).
    :param progress: show a tqdm progress bar.
    :param progress_desc: its label.
    :param exploration: a :class:`~gan_transfer.engine.exploration.UCBExploration` (per-run visit counts,
        count-based step sizes and bonus, tables started at its ``v_max``; ``learning_rate`` is then
        unused, and ``epsilon`` must be 0), or ``None``: epsilon-greedy.
    :param family: the task family of the layouts (:mod:`gan_transfer.families`); ``None``: FrozenLake maps
        through :class:`MapModel`, the published results' path.
    :return: a :class:`LockstepResult`.
    """
    if family is not None:
        model, max_steps = _family_model(family, maps_or_model, max_steps, reward)
    else:
        max_steps = 100 if max_steps is None else max_steps
    _check_config(timesteps, eval_every, learning_rate, gamma, epsilon, max_steps, reward, window, td)
    check_failure_penalty(failure_penalty)
    _check_exploration(exploration, epsilon, q_init, td)
    comps = _check_components([*components, *([prior] if prior is not None else [])])
    if family is None:
        model = build_model(maps_or_model)
        run = _runs(model, run_maps, seeds, q_init, timesteps, eval_every)
        dynamics: MapDynamics | SparseDynamics = MapDynamics(run.model, reward, int(max_steps))
    else:
        size = int(round(len(model.layout_ids[0]) ** 0.5))  # a layout id is its rows joined
        run = _runs(model, run_maps, seeds, q_init, timesteps, eval_every, family, size)
        dynamics = SparseDynamics(run.model)
    if exploration is not None:
        exploration.start(run, gamma)
        exploration.initial_tables(run)
    curves = _Curves(run, window, dynamics, _settings(learning_rate, gamma, failure_penalty, exploration, comps))
    for c in comps:
        c.start(run)
    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=timesteps, desc=progress_desc, unit="step", leave=False, mininterval=1.0)
    try:
        curves.evaluate(0, comps)
        _loop(run, curves, comps, dynamics, learning_rate, gamma, epsilon, int(max_steps), float(failure_penalty),
              bool(td), bar, exploration)
    finally:
        if bar is not None:
            bar.close()
    extra: dict[str, Any] = {"nonfinite_runs": sorted(curves.nonfinite)}
    for c in comps:
        extra.update(c.outputs())
    terms = [c for c in comps if isinstance(c, PriorTerm)]
    return LockstepResult(
        timesteps=curves.grid, success=curves.success, shaped=curves.shaped, online=curves.online,
        episodes=run.episodes, q_tables=run.q, prior_calls=sum(c.calls for c in terms),
        prior_step_max=max((c.step_max for c in terms), default=0.0), extra=extra,
    )


def _family_model(family: TaskFamily, layouts: Any, max_steps: int | None, reward: str) -> tuple[SparseModel, int]:
    """The family's checked sparse model of the layouts and its step limit (the engine's ``max_steps``)."""
    if not isinstance(family, TaskFamily):
        raise ValueError(f"family must be a TaskFamily (gan_transfer.families.get_family), got {type(family).__name__}")
    if isinstance(layouts, SparseModel):
        if layouts.family != family.name:
            raise ValueError(f"the model is of task family {layouts.family!r}, not {family.name!r}")
        model = layouts.check()
    elif isinstance(layouts, MapModel):
        raise ValueError("a MapModel is FrozenLake's maps path: pass the layouts (or family.exact_model) with a family")
    else:
        model = family.exact_model(layouts)
    if max_steps is not None and max_steps != model.max_steps:
        raise ValueError(f"task family {family.name!r}: the step limit is the family's {model.max_steps}; "
                         f"got max_steps={max_steps!r} (pass None)")
    if reward != "sparse":
        raise ValueError(f"task family {family.name!r}: the training reward is the family's own (its model's "
                         f"rewards and step scale); got reward={reward!r} (set it on the family)")
    return model, model.max_steps


def _settings(learning_rate: Any, gamma: float, failure_penalty: float, exploration: UCBExploration | None,
              comps: Sequence[Component]) -> dict[str, Any]:
    """The settings that move the tables, by name, for the NaN guard's message."""
    settings: dict[str, Any] = {"gamma": gamma}
    if exploration is not None:
        settings["ucb_bonus"] = exploration.bonus
    else:
        settings["learning_rate"] = learning_rate
    if failure_penalty:
        settings["failure_penalty"] = failure_penalty
    for i, c in enumerate(comps):
        for attr in ("beta", "max_step", "mode"):
            if hasattr(c, attr):
                settings[f"{type(c).__name__}[{i}].{attr}"] = getattr(c, attr)
    return settings


def _compiled(q: np.ndarray, state: np.ndarray, keys: np.ndarray) -> bool:
    """Whether the compiled step applies: C-ordered float64 tables, int64 states and uint64 keys (else numpy's)."""
    return (q.dtype == np.float64 and q.flags.c_contiguous and state.dtype == np.int64 and keys.dtype == np.uint64
            and state.ndim == 1 and keys.ndim == 1)


def _loop(run: RunState, curves: _Curves, comps: list[Component], dynamics: MapDynamics | SparseDynamics,
          learning_rate: float, gamma: float, epsilon: float | EpsilonSchedule, max_steps: int, penalty: float,
          td: bool, bar: Any, ucb: UCBExploration | None = None) -> None:
    """The step loop: every run acts, learns, and the components act, once per timestep."""
    q, rows, keys, episodes = run.q, run.rows, run.keys, run.episodes
    start, n_actions, world = dynamics.start, float(dynamics.n_actions), dynamics.step
    state = run.state
    ep_t = np.zeros(run.n_runs, dtype=np.int64)
    ep_ret = np.zeros(run.n_runs)
    timesteps, eval_every = run.timesteps, run.eval_every
    compiled = _compiled(q, state, keys) and start.dtype == np.int64 and episodes.dtype == np.int64
    done_buffer = np.empty(run.n_runs, dtype=np.int64)
    compiled_ucb = compiled and ucb is not None and ucb.counts.dtype == np.int64 and ucb.counts.flags.c_contiguous \
        and ucb.counts.shape == q.shape
    # a component that keeps the base class's hook has nothing to do there: it is not called
    steppers = [c for c in comps if type(c).step is not Component.step]
    enders = [c for c in comps if type(c).end_episodes is not Component.end_episodes]
    for t in range(timesteps):
        eps = epsilon(t, timesteps) if isinstance(epsilon, EpsilonSchedule) else float(epsilon)
        ep_t += 1
        if compiled:  # the same draws, action and outcome as the expressions below (engine.step_kernels)
            action, nxt, r, term, at_goal, ended = dynamics.act(q, state, keys, t, eps, ep_t, max_steps)
        else:
            u = stream_uniforms(keys, t * DRAWS_PER_STEP, DRAWS_PER_STEP)
            action = epsilon_greedy(np.argmax(q[rows, state], axis=1), u[:, 0],
                                    (u[:, 1] * n_actions).astype(np.int64), eps)
            nxt, r, term, at_goal = world(rows, state, action, u[:, 2], ep_t)
            ended = term | (ep_t >= max_steps)
        if td and ucb is None and compiled:  # the TD step and failure penalty below, compiled
            step_kernels._td_step(q, state, action, nxt, r, term, ended, at_goal, gamma, learning_rate, penalty)
        elif td and compiled_ucb:  # UCB's TD step and failure penalty below, compiled
            step_kernels._ucb_td_step(q, ucb.counts, state, action, nxt, r, term, ended, at_goal, gamma, ucb.horizon,
                                      ucb.bonus, ucb.bound, penalty)
        elif td:
            if ucb is None:
                target = td_target(r, q[rows, nxt].max(axis=1), gamma, bootstrap_weight(term))
                q_sa = td_update(q[rows, state, action], target, learning_rate)
            else:  # UCB: the k-th visit's step size and bonus, the bootstrapped value bounded by v_max
                alpha, bonus = ucb.step_sizes(rows, state, action)
                next_max = np.minimum(q[rows, nxt].max(axis=1), ucb.bound)
                q_sa = td_update(q[rows, state, action],
                                 td_target(r + bonus, next_max, gamma, bootstrap_weight(term)), alpha)
            if penalty:
                q_sa = penalise_failure(q_sa, penalty, ended, at_goal)
            q[rows, state, action] = q_sa
        if comps:
            run.t, run.state, run.action, run.next_state = t, state, action, nxt
            run.reward, run.terminated, run.ended, run.at_goal = r, term, ended, at_goal
            for c in steppers:
                c.step(run)
        if compiled:  # the bookkeeping below, compiled
            state = np.empty_like(state)
            n_done = step_kernels._end_step(ended, r, ep_ret, ep_t, episodes, curves.recent, start, nxt, state,
                                           done_buffer)
            if n_done and enders:
                done = done_buffer[:n_done].copy()
                for c in enders:
                    c.end_episodes(run, done)
            nxt = state
        else:
            ep_ret += r
            done = np.flatnonzero(ended)
            if done.size:
                curves.record_episodes(done, ep_ret[done])
                episodes[done] += 1
                ep_ret[done] = 0.0
                ep_t[done] = 0
                nxt = nxt.copy()
                nxt[done] = start[done]
                for c in enders:
                    c.end_episodes(run, done)
        state = nxt
        if (t + 1) % eval_every == 0:
            run.state = state
            curves.evaluate((t + 1) // eval_every, comps)
            if bar is not None:
                bar.update(eval_every)
    run.state = state
