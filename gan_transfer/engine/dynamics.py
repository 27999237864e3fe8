"""The lockstep engine's worlds: how a batch of runs steps, is rewarded and is evaluated exactly.

The engine's step loop (:mod:`gan_transfer.engine.lockstep`) is model-agnostic: it asks a *dynamics* object for
the outcome of every run's action and for the exact values of every run's greedy policy. Two exist:

- :class:`MapDynamics`: FrozenLake's :class:`~gan_transfer.envs.model.MapModel` (three equally likely slip
  outcomes, the outcome index ``floor(3 u)``), rewarded by :func:`~gan_transfer.envs.model.step_rewards` and
  evaluated by :func:`gan_transfer.envs.model.evaluate_greedy`. It is the code path of every published
  FrozenLake result, kept as it was, so those rerun bit for bit.
- :class:`SparseDynamics`: any task family's :class:`~gan_transfer.families.sparse_model.SparseModel`
  (``family.exact_model``), one row per run. The next state is drawn from the sparse row with the run's own
  uniform ``u`` (:mod:`gan_transfer.engine.streams`): outcome ``k`` is the number of cumulative probabilities
  ``<= u`` (outcomes of probability 0 are never drawn); the reward is the outcome's reward times the model's
  ``step_scale`` at the episode's step (MiniGrid's ``1 - 0.9 t / max_steps``); the terminal and success flags
  are the model's; the step limit is the model's ``max_steps``. Greedy policies are evaluated by
  :func:`gan_transfer.families.exact.evaluate_greedy`: ``success`` is the exact probability of reaching a
  success state within the limit, ``shaped`` the exact expected return under the family's own reward.

On FrozenLake's family model (probabilities ``1/3``) the sparse draw picks the same outcome as
``floor(3 u)`` for every ``u`` the streams produce (multiples of ``2**-53``), so a FrozenLake family run through
:class:`SparseDynamics` takes the same steps and learns the same tables as through :class:`MapDynamics`
(tested); only its evaluation goes through the family's exact evaluation instead.
"""

from __future__ import annotations

import numpy as np

from gan_transfer.engine import step_kernels
from gan_transfer.envs.model import MapModel, evaluate_greedy, step_rewards
from gan_transfer.families import exact
from gan_transfer.families.sparse_model import SparseModel

#: what one step gives back: ``(next_state, reward, terminated, at_goal)``, each ``[R]``
Outcome = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]
#: what one compiled step gives back: ``(action, next_state, reward, terminated, at_goal, ended)``, each ``[R]``
Transition = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]


def _outputs(n: int) -> Transition:
    """Fresh arrays of one step's transition (a component may keep the previous step's)."""
    return (np.empty(n, dtype=np.int64), np.empty(n, dtype=np.int64), np.empty(n), np.empty(n, dtype=bool),
            np.empty(n, dtype=bool), np.empty(n, dtype=bool))


class MapDynamics:
    """FrozenLake's slip model of ``R`` maps (run ``i`` on map ``i``), the published code path.

    :param model: the runs' maps (one per run).
    :param reward: ``"sparse"`` or ``"inverse_steps"``, the training reward.
    :param max_steps: the episode's step limit.
    """

    n_actions = 4

    def __init__(self, model: MapModel, reward: str, max_steps: int) -> None:
        self.model, self.max_steps = model, int(max_steps)
        self.goal_reward = np.ascontiguousarray(step_rewards(reward, model.size, self.max_steps), dtype=np.float64)
        self.start = model.start
        self._outcomes = np.ascontiguousarray(model.outcomes, dtype=np.int64)
        self._goal = np.ascontiguousarray(model.goal, dtype=bool)
        self._terminal = np.ascontiguousarray(model.terminal, dtype=bool)

    def step(self, rows: np.ndarray, state: np.ndarray, action: np.ndarray, u: np.ndarray,
             ep_t: np.ndarray) -> Outcome:
        """Each run's outcome: slip ``floor(3 u)``; the goal's reward at the episode's step ``ep_t`` (1-based)."""
        m = self.model
        nxt = m.outcomes[rows, state, action, (u * 3.0).astype(np.int64)]
        at_goal = m.goal[rows, nxt]
        return nxt, np.where(at_goal, self.goal_reward[ep_t - 1], 0.0), m.terminal[rows, nxt], at_goal

    def act(self, q: np.ndarray, state: np.ndarray, keys: np.ndarray, t: int, epsilon: float,
            ep_t: np.ndarray, max_steps: int) -> Transition:
        """Step ``t`` of every run, compiled: its draws, epsilon-greedy action on ``q`` and outcome (``ep_t``: the
        episode's step, 1-based; ``ended`` at ``max_steps``). The same numbers as
        :func:`~gan_transfer.engine.streams.stream_uniforms`, :func:`~gan_transfer.updates.epsilon_greedy` and
        :meth:`step` (:mod:`gan_transfer.engine.step_kernels`)."""
        out = _outputs(len(state))
        step_kernels._map_step(keys, np.uint64(3 * t), q, state, float(epsilon), ep_t, int(max_steps), self._outcomes,
                              self._goal, self._terminal, self.goal_reward, *out)
        return out

    def evaluate(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``([R] success probability, [R] inverse-steps return)`` of each run's greedy policy, exactly."""
        return (evaluate_greedy(self.model, q, reward="sparse", max_steps=self.max_steps),
                evaluate_greedy(self.model, q, reward="inverse_steps", max_steps=self.max_steps))


class SparseDynamics:
    """A task family's sparse exact model of ``R`` layouts (run ``i`` on layout ``i``).

    :param model: the runs' model (``family.exact_model`` of each run's layout, in run order).
    """

    def __init__(self, model: SparseModel) -> None:
        self.model = model
        self.n_actions, self.max_steps = model.n_actions, model.max_steps
        self.start = model.start
        self.step_scale = np.ascontiguousarray(model.step_scale, dtype=np.float64)
        probs = np.asarray(model.probs, dtype=np.float64)
        self.single = probs.shape[-1] == 1  # a deterministic world (MiniGrid): no draw needed
        cum = np.cumsum(probs, axis=-1)
        # the last outcome of positive probability closes the row: no rounding of the sums draws padding
        k = np.arange(probs.shape[-1])
        last = (probs.shape[-1] - 1) - np.argmax((probs > 0)[..., ::-1], axis=-1)
        self.cumulative = np.where(k >= last[..., None], np.inf, cum)
        self._next_states = np.ascontiguousarray(model.next_states, dtype=np.int64)
        self._rewards = np.ascontiguousarray(model.rewards, dtype=np.float64)
        self._terminal = np.ascontiguousarray(model.terminal, dtype=bool)
        self._success = np.ascontiguousarray(model.success, dtype=bool)
        self._cumulative = np.ascontiguousarray(self.cumulative, dtype=np.float64)

    def act(self, q: np.ndarray, state: np.ndarray, keys: np.ndarray, t: int, epsilon: float,
            ep_t: np.ndarray, max_steps: int) -> Transition:
        """Step ``t`` of every run, compiled: its draws, epsilon-greedy action on ``q`` and outcome (``ep_t``: the
        episode's step, 1-based; ``ended`` at ``max_steps``). The same numbers as
        :func:`~gan_transfer.engine.streams.stream_uniforms`, :func:`~gan_transfer.updates.epsilon_greedy` and
        :meth:`step` (:mod:`gan_transfer.engine.step_kernels`)."""
        out = _outputs(len(state))
        step_kernels._sparse_step(keys, np.uint64(3 * t), q, state, float(epsilon), ep_t, int(max_steps),
                                 self._next_states, self._cumulative, self.single, self._rewards, self.step_scale,
                                 self._terminal, self._success, *out)
        return out

    def step(self, rows: np.ndarray, state: np.ndarray, action: np.ndarray, u: np.ndarray,
             ep_t: np.ndarray) -> Outcome:
        """Each run's outcome drawn from its sparse row with ``u``; the reward scaled at step ``ep_t`` (1-based)."""
        m = self.model
        if self.single:
            k = np.zeros(len(rows), dtype=np.int64)
        else:
            k = np.count_nonzero(u[:, None] >= self.cumulative[rows, state, action], axis=1)
        nxt = m.next_states[rows, state, action, k]
        r = m.rewards[rows, state, action, k] * self.step_scale[ep_t - 1]
        return nxt, r, m.terminal[rows, nxt], m.success[rows, nxt]

    def evaluate(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``([R] success probability, [R] expected return)`` of each run's greedy policy, exactly."""
        values = exact.evaluate_greedy(self.model, q)
        return values.success, values.returns


def run_model(model: SparseModel, run_layouts: np.ndarray) -> SparseModel:
    """The model with one layout per run: layout ``run_layouts[i]`` of ``model`` as run ``i``'s."""
    idx = np.asarray(run_layouts, dtype=np.int64)
    return SparseModel(
        family=model.family, layout_ids=tuple(model.layout_ids[i] for i in idx),
        next_states=model.next_states[idx], probs=model.probs[idx], rewards=model.rewards[idx],
        terminal=model.terminal[idx], success=model.success[idx], start=model.start[idx],
        step_scale=model.step_scale)
