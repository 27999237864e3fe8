"""Speed of the task-family layer on LavaCrossingS9N3: exact evaluation, the optimum, the model, the env.

- exact greedy evaluation (:func:`gan_transfer.families.exact.evaluate_greedy`) of 1,000 tables on 1,000
  distinct layouts of the test set: table i on layout i (each table greedy along a shortest path of its layout,
  so every episode runs to the goal), and every table on every layout (``cross=True``, 1,000,000 pairs: most
  tables meet lava or a wall of a layout not their own);
- the exact optimum of the 1,000 layouts (finite-horizon dynamic programming, 324 steps);
- building and checking their sparse model;
- one wrapped MiniGrid env (``gym.make("gan_transfer/LavaCrossingS9N3-v0")``) stepping random actions, steps/s;
- the lockstep engine on the family (``run_lockstep(..., family=...)``): 100 runs at once (20 training layouts x
  5 seeds), epsilon-greedy Q-learning (epsilon 0.1, learning rate 0.5, gamma 0.99) for ``--engine-steps`` steps
  each, evaluated exactly at 0 and at the end; summed run-steps per second, and its ratio to the env's steps/s
  measured in the same run (target: at least 50x);
- the SB3 agents on the real env: ``GANQLearning(env, prior="conditional")`` (the family's shipped layout prior,
  planned on) against ``QLearning(env)``, both with their defaults, each ``learn(--agent-steps)`` from a fresh agent
  on the same held-out test layout (so the prior's early replans are in the timing; making the agent, its first
  plan included, is not), the two interleaved in each repeat; steps/s of each and their ratio (target: at least
  0.3x).

Each figure is the median of ``--repeats`` timed calls after one untimed call (numba compiles there).

    python benchmarks/bench_families.py [--layouts 1000] [--repeats 5] [--engine-steps 10000] [--agent-steps 5000]
    python benchmarks/bench_families.py --agents-only   # only the agents' comparison
"""

from __future__ import annotations

import argparse
import statistics
import time
from collections.abc import Callable

import gymnasium as gym
import numpy as np

import gan_transfer  # noqa: F401  (registers the ids)
from gan_transfer.engine import run_lockstep
from gan_transfer.families import exact
from gan_transfer.families.crosscheck import steps_to_success
from gan_transfer.families.registry import get_family

FAMILY = "LavaCrossingS9N3"


def timed(call: Callable[[], object], repeats: int) -> float:
    """Median seconds of ``repeats`` calls, after one untimed call."""
    call()
    seconds = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        call()
        seconds.append(time.perf_counter() - t0)
    return statistics.median(seconds)


def env_steps_per_second(seconds: float = 3.0, seed: int = 0) -> float:
    """Random-action steps per second of one wrapped MiniGrid env (resets included)."""
    env = gym.make(f"gan_transfer/{FAMILY}-v0", layout_seed=seed)
    env.reset()
    rng = np.random.default_rng(seed)
    steps, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        for _ in range(1000):
            _, _, terminated, truncated, _ = env.step(int(rng.integers(3)))
            if terminated or truncated:
                env.reset()
        steps += 1000
    rate = steps / (time.perf_counter() - t0)
    env.close()
    return rate


def engine_run(family, layouts: list, seeds: int, steps: int) -> Callable[[], object]:
    """One lockstep batch of every layout x ``seeds`` seeds, ``steps`` steps each (a call)."""
    run_layouts = np.tile(np.arange(len(layouts)), seeds)
    run_seeds = np.repeat(np.arange(seeds), len(layouts))
    return lambda: run_lockstep(layouts, run_layouts, run_seeds, steps, steps, learning_rate=0.5, gamma=0.99,
                                epsilon=0.1, family=family)


def agent_rates(steps: int, repeats: int, layout_seed: int) -> tuple[float, float]:
    """Median steps/s of ``GANQLearning(env, prior="conditional")`` and of ``QLearning(env)``, learning ``steps``
    steps each from a fresh agent, interleaved, after one untimed pair."""
    from gan_transfer import GANQLearning, QLearning

    def rate(make: Callable[[gym.Env], object], seed: int) -> float:
        agent = make(gym.make(f"gan_transfer/{FAMILY}-v0", layout_seed=layout_seed), seed)
        t0 = time.perf_counter()
        agent.learn(steps)
        return steps / (time.perf_counter() - t0)

    makers = {"prior": lambda env, seed: GANQLearning(env, prior="conditional", seed=seed),
              "q": lambda env, seed: QLearning(env, seed=seed)}
    for make in makers.values():
        rate(make, 0)
    rates: dict[str, list[float]] = {name: [] for name in makers}
    for r in range(repeats):
        for name, make in makers.items():
            rates[name].append(rate(make, r + 1))
    return statistics.median(rates["prior"]), statistics.median(rates["q"])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--layouts", type=int, default=1000, help="layouts and tables (default 1000)")
    parser.add_argument("--repeats", type=int, default=5, help="timed calls per figure (default 5)")
    parser.add_argument("--engine-steps", type=int, default=10_000,
                        help="steps of each of the engine's 100 runs (default 10000)")
    parser.add_argument("--agent-steps", type=int, default=5000,
                        help="steps of each agent's learn in the agents' comparison (default 5000)")
    parser.add_argument("--agents-only", action="store_true", help="only the agents' comparison")
    args = parser.parse_args()
    if args.layouts < 1 or args.repeats < 1 or args.engine_steps < 1 or args.agent_steps < 1:
        parser.error("--layouts, --repeats, --engine-steps and --agent-steps must be at least 1")
    family = get_family(FAMILY)
    if args.agents_only:
        compare_agents(family, args)
        return
    layouts = family.layout_set(9, "test", args.layouts)
    model = family.exact_model(layouts)
    q = np.empty((len(layouts), model.n_states, model.n_actions))
    for i in range(len(layouts)):  # greedy along a shortest path to the goal
        q[i] = -steps_to_success(model, i)[model.next_states[i, :, :, 0]]
    values = exact.evaluate_greedy(model, q)
    assert np.all(values.success == 1.0), "the shortest-path tables must reach the goal"
    n = len(layouts)
    rows = [
        (f"exact greedy, {n} tables on their {n} layouts", timed(lambda: exact.evaluate_greedy(model, q),
                                                                 args.repeats)),
        (f"exact greedy, {n} tables x {n} layouts (cross)", timed(lambda: exact.evaluate_greedy(model, q, cross=True),
                                                                  max(1, args.repeats // 2))),
        (f"exact optimum of {n} layouts", timed(lambda: exact.optimal_value(model), max(1, args.repeats // 2))),
        (f"sparse model of {n} layouts, built and checked", timed(lambda: family.exact_model(layouts), args.repeats)),
    ]
    print(f"{FAMILY}: {model.n_states} states, {model.n_actions} actions, {model.max_steps} steps; "
          f"{n} distinct test layouts")
    for label, seconds in rows:
        print(f"  {label:<52} {seconds:8.3f} s")
    env_rate = statistics.median(env_steps_per_second() for _ in range(args.repeats))
    print(f"  {'one wrapped MiniGrid env, random actions':<52} {env_rate:8.0f} steps/s")
    n_layouts, n_seeds = 20, 5
    engine_layouts = family.layout_set(9, "train", n_layouts)
    seconds = timed(engine_run(family, engine_layouts, n_seeds, args.engine_steps), args.repeats)
    engine_rate = n_layouts * n_seeds * args.engine_steps / seconds
    label = f"engine, {n_layouts * n_seeds} runs x {args.engine_steps} steps"
    print(f"  {label:<52} {engine_rate:8.0f} run-steps/s ({seconds:.2f} s)")
    print(f"  {'engine / env':<52} {engine_rate / env_rate:8.1f} x (target >= 50 x)")
    compare_agents(family, args)


def compare_agents(family, args: argparse.Namespace) -> None:
    """The agents' comparison on the family's first test layout (printed)."""
    layout = family.layout_set(9, "test", 1)[0]
    prior_rate, q_rate = agent_rates(args.agent_steps, args.repeats, family.seed_of(layout))
    print(f"  agents on the real env, learn({args.agent_steps}) from a fresh agent, median of {args.repeats}:")
    label = 'GANQLearning(env, prior="conditional")'
    print(f"  {label:<52} {prior_rate:8.0f} steps/s")
    print(f"  {'QLearning(env)':<52} {q_rate:8.0f} steps/s")
    print(f"  {'GANQLearning / QLearning':<52} {prior_rate / q_rate:8.2f} x (target >= 0.3 x)")


if __name__ == "__main__":
    main()
