"""Speed of the conditional prior's paths: the SB3 agent's step loop and the lockstep rows.

Run: ``python benchmarks/bench_conditional.py``. Prints the median of 3 runs of each case and its
ratio to a baseline measured in the same run (plain ``QLearning`` for the agent, the lockstep
model-based yardstick for the batched rows). Timings on a shared 2-core machine are noisy.
"""

from __future__ import annotations

import statistics
import time

import gymnasium as gym
import torch

import gan_transfer  # noqa: F401
from gan_transfer import GANQLearning, QLearning
from gan_transfer.benchmark.methods import JobConfig, run_method
from gan_transfer.benchmark.specs import METHOD_SPECS
from gan_transfer.envs.maps import as_map
from gan_transfer.prior.conditional_gan import load_conditional_prior

REPEATS = 3
AGENT_STEPS = 5000
LOCKSTEP_STEPS = 2000


def _median(fn) -> float:
    times = []
    for _ in range(REPEATS):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def main() -> None:
    torch.set_num_threads(1)
    prior = load_conditional_prior("conditional")
    rows = as_map(prior.test_map_ids[0])
    env = gym.make("RandomisedFrozenLake-v0", desc=list(rows), reward="sparse")
    base = _median(lambda: QLearning(env, seed=0).learn(AGENT_STEPS))
    print(f"agent, {AGENT_STEPS} steps (median of {REPEATS})")
    print(f"  QLearning                         {base:7.3f} s  1.00x")
    cases = {
        "GANQLearning conditional, pull": dict(prior_update=None),
        "GANQLearning conditional, pull+D": dict(prior_update="pair", prior_warmup_episodes=0),
    }
    for name, kw in cases.items():
        t = _median(lambda kw=kw: GANQLearning(env, prior=prior, seed=0, **kw).learn(AGENT_STEPS))
        print(f"  {name:<33} {t:7.3f} s  {t / base:5.2f}x")
    maps = [as_map(i) for i in prior.test_map_ids[:50]]
    print(f"lockstep, 50 maps x 2 seeds, {LOCKSTEP_STEPS} steps (median of {REPEATS})")
    cfg = JobConfig(LOCKSTEP_STEPS, 1000, (1,), 1, 1, 1, 1)
    base = _median(lambda: run_method(METHOD_SPECS["model_based"], maps, [0, 1], cfg, None))
    print(f"  model_based                       {base:7.3f} s  1.00x")
    for name in ("cond_pull", "cond_grad"):
        t = _median(lambda name=name: run_method(METHOD_SPECS[name], maps, [0, 1], cfg, prior))
        print(f"  {name:<33} {t:7.3f} s  {t / base:5.2f}x")


if __name__ == "__main__":
    main()
