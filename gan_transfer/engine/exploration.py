"""UCB exploration for the lockstep engine: per-run visit counts, count-based step sizes and a bonus.

Q-learning with a UCB-style bonus (Jin, Allen-Zhu, Bubeck & Jordan, NeurIPS 2018, "Is Q-learning provably
efficient?"), in the discounted setting as Dong, Wang, Chen & Wang (2019) adapt it. With
``H = 1 / (1 - gamma)`` (:func:`gan_transfer.updates.effective_horizon`), on the ``k``-th visit of
``(s, a)`` by a run:

- ``alpha_k = (H + 1) / (H + k)`` replaces the learning rate, ``b_k = c * sqrt(H / k)`` is added to the
  reward (:func:`gan_transfer.updates.ucb_step`; the papers' log factor and value range are folded into
  ``c``);
- the bootstrapped value is bounded, ``min(v_max, max Q[s'])``, as the episodic algorithm bounds
  ``V <= H``;
- every table starts at ``v_max`` (the papers' optimistic start; the first visit of a pair, with
  ``alpha_1 = 1``, overwrites it), and actions are greedy on the table: no epsilon.

``v_max`` is the largest value a state can have: ``1 / (1 - gamma)`` for rewards in ``[0, 1]``
(:func:`gan_transfer.updates.ucb_value_max`'s default); 1 is tight for FrozenLake's 0/1 reward, which
ends the episode. :class:`~gan_transfer.agents.QLearning` with ``exploration="ucb"`` applies the same rules
to one table, so the agent and the engine learn alike. Optimistic initial values alone (epsilon-greedy
from a table of one value) are ``run_lockstep(q_init=<float>)``.
"""

from __future__ import annotations

import numpy as np

from gan_transfer.engine.state import RunState
from gan_transfer.hyperparameters import MAX_ABS_Q, check_range, check_ucb_bonus
from gan_transfer.updates import effective_horizon, ucb_step, ucb_value_max


class UCBExploration:
    """The UCB rules of the lockstep engine: counts ``N[run, s, a]``, ``alpha_k``, ``b_k`` and ``v_max``.

    Pass it as ``run_lockstep(..., exploration=UCBExploration(bonus=c))`` with ``epsilon=0`` and no
    ``q_init``; it keeps its counts per batch (a fresh one, or the same one restarted, for each batch).

    :param bonus: ``c >= 0``, the bonus scale (0: count-based step sizes and optimism only).
    :param value_max: ``v_max``, the optimistic start and the bound of every bootstrapped value
        (``None``: ``1 / (1 - gamma)``).
    """

    def __init__(self, bonus: float, value_max: float | None = None) -> None:
        self.bonus = check_ucb_bonus(bonus)
        self.value_max = None if value_max is None else check_range(value_max, "ucb value_max", 0.0, MAX_ABS_Q,
                                                                    low_open=True)
        self.counts = np.zeros((0, 0, 4), dtype=np.int64)
        self.horizon = 0.0
        self.bound = 0.0

    def start(self, run: RunState, gamma: float) -> None:
        """Zero the counts of a new batch and resolve ``H`` and ``v_max`` for its discount.

        :param run: the batch.
        :param gamma: the discount (below 1).
        """
        gamma = check_range(gamma, "gamma (with UCB exploration)", 0.0, 1.0, high_open=True)
        self.counts = np.zeros((run.n_runs, run.n_states, run.n_actions), dtype=np.int64)
        self.horizon = float(effective_horizon(gamma))
        self.bound = ucb_value_max(self.value_max, gamma)

    def initial_tables(self, run: RunState) -> None:
        """Every entry of every table at ``v_max`` (the optimistic start)."""
        run.q[...] = self.bound

    def step_sizes(self, rows: np.ndarray, state: np.ndarray, action: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Count this step's visit of each run's ``(s, a)``; its ``alpha_k`` and ``b_k``.

        :param rows: ``arange(R)``.
        :param state: ``[R]`` the states acted in.
        :param action: ``[R]`` the actions taken.
        :return: ``([R] alpha_k, [R] b_k)``.
        """
        self.counts[rows, state, action] += 1
        return ucb_step(self.counts[rows, state, action].astype(np.float64), self.horizon, self.bonus)
