"""Exact evaluation of a greedy table on a FrozenLake env, shared by the agents and ``ExactValueCallback``.

:class:`ExactEvaluator` reads the known task behind an env (:func:`gan_transfer.envs.task.frozen_lake_task`:
the map, reward, dynamics and step limit) at every call, so an env that draws a new map at each reset
is evaluated on its current map, and caches the exact optimum of each map. :func:`auto_eval_freq` is
the agents' default evaluation interval for a map size.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from gan_transfer.envs.model import evaluate_greedy, optimal_value
from gan_transfer.envs.task import FrozenLakeTask, frozen_lake_task

#: the tags of one evaluation (the ``*_return`` pair only under ``reward="inverse_steps"``)
EXACT_SUCCESS = "eval/exact_success"
EXACT_SUCCESS_FRACTION = "eval/exact_success_fraction"
EXACT_RETURN = "eval/exact_return"
EXACT_RETURN_FRACTION = "eval/exact_return_fraction"

#: ``eval_freq="auto"``: timesteps between two evaluations per 16 states of the map, and the least interval
AUTO_EVAL_STEPS_PER_16_STATES = 1_000
AUTO_EVAL_MIN = 2_000
#: ``eval_freq="auto"``: each ``learn`` evaluates at least this many times after its start (the interval is also
#: capped at the call's budget over this), so a short run on a large layout still draws a curve
AUTO_POINTS = 10


def auto_eval_freq(n_states: int) -> int:
    """The default interval between two exact evaluations of a map of ``n_states`` states.

    ``max(2000, 1000 * ceil(n_states / 16))``: 2,000 on 4x4, 4,000 on 8x8 (13 points in a 50k run, 0
    included), 16,000 on 16x16. An evaluation's cost grows with the map (3 ms on 8x8, 8 ms on 16x16, the
    policy image included, plus the map's exact optimum once: 8 ms and 150 ms), a tabular step's hardly
    at all, so the interval grows with the map to keep the evaluations within 5 % of ``QLearning``'s
    learning time over ten intervals (2.8 % on 8x8, 4.7 % on 16x16: ``benchmarks/bench_agents.py
    --eval-cost``).

    :param n_states: states of the map.
    :return: timesteps between two evaluations.
    """
    if isinstance(n_states, bool) or not isinstance(n_states, (int, np.integer)) or n_states < 1:
        raise ValueError(f"n_states is {n_states!r}; expected a positive integer")
    return max(AUTO_EVAL_MIN, AUTO_EVAL_STEPS_PER_16_STATES * -(-int(n_states) // 16))


def check_eval_freq(eval_freq: Any) -> int | str:
    """``eval_freq`` checked: ``"auto"``, or an integer ``>= 0`` (0: no evaluation).

    :param eval_freq: the value given.
    :return: ``"auto"`` or the integer.
    """
    if isinstance(eval_freq, str):
        if eval_freq != "auto":
            raise ValueError(f"eval_freq is {eval_freq!r}; expected 'auto', 0 (off) or a number of timesteps")
        return eval_freq
    if isinstance(eval_freq, bool) or not isinstance(eval_freq, (int, np.integer)) or eval_freq < 0:
        raise ValueError(f"eval_freq is {eval_freq!r}; expected 'auto', 0 (off) or a positive number of timesteps")
    return int(eval_freq)


class ExactEvaluator:
    """
    The exact greedy value of a table on an env's current FrozenLake map, and its fraction of the optimum.

    :param env: a FrozenLake env (``RandomisedFrozenLake-v0`` or gymnasium's ``FrozenLake-v1``, wrapped or in a
        VecEnv: its first env).
    :raises ValueError: the env is not a FrozenLake whose model is known (:func:`frozen_lake_task`).
    """

    def __init__(self, env: Any) -> None:
        frozen_lake_task(env)  # fail now, not at the first evaluation
        self.env = env
        self._optimum: dict[tuple, float] = {}

    @classmethod
    def for_env(cls, env: Any) -> ExactEvaluator | None:
        """An evaluator for ``env``, or ``None`` when its model is not known (not a FrozenLake env)."""
        try:
            return cls(env)
        except ValueError:
            return None

    def task(self) -> FrozenLakeTask:
        """The env's task now (its current map)."""
        return frozen_lake_task(self.env)

    def optimum(self, task: FrozenLakeTask, reward: str) -> float:
        """The exact optimum of ``task`` under ``reward`` (computed once per map)."""
        key = (task.map, reward, task.max_steps, task.is_slippery)
        if key not in self._optimum:
            self._optimum[key] = float(optimal_value([task.map], reward, task.max_steps, task.is_slippery)[0])
        return self._optimum[key]

    def evaluate(self, q_table: np.ndarray, task: FrozenLakeTask | None = None) -> dict[str, float]:
        """Evaluate the greedy policy of ``q_table`` exactly.

        :param q_table: ``[n_states, n_actions]``.
        :param task: the task to evaluate on (default: the env's current one).
        :return: ``eval/exact_success`` and ``eval/exact_success_fraction`` (of the optimum; NaN when the
            optimum is 0), plus ``eval/exact_return`` and ``eval/exact_return_fraction`` when the env's
            reward is ``inverse_steps``.
        """
        task = self.task() if task is None else task
        q = np.asarray(q_table)[None]
        out: dict[str, float] = {}
        rewards = ["sparse"] + (["inverse_steps"] if task.reward == "inverse_steps" else [])
        for reward in rewards:
            value = float(evaluate_greedy([task.map], q, reward, task.max_steps, is_slippery=task.is_slippery)[0])
            best = self.optimum(task, reward)
            value_tag, fraction_tag = ((EXACT_SUCCESS, EXACT_SUCCESS_FRACTION) if reward == "sparse"
                                       else (EXACT_RETURN, EXACT_RETURN_FRACTION))
            out[value_tag] = value
            out[fraction_tag] = value / best if best > 0 else float("nan")
        return out
