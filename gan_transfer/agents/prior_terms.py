"""The terms the agents apply to their table after each TD step: the L2 pull and the discriminator term.

Each term is a small object with ``step(s, a, episodes, progress_remaining)``, called by the agents'
step loop (:meth:`QLearning._collect <gan_transfer.agents.q_learning.QLearning._collect>`) after the TD
step and the failure penalty of the transition that left state ``s`` by action ``a``; ``episodes`` is
the agent's lifetime episode count (the warm-up gate reads it) and ``progress_remaining`` SB3's
progress, 1 to 0 over the ``learn`` budget (the fade-out reads it). The rules are
:mod:`gan_transfer.updates`'s; a term only holds their settings and a view of the table.

- :class:`L2Pull`: ``Q -= beta * (Q - target)`` toward a fixed table (the L2 baseline, toward a prior's
  mean table) or toward a table that changes in place (a conditional prior's proposal);
- :class:`DiscriminatorTerm`: ``Q -= weight * dL/dQ`` of a prior's discriminator, after a warm-up,
  bounded, optionally faded out; what it did is kept in a :class:`TermRecord`, saved with the agent.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from gan_transfer.agents import serialization as ser
from gan_transfer.hyperparameters import check_prior_beta, check_prior_max_step, check_pull_step
from gan_transfer.updates import apply_prior_step, check_prior_update, l2_gradient, warmed_up


class StepTerm(Protocol):
    """What the agents' step loop calls after each TD step."""

    def step(self, s: int, a: int, episodes: int, progress_remaining: float) -> None:
        """Act on the table after the TD step of the transition ``(s, a)``."""


class L2Pull:
    """``Q -= beta * (Q - target)`` after each TD step, on the whole table, the visited pair or the visited row.

    :param q: the agent's table ``[n_states, n_actions]`` (changed in place).
    :param target: the table pulled toward, same shape; read at every step, so a target changed in
        place (a conditional prior's latest proposal) is followed.
    :param beta: step size, in ``[0, 1]`` (:func:`gan_transfer.hyperparameters.check_pull_step`).
    :param mode: ``"whole"``, ``"pair"`` or ``"row"``.
    """

    def __init__(self, q: np.ndarray, target: np.ndarray, beta: float, mode: str) -> None:
        if target.shape != q.shape:
            raise ValueError(f"the pull's target has shape {target.shape}; the table's is {q.shape}")
        self.beta, self.mode = check_pull_step(beta, "the pull's beta"), check_prior_update(mode)
        # batches of one table: the rules of updates.py work on [n, n_states, n_actions]
        self._q3, self._target3 = q[None], target[None]

    def step(self, s: int, a: int, episodes: int, progress_remaining: float) -> None:
        """Pull toward the target (the pair ``(s, a)``, the row ``s`` or the whole table)."""
        apply_prior_step(self._q3, l2_gradient(self._q3, self._target3), np.array([s]), np.array([a]), self.beta,
                         self.mode)


@dataclass
class TermRecord:
    """How much a discriminator term acted over the agent's life (saved in the agent's zip).

    :param abs_change: the sum of the absolute changes it made to the table.
    :param steps: the TD steps it was called after (warm-up included).
    """

    abs_change: float = 0.0
    steps: int = 0

    @property
    def mean_abs_change(self) -> float:
        """Mean absolute change per step (0 when it never acted)."""
        return self.abs_change / max(self.steps, 1)


#: How a :class:`TermRecord` travels in the agent's zip.
TERM_RECORD = ser.Record(TermRecord, {"abs_change": ser.Float(0.0), "steps": ser.Int(0)})


class DiscriminatorTerm:
    """``Q -= weight * dL/dQ`` of a prior's discriminator after each TD step (thesis chapter 6).

    ``L = (1 - D(Q))^2`` (``"squared"``, the author's code) or ``1 - D(Q)`` (``"linear"``, the text). The
    weight is 0 until the agent has completed ``warmup_episodes`` episodes, then ``beta``, falling
    linearly to 0 over the first ``anneal_fraction`` of each ``learn`` budget when that is set.

    :param q: the agent's table (changed in place).
    :param discriminator: what gives ``grad(q, loss) -> dL/dQ`` for one table (a prior's
        :class:`~gan_transfer.prior.NumpyDiscriminator`); the agent replaces it when a conditional
        prior is queried under new knowledge.
    :param loss: ``"squared"`` or ``"linear"``.
    :param beta: step size.
    :param mode: ``"whole"``, ``"pair"`` or ``"row"``.
    :param max_step: bound on each entry of ``weight * dL/dQ`` (``None``: unbounded, the thesis).
    :param warmup_episodes: episodes before the term acts.
    :param anneal_fraction: fraction of the budget over which the weight fades out (``None``: constant).
    :param record: where the term adds up what it did.
    """

    def __init__(
        self,
        q: np.ndarray,
        discriminator: Any,
        loss: str,
        beta: float,
        mode: str,
        max_step: float | None,
        warmup_episodes: int,
        anneal_fraction: float | None,
        record: TermRecord,
    ) -> None:
        self.discriminator = discriminator
        self.loss, self.beta, self.mode = loss, check_prior_beta(beta), check_prior_update(mode)
        if max_step is not None:
            check_prior_max_step(max_step)
        self.max_step, self.warmup_episodes, self.anneal_fraction = max_step, int(warmup_episodes), anneal_fraction
        self.record = record
        self._q, self._q3 = q, q[None]

    def fade(self, episodes: int, progress_remaining: float) -> float:
        """How much of the term acts now: 0 in the warm-up, then 1, falling linearly to 0 over the first
        ``anneal_fraction`` of the budget when that is set."""
        if not warmed_up(episodes, self.warmup_episodes):
            return 0.0
        if self.anneal_fraction is None:
            return 1.0
        return max(0.0, 1.0 - (1.0 - progress_remaining) / self.anneal_fraction)

    def weight(self, episodes: int, progress_remaining: float) -> float:
        """The step size now: ``beta`` times :meth:`fade`."""
        return self.beta * self.fade(episodes, progress_remaining)

    def step(self, s: int, a: int, episodes: int, progress_remaining: float) -> None:
        """Step against the discriminator's gradient (when its weight is not 0)."""
        self.record.steps += 1
        fade = self.fade(episodes, progress_remaining)
        if fade == 0.0:
            return
        grad = self.discriminator.grad(self._q, self.loss)
        # the fade scales the bound too: a saturated discriminator's raw step is far above the bound,
        # so scaling beta alone would leave the bounded step unchanged
        bound = None if self.max_step is None else self.max_step * fade
        self.record.abs_change += apply_prior_step(self._q3, grad[None], np.array([s]), np.array([a]),
                                                   self.beta * fade, self.mode, bound)
