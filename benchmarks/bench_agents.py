"""Speed of the SB3 agents against a bare loop over SB3's own machinery.

Baseline: a bare loop over ``DummyVecEnv([Monitor(env)])`` with a numpy Q update (truncation
bootstrapped as the agent does), the same exploration schedule, and SB3's per-step callback calls
(``update_locals(locals())``, ``on_step()``). Then ``QLearning.learn`` and ``GANQLearning.learn``
with the pair update on every step (warm-up 0, thesis-sized discriminator). Runs are interleaved
(bare, QLearning, GAN) ``--repeats`` times in one process; the script prints each run, the median
and the best steps/s, and the ratios to the bare loop (targets: QLearning >= 0.85 of the bare loop,
best of 3; GANQLearning pair >= 3,000 steps/s).

    python benchmarks/bench_agents.py [--timesteps 30000] [--repeats 3]
"""

from __future__ import annotations

import argparse
import statistics
import time
from types import SimpleNamespace

import gymnasium as gym
import numpy as np
from stable_baselines3.common.callbacks import CallbackList
from stable_baselines3.common.logger import configure
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.utils import LinearSchedule
from stable_baselines3.common.vec_env import DummyVecEnv

import gan_transfer  # noqa: F401  (registers the env)
from gan_transfer import GANQLearning, QLearning
from gan_transfer.prior import PolicyGAN, load_prior

ENV_KWARGS = dict(map_seed=3, reward="sparse")


def make_env() -> gym.Env:
    return gym.make("RandomisedFrozenLake-v0", **ENV_KWARGS)


def bare_loop(total: int, seed: int) -> float:
    """The baseline; returns steps/s."""
    venv = DummyVecEnv([lambda: Monitor(make_env())])
    venv.seed(seed)
    n_states, n_actions = venv.observation_space.n, venv.action_space.n
    q = np.zeros((n_states, n_actions))
    rng = np.random.default_rng(seed)
    schedule = LinearSchedule(1.0, 0.05, 0.5)
    lr, gamma = 0.1, 0.99
    owner = SimpleNamespace(num_timesteps=0, get_env=lambda: venv, logger=configure(None, [""]))
    callback = CallbackList([])
    callback.init_callback(owner)  # type: ignore[arg-type]
    start = time.perf_counter()
    callback.on_training_start(locals(), globals())
    obs = venv.reset()
    while owner.num_timesteps < total:
        eps = schedule(1.0 - owner.num_timesteps / total)
        actions = np.argmax(q[obs], axis=1)
        explore = rng.random(1) < eps
        if explore.any():
            actions[explore] = rng.integers(n_actions, size=int(explore.sum()))
        new_obs, rewards, dones, infos = venv.step(actions)
        owner.num_timesteps += 1
        s, a, r = obs[0], actions[0], float(rewards[0])
        if dones[0]:
            nxt, boot = infos[0]["terminal_observation"], float(infos[0].get("TimeLimit.truncated", False))
        else:
            nxt, boot = new_obs[0], 1.0
        q[s, a] += lr * (r + gamma * q[nxt].max() * boot - q[s, a])
        obs = new_obs
        callback.update_locals(locals())
        if not callback.on_step():
            break
    return total / (time.perf_counter() - start)


def timed_learn(model: QLearning, total: int) -> float:
    start = time.perf_counter()
    model.learn(total, log_interval=None)
    return total / (time.perf_counter() - start)


def thesis_sized_prior() -> tuple[PolicyGAN, str]:
    try:
        return load_prior("default"), "shipped default"
    except FileNotFoundError:
        # speed does not depend on the weights: the thesis architecture with random ones
        prior = PolicyGAN(size=4)
        prior.untrained = True
        return prior, "thesis architecture, random weights (default prior not shipped)"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--timesteps", type=int, default=30_000)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    prior, prior_label = thesis_sized_prior()
    print(f"prior: {prior_label}; discriminator hidden {prior.discriminator_hidden}")
    runs: dict[str, list[float]] = {"bare": [], "qlearning": [], "gan_pair": []}
    for rep in range(args.repeats):
        runs["bare"].append(bare_loop(args.timesteps, args.seed + rep))
        runs["qlearning"].append(timed_learn(QLearning(make_env(), seed=args.seed + rep), args.timesteps))
        gan = GANQLearning(make_env(), prior=prior, prior_update="pair", prior_warmup_episodes=0, seed=args.seed + rep)
        runs["gan_pair"].append(timed_learn(gan, args.timesteps // 3))
        print(f"run {rep}: " + ", ".join(f"{k} {v[-1]:,.0f} steps/s" for k, v in runs.items()))
    best = {k: max(v) for k, v in runs.items()}
    median = {k: statistics.median(v) for k, v in runs.items()}
    for name in runs:
        print(
            f"{name:10s} median {median[name]:9,.0f}  best {best[name]:9,.0f} steps/s   "
            f"ratio to bare: median {median[name] / median['bare']:.3f}, best {best[name] / best['bare']:.3f}"
        )
    print(f"QLearning/bare (best of {args.repeats}): {best['qlearning'] / best['bare']:.3f} (target >= 0.85)")
    print(f"GANQLearning pair: {best['gan_pair']:,.0f} steps/s (target >= 3,000)")


if __name__ == "__main__":
    main()
