"""Vanilla tabular Q-learning with the SB3 API, on gymnasium's FrozenLake-v1 and on a random map.

    python examples/train_vanilla.py [--timesteps 100000] [--out runs/examples/vanilla]

Trains ``QLearning`` with its defaults (no tuning needed), reports the exact greedy success next to
the map's exact optimum, then saves the agent, loads it back and checks the predictions agree.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import gymnasium as gym
import numpy as np

import gan_transfer  # noqa: F401  (registers RandomisedFrozenLake-v0)
from gan_transfer import QLearning
from gan_transfer.envs.model import evaluate_greedy, optimal_value
from gan_transfer.envs.task import frozen_lake_task


def train_and_report(env: gym.Env, timesteps: int, seed: int, label: str) -> QLearning:
    model = QLearning(env, seed=seed).learn(timesteps)
    task = frozen_lake_task(env)
    success = evaluate_greedy([task.map], model.q_table[None], "sparse", task.max_steps)[0]
    best = optimal_value([task.map], "sparse", task.max_steps)[0]
    print(f"{label}: map {''.join(task.map)}, exact greedy success {success:.3f} (optimum {best:.3f}) "
          f"after {model.num_timesteps:,} timesteps")
    return model


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--timesteps", type=int, default=100_000)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=Path("runs/examples/vanilla"))
    args = parser.parse_args()

    classic = train_and_report(gym.make("FrozenLake-v1"), args.timesteps, args.seed, "FrozenLake-v1")
    env = gym.make("RandomisedFrozenLake-v0", map_seed=7, reward="sparse")
    train_and_report(env, args.timesteps, args.seed, "RandomisedFrozenLake-v0")

    args.out.mkdir(parents=True, exist_ok=True)
    classic.save(args.out / "qlearning_frozenlake.zip")
    loaded = QLearning.load(args.out / "qlearning_frozenlake.zip", env=gym.make("FrozenLake-v1"))
    states = np.arange(16)
    same = np.array_equal(loaded.predict(states, deterministic=True)[0], classic.predict(states, deterministic=True)[0])
    print(f"saved to {args.out / 'qlearning_frozenlake.zip'}; loaded agent predicts the same actions: {same}")
    if not same:
        raise SystemExit("the loaded agent disagrees with the saved one")


if __name__ == "__main__":
    main()
