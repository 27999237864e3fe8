"""``QTablePolicy``: a tabular Q-function as an SB3 policy.

The table is a float64 numpy array whose memory is the storage of a registered torch buffer
(``torch.from_numpy`` shares it). The agents update the numpy view in their step loop, so torch never
enters the per-step path, while SB3's ``state_dict`` / ``save`` / ``load`` / ``set_parameters`` see
an ordinary buffer. The table stays on the CPU whatever ``device`` SB3 asks for: moving it would
break the shared view.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.policies import BasePolicy

N_ACTIONS_HINT = "QTablePolicy needs Discrete observation and action spaces (tabular Q-learning)"


def check_discrete_spaces(observation_space: spaces.Space, action_space: spaces.Space) -> tuple[int, int]:
    """Return ``(n_states, n_actions)`` or raise ``ValueError`` for anything but two ``Discrete`` spaces."""
    for name, space in (("observation", observation_space), ("action", action_space)):
        if not isinstance(space, spaces.Discrete):
            raise ValueError(f"{N_ACTIONS_HINT}; got {name} space {space!r}")
        if int(space.start) != 0:
            raise ValueError(f"{N_ACTIONS_HINT} starting at 0; got {name} space {space!r}")
    return int(observation_space.n), int(action_space.n)


class QTablePolicy(BasePolicy):
    """
    Greedy (or epsilon-greedy) policy over a Q-table ``[n_states, n_actions]``.

    :param observation_space: a ``Discrete`` observation space.
    :param action_space: a ``Discrete`` action space.
    :param lr_schedule: unused (SB3's policy signature); kept so SB3 can rebuild the policy.
    :param seed: seed of the generator behind ``predict(deterministic=False)``.
    """

    q_table_tensor: th.Tensor

    def __init__(
        self,
        observation_space: spaces.Space,
        action_space: spaces.Space,
        lr_schedule: Any = None,
        seed: int | None = None,
    ) -> None:
        n_states, n_actions = check_discrete_spaces(observation_space, action_space)
        super().__init__(observation_space, action_space)
        self.n_states = n_states
        self.n_actions = n_actions
        #: The table itself; the agents write to it in place.
        self.q_table = np.zeros((n_states, n_actions), dtype=np.float64)
        self.register_buffer("q_table_tensor", th.from_numpy(self.q_table))
        # A one-item list, so that the agents' step loop can update the rate without going through
        # ``nn.Module.__setattr__`` (microseconds per step).
        self.exploration_box = [0.0]
        self.rng = np.random.default_rng(seed)

    @property
    def exploration_rate(self) -> float:
        """Epsilon of ``predict(deterministic=False)``; the agents keep it equal to their schedule."""
        return self.exploration_box[0]

    @exploration_rate.setter
    def exploration_rate(self, value: float) -> None:
        self.exploration_box[0] = float(value)

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data.update(lr_schedule=None)
        return data

    def _apply(self, fn: Any, recurse: bool = True) -> QTablePolicy:
        # ``.to(device)`` / ``.cuda()`` / ``.double()`` all land here: the table must keep its CPU
        # float64 storage, or the numpy view the agents write to would be detached from the buffer.
        return self

    def set_q_table(self, table: np.ndarray) -> None:
        """Copy ``table`` into the policy's table (in place, the buffer keeps its storage).

        :param table: ``[n_states, n_actions]`` finite values.
        """
        values = np.asarray(table, dtype=np.float64)
        if values.shape != self.q_table.shape:
            raise ValueError(f"Q-table has shape {values.shape}, expected {self.q_table.shape}")
        if not np.all(np.isfinite(values)):
            raise ValueError("Q-table contains NaN or infinite values")
        self.q_table[...] = values

    def _load_from_state_dict(self, state_dict: dict, prefix: str, *args: Any, **kwargs: Any) -> None:
        key = prefix + "q_table_tensor"
        if key in state_dict:
            incoming = state_dict[key]
            if tuple(incoming.shape) == self.q_table.shape and not bool(th.isfinite(incoming).all()):
                raise ValueError("the Q-table being loaded contains NaN or infinite values")
        super()._load_from_state_dict(state_dict, prefix, *args, **kwargs)

    def forward(self, obs: th.Tensor, deterministic: bool = True) -> th.Tensor:
        return self._predict(obs, deterministic)

    def _predict(self, observation: th.Tensor, deterministic: bool = True) -> th.Tensor:
        """Greedy actions for a batch of state indices (torch path, for SB3 code that calls it)."""
        states = observation.long().reshape(-1).cpu()
        actions = th.argmax(self.q_table_tensor[states], dim=1)  # first index among ties, as np.argmax
        if not deterministic and self.exploration_rate > 0.0:
            actions = th.from_numpy(self._explore(actions.numpy().copy()))
        return actions

    def _explore(self, actions: np.ndarray) -> np.ndarray:
        explore = self.rng.random(actions.shape[0]) < self.exploration_rate
        n = int(explore.sum())
        if n:
            actions[explore] = self.rng.integers(self.n_actions, size=n)
        return actions

    def predict(
        self,
        observation: np.ndarray | int,
        state: tuple[np.ndarray, ...] | None = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = False,
    ) -> tuple[np.ndarray, tuple[np.ndarray, ...] | None]:
        """
        Actions for one observation or a batch, in numpy (no torch call).

        :param observation: a state index (scalar) or an array ``[n]`` of them (a VecEnv's obs).
        :param state: unused (no recurrent state); returned as given.
        :param episode_start: unused.
        :param deterministic: ``True``: greedy (``np.argmax``, first index among ties);
            ``False``: epsilon-greedy with the current ``exploration_rate``, as SB3's DQN.
        :return: the actions (a 0-d array for a scalar observation, ``[n]`` for a batch) and ``state``.
        """
        if isinstance(observation, tuple) and len(observation) == 2 and isinstance(observation[1], dict):
            raise ValueError(
                "predict got a (obs, info) tuple: pass only the observation (gymnasium's reset returns both)"
            )
        obs = np.asarray(observation)
        if obs.dtype.kind not in "iu" and not (obs.dtype.kind == "f" and np.all(obs == np.round(obs))):
            raise ValueError(f"observations must be integer state indices, got dtype {obs.dtype}")
        vectorized = obs.ndim > 0
        states = obs.reshape(-1).astype(np.int64)
        if states.size and (states.min() < 0 or states.max() >= self.n_states):
            raise ValueError(f"observation out of range [0, {self.n_states}): {states}")
        actions = np.argmax(self.q_table[states], axis=1)
        if not deterministic and self.exploration_rate > 0.0:
            actions = self._explore(actions)
        if not vectorized:
            return actions.reshape(()), state
        return actions, state
