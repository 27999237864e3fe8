"""The agents with Stable-Baselines3's own callbacks: evaluation, early stopping, checkpoints.

    python examples/sb3_callbacks.py [--timesteps 200000] [--out runs/examples/sb3_callbacks]

``EvalCallback`` evaluates the greedy policy on a separate env and, through
``StopTrainingOnRewardThreshold``, stops training once the mean evaluation reward reaches the
threshold; ``CheckpointCallback`` saves the agent periodically; ``CallbackList`` chains them.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import gymnasium as gym
from stable_baselines3.common.callbacks import (
    CallbackList,
    CheckpointCallback,
    EvalCallback,
    StopTrainingOnRewardThreshold,
)
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.monitor import Monitor

import gan_transfer  # noqa: F401
from gan_transfer import QLearning


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--timesteps", type=int, default=200_000)
    parser.add_argument("--threshold", type=float, default=0.7, help="mean evaluation success that stops training")
    parser.add_argument("--eval-freq", type=int, default=5_000)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=Path("runs/examples/sb3_callbacks"))
    args = parser.parse_args()

    # four envs stepping together, one shared table
    train_env = make_vec_env("FrozenLake-v1", n_envs=4, seed=args.seed)
    eval_env = Monitor(gym.make("FrozenLake-v1"))
    stop = StopTrainingOnRewardThreshold(reward_threshold=args.threshold, verbose=1)
    eval_cb = EvalCallback(eval_env, callback_on_new_best=stop, eval_freq=max(args.eval_freq // 4, 1),
                           n_eval_episodes=200, best_model_save_path=str(args.out / "best"), verbose=0)
    # SB3 counts save_freq and eval_freq in calls, i.e. steps of the VecEnv (4 timesteps each here)
    checkpoints = CheckpointCallback(save_freq=max(args.timesteps // 80, 1), save_path=str(args.out / "checkpoints"),
                                     name_prefix="qlearning")
    model = QLearning(train_env, seed=args.seed)
    model.learn(args.timesteps, callback=CallbackList([checkpoints, eval_cb]))
    print(f"stopped after {model.num_timesteps:,} of {args.timesteps:,} timesteps; "
          f"best evaluation mean reward {eval_cb.best_mean_reward:.3f}")
    best = QLearning.load(args.out / "best" / "best_model.zip")
    mean, std = evaluate_policy(best, eval_env, n_eval_episodes=200)
    print(f"best model re-evaluated: {mean:.3f} +/- {std:.3f} over 200 episodes")
    print(f"checkpoints: {sorted(p.name for p in (args.out / 'checkpoints').glob('*.zip'))}")


if __name__ == "__main__":
    main()
