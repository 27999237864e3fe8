"""What a newcomer gets with no arguments: ``QLearning(env)`` and ``GANQLearning(env, prior=...)``.

Maps are drawn the way a user gets them, ``gym.make("RandomisedFrozenLake-v0", map_seed=k)`` with no
other env argument; each agent runs with its defaults (plus ``--gan-kwargs`` when given) for
``--timesteps``; "success" is the exact greedy success probability of the learnt table and
"optimum" the map's exact best success within its step limit. Printed figures:

- ``QLearning``: the share of runs reaching >= 0.9 of the optimum (target >= 95 %);
- ``GANQLearning``: its mean final success over ``QLearning``'s (a ratio of means; target >= 0.95),
  the number of runs below half of ``QLearning``'s on the same map and seed (target 0), and the
  mean absolute change its prior term made to the table per step (> 0: the term acts).

Run as ``python benchmarks/bench_defaults.py`` (map seeds 1-20 x seeds 0, 1 x 100k timesteps; a few
minutes on 2 cores). ``--out FILE`` keeps every run's figures as JSON.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any


def parse_range(text: str) -> list[int]:
    """``"1-20"`` or ``"0,1,5"`` as a list of ints."""
    out: list[int] = []
    for part in text.split(","):
        lo, _, hi = part.partition("-")
        out.extend(range(int(lo), int(hi) + 1) if hi else [int(lo)])
    return out


def one_run(job: tuple[str, int, int, int, dict[str, Any], int]) -> dict[str, Any]:
    """Train one agent on one map with one seed; its exact final success and prior-term activity."""
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    import gymnasium as gym
    import torch

    from gan_transfer import GANQLearning, QLearning
    from gan_transfer.envs.model import evaluate_greedy, optimal_value

    torch.set_num_threads(1)
    algo, map_seed, seed, timesteps, kwargs, size = job
    # the 4x4 default stays exactly what a newcomer types: no size argument at all
    env = gym.make("RandomisedFrozenLake-v0", map_seed=map_seed, **({} if size == 4 else {"size": size}))
    rows = env.unwrapped.map
    start = time.perf_counter()
    if algo == "QLearning":
        agent: Any = QLearning(env, seed=seed, **kwargs)
    else:
        agent = GANQLearning(env, seed=seed, **kwargs)
    agent.learn(timesteps)
    seconds = time.perf_counter() - start
    record = {
        "algo": algo,
        "map_seed": map_seed,
        "map_id": "".join(rows),
        "seed": seed,
        "size": size,
        "success": float(evaluate_greedy([rows], agent.q_table.copy())[0]),
        "optimum": float(optimal_value([rows])[0]),
        "max_q": float(agent.q_table.max()),
        "seconds": seconds,
    }
    if algo != "QLearning":
        record["prior_mean_abs_change"] = float(agent.prior_term_mean_abs_change)
    return record


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--map-seeds", default="1-20", help="map seeds, e.g. 1-20 or 1,2,5")
    parser.add_argument("--seeds", default="0,1", help="agent seeds")
    parser.add_argument("--timesteps", type=int, default=100_000)
    parser.add_argument("--size", type=int, default=4, help="map side (gym.make's size=; 4: no size argument)")
    parser.add_argument("--prior", default="default", help="GANQLearning's prior argument")
    parser.add_argument("--gan-kwargs", default="{}", help="extra GANQLearning keyword arguments, as JSON")
    parser.add_argument("--skip-gan", action="store_true", help="only QLearning's defaults")
    parser.add_argument("--baseline", type=Path, default=None,
                        help="reuse the QLearning runs of an earlier --out file (same maps, seeds and budget)")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--out", type=Path, default=None, help="write every run's figures here (JSON)")
    args = parser.parse_args(argv)
    gan_kwargs = {"prior": args.prior, **json.loads(args.gan_kwargs)}
    pairs = [(m, s) for m in parse_range(args.map_seeds) for s in parse_range(args.seeds)]
    reused: list[dict[str, Any]] = []
    if args.baseline is not None:
        baseline = json.loads(args.baseline.read_text())
        reused = [r for r in baseline["runs"] if r["algo"] == "QLearning"]
        if sorted((r["map_seed"], r["seed"]) for r in reused) != sorted(pairs):
            raise SystemExit(f"{args.baseline} holds QLearning runs of other maps or seeds")
        if baseline["args"]["timesteps"] != str(args.timesteps):
            raise SystemExit(f"{args.baseline} was run with another --timesteps")
        if int(baseline["args"].get("size", 4)) != args.size:
            raise SystemExit(f"{args.baseline} was run on another map size")
    jobs = [] if reused else [("QLearning", m, s, args.timesteps, {}, args.size) for m, s in pairs]
    if not args.skip_gan:
        jobs += [("GANQLearning", m, s, args.timesteps, gan_kwargs, args.size) for m, s in pairs]
    start = time.perf_counter()
    with ProcessPoolExecutor(args.workers) as pool:
        records = reused + list(pool.map(one_run, jobs))
    wall = time.perf_counter() - start
    ql = {(r["map_seed"], r["seed"]): r for r in records if r["algo"] == "QLearning"}
    n = len(ql)
    reached = sum(r["success"] >= 0.9 * r["optimum"] for r in ql.values())
    ql_mean = sum(r["success"] for r in ql.values()) / n
    print(f"{n} runs (map seeds {args.map_seeds} x seeds {args.seeds}), {args.timesteps} timesteps, {wall:.0f} s")
    print(f"QLearning defaults: >= 0.9 of the optimum on {reached}/{n} runs ({100 * reached / n:.1f} %; "
          f"target >= 95 %); mean success {ql_mean:.3f}; mean optimum "
          f"{sum(r['optimum'] for r in ql.values()) / n:.3f}")
    summary: dict[str, Any] = {"runs": n, "qlearning_reach_fraction": reached / n, "qlearning_mean": ql_mean}
    if not args.skip_gan:
        gan = {(r["map_seed"], r["seed"]): r for r in records if r["algo"] == "GANQLearning"}
        gan_mean = sum(r["success"] for r in gan.values()) / n
        below = [k for k in gan if gan[k]["success"] < 0.5 * ql[k]["success"]]
        change = sum(r["prior_mean_abs_change"] for r in gan.values()) / n
        print(f"GANQLearning({', '.join(f'{k}={v!r}' for k, v in gan_kwargs.items())}): mean success "
              f"{gan_mean:.3f} = {gan_mean / ql_mean:.3f}x QLearning's (target >= 0.95); runs below half of "
              f"QLearning's: {len(below)} {sorted(below)} (target 0); prior term's mean |change| per step "
              f"{change:.2e}; max Q {max(r['max_q'] for r in gan.values()):.2f}")
        summary.update(gan_kwargs=gan_kwargs, gan_mean=gan_mean, ratio=gan_mean / ql_mean, below_half=below,
                       prior_mean_abs_change=change)
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        text = json.dumps({"args": {k: str(v) for k, v in vars(args).items()}, "summary": summary,
                           "runs": records, "wall_seconds": wall}, indent=1, default=str)
        from gan_transfer.outputs import write_text_atomic

        write_text_atomic(args.out, text + "\n")


if __name__ == "__main__":
    main()
