"""The rules of a task family's world, as a sparse exact tabular model of many layouts at once.

A :class:`SparseModel` stores, for every layout ``l``, state ``s`` and action ``a``, the ``K`` possible next
states with their probabilities and rewards (gymnasium's ``toy_text`` ``P[s][a] = [(p, s', r, done)]``, as
padded arrays). An outcome of probability 0 is padding. Entering a *terminal* state ends the episode; a
*success* state is a terminal state that counts as reaching the goal. A reward received at step ``t`` of the
episode (``t = 1 .. max_steps``) is the outcome's reward times ``step_scale[t - 1]``: FrozenLake's
inverse-steps reward (``2 (n - 1) / t``) and MiniGrid's goal reward (``1 - 0.9 t / max_steps``) are both of
that form, and the finite-horizon evaluation of :mod:`gan_transfer.families.exact` reads it.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

#: Tolerance of the check that each state-action's outcome probabilities sum to 1.
PROBABILITY_TOLERANCE = 1e-9


@dataclass(frozen=True)
class SparseModel:
    """The exact model of ``n_layouts`` layouts of one family and size.

    :param family: the family's name (it names the model in every error).
    :param layout_ids: the layouts' ids, in order.
    :param next_states: ``[n_layouts, n_states, n_actions, K]`` int64, the possible next states.
    :param probs: ``[n_layouts, n_states, n_actions, K]`` float64, their probabilities (each row sums to 1).
    :param rewards: ``[n_layouts, n_states, n_actions, K]`` float64, the reward of each outcome, before the
        step's scale.
    :param terminal: ``[n_layouts, n_states]`` bool, entering the state ends the episode.
    :param success: ``[n_layouts, n_states]`` bool, entering the state is reaching the goal (terminal too).
    :param start: ``[n_layouts]`` int64, the start state.
    :param step_scale: ``[max_steps]`` float64, the factor of a reward received at step ``t`` (index ``t - 1``).
    """

    family: str
    layout_ids: tuple[str, ...]
    next_states: np.ndarray
    probs: np.ndarray
    rewards: np.ndarray
    terminal: np.ndarray
    success: np.ndarray
    start: np.ndarray
    step_scale: np.ndarray

    @property
    def n_layouts(self) -> int:
        return int(self.next_states.shape[0])

    @property
    def n_states(self) -> int:
        return int(self.next_states.shape[1])

    @property
    def n_actions(self) -> int:
        return int(self.next_states.shape[2])

    @property
    def max_steps(self) -> int:
        return int(self.step_scale.shape[0])

    def check(self) -> SparseModel:
        """Check every rule of the contract; return the model.

        :raises ValueError: naming the family and the broken rule: shapes, next states out of range, negative
            or non-finite probabilities, rows that do not sum to 1, non-finite rewards, a success state that is
            not terminal, a start out of range or terminal, a start from which no success state is reachable.
        """
        name = f"task family {self.family!r}"
        shape = self.next_states.shape
        if len(shape) != 4 or min(shape) < 1:
            raise ValueError(f"{name}: next_states has shape {shape}; expected (n_layouts, n_states, n_actions, K)")
        n_layouts, n_states = shape[0], shape[1]
        for label, array in (("probs", self.probs), ("rewards", self.rewards)):
            if array.shape != shape:
                raise ValueError(f"{name}: {label} has shape {array.shape}; next_states has {shape}")
        for label, array in (("terminal", self.terminal), ("success", self.success)):
            if array.shape != (n_layouts, n_states) or array.dtype != bool:
                raise ValueError(f"{name}: {label} must be bool of shape {(n_layouts, n_states)}; "
                                 f"got {array.dtype} {array.shape}")
        if len(self.layout_ids) != n_layouts or self.start.shape != (n_layouts,):
            raise ValueError(f"{name}: {len(self.layout_ids)} layout ids and {self.start.shape} starts "
                             f"for {n_layouts} layouts")
        if self.step_scale.ndim != 1 or self.step_scale.size < 1 or not np.all(np.isfinite(self.step_scale)):
            raise ValueError(f"{name}: step_scale must be a finite 1-d array of one factor per step (max_steps >= 1)")
        if self.next_states.min() < 0 or self.next_states.max() >= n_states:
            raise ValueError(f"{name}: a next state lies outside 0..{n_states - 1}")
        if not np.all(np.isfinite(self.probs)) or self.probs.min() < 0.0:
            raise ValueError(f"{name}: transition probabilities must be finite and non-negative")
        sums = self.probs.sum(axis=-1)
        bad = np.argwhere(np.abs(sums - 1.0) > PROBABILITY_TOLERANCE)
        if bad.size:
            lay, s, a = (int(v) for v in bad[0])
            raise ValueError(f"{name}: the transition row of layout {lay}, state {s}, action {a} sums to "
                             f"{sums[lay, s, a]:.6g}, not 1")
        if not np.all(np.isfinite(self.rewards)):
            raise ValueError(f"{name}: rewards contain NaN or infinite values")
        if np.any(self.success & ~self.terminal):
            raise ValueError(f"{name}: a success state must be terminal (entering the goal ends the episode)")
        if self.start.min() < 0 or self.start.max() >= n_states:
            raise ValueError(f"{name}: a start state lies outside 0..{n_states - 1}")
        rows = np.arange(n_layouts)
        if np.any(self.terminal[rows, self.start]):
            raise ValueError(f"{name}: the start of layout {int(np.argmax(self.terminal[rows, self.start]))} "
                             "is terminal")
        from gan_transfer.families.exact import reachable_success

        ok = reachable_success(self)
        if not ok.all():
            lay = int(np.argmin(ok))
            raise ValueError(f"{name}: no success state can be reached from the start of layout {lay} "
                             f"({self.layout_ids[lay]!r})")
        return self


def stack_models(models: Sequence[SparseModel]) -> SparseModel:
    """One model of the layouts of several models of one family, state space and step limit.

    Models with fewer outcomes per state-action are padded with probability-0 outcomes.

    :param models: the models.
    :return: their layouts, in order, in one model.
    """
    if not models:
        raise ValueError("no models to stack")
    first = models[0]
    for m in models[1:]:
        if (m.family, m.n_states, m.n_actions) != (first.family, first.n_states, first.n_actions):
            raise ValueError("stacked models must share family, states and actions")
        if not np.array_equal(m.step_scale, first.step_scale):
            raise ValueError("stacked models must share the step limit and the reward's step scale")
    k = max(m.next_states.shape[-1] for m in models)

    def pad(array: np.ndarray, value: float) -> np.ndarray:
        extra = k - array.shape[-1]
        return np.pad(array, [(0, 0)] * 3 + [(0, extra)], constant_values=value) if extra else array

    return SparseModel(
        family=first.family,
        layout_ids=tuple(i for m in models for i in m.layout_ids),
        next_states=np.concatenate([pad(m.next_states, 0) for m in models]),
        probs=np.concatenate([pad(m.probs, 0.0) for m in models]),
        rewards=np.concatenate([pad(m.rewards, 0.0) for m in models]),
        terminal=np.concatenate([m.terminal for m in models]),
        success=np.concatenate([m.success for m in models]),
        start=np.concatenate([m.start for m in models]),
        step_scale=first.step_scale,
    )
