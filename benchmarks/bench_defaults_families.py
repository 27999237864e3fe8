"""What a newcomer gets with no arguments beyond the env: ``GANQLearning(env)`` and ``QLearning(env)``, on every
shipped MiniGrid family and on FrozenLake 4x4 and 8x8 maps.

Per env, each agent is made with nothing but the env and a seed (``GANQLearning``'s default prior is
``"conditional"``), on the env a user makes, ``gym.make("gan_transfer/<family>-v0", layout_seed=k)`` for the
family's first ``--layouts`` held-out test layouts, and ``gym.make("RandomisedFrozenLake-v0", desc=rows)`` for
the first ``--layouts`` maps of FrozenLake's held-out test set (``envs.map_sets.map_set(size, "test", n)``, maps no
shipped prior trained on), x ``--seeds`` seeds, and learns ``--timesteps`` steps in one ``learn`` call. On
FrozenLake "success" is :func:`gan_transfer.envs.model.evaluate_greedy` of the table and "optimum"
:func:`gan_transfer.envs.model.optimal_value`; on a MiniGrid family "success" is the exact success
probability of the greedy policy of the agent's table within MiniGrid's step limit
(:func:`gan_transfer.families.exact.evaluate_greedy` on the family's exact model), read by a callback at the
``--points`` timesteps on the way and at the end; "optimum" is the layout's exact best
(:func:`gan_transfer.families.exact.optimal_value`).

Writes into ``--out`` (default ``runs/defaults_families``): ``runs/<family>__<agent>__layout<i>__seed<s>.json``,
one file per run (written atomically; a run whose file exists is not run again, so an interrupted call resumes),
``config.json`` (the arguments) and ``summary.md`` / ``summary.json``: per family and agent, the mean exact
success at each point, the runs at the optimum at the end, and the mean seconds per run. Timings are the machine's
at the time (a loaded machine's: compare only within one call).

    python benchmarks/bench_defaults_families.py --out benchmarks/results/defaults/families_default
    python benchmarks/bench_defaults_families.py --families SimpleCrossingS9N2 --layouts 1 --timesteps 5000
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

FAMILIES = ("LavaCrossingS9N2", "LavaCrossingS9N3", "LavaCrossingS11N5", "SimpleCrossingS9N2", "SimpleCrossingS9N3",
            "SimpleCrossingS11N5")
#: FrozenLake entries: the map side of each
FROZEN_LAKE = {"FrozenLake4x4": 4, "FrozenLake8x8": 8}
ENVS = (*FAMILIES, *FROZEN_LAKE)
AGENTS = ("GANQLearning", "QLearning")
POINTS = (1_000, 5_000, 10_000, 20_000)


def run_path(out: Path, family: str, agent: str, layout: int, seed: int) -> Path:
    """Where one run's record lives."""
    return out / "runs" / f"{family}__{agent}__layout{layout}__seed{seed}.json"


def one_run(job: tuple[str, str, int, int, int, list[int], str]) -> dict[str, Any]:
    """Make one agent with its defaults on one test layout, learn, and read its exact success on the way."""
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    import gymnasium as gym
    import numpy as np
    import torch
    from stable_baselines3.common.callbacks import BaseCallback

    from gan_transfer import GANQLearning, QLearning
    from gan_transfer.families import exact
    from gan_transfer.families.registration import register_envs
    from gan_transfer.families.registry import get_family
    from gan_transfer.outputs import write_text_atomic

    torch.set_num_threads(1)
    name, agent_name, index, seed, timesteps, points, out = job
    if name in FROZEN_LAKE:
        from gan_transfer.envs import model as fl_model
        from gan_transfer.envs.map_sets import map_set

        layout = list(map_set(FROZEN_LAKE[name], "test", index + 1)[index])

        def success(q: np.ndarray) -> float:
            return float(fl_model.evaluate_greedy([layout], np.asarray(q).copy())[0])

        optimum = float(fl_model.optimal_value([layout])[0])
        layout_seed = None
    else:
        family = get_family(name)
        layout = family.layout_set(family.sizes[0], "test", index + 1)[index]
        model = family.exact_model([layout])
        layout_seed = family.seed_of(layout)

        def success(q: np.ndarray) -> float:
            return float(exact.evaluate_greedy(model, np.asarray(q)[None]).success[0])

        optimum = float(exact.optimal_value(model, "success")[0])

    class Points(BaseCallback):
        """The exact success at each point (read between two steps; the agent's table is not touched)."""

        def __init__(self) -> None:
            super().__init__()
            self.values: dict[int, float] = {}

        def _on_step(self) -> bool:
            if self.num_timesteps in wanted:
                self.values[self.num_timesteps] = success(self.model.q_table)
            return True

    wanted = {p for p in points if p < timesteps}
    register_envs()
    env = (gym.make("RandomisedFrozenLake-v0", desc=layout) if name in FROZEN_LAKE
           else gym.make(f"gan_transfer/{name}-v0", layout_seed=layout_seed))
    start = time.perf_counter()
    # nothing but the env and the seed: the defaults are what is measured
    agent: Any = GANQLearning(env, seed=seed) if agent_name == "GANQLearning" else QLearning(env, seed=seed)
    callback = Points()
    agent.learn(timesteps, callback=callback)
    seconds = time.perf_counter() - start
    curve = {**callback.values, timesteps: success(agent.q_table)}
    record = {"family": name, "agent": agent_name, "layout_index": index, "layout_id": "".join(layout),
              "layout_seed": layout_seed, "seed": seed, "timesteps": timesteps,
              "success": {str(k): curve[k] for k in sorted(curve)}, "final_success": curve[timesteps],
              "optimum": optimum, "seconds": round(seconds, 2),
              "hyperparameters": agent.hyperparameters()}
    if agent_name == "GANQLearning" and name not in FROZEN_LAKE:
        record["plans"] = int(agent.family_plans)
    path = run_path(Path(out), name, agent_name, index, seed)
    path.parent.mkdir(parents=True, exist_ok=True)
    write_text_atomic(path, json.dumps(record, indent=1) + "\n")
    return record


def summarise(records: list[dict[str, Any]], families: list[str], grid: list[int]) -> tuple[dict, str]:
    """Per family and agent: mean success per point, runs at the optimum at the end, seconds; as JSON and Markdown."""
    summary: dict[str, Any] = {}
    lines = ["| env | agent | runs | " + " | ".join(f"{p:,}" for p in grid) + " | at optimum | optimum | s/run |",
             "|---" * (len(grid) + 6) + "|"]
    verdicts = []
    for family in families:
        summary[family] = {}
        for agent in AGENTS:
            runs = [r for r in records if r["family"] == family and r["agent"] == agent]
            if not runs:
                continue
            means = {str(p): statistics.fmean(r["success"][str(p)] for r in runs) for p in grid}
            at_optimum = sum(r["final_success"] >= r["optimum"] - 1e-9 for r in runs)
            entry = {"runs": len(runs), "mean_success": means, "at_optimum": at_optimum,
                     "mean_optimum": statistics.fmean(r["optimum"] for r in runs),
                     "mean_seconds": statistics.fmean(r["seconds"] for r in runs)}
            summary[family][agent] = entry
            lines.append(f"| {family} | {agent} | {len(runs)} | " + " | ".join(f"{means[str(p)]:.3f}" for p in grid)
                         + f" | {at_optimum}/{len(runs)} | {entry['mean_optimum']:.3f} | "
                         f"{entry['mean_seconds']:.1f} |")
        if len(summary[family]) == len(AGENTS):
            gan, q = (summary[family][a]["mean_success"][str(grid[-1])] for a in AGENTS)
            summary[family]["target_met"] = bool(gan >= q - 1e-12)
            verdicts.append(f"- {family}: GANQLearning {gan:.3f} vs QLearning {q:.3f} at {grid[-1]:,}: target "
                            f"{'met' if gan >= q - 1e-12 else 'MISSED'}")
    target = ("\nTarget: GANQLearning(env)'s mean final success at least QLearning(env)'s on every env.\n"
              + "\n".join(verdicts) + "\n") if verdicts else ""
    return summary, "\n".join(lines) + "\n" + target


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--families", default=",".join(ENVS),
                        help=f"comma-separated envs among {', '.join(ENVS)} (default all)")
    parser.add_argument("--layouts", type=int, default=5, help="held-out test layouts per family (default 5)")
    parser.add_argument("--seeds", type=int, default=2, help="agent seeds 0..N-1 (default 2)")
    parser.add_argument("--timesteps", type=int, default=50_000, help="one learn call (default 50000)")
    parser.add_argument("--workers", type=int, default=2, help="processes (default 2)")
    parser.add_argument("--out", type=Path, default=Path("runs/defaults_families"), help="output folder")
    args = parser.parse_args(argv)
    families = [f for f in args.families.split(",") if f]
    unknown = [f for f in families if f not in ENVS]
    if unknown:
        parser.error(f"--families: {unknown} are not among {list(ENVS)}")
    if not 1 <= args.layouts <= 100 or not 1 <= args.seeds <= 100 or not 1 <= args.timesteps <= 10_000_000:
        parser.error("--layouts and --seeds must lie in 1..100, --timesteps in 1..10,000,000")
    if not 1 <= args.workers <= 64:
        parser.error("--workers must lie in 1..64")
    from gan_transfer.outputs import write_text_atomic

    grid = [p for p in POINTS if p < args.timesteps] + [args.timesteps]
    args.out.mkdir(parents=True, exist_ok=True)
    config = {"families": families, "layouts": args.layouts, "seeds": args.seeds, "timesteps": args.timesteps,
              "grid": grid, "agents": {"GANQLearning": "GANQLearning(env, seed=s)",
                                       "QLearning": "QLearning(env, seed=s)"},
              "env": {"family": "gym.make('gan_transfer/<family>-v0', layout_seed=<the test layout's seed>)",
                      "FrozenLake": "gym.make('RandomisedFrozenLake-v0', desc=<map_set(size, 'test', n)[i]>)"}}
    write_text_atomic(args.out / "config.json", json.dumps(config, indent=1) + "\n")
    jobs, records = [], []
    for family in families:
        for index in range(args.layouts):
            for seed in range(args.seeds):
                for agent in AGENTS:
                    path = run_path(args.out, family, agent, index, seed)
                    if path.is_file():
                        record = json.loads(path.read_text())
                        if record.get("timesteps") == args.timesteps:
                            records.append(record)
                            continue
                    jobs.append((family, agent, index, seed, args.timesteps, grid, str(args.out)))
    start = time.perf_counter()
    with ProcessPoolExecutor(args.workers) as pool:
        for record in pool.map(one_run, jobs):
            records.append(record)
            print(f"{record['family']} {record['agent']:<12} layout {record['layout_index']} seed {record['seed']}: "
                  f"success {record['final_success']:.3f} (optimum {record['optimum']:.3f}), "
                  f"{record['seconds']:.0f} s", flush=True)
    wall = time.perf_counter() - start
    summary, table = summarise(records, families, grid)
    text = (f"Exact greedy success, mean over runs ({args.layouts} test layouts x {args.seeds} seeds per family), "
            f"at each timestep of one learn({args.timesteps}) call; both agents with their defaults (nothing but the "
            f"env and the seed).\n\n{table}")
    write_text_atomic(args.out / "summary.md", text)
    write_text_atomic(args.out / "summary.json", json.dumps({"config": config, "summary": summary,
                                                             "wall_seconds_this_call": round(wall, 1)},
                                                            indent=1) + "\n")
    print(text)


if __name__ == "__main__":
    main()
