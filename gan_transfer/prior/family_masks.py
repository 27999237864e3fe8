"""Knowledge states that planners visit, as training and validation examples of the task-family layout prior.

The explorers' masks (:func:`gan_transfer.dataset.family.simulate_family_knowledge`) come half from uniformly
random agents and half from agents epsilon-greedy on the layout's own Q*: the second half's knowledge depends on
the layout beyond what it shows (an agent that knows the way goes to the gap), so the conditional distribution a
network learns from them is not the posterior a planner needs, and their knowledge states (a random walk's blob,
Q*'s corridor) are not the ones a planner visits. :func:`planner_examples` runs a planner that knows only what it
saw (the yardstick, unknown cells free, or the prior's own :class:`~gan_transfer.engine.belief_planner.BeliefPlanner`)
with the lockstep engine on the layouts and keeps its knowledge at every moment it replans (the start, an
episode end after it learnt a cell, a learnt cell that is not free): the states the prior is queried on. A
planner's actions depend only on its knowledge, so which cells stay unknown says nothing more of them, and the
minimiser of the cross-entropy on these states is the family's posterior there.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, ClassVar

import numpy as np

from gan_transfer.engine import KnowledgeTracking, ModelBasedPlanner, run_lockstep
from gan_transfer.engine.belief_planner import BeliefFn, BeliefPlanner
from gan_transfer.engine.components import Component
from gan_transfer.engine.state import RunState
from gan_transfer.families import exact
from gan_transfer.families.base import Layout, TaskFamily
from gan_transfer.families.sampling import layout_knowledge

#: the planners' epsilon, discount and evaluation interval (the yardstick's, as the families benchmark runs it)
EPSILON, GAMMA, EVAL_EVERY = 0.05, 0.99, 20


class KnowledgeSnapshots(Component):
    """Records each run's knowledge at the moments a planner replans (module docs); put it after a
    :class:`~gan_transfer.engine.components.KnowledgeTracking`."""

    needs_knowledge: ClassVar[bool] = True

    def start(self, run: RunState) -> None:
        codes = np.asarray(run.knowledge.codes)
        self._last = codes.copy()
        self.codes: list[np.ndarray] = [codes.copy()]
        self.runs: list[np.ndarray] = [np.arange(run.n_runs)]

    def step(self, run: RunState) -> None:
        codes = np.asarray(run.knowledge.codes)
        due = run.ended & (codes != self._last).any(axis=1)
        if run.found_hole is not None:
            due |= run.found_hole
        rows = np.flatnonzero(due)
        if rows.size:
            self.codes.append(codes[rows].copy())
            self.runs.append(rows)
            self._last[rows] = codes[rows]

    def outputs(self) -> dict[str, Any]:
        return {"snapshot_codes": np.concatenate(self.codes), "snapshot_runs": np.concatenate(self.runs)}


def planner_examples(family: TaskFamily, layouts: Sequence[Layout], runs_per_layout: int, seed: int,
                     timesteps: int, belief: BeliefFn | None = None,
                     classes: tuple[str, ...] = ()) -> tuple[np.ndarray, np.ndarray]:
    """The knowledge states of planners on the layouts and each state's full layout codes (module docs).

    :param family: the task family.
    :param layouts: the layouts (of one size).
    :param runs_per_layout: planner runs per layout (seeds ``seed * 1000 + r``).
    :param seed: seed of the runs.
    :param timesteps: steps per run.
    :param belief: the belief the planner plans on (default ``None``: the yardstick, unknown cells free).
    :param classes: the belief's classes (with ``belief``).
    :return: ``(codes [n, n_cells] uint8, truth [n, n_cells] uint8)``, ``n`` the snapshots (duplicates kept: a
        state a planner visits often weighs more).
    """
    layouts = list(layouts)
    n = len(layouts)
    run_layouts = np.tile(np.arange(n), runs_per_layout)
    seeds = np.repeat(seed * 1000 + np.arange(runs_per_layout), n)
    planner = ModelBasedPlanner(gamma=GAMMA) if belief is None else BeliefPlanner(belief, classes, gamma=GAMMA)
    snapshots = KnowledgeSnapshots()
    timesteps = max(EVAL_EVERY, timesteps - timesteps % EVAL_EVERY)
    res = run_lockstep(layouts, run_layouts, seeds, timesteps, EVAL_EVERY, gamma=GAMMA, epsilon=EPSILON, td=False,
                       family=family, components=[KnowledgeTracking(), snapshots, planner])
    # a byte per cell (the codes are below MAX_CODES): the training set's memory is bounded at this size
    codes, runs = res.extra["snapshot_codes"].astype(np.uint8), res.extra["snapshot_runs"]
    truth = layout_knowledge(family, layouts).astype(np.uint8)[run_layouts[runs]]
    return codes, truth


def planning_regret(family: TaskFamily, layouts: Sequence[Layout], runs_per_layout: int, seed: int,
                    timesteps: int, belief: BeliefFn | None = None, classes: tuple[str, ...] = ()) -> np.ndarray:
    """``[runs]`` each planner run's regret on the layouts: the mean over the evaluation grid (every
    :data:`EVAL_EVERY` steps) of the optimum's exact success minus the greedy policy's (the check's and the families
    benchmark's measure; the yardstick with ``belief=None``).

    Runs ``r * len(layouts) + i`` is layout ``i``'s ``r``-th, with the same seeds as :func:`planner_examples`'s,
    so two beliefs' regrets pair run by run.
    """
    layouts = list(layouts)
    n = len(layouts)
    run_layouts = np.tile(np.arange(n), runs_per_layout)
    seeds = np.repeat(seed * 1000 + np.arange(runs_per_layout), n)
    planner = ModelBasedPlanner(gamma=GAMMA) if belief is None else BeliefPlanner(belief, classes, gamma=GAMMA)
    timesteps = max(EVAL_EVERY, timesteps - timesteps % EVAL_EVERY)
    res = run_lockstep(layouts, run_layouts, seeds, timesteps, EVAL_EVERY, gamma=GAMMA, epsilon=EPSILON, td=False,
                       family=family, components=[KnowledgeTracking(), planner])
    optimum = exact.optimal_value(family.exact_model(layouts), "success")[run_layouts]
    return (optimum[:, None] - res.success).mean(axis=1)
