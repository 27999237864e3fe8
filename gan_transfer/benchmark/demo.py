"""The demo's pieces beside the benchmark: one ``GANQLearning`` run with a TensorBoard log."""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any


def tensorboard_example(
    prior: Any, rows: Sequence[str], log_dir: str | os.PathLike, timesteps: int = 20_000, seed: int = 0
) -> Path:
    """Train one ``GANQLearning`` agent (pair update) on a held-out map with a TensorBoard log.

    :param prior: the PolicyGAN.
    :param rows: the map.
    :param log_dir: TensorBoard folder.
    :param timesteps: training budget.
    :param seed: the agent's seed.
    :return: the folder of the run's event file.
    """
    import gymnasium as gym

    import gan_transfer  # noqa: F401  (registers the env)
    from gan_transfer.agents import GANQLearning

    env = gym.make("RandomisedFrozenLake-v0", desc=list(rows), reward="sparse")
    agent = GANQLearning(env, prior=prior, prior_update="pair", tensorboard_log=str(log_dir), seed=int(seed))
    agent.learn(int(timesteps), tb_log_name="demo_gan_pair")
    return Path(agent.logger.get_dir() or log_dir)
