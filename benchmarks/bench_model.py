"""Exact evaluation speed: 765 4x4 Q-tables on their own maps vs 100 Monte-Carlo episodes per map.

Run: python benchmarks/bench_model.py   (prints medians of 5 runs; target <= 20 ms for the exact part)
"""

from __future__ import annotations

import statistics
import time

import gymnasium as gym
import numpy as np

import gan_transfer  # noqa: F401
from gan_transfer.envs import all_valid_maps, split_maps
from gan_transfer.envs.model import build_model, evaluate_greedy


def _monte_carlo(maps, q, episodes: int) -> float:
    """Seconds for `episodes` greedy episodes per map on gym.make envs."""
    start = time.perf_counter()
    for rows, table in zip(maps, q):
        env = gym.make("RandomisedFrozenLake-v0", desc=rows, reward="sparse")
        policy = np.argmax(table, axis=1)
        env.reset(seed=0)
        for _ in range(episodes):
            obs, _ = env.reset()
            done = False
            while not done:
                obs, _, terminated, truncated, _ = env.step(int(policy[obs]))
                done = terminated or truncated
    return time.perf_counter() - start


def main() -> None:
    _, test = split_maps(all_valid_maps(4), 0.2, seed=0)
    q = np.random.default_rng(0).random((len(test), 16, 4))
    t0 = time.perf_counter()
    model = build_model(test)
    build_s = time.perf_counter() - t0
    evaluate_greedy(model, q)  # warm-up
    exact = []
    for _ in range(5):
        t0 = time.perf_counter()
        evaluate_greedy(model, q, reward="sparse")
        exact.append(time.perf_counter() - t0)
    n_mc_maps = 20
    mc = [_monte_carlo(test[:n_mc_maps], q[:n_mc_maps], 100) * len(test) / n_mc_maps for _ in range(3)]
    exact_ms = statistics.median(exact) * 1e3
    mc_s = statistics.median(mc)
    print(f"maps: {len(test)} test maps of the seed-0 split, random Q-tables")
    print(f"model build (once):              {build_s * 1e3:8.1f} ms")
    print(f"exact evaluation, median of 5:   {exact_ms:8.2f} ms   (target <= 20 ms)")
    print(f"Monte Carlo, 100 episodes/map:   {mc_s * 1e3:8.0f} ms   (extrapolated from {n_mc_maps} maps, median of 3)")
    print(f"ratio Monte Carlo / exact:       {mc_s * 1e3 / exact_ms:8.0f}x")


if __name__ == "__main__":
    main()
