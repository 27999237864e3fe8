"""Check a family's exact model against its env, step by step over whole episodes.

At every step of an episode on ``family.make_env(layout)``, the env's transition must be one the model allows:
the observation a next state of positive probability, the reward that outcome's reward times the step's scale,
``terminated`` whether that state is terminal, ``truncated`` whether the step limit is reached. For a
deterministic family (MiniGrid) that is equality of observations, rewards and flags. The episodes' actions come
from one of :data:`POLICIES`, so that every ending (success, failure, truncation) occurs:

- ``"towards_goal"``: a step along a shortest path to a success state, a random action with probability 0.3;
- ``"random"``: uniformly random actions;
- ``"wander"``: random actions among those that cannot end the episode (so it is truncated).
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Sequence
from typing import Any

import numpy as np

from gan_transfer.families.base import TaskFamily
from gan_transfer.families.sparse_model import SparseModel

ENDINGS = ("success", "failure", "truncation")
POLICIES = ("towards_goal", "random", "wander")
#: random-action probability of the ``"towards_goal"`` policy
TOWARDS_GOAL_RANDOMNESS = 0.3


def steps_to_success(model: SparseModel, layout: int) -> np.ndarray:
    """``[n_states]`` fewest steps from each state to a success state along positive-probability outcomes.

    Unreachable states get ``n_states``. (The optimistic distance: it assumes the luckiest outcome.)
    """
    n_states = model.n_states
    dist = np.full(n_states, n_states, dtype=np.int64)
    dist[model.success[layout]] = 0
    nxt, ok = model.next_states[layout], model.probs[layout] > 0
    live = ~model.terminal[layout]
    for _ in range(n_states):
        through = np.where(ok, dist[nxt], n_states).min(axis=(1, 2)) + 1
        new = np.where(live, np.minimum(dist, through), dist)
        if np.array_equal(new, dist):
            break
        dist = new
    return dist


def _action(model: SparseModel, layout: int, state: int, policy: str, dist: np.ndarray,
            rng: np.random.Generator) -> int:
    ok = model.probs[layout, state] > 0
    if policy == "wander":
        safe = np.flatnonzero(~(ok & model.terminal[layout, model.next_states[layout, state]]).any(axis=1))
        return int(rng.choice(safe)) if safe.size else int(rng.integers(model.n_actions))
    if policy == "random" or rng.random() < TOWARDS_GOAL_RANDOMNESS:
        return int(rng.integers(model.n_actions))
    best = np.where(ok, dist[model.next_states[layout, state]], model.n_states).min(axis=1)
    return int(rng.choice(np.flatnonzero(best == best.min())))


def run_episode(family: TaskFamily, model: SparseModel, layout: int, env: Any, rng: np.random.Generator,
                policy: str = "towards_goal", seed: int | None = None) -> str:
    """Run one episode on ``env`` (the env of ``model``'s layout ``layout``) and check every step.

    :param family: the family (names it in errors).
    :param model: the layouts' model.
    :param layout: which of the model's layouts the env is.
    :param env: the env.
    :param rng: the actions' random stream.
    :param policy: one of :data:`POLICIES`.
    :param seed: passed to ``env.reset``.
    :return: the ending: ``"success"``, ``"failure"`` or ``"truncation"``.
    :raises ValueError: at the first step where env and model disagree, saying what differs.
    """
    if policy not in POLICIES:
        raise ValueError(f"unknown policy {policy!r}; expected one of {POLICIES}")
    dist = steps_to_success(model, layout)
    state, _ = env.reset(seed=seed)
    where = f"task family {family.name!r}, layout {model.layout_ids[layout]!r}"
    if state != model.start[layout]:
        raise ValueError(f"{where}: the env starts in state {state}, the model in {model.start[layout]}")
    for t in range(1, model.max_steps + 1):
        action = _action(model, layout, state, policy, dist, rng)
        obs, reward, terminated, truncated, _ = env.step(action)
        outcomes = np.flatnonzero((model.next_states[layout, state, action] == obs)
                                  & (model.probs[layout, state, action] > 0))
        step = f"{where}, step {t}, state {state}, action {action}"
        if not outcomes.size:
            raise ValueError(f"{step}: the env reached state {obs}, which the model gives probability 0")
        want = model.rewards[layout, state, action, outcomes[0]] * model.step_scale[t - 1]
        if reward != want:
            raise ValueError(f"{step}: the env's reward is {reward!r}, the model's {want!r}")
        if bool(terminated) != bool(model.terminal[layout, obs]):
            raise ValueError(f"{step}: the env's terminated is {terminated}, the model's {model.terminal[layout, obs]}")
        if bool(truncated) != (t >= model.max_steps):
            raise ValueError(f"{step}: the env's truncated is {truncated} at step {t} of {model.max_steps}")
        if terminated:
            return "success" if model.success[layout, obs] else "failure"
        if truncated:
            return "truncation"
        state = int(obs)
    raise ValueError(f"{where}: the env ran past the model's step limit {model.max_steps}")


def check_family(family: TaskFamily, layouts: Sequence[Sequence[str]], seed: int = 0,
                 policies: Sequence[str] = POLICIES, envs: Sequence[Any] | None = None) -> Counter:
    """Episodes on every layout, one per policy, each step checked; count their endings.

    :param family: the family.
    :param layouts: layouts of one size.
    :param seed: the actions' seed.
    :param policies: the policies of each layout's episodes (:data:`POLICIES`).
    :param envs: the layouts' envs (default ``family.make_env(layout)``; closed after use either way).
    :return: endings counted (keys of :data:`ENDINGS`).
    """
    model = family.exact_model(layouts)
    rng = np.random.default_rng(seed)
    counts: Counter = Counter()
    for i, layout in enumerate(layouts):
        env = family.make_env(layout) if envs is None else envs[i]
        try:
            for policy in policies:
                counts[run_episode(family, model, i, env, rng, policy)] += 1
        finally:
            env.close()
    return counts
