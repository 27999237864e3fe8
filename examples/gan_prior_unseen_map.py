"""Transfer with the Policy GAN prior on a map the prior never saw, logged to TensorBoard.

    python examples/gan_prior_unseen_map.py [--prior default] [--timesteps 100000] [--logdir runs/examples/tb]
    tensorboard --logdir runs/examples/tb

Trains vanilla ``QLearning`` and ``GANQLearning`` (discriminator pair update, then the hybrid:
global search + pair update) on the same unseen map, with the package's callbacks: reward curve
(rolling 20), exact success every few thousand steps, the prior's score of the table, and the table
as an image. Prints each agent's exact greedy success next to the map's optimum.
"""

from __future__ import annotations

import argparse

import gymnasium as gym
import numpy as np

import gan_transfer  # noqa: F401
from gan_transfer import GANQLearning, QLearning
from gan_transfer.callbacks import ExactValueCallback, PriorScoreCallback, QTableImageCallback, RewardCurveCallback
from gan_transfer.envs import generate_map, map_id
from gan_transfer.envs.model import optimal_value
from gan_transfer.prior import load_prior


def unseen_map(prior, seed: int) -> tuple[str, ...]:
    """A held-out map of the prior's split if it records one, else a random map outside its train set."""
    if prior.test_map_ids:
        ident = prior.test_map_ids[seed % len(prior.test_map_ids)]
        return tuple(ident[i : i + prior.size] for i in range(0, len(ident), prior.size))
    rng = np.random.default_rng(seed)
    train = set(prior.train_map_ids)
    while True:
        rows = generate_map(prior.size, 0.8, rng)
        if map_id(rows) not in train:
            return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--prior", default="default", help="'default' (shipped 4x4 prior) or a checkpoint path")
    parser.add_argument("--timesteps", type=int, default=100_000)
    parser.add_argument("--eval-freq", type=int, default=5_000)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--logdir", default="runs/examples/tb")
    args = parser.parse_args()

    prior = load_prior(args.prior)
    rows = unseen_map(prior, args.seed)
    print(f"unseen map {map_id(rows)}; exact optimum success {optimal_value([rows])[0]:.3f}")

    def make_env() -> gym.Env:
        return gym.make("RandomisedFrozenLake-v0", desc=rows, reward="sparse")

    agents = {
        "vanilla": QLearning(make_env(), tensorboard_log=args.logdir, seed=args.seed),
        "gan_pair": GANQLearning(make_env(), prior=prior, prior_update="pair", tensorboard_log=args.logdir,
                                 seed=args.seed),
        "hybrid": GANQLearning(make_env(), prior=prior, prior_update="pair", init="global_search",
                               tensorboard_log=args.logdir, seed=args.seed),
    }
    for name, model in agents.items():
        exact = ExactValueCallback(eval_freq=args.eval_freq)
        callbacks = [RewardCurveCallback(), exact, QTableImageCallback(freq=max(args.timesteps // 4, 1))]
        callbacks.append(PriorScoreCallback(prior=prior, freq=args.eval_freq))
        model.learn(args.timesteps, callback=callbacks, tb_log_name=name)
        final = exact.evaluate()
        extra = f", {model.search_timesteps:,} of them in global search" if name == "hybrid" else ""
        print(f"{name:8s}: exact greedy success {final['eval/exact_success']:.3f} "
              f"({final['eval/exact_success_fraction']:.0%} of the optimum) after {model.num_timesteps:,} timesteps"
              f"{extra}")
    print(f"TensorBoard logs in {args.logdir} (tensorboard --logdir {args.logdir})")


if __name__ == "__main__":
    main()
