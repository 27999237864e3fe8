"""Tabular Q-learning on many runs in lockstep: one environment step of every run per iteration.

A *run* is a (map, seed) pair. All runs advance together, vectorised with numpy over ``[R]``
states and ``[R, n_states, 4]`` Q-tables, so that a prior term can be evaluated for every run in
one batched call (the discriminator's gradient is one torch call per step for all runs). The
benchmark uses this engine for every learning method; the dataset uses the compiled per-map
engine (:mod:`gan_transfer.dataset.engine`).

- Dynamics: :func:`gan_transfer.envs.model.build_model` (``outcomes``, ``terminal``, ``goal``,
  ``start``): each step picks one of the three equally likely outcomes of the action.
- Update rules: only :mod:`gan_transfer.updates` (``td_target``, ``td_update``, ``apply_prior_step``).
  A prior term is a function ``grad_fn(Q [n, n_states, 4]) -> dL/dQ`` handed in by the caller (this
  package's ``dataset`` never imports ``prior``), applied after the TD step (and the failure
  penalty) in mode ``whole``, ``pair`` or ``row``, once a run has finished its warm-up episodes;
  the gradient is recomputed every ``refresh_every`` steps and reused in between.
- Random streams: each run owns a splitmix64 counter stream keyed by ``(seed, map id)``; draw ``j``
  of step ``t`` is a pure function of the key, ``t`` and ``j``. Results therefore do not depend on
  the batch layout except through the caller's ``grad_fn`` (batched float sums may differ in the last
  bits between layouts); for the same layout and seed they are identical.
- Evaluation: every ``eval_every`` timesteps (and at 0), the exact success probability and shaped
  return of every run's greedy policy (:func:`gan_transfer.envs.model.evaluate_greedy`), and the
  thesis's online training reward: the mean return of each run's last ``window`` episodes.
"""

from __future__ import annotations

import hashlib
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from gan_transfer.envs.model import REWARDS, MapModel, build_model, evaluate_greedy, step_rewards
from gan_transfer.hyperparameters import (
    check_epsilon,
    check_fraction,
    check_gamma,
    check_int,
    check_learning_rate,
    check_nonnegative,
    check_positive,
)
from gan_transfer.updates import PRIOR_UPDATES, apply_prior_step, td_target, td_update

GradFn = Callable[[np.ndarray], np.ndarray]

_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_MIX1 = np.uint64(0xBF58476D1CE4E5B9)
_MIX2 = np.uint64(0x94D049BB133111EB)
_DRAWS_PER_STEP = 3  # explore coin, random action, slip outcome


def run_key(seed: int, map_id: str) -> int:
    """The 64-bit key of one run's random stream, a stable hash of ``(seed, map id)``."""
    digest = hashlib.blake2b(f"lockstep:{int(seed)}:{map_id}".encode(), digest_size=8).digest()
    return int.from_bytes(digest, "little")


def _mix(z: np.ndarray) -> np.ndarray:
    """splitmix64's output function (uint64 arithmetic wraps, as the algorithm intends)."""
    z = (z ^ (z >> np.uint64(30))) * _MIX1
    z = (z ^ (z >> np.uint64(27))) * _MIX2
    return z ^ (z >> np.uint64(31))


def stream_uniforms(keys: np.ndarray, counter: int, n: int) -> np.ndarray:
    """Draws ``counter .. counter+n-1`` of every run's stream as uniforms in [0, 1): ``[R, n]``."""
    idx = (np.arange(counter, counter + n, dtype=np.uint64) + np.uint64(1)) * _GOLDEN
    with np.errstate(over="ignore"):
        z = _mix(keys[:, None] + idx[None, :])
    return (z >> np.uint64(11)).astype(np.float64) * (1.0 / (1 << 53))


@dataclass(frozen=True)
class LinearSchedule:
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


@dataclass(frozen=True)
class PriorTerm:
    """A prior term applied after every TD step.

    :param grad_fn: ``Q [n, n_states, 4] -> dL/dQ`` of the same shape (Q scale), batched.
    :param mode: ``"whole"``, ``"pair"`` or ``"row"``.
    :param beta: step size.
    :param max_step: bound on each entry of the step (``None``: unbounded, the thesis).
    :param warmup_episodes: episodes a run completes before its prior term switches on.
    :param refresh_every: the gradient is recomputed every this many steps and reused in between.
    """

    grad_fn: GradFn
    mode: str = "pair"
    beta: float = 0.5
    max_step: float | None = None
    warmup_episodes: int = 0
    refresh_every: int = 1

    def __post_init__(self) -> None:
        if not callable(self.grad_fn):
            raise ValueError("prior grad_fn must be callable: Q [n, n_states, 4] -> dL/dQ")
        if self.mode not in PRIOR_UPDATES:
            raise ValueError(f"unknown prior update {self.mode!r}; expected one of {PRIOR_UPDATES}")
        check_nonnegative(self.beta, "prior beta")
        if self.max_step is not None:
            check_positive(self.max_step, "prior max_step")
        check_int(self.warmup_episodes, "warmup_episodes", 0)
        check_int(self.refresh_every, "refresh_every", 1)


@dataclass
class LockstepResult:
    """Curves of every run on the evaluation grid.

    :param timesteps: ``[T]`` the grid (0, eval_every, ..., the budget).
    :param success: ``[R, T]`` exact success probability of the greedy policy.
    :param shaped: ``[R, T]`` exact expected inverse-steps return of the greedy policy.
    :param online: ``[R, T]`` mean return of each run's last ``window`` training episodes (0 before any).
    :param episodes: ``[R]`` training episodes completed.
    :param q_tables: ``[R, n_states, 4]`` final tables.
    :param prior_calls: how many times the prior's gradient was computed.
    :param prior_step_max: largest absolute change of any entry by one prior step (after bounding).
    :param extra: ``nonfinite_runs``: runs whose table held NaN or infinite values at an evaluation
        (their greedy policy is then taken with NaN ranked lowest).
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


def _prior_step(q: np.ndarray, grad: np.ndarray, states: np.ndarray, actions: np.ndarray, prior: PriorTerm) -> float:
    """Apply the prior step in place (``updates.apply_prior_step``); return the largest change it made."""
    rows = np.arange(len(q))
    if prior.mode == "pair":
        touched = lambda: q[rows, states, actions]  # noqa: E731
    elif prior.mode == "row":
        touched = lambda: q[rows, states]  # noqa: E731
    else:
        touched = lambda: q.copy()  # noqa: E731
    before = touched()
    apply_prior_step(q, grad, states, actions, prior.beta, prior.mode, prior.max_step)
    return float(np.max(np.abs(touched() - before)))


def _check_config(timesteps, eval_every, learning_rate, gamma, epsilon, max_steps, reward, window) -> None:
    for name, v in (("timesteps", timesteps), ("eval_every", eval_every), ("max_steps", max_steps), ("window", window)):
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1:
            raise ValueError(f"{name} is {v!r}; expected a positive integer")
    if timesteps % eval_every:
        raise ValueError(f"timesteps ({timesteps}) must be a multiple of eval_every ({eval_every})")
    check_learning_rate(learning_rate)
    check_gamma(gamma)
    if not isinstance(epsilon, LinearSchedule):
        check_epsilon(epsilon)
    if reward not in REWARDS:
        raise ValueError(f"unknown reward {reward!r}; expected one of {REWARDS}")


def run_lockstep(
    maps_or_model: Sequence[Sequence[str] | str] | MapModel,
    run_maps: Sequence[int] | np.ndarray,
    seeds: Sequence[int] | np.ndarray,
    timesteps: int,
    eval_every: int,
    learning_rate: float = 0.8,
    gamma: float = 0.95,
    epsilon: float | LinearSchedule = 0.1,
    max_steps: int = 100,
    reward: str = "sparse",
    failure_penalty: float = 0.0,
    q_init: np.ndarray | None = None,
    prior: PriorTerm | None = None,
    window: int = 20,
    progress: bool = False,
    progress_desc: str = "lockstep",
) -> LockstepResult:
    """Q-learning on ``R`` runs at once, run ``i`` on map ``run_maps[i]`` with seed ``seeds[i]``.

    :param maps_or_model: maps of one size (rows or ids), or their :class:`MapModel`.
    :param run_maps: ``[R]`` index of each run's map.
    :param seeds: ``[R]`` each run's seed (its stream is keyed by ``(seed, map id)``).
    :param timesteps: environment steps per run.
    :param eval_every: timesteps between exact evaluations (divides ``timesteps``).
    :param learning_rate: TD step size.
    :param gamma: discount.
    :param epsilon: exploration probability, constant or a :class:`LinearSchedule` over ``timesteps``.
    :param max_steps: episode step limit; at the limit the TD target bootstraps (not terminal).
    :param reward: the training reward, ``"sparse"`` or ``"inverse_steps"``.
    :param failure_penalty: subtracted from ``Q[s,a]`` on the last step of an episode that did not reach G
        (the thesis author's 0.01; 0 for none).
    :param q_init: ``[R, n_states, 4]`` initial tables (default zeros), e.g. global search's best sample.
    :param prior: an optional :class:`PriorTerm`.
    :param window: episodes in the online reward's rolling mean (the thesis's 20).
    :param progress: show a tqdm progress bar.
    :param progress_desc: its label.
    :return: a :class:`LockstepResult`.
    """
    _check_config(timesteps, eval_every, learning_rate, gamma, epsilon, max_steps, reward, window)
    model = build_model(maps_or_model)
    run_maps = np.asarray(run_maps, dtype=np.int64)
    seeds = np.asarray(seeds, dtype=np.int64)
    if run_maps.ndim != 1 or run_maps.shape != seeds.shape or run_maps.size == 0:
        raise ValueError(f"run_maps {run_maps.shape} and seeds {seeds.shape} must be equal non-empty 1-D arrays")
    if run_maps.min() < 0 or run_maps.max() >= model.n_maps:
        raise ValueError(f"run_maps must index the {model.n_maps} maps")
    check_nonnegative(failure_penalty, "failure_penalty")
    n_runs, n_states = run_maps.size, model.n_states
    if q_init is None:
        q = np.zeros((n_runs, n_states, 4))
    else:
        q = np.array(q_init, dtype=np.float64)
        if q.shape != (n_runs, n_states, 4) or not np.all(np.isfinite(q)):
            raise ValueError(f"q_init must be finite with shape {(n_runs, n_states, 4)}, got {np.shape(q_init)}")

    ids = model.map_ids
    keys = np.array([run_key(int(s), ids[m]) for m, s in zip(run_maps, seeds)], dtype=np.uint64)
    run_model = build_model([model.maps[m] for m in run_maps])
    outcomes = model.outcomes[run_maps]  # [R, S, 4, 3]
    terminal = model.terminal[run_maps]
    goal = model.goal[run_maps]
    start = model.start[run_maps]
    goal_reward = step_rewards(reward, model.size, int(max_steps))

    rows = np.arange(n_runs)
    state = start.copy()
    ep_t = np.zeros(n_runs, dtype=np.int64)
    ep_ret = np.zeros(n_runs)
    episodes = np.zeros(n_runs, dtype=np.int64)
    recent = np.zeros((n_runs, window))  # ring buffer of the last `window` episode returns
    grad = np.zeros_like(q) if prior is not None else None
    prior_calls, step_max = 0, 0.0

    n_evals = timesteps // eval_every + 1
    grid = np.arange(n_evals, dtype=np.int64) * eval_every
    success, shaped, online = (np.zeros((n_runs, n_evals)) for _ in range(3))
    nonfinite: set[int] = set()

    def evaluate(k: int) -> None:
        q_eval = q
        if not np.all(np.isfinite(q)):  # an unbounded prior step can diverge: keep the run, rank NaN lowest
            q_eval = np.nan_to_num(q, nan=-1e300, posinf=1e300, neginf=-1e300)
            nonfinite.update(np.flatnonzero(~np.isfinite(q).all(axis=(1, 2))).tolist())
        success[:, k] = evaluate_greedy(run_model, q_eval, reward="sparse", max_steps=max_steps)
        shaped[:, k] = evaluate_greedy(run_model, q_eval, reward="inverse_steps", max_steps=max_steps)
        filled = np.minimum(episodes, window)
        online[:, k] = np.where(filled > 0, recent.sum(axis=1) / np.maximum(filled, 1), 0.0)

    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=timesteps, desc=progress_desc, unit="step", leave=False, mininterval=1.0)
    evaluate(0)
    for t in range(timesteps):
        eps = epsilon(t, timesteps) if isinstance(epsilon, LinearSchedule) else float(epsilon)
        u = stream_uniforms(keys, t * _DRAWS_PER_STEP, _DRAWS_PER_STEP)
        greedy = np.argmax(q[rows, state], axis=1)
        action = np.where(u[:, 0] < eps, (u[:, 1] * 4.0).astype(np.int64), greedy)
        nxt = outcomes[rows, state, action, (u[:, 2] * 3.0).astype(np.int64)]
        ep_t += 1
        at_goal = goal[rows, nxt]
        ended = terminal[rows, nxt] | (ep_t >= max_steps)
        r = np.where(at_goal, goal_reward[ep_t - 1], 0.0)
        bootstrap = (~terminal[rows, nxt]).astype(np.float64)
        target = td_target(r, q[rows, nxt].max(axis=1), gamma, bootstrap)
        q[rows, state, action] = td_update(q[rows, state, action], target, learning_rate)
        if failure_penalty:
            q[rows, state, action] -= failure_penalty * (ended & ~at_goal)
        if prior is not None:
            active = np.flatnonzero(episodes >= prior.warmup_episodes)
            if active.size == n_runs:  # every run past its warm-up: work in place, no gathers
                if t % prior.refresh_every == 0:
                    grad[:] = prior.grad_fn(q)
                    prior_calls += 1
                step_max = max(step_max, _prior_step(q, grad, state, action, prior))
            elif active.size:
                if t % prior.refresh_every == 0:
                    grad[active] = prior.grad_fn(q[active])
                    prior_calls += 1
                sub = q[active]
                step_max = max(step_max, _prior_step(sub, grad[active], state[active], action[active], prior))
                q[active] = sub
        ep_ret += r
        done = np.flatnonzero(ended)
        if done.size:
            recent[done, episodes[done] % window] = ep_ret[done]
            episodes[done] += 1
            ep_ret[done] = 0.0
            ep_t[done] = 0
            nxt = nxt.copy()
            nxt[done] = start[done]
        state = nxt
        if (t + 1) % eval_every == 0:
            evaluate((t + 1) // eval_every)
            if bar is not None:
                bar.update(eval_every)
    if bar is not None:
        bar.close()
    return LockstepResult(
        timesteps=grid,
        success=success,
        shaped=shaped,
        online=online,
        episodes=episodes,
        q_tables=q,
        prior_calls=prior_calls,
        prior_step_max=step_max,
        extra={"nonfinite_runs": sorted(nonfinite)},
    )
