"""The families benchmark's planner rows measured on the Bayes-optimal objective: steps to the first goal.

The objective is :mod:`gan_transfer.families.bayes_optimal`'s: the expected number of steps until a run first
reaches a goal, over the family's layouts weighted by the generator's probabilities, an episode that ends in lava
(or at the step limit) starting the next one from the start with the run's knowledge kept. That is what the
lockstep engine does to every row, so each row runs as the benchmark runs it (:func:`gan_transfer.benchmark.
families.row_components`, the same engine settings as :func:`gan_transfer.benchmark.families.run_row`) with a
:class:`FirstGoal` component that records the step of each run's first goal.

A row whose plan is a function of the run's knowledge alone (the yardsticks, ``exact_posterior_planner``) at
``epsilon`` 0 is deterministic: one run per layout gives its exact figure. The others (``psrl``,
``posterior_planner``: posterior draws; any row at ``epsilon`` > 0) are measured on several seeds per layout, the
mean's interval a stratified bootstrap over the seeds of each layout.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from gan_transfer import presets
from gan_transfer.benchmark.families import FAMILY_ROWS, row_components
from gan_transfer.engine import Component, run_lockstep
from gan_transfer.engine.state import RunState
from gan_transfer.families.base import TaskFamily

#: the planner rows of the families benchmark measured here (the ``prior`` row needs a layout prior of the family)
PLANNER_ROWS = ("model_based", "model_based_forward", "psrl", "posterior_planner", "exact_posterior_planner")
#: rows whose runs draw from the posterior: random even at epsilon 0
DRAWING_ROWS = frozenset({"psrl", "posterior_planner"})


class FirstGoal(Component):
    """Records the step (1-based) at which each run first reaches a goal; -1 while it has not."""

    def start(self, run: RunState) -> None:
        self.steps = np.full(run.n_runs, -1, dtype=np.int64)

    def step(self, run: RunState) -> None:
        first = run.at_goal & (self.steps < 0)
        self.steps[first] = run.t + 1

    def outputs(self) -> dict[str, np.ndarray]:
        return {"first_goal_steps": self.steps.copy()}


def is_deterministic(row: str, epsilon: float) -> bool:
    """Whether a row's runs are one function of the layout (then one seed per layout is its exact figure)."""
    return epsilon == 0 and row not in DRAWING_ROWS


def first_goal_steps(family: TaskFamily, layouts: Sequence[Sequence[str] | str], row: str, seeds: Sequence[int],
                     timesteps: int, epsilon: float = 0.0) -> np.ndarray:
    """Steps to the first goal of a planner row, every layout times every seed, in one lockstep batch.

    :param family: the task family.
    :param layouts: its layouts (one size).
    :param row: one of :data:`PLANNER_ROWS`.
    :param seeds: the runs' seeds (each run's stream is keyed by its seed and layout, as in the benchmark).
    :param timesteps: steps per run; a run without a goal by then reads -1.
    :param epsilon: the rows' exploration (the benchmark's is ``presets.MODEL_BASED``'s 0.05; 0: the plan's own
        greedy actions).
    :return: ``[len(seeds), len(layouts)]`` int64.
    """
    if row not in PLANNER_ROWS:
        raise ValueError(f"row {row!r} is not a planner row measured here; expected one of {list(PLANNER_ROWS)}")
    if not 0.0 <= float(epsilon) <= 1.0:
        raise ValueError(f"epsilon is {epsilon!r}; expected a probability")
    seeds = [int(s) for s in seeds]
    if not seeds:
        raise ValueError("give at least one seed")
    n = len(layouts)
    goal = FirstGoal()
    run_lockstep(list(layouts), np.tile(np.arange(n), len(seeds)), np.repeat(seeds, n), int(timesteps),
                 int(timesteps), gamma=presets.MODEL_BASED["gamma"], epsilon=float(epsilon), td=False,
                 components=[*row_components(FAMILY_ROWS[row], family), goal], family=family)
    return goal.steps.reshape(len(seeds), n)


def expected_steps(steps: np.ndarray, prior: np.ndarray, n_boot: int = 2000,
                   seed: int = 0) -> tuple[float, float, float]:
    """The prior-weighted mean of ``steps [n_seeds, L]`` and its 95 % stratified-bootstrap interval.

    With one seed, or every layout's seeds equal, the mean is exact and so is its interval (both ends the mean).

    :raises ValueError: for a run that never reached the goal (-1): its figure would only be a bound.
    """
    steps = np.asarray(steps, dtype=np.float64)
    prior = np.asarray(prior, dtype=np.float64)
    if steps.ndim != 2 or steps.shape[1] != prior.shape[0]:
        raise ValueError(f"steps must be [n_seeds, {prior.shape[0]}]; got {steps.shape}")
    if np.any(steps < 0):
        raise ValueError(f"{int((steps < 0).sum())} runs never reached the goal: give them more timesteps")
    mean = float(steps.mean(axis=0) @ prior)
    if steps.shape[0] == 1 or np.all(steps == steps[:1]):
        return mean, mean, mean
    rng = np.random.default_rng(seed)
    pick = rng.integers(0, steps.shape[0], size=(n_boot, *steps.shape))  # seeds resampled within each layout
    boot = np.take_along_axis(steps[None], pick, axis=1).mean(axis=1) @ prior
    lo, hi = np.quantile(boot, [0.025, 0.975])
    return mean, float(lo), float(hi)
