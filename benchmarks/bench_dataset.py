"""Speed of the policy dataset engine: all 3,828 4x4 maps x 10,000 episodes x 1 restart.

Three measurements, each ``--repeats`` times, medians printed:

1. cold engine: a fresh Python process imports the package and runs ``train_q_learning`` on every
   valid 4x4 map with the thesis author's settings, one restart, on ``--threads`` numba threads;
   wall time from process start, compilation included (numba's on-disk cache allowed; one extra
   run with an empty cache shows the price of compiling from scratch). Target: <= 15 s on 2 cores.
2. cold build: the same through ``gan-transfer dataset`` (process pool of ``--threads`` workers,
   exact greedy values and optimum included, files written).
3. per map: a plain Python Q-learning loop over ``gym.make("RandomisedFrozenLake-v0", desc=...)``
   (the same settings, one transition at a time) on ``--python-maps`` maps, against the engine on
   one thread on the same maps, and against the parallel engine's wall time per map. Target >= 300x.
   (The thesis: ~15 s per map.)

    python benchmarks/bench_dataset.py [--repeats 3] [--threads 2] [--python-maps 3]
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time

import gymnasium as gym
import numpy as np

import gan_transfer  # noqa: F401  (registers the env)
from gan_transfer.dataset.engine import train_q_learning
from gan_transfer.envs.maps import all_valid_maps
from gan_transfer.updates import THESIS_FAILURE_PENALTY, td_target, td_update

COLD_ENGINE = """
import time, sys
t0 = float(sys.argv[1])
from gan_transfer.dataset.engine import train_q_learning
from gan_transfer.envs.maps import all_valid_maps
res = train_q_learning(all_valid_maps(4), episodes=10_000, restarts=1, seed=0, n_threads=int(sys.argv[2]))
print(time.time() - t0, int(res.timesteps.sum()))
"""


def cold_engine(threads: int, env: dict | None = None) -> tuple[float, int]:
    """Wall seconds from launching a fresh interpreter to the trained tables, and the steps taken."""
    start = time.time()
    out = subprocess.run(
        [sys.executable, "-c", COLD_ENGINE, repr(start), str(threads)],
        check=True, capture_output=True, text=True, env=env,
    ).stdout.split()  # fmt: skip
    return float(out[0]), int(out[1])


def cold_build(threads: int) -> float:
    with tempfile.TemporaryDirectory() as tmp:
        start = time.time()
        subprocess.run(
            [sys.executable, "-m", "gan_transfer.cli", "dataset", "--size", "4", "--episodes", "10000",
             "--restarts", "1", "--workers", str(threads), "--quiet", "--out", tmp],
            check=True, capture_output=True,
        )  # fmt: skip
        return time.time() - start


def python_loop(desc: tuple[str, ...], episodes: int, seed: int) -> int:
    """The baseline: Q-learning on the gymnasium env, one transition at a time; returns steps taken."""
    env = gym.make("RandomisedFrozenLake-v0", desc=list(desc), reward="sparse")
    rng = np.random.default_rng(seed)
    q = np.zeros((env.observation_space.n, 4))
    env.reset(seed=seed)
    steps = 0
    for _ in range(episodes):
        s, _ = env.reset()
        while True:
            a = int(rng.integers(4)) if rng.random() < 0.1 else int(np.argmax(q[s]))
            s_next, r, terminated, truncated, _ = env.step(a)
            q[s, a] = td_update(q[s, a], td_target(r, q[s_next].max(), 0.95, 0.0 if terminated else 1.0), 0.8)
            if (terminated or truncated) and r <= 0:
                q[s, a] -= THESIS_FAILURE_PENALTY
            steps += 1
            s = s_next
            if terminated or truncated:
                break
    return steps


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--python-maps", type=int, default=3)
    args = parser.parse_args()
    maps = all_valid_maps(4)
    print(f"cpus: {os.cpu_count()}, threads/workers: {args.threads}, maps: {len(maps)}, load: {os.getloadavg()}")

    cold_engine(args.threads)  # make sure numba's cache is filled
    with tempfile.TemporaryDirectory() as cache:
        compile_s, _ = cold_engine(args.threads, env={**os.environ, "NUMBA_CACHE_DIR": cache})
    engine_runs = [cold_engine(args.threads) for _ in range(args.repeats)]
    engine_s = statistics.median(t for t, _ in engine_runs)
    total_steps = engine_runs[0][1]
    print(f"cold engine, all maps x 10,000 episodes x 1 restart: runs {[round(t, 2) for t, _ in engine_runs]} s, "
          f"median {engine_s:.2f} s (target <= 15 s); {total_steps / 1e6:.0f} M steps, "
          f"{engine_s / total_steps * 1e9:.1f} ns/step wall")  # fmt: skip
    print(f"cold engine with an empty numba cache (compiling from scratch): {compile_s:.2f} s")
    build_runs = [cold_build(args.threads) for _ in range(args.repeats)]
    print(f"cold build (gan-transfer dataset --restarts 1 --workers {args.threads}, exact values, files): "
          f"runs {[round(t, 2) for t in build_runs]} s, median {statistics.median(build_runs):.2f} s")  # fmt: skip

    few = maps[:: len(maps) // args.python_maps][: args.python_maps]
    py_times, py_steps = [], []
    for i, desc in enumerate(few):
        start = time.perf_counter()
        py_steps.append(python_loop(desc, 10_000, i))
        py_times.append(time.perf_counter() - start)
    train_q_learning(few, episodes=10, restarts=1, n_threads=1)  # compiled or loaded already
    one_thread = []
    for _ in range(args.repeats):
        start = time.perf_counter()
        res = train_q_learning(few, episodes=10_000, restarts=1, n_threads=1)
        one_thread.append(time.perf_counter() - start)
    py_per_map = float(np.mean(py_times))
    eng_per_map_1t = statistics.median(one_thread) / len(few)
    eng_per_map_wall = engine_s / len(maps)
    py_ns = sum(py_times) / sum(py_steps) * 1e9
    eng_ns = statistics.median(one_thread) / int(res.timesteps.sum()) * 1e9
    print(f"plain Python loop over gym.make envs, {len(few)} maps x 10,000 episodes: {py_per_map:.2f} s per map "
          f"({py_ns:.0f} ns/step)")  # fmt: skip
    print(f"engine, one thread, same maps: {eng_per_map_1t * 1e3:.1f} ms per map ({eng_ns:.1f} ns/step); "
          f"ratio {py_per_map / eng_per_map_1t:.0f}x per map, {py_ns / eng_ns:.0f}x per step")  # fmt: skip
    print(f"engine, all maps on {args.threads} threads, cold: {eng_per_map_wall * 1e3:.2f} ms wall per map; "
          f"ratio {py_per_map / eng_per_map_wall:.0f}x per map (target >= 300x)")  # fmt: skip


if __name__ == "__main__":
    main()
