"""What the lockstep engine shares with its components: the batch of runs and the transition of the step."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from gan_transfer.envs.knowledge import KnowledgeTracker
from gan_transfer.envs.model import MapModel
from gan_transfer.families.sparse_model import SparseModel


@dataclass(eq=False)
class RunState:
    """The ``R`` runs of one lockstep batch, as the components see them.

    The engine fills the transition fields (``state`` to ``ended``) at every step before it calls the
    components' :meth:`~gan_transfer.engine.components.Component.step`; components change ``q`` in place.

    :param model: the known model of each run's map (``R`` maps, run ``i`` on map ``i``): FrozenLake's
        :class:`~gan_transfer.envs.model.MapModel`, or a task family's
        :class:`~gan_transfer.families.sparse_model.SparseModel` when ``family`` is set.
    :param map_ids: ``[R]`` each run's map id.
    :param seeds: ``[R]`` each run's seed.
    :param keys: ``[R]`` each run's stream key (:func:`gan_transfer.engine.streams.run_key`).
    :param q: ``[R, n_states, 4]`` the tables, changed in place.
    :param timesteps: the budget of every run.
    :param eval_every: timesteps between two evaluations (evaluation ``k`` is at ``k * eval_every``).
    :param episodes: ``[R]`` episodes completed (updated after the components' ``step``).
    :param t: the current timestep.
    :param state: ``[R]`` the state each run acted in.
    :param action: ``[R]`` the action it took.
    :param next_state: ``[R]`` the state it reached.
    :param reward: ``[R]`` the reward it got.
    :param terminated: ``[R]`` whether it reached a hole or the goal.
    :param ended: ``[R]`` whether its episode ended (terminated, or at the step limit).
    :param at_goal: ``[R]`` whether it reached the goal.
    :param knowledge: the runs' tile knowledge, once a ``KnowledgeTracking`` component has started (a task
        family's :class:`~gan_transfer.families.base.Knowledge` on a family).
    :param found_hole: ``[R]`` whether this step revealed a hole the run did not know (with knowledge; on a
        family: whether the run learnt a cell that is not the family's free tile).
    :param family: the task family of the runs' layouts (``None``: FrozenLake maps through ``MapModel``).
    :param size: the side of every run's layout.
    :param learnt: ``[R]`` whether this step taught the run a cell it did not know (with knowledge).
    :param changed: ``[R]`` whether this step changed the run's knowledge codes (on a family, where the tracker
        knows it; ``None``: not known, compare the codes).
    :ivar rows: ``arange(R)``, for fancy indexing one entry per run.
    """

    model: MapModel | SparseModel
    map_ids: list[str]
    seeds: np.ndarray
    keys: np.ndarray
    q: np.ndarray
    timesteps: int
    eval_every: int
    episodes: np.ndarray
    t: int = 0
    state: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    action: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    next_state: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    reward: np.ndarray = field(default_factory=lambda: np.zeros(0))
    terminated: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=bool))
    ended: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=bool))
    at_goal: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=bool))
    knowledge: KnowledgeTracker | Any = None
    found_hole: np.ndarray | None = None
    family: Any = None
    size: int = 0
    learnt: np.ndarray | None = None
    changed: np.ndarray | None = None
    rows: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        self.rows = np.arange(self.q.shape[0])  # made once: components index with it at every step

    @property
    def n_runs(self) -> int:
        """Runs in the batch."""
        return int(self.q.shape[0])

    @property
    def n_evals(self) -> int:
        """Evaluation points, 0 and the budget included."""
        return self.timesteps // self.eval_every + 1

    @property
    def n_states(self) -> int:
        """States of every run's map."""
        return int(self.q.shape[1])

    @property
    def n_actions(self) -> int:
        """Actions of every run's task."""
        return int(self.q.shape[2])
