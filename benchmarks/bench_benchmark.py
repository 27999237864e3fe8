"""Speed of the benchmark's lockstep engine with the discriminator gradient, against GANQLearning.

Runs the pair/row/whole discriminator updates (warm-up 0, so the gradient is computed every step)
on M maps x S seeds in one lockstep batch, and the same kind of run stepped one map at a time
through ``GANQLearning`` (SB3 API, one env). Prints medians of several repeats and the ratio.

    python benchmarks/bench_benchmark.py [--maps 40] [--seeds 5] [--steps 1000] [--repeats 3]
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import torch


def _prior():
    from gan_transfer.envs import all_valid_maps, map_id, split_maps
    from gan_transfer.prior import PolicyGAN, load_prior

    try:
        return load_prior("default"), "shipped default"
    except FileNotFoundError:
        train, test = split_maps(all_valid_maps(4), 0.2, 0)
        p = PolicyGAN(size=4, seed=0)  # same architecture, so the same cost per gradient
        p.train_map_ids, p.test_map_ids = [map_id(m) for m in train], [map_id(m) for m in test]
        return p, "untrained stand-in (no shipped prior yet)"


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--maps", type=int, default=40)
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--steps", type=int, default=1000)
    ap.add_argument("--sb3-runs", type=int, default=2)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--torch-threads", type=int, default=1)
    args = ap.parse_args()

    import gymnasium as gym

    import gan_transfer  # noqa: F401
    from gan_transfer.agents import GANQLearning
    from gan_transfer.benchmark.priors import held_out_maps, prior_grad_fn
    from gan_transfer.engine import PriorTerm, run_lockstep

    torch.set_num_threads(args.torch_threads)
    prior, what = _prior()
    maps = held_out_maps(prior, args.maps)
    runs = np.tile(np.arange(len(maps)), args.seeds)
    seeds = np.repeat(np.arange(args.seeds), len(maps))
    n = len(runs)
    print(f"prior: {what}; {len(maps)} maps x {args.seeds} seeds = {n} runs x {args.steps} steps; "
          f"torch threads {torch.get_num_threads()}; medians of {args.repeats}")
    grad = prior_grad_fn(prior)
    kw = dict(learning_rate=0.8, gamma=0.95, epsilon=0.1, failure_penalty=0.01)
    results = {}
    for label, term in (("vanilla", None), ("pair", PriorTerm(grad, "pair", 0.5)), ("row", PriorTerm(grad, "row", 0.5)),
                        ("whole", PriorTerm(grad, "whole", 0.3)), ("pair k=10", PriorTerm(grad, "pair", 0.5,
                                                                                         refresh_every=10))):
        times = []
        for _ in range(args.repeats):
            t0 = time.perf_counter()
            run_lockstep(maps, runs, seeds, args.steps, args.steps, prior=term, **kw)
            times.append(time.perf_counter() - t0)
        results[label] = np.median(times) / (n * args.steps) * 1e6
        print(f"lockstep {label:<10} {results[label]:8.2f} us per map-step")

    times = []
    for _ in range(args.repeats):
        t0 = time.perf_counter()
        for i in range(args.sb3_runs):
            env = gym.make("RandomisedFrozenLake-v0", desc=list(maps[i % len(maps)]), reward="sparse")
            agent = GANQLearning(env, prior=prior, prior_update="pair", prior_warmup_episodes=0, prior_max_step=None,
                                 learning_rate=0.8, gamma=0.95, exploration_initial_eps=0.1,
                                 exploration_final_eps=0.1, failure_penalty=0.01, seed=i)
            agent.learn(args.steps)
        times.append(time.perf_counter() - t0)
    sb3 = np.median(times) / (args.sb3_runs * args.steps) * 1e6
    print(f"GANQLearning pair (one map at a time) {sb3:8.2f} us per map-step")
    print(f"ratio GANQLearning / lockstep (pair): {sb3 / results['pair']:.1f}x")
    print(f"target: discriminator-gradient methods <= 8 us per map-step: pair {results['pair']:.2f}, "
          f"row {results['row']:.2f}, whole {results['whole']:.2f}")


if __name__ == "__main__":
    main()
