"""SB3 callbacks that put the thesis's quantities into TensorBoard (stable names, x axis timesteps).

Every point is written to TensorBoard at the timestep it was computed (:mod:`gan_transfer.callbacks.writer`),
not at the agent's next log dump, so none is moved or overwritten; the logger's other formats (stdout,
csv) get the latest values at its dumps as before.

- :class:`RewardCurveCallback`: episode reward and success, rolling mean over the thesis's 20 episodes
  (``curve/...``); the full per-episode record stays on the callback for plotting.
- :class:`ExactValueCallback`: the exact greedy success (and shaped return) of the current table and
  its fraction of the map's exact optimum, every ``eval_freq`` steps (``eval/exact_...``); any
  FrozenLake env, gymnasium's ``FrozenLake-v1`` included. The agents log the same figures themselves when
  they write TensorBoard (their ``eval_freq``); this callback is for another interval or another env.
- :class:`PriorScoreCallback`: the prior's ``D(Q)`` of the current table (``prior/score``).
- :class:`QTableImageCallback`: the table as a heatmap image (``qtable/heatmap``).

The agents log their hyperparameters as TensorBoard hparams themselves at the start of ``learn``, and,
with TensorBoard, the exact evaluation and the policy drawn on the map
(:mod:`gan_transfer.callbacks.policy_image`) every ``eval_freq`` timesteps.
The callbacks read the table as ``model.policy.q_table`` (the agents' ``QTablePolicy``).
"""

from __future__ import annotations

from collections import deque
from typing import Any

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback

from gan_transfer.callbacks.exact_eval import EXACT_SUCCESS, EXACT_SUCCESS_FRACTION, ExactEvaluator
from gan_transfer.callbacks.writer import write_figure, write_scalars

#: The thesis's rolling window for its learning curves (episodes).
THESIS_WINDOW = 20


def _q_table(model: Any) -> np.ndarray:
    table = getattr(getattr(model, "policy", None), "q_table", None)
    if table is None:
        raise ValueError(f"{type(model).__name__} has no Q-table (model.policy.q_table); use QLearning or GANQLearning")
    return table


def _check_freq(name: str, value: int) -> int:
    if int(value) < 1:
        raise ValueError(f"{name} is {value}; expected at least 1")
    return int(value)


class RewardCurveCallback(BaseCallback):
    """
    Episode reward and success with a rolling window (the thesis's 20 episodes), on the timestep axis.

    Success is the env's ``info["is_success"]`` at the episode's end, else a positive last reward
    (FrozenLake's convention). Logs ``curve/ep_reward``, ``curve/reward_rolling`` and
    ``curve/success_rolling`` at the step each episode ended (with several envs ending at one step, the
    last one's reward); keeps ``timesteps``, ``rewards`` and ``successes`` per episode.

    :param window: episodes in the rolling mean.
    :param verbose: verbosity.
    """

    def __init__(self, window: int = THESIS_WINDOW, verbose: int = 0) -> None:
        super().__init__(verbose)
        self.window = _check_freq("window", window)
        self.timesteps: list[int] = []
        self.rewards: list[float] = []
        self.successes: list[float] = []
        self._running: np.ndarray | None = None
        self._recent_rewards: deque = deque(maxlen=self.window)
        self._recent_successes: deque = deque(maxlen=self.window)

    def _on_training_start(self) -> None:
        self._running = np.zeros(self.training_env.num_envs)

    def _on_step(self) -> bool:
        rewards, dones = self.locals["rewards"], self.locals["dones"]
        self._running += rewards
        if dones.any():
            infos = self.locals["infos"]
            for i in np.flatnonzero(dones):
                success = infos[i].get("is_success")
                success = float(rewards[i] > 0) if success is None else float(success)
                self.timesteps.append(int(self.num_timesteps))
                self.rewards.append(float(self._running[i]))
                self.successes.append(success)
                self._recent_rewards.append(self.rewards[-1])
                self._recent_successes.append(success)
                self._running[i] = 0.0
            write_scalars(self.logger, {"curve/ep_reward": self.rewards[-1],
                                        "curve/reward_rolling": float(np.mean(self._recent_rewards)),
                                        "curve/success_rolling": float(np.mean(self._recent_successes))},
                          self.num_timesteps)
        return True

    def rolling(self, values: list[float] | None = None) -> np.ndarray:
        """Trailing mean over ``window`` episodes of ``values`` (default: the rewards), one per episode.

        :param values: per-episode values.
        :return: ``[n_episodes]``; the first ``window - 1`` entries average the episodes so far.
        """
        v = np.asarray(self.rewards if values is None else values, dtype=np.float64)
        c = np.concatenate([[0.0], np.cumsum(v)])
        idx = np.arange(1, len(v) + 1)
        lo = np.maximum(idx - self.window, 0)
        return (c[idx] - c[lo]) / (idx - lo)


class ExactValueCallback(BaseCallback):
    """
    Exact greedy value of the current table every ``eval_freq`` steps, with its fraction of the optimum.

    Logs ``eval/exact_success`` (success probability within the step limit) and
    ``eval/exact_success_fraction`` (of the map's exact optimum), plus ``eval/exact_return`` and
    ``eval/exact_return_fraction`` when the env's reward is ``inverse_steps``, each written to TensorBoard
    at the timestep it was computed (every point kept). The values are exact (the known model), not
    sampled. With ``resample="reset"`` the map is the env's current one. The agents log the same tags
    themselves every ``eval_freq`` timesteps of their own (a constructor argument); give them
    ``eval_freq=0`` when this callback should be the only source.

    :param eval_freq: evaluate every this many calls (env steps of the VecEnv, as SB3's ``EvalCallback``).
    :param env: the FrozenLake env to evaluate on (default: the training env's first env).
    :param verbose: 1 prints each evaluation.
    """

    def __init__(self, eval_freq: int = 1000, env: Any = None, verbose: int = 0) -> None:
        super().__init__(verbose)
        self.eval_freq = _check_freq("eval_freq", eval_freq)
        self.eval_env = env
        self.timesteps: list[int] = []
        self.success: list[float] = []
        self.success_fraction: list[float] = []
        self._evaluator: ExactEvaluator | None = None

    def _init_callback(self) -> None:
        # fails early for an env whose model is not known
        self._evaluator = ExactEvaluator(self.eval_env if self.eval_env is not None else self.training_env)

    def evaluate(self) -> dict[str, float]:
        """Evaluate the current table now and log it at the current timestep; returns the logged values."""
        if self._evaluator is None:
            raise ValueError("ExactValueCallback.evaluate needs the callback to be initialised by learn(callback=...)")
        out = self._evaluator.evaluate(_q_table(self.model))
        step = int(self.model.num_timesteps)
        write_scalars(self.logger, out, step)
        self.timesteps.append(step)
        self.success.append(out[EXACT_SUCCESS])
        self.success_fraction.append(out[EXACT_SUCCESS_FRACTION])
        if self.verbose >= 1:
            print(f"t={step}: " + ", ".join(f"{k}={v:.4f}" for k, v in out.items()))
        return out

    def _on_step(self) -> bool:
        if self.n_calls % self.eval_freq == 0:
            self.evaluate()
        return True


class PriorScoreCallback(BaseCallback):
    """
    The discriminator's score ``D(Q)`` of the current table every ``freq`` steps (``prior/score``, at its step).

    :param prior: a ``PolicyGAN`` (default: the model's own ``prior``).
    :param freq: score every this many calls.
    :param verbose: verbosity.
    """

    def __init__(self, prior: Any = None, freq: int = 1000, verbose: int = 0) -> None:
        super().__init__(verbose)
        self.prior = prior
        self.freq = _check_freq("freq", freq)
        self.timesteps: list[int] = []
        self.scores: list[float] = []
        self._disc: Any = None

    def _init_callback(self) -> None:
        prior = self.prior if self.prior is not None else getattr(self.model, "prior", None)
        if prior is None:
            raise ValueError("PriorScoreCallback needs a prior: pass one, or use it with GANQLearning")
        prior.check_fits(_q_table(self.model).shape[0])
        self._disc = prior.numpy_discriminator()

    def _on_step(self) -> bool:
        if self.n_calls % self.freq == 0:
            score = float(self._disc.score(_q_table(self.model)))
            self.timesteps.append(int(self.model.num_timesteps))
            self.scores.append(score)
            write_scalars(self.logger, {"prior/score": score}, self.num_timesteps)
        return True


class QTableImageCallback(BaseCallback):
    """
    The table as a heatmap image (states x actions) every ``freq`` steps (``qtable/heatmap``, at its step).

    For the policy drawn on the map, see :class:`~gan_transfer.callbacks.policy_image.PolicyImageCallback`
    (the agents log that image themselves with their exact evaluation).

    :param freq: draw every this many calls.
    :param verbose: verbosity.
    """

    def __init__(self, freq: int = 10_000, verbose: int = 0) -> None:
        super().__init__(verbose)
        self.freq = _check_freq("freq", freq)
        self.n_images = 0

    def _on_step(self) -> bool:
        if self.n_calls % self.freq == 0:
            self.log_image()
        return True

    def log_image(self) -> None:
        """Draw the current table and write it to TensorBoard at the current timestep."""
        import matplotlib

        matplotlib.use("Agg", force=False)
        import matplotlib.pyplot as plt

        q = _q_table(self.model)
        fig, ax = plt.subplots(figsize=(3.0, max(2.0, 0.18 * q.shape[0])))
        im = ax.imshow(q, aspect="auto", cmap="viridis")
        ax.set_xticks(range(q.shape[1]), ["L", "D", "R", "U"][: q.shape[1]] if q.shape[1] == 4 else None)
        ax.set_ylabel("state")
        ax.set_title(f"Q at t={self.model.num_timesteps}", fontsize=8)
        fig.colorbar(im, ax=ax)
        fig.tight_layout()
        write_figure(self.logger, "qtable/heatmap", fig, self.model.num_timesteps)
        self.n_images += 1
