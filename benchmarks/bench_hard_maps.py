"""How often ``QLearning``'s defaults end below half of the optimum, and whether optimism or UCB avoids it.

Maps are drawn the way a user gets them, ``gym.make("RandomisedFrozenLake-v0", map_seed=k)`` (``--size``
other than 4 adds ``size=``); "success" is the exact greedy success probability of the final table
(:func:`gan_transfer.envs.model.evaluate_greedy`), "optimum" the map's exact best success within its step
limit (:func:`gan_transfer.envs.model.optimal_value`), both for :func:`gan_transfer.envs.task.frozen_lake_task`
of the env. A run *fails* when its success is below ``--threshold`` (0.5) times the optimum.

Four settings, each as ``QLearning`` takes it and as the lockstep engine runs it:

- ``defaults``: ``QLearning(env)``; on the engine, the benchmark's ``vanilla_tuned`` row
  (:func:`gan_transfer.benchmark.methods.engine_settings`: lr 0.1, gamma 0.99, epsilon 1 -> 0.05 over half
  the budget, tables from 0);
- ``optimistic``: ``QLearning(env, q_init=0.5)``; the same row with every entry starting at 0.5;
- ``ucb``: ``QLearning(env, exploration="ucb", ucb_bonus=0.003, q_init=1.0)``; the same row with
  ``exploration="ucb"`` (greedy, count-based steps and bonus, tables from ``v_max`` = 1);
- ``ucb_default_bonus``: ``QLearning(env, exploration="ucb", q_init=1.0)``, UCB with its default bonus 0.01.

The count runs on the lockstep engine (every map x seed of a setting in one batch: seconds). The engine's
random streams are not the agent's, so the same (map, seed) is another random run there; the agent is then
run with every setting on every map where the engine found a failure under any setting (and on the maps of
``--agent-cases``), for each seed of ``--agent-seeds``: these are the confirmation.

Run as ``python benchmarks/bench_hard_maps.py`` (map seeds 1-100 x seeds 0, 1, 2 x 100k timesteps; about
a minute of engine time per setting and 3 to 8 s per agent run on a loaded 2-core machine). It writes under
``--out`` (default ``runs/bench_hard_maps``): ``config.json``, ``engine_<setting>.csv`` (one row per run;
``ends``: the probability that its greedy episode ends, in a hole or at the goal, within the step limit),
``agent_runs.csv`` / ``agent_runs.json`` (the confirmation runs) and ``summary.json`` / ``summary.txt``;
every file is written atomically. Run again with the same ``--out`` and arguments, it
reuses what is there (an engine file per setting, each finished agent run); other arguments are refused.
"""

from __future__ import annotations

import argparse
import csv
import io
import json
import os
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np  # noqa: E402

FIELDS_ENGINE = ("setting", "map_seed", "map_id", "seed", "success", "optimum", "fraction", "failed", "ends")
FIELDS_AGENT = ("setting", "map_seed", "map_id", "seed", "success", "optimum", "fraction", "failed",
                "engine_success", "seconds")


@dataclass(frozen=True)
class Setting:
    """One way of running Q-learning: the agent's keyword arguments and the benchmark row that runs it on the engine.

    :param name: file-safe key.
    :param agent_kwargs: ``QLearning(env, **agent_kwargs)``.
    :param q_overrides: the ``vanilla_tuned`` row's ``q_overrides`` for the engine.
    :param exploration: the row's ``exploration``.
    """

    name: str
    agent_kwargs: dict[str, Any]
    q_overrides: tuple[tuple[str, Any], ...] = ()
    exploration: str = "epsilon"

    def spec(self) -> Any:
        """The benchmark row: ``vanilla_tuned`` (``QLearning``'s defaults) with this setting's changes."""
        from dataclasses import replace

        from gan_transfer.benchmark.specs import METHOD_SPECS

        return replace(METHOD_SPECS["vanilla_tuned"], name=f"hard_{self.name}", q_overrides=self.q_overrides,
                       exploration=self.exploration)


SETTINGS: dict[str, Setting] = {
    "defaults": Setting("defaults", {}),
    "optimistic": Setting("optimistic", {"q_init": 0.5}, (("q_init_value", 0.5),)),
    "ucb": Setting("ucb", {"exploration": "ucb", "ucb_bonus": 0.003, "q_init": 1.0},
                   (("ucb_bonus", 0.003), ("q_init_value", 1.0)), exploration="ucb"),
    # UCB with QLearning's own default bonus (0.01)
    "ucb_default_bonus": Setting("ucb_default_bonus", {"exploration": "ucb", "q_init": 1.0}, (("q_init_value", 1.0),),
                                 exploration="ucb"),
}
DEFAULT_SETTINGS = tuple(SETTINGS)


def parse_range(text: str, what: str) -> list[int]:
    """``"1-20"`` or ``"0,1,5"`` as a sorted list of distinct ints (``""``: none).

    :param text: the ranges.
    :param what: the option, for messages.
    :return: the ints.
    :raises ValueError: a part that is not an int or ``lo-hi`` with ``lo <= hi``, or a negative value.
    """
    out: set[int] = set()
    for part in filter(None, (p.strip() for p in text.split(","))):
        lo, _, hi = part.partition("-")
        try:
            low, high = int(lo), int(hi) if hi else int(lo)
        except ValueError:
            raise ValueError(f"{what}: {part!r} is not an integer or a range lo-hi") from None
        if low < 0 or high < low:
            raise ValueError(f"{what}: {part!r} must be non-negative, lo <= hi")
        out.update(range(low, high + 1))
    return sorted(out)


def make_env(map_seed: int, size: int) -> Any:
    """The env a user gets: no size argument at all for 4x4."""
    import gymnasium as gym

    import gan_transfer  # noqa: F401  (registers the env)

    return gym.make("RandomisedFrozenLake-v0", map_seed=map_seed, **({} if size == 4 else {"size": size}))


def load_tasks(map_seeds: Sequence[int], size: int) -> dict[int, Any]:
    """Each map seed's :class:`~gan_transfer.envs.task.FrozenLakeTask`."""
    from gan_transfer.envs.task import frozen_lake_task

    tasks = {}
    for k in map_seeds:
        env = make_env(k, size)
        tasks[k] = frozen_lake_task(env)
        env.close()
    return tasks


def to_csv(rows: Sequence[dict[str, Any]], fields: Sequence[str]) -> str:
    """Rows as CSV text (floats as ``repr``, so they read back exactly)."""
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=list(fields), lineterminator="\n")
    writer.writeheader()
    for row in rows:
        writer.writerow({k: repr(v) if isinstance(v, float) else v for k, v in row.items()})
    return buf.getvalue()


def read_engine_csv(path: Path, expected: set[tuple[int, int]]) -> list[dict[str, Any]] | None:
    """An engine file written by this script for exactly the runs ``expected``; ``None`` if it is not one."""
    try:
        with path.open(newline="") as fh:
            raw = list(csv.DictReader(fh))
        rows = [{"setting": r["setting"], "map_seed": int(r["map_seed"]), "map_id": r["map_id"], "seed": int(r["seed"]),
                 "success": float(r["success"]), "optimum": float(r["optimum"]), "fraction": float(r["fraction"]),
                 "failed": r["failed"] == "True", "ends": float(r["ends"])} for r in raw]
    except (OSError, KeyError, ValueError, TypeError):
        return None
    if {(r["map_seed"], r["seed"]) for r in rows} != expected or len(rows) != len(expected):
        return None
    return rows


def check_agent_defaults() -> None:
    """``QLearning``'s signature defaults are the ``vanilla_tuned`` row's settings (else the count is not theirs)."""
    import inspect

    from gan_transfer import QLearning
    from gan_transfer.benchmark.specs import METHOD_SPECS, q_settings

    row = q_settings(METHOD_SPECS["vanilla_tuned"])
    params = inspect.signature(QLearning.__init__).parameters
    differ = {k: (params[k].default, v) for k, v in row.items() if params[k].default != v}
    if differ or params["q_init"].default is not None or params["exploration"].default != "epsilon":
        raise SystemExit(f"QLearning's defaults are not the vanilla_tuned row's (agent, row): {differ}")


def episode_end_probability(maps: Sequence[Sequence[str]], run_maps: np.ndarray, q_tables: np.ndarray,
                            max_steps: int) -> np.ndarray:
    """The probability that the greedy policy's episode ends (in a hole or at the goal) within ``max_steps``.

    A success of 0 with an end probability of 0 is a policy that never leaves the frozen tiles: it walks a
    safe loop until the step limit. Exact, from the known model (greedy by ``np.argmax``, as everywhere).

    :param maps: the maps.
    :param run_maps: ``[R]`` each run's map index.
    :param q_tables: ``[R, n_states, 4]`` the final tables.
    :param max_steps: the step limit.
    :return: ``[R]``.
    """
    from gan_transfer.envs.model import build_model

    model = build_model(maps)
    policy = np.argmax(q_tables, axis=2)
    runs, states = np.meshgrid(np.arange(len(run_maps)), np.arange(model.n_states), indexing="ij")
    move = model.transitions[run_maps[runs], states, policy]  # [R, S, S] under the greedy policy
    terminal = model.terminal[run_maps]
    alive = np.zeros(terminal.shape)
    alive[np.arange(len(run_maps)), model.start[run_maps]] = 1.0
    ended = np.zeros(len(run_maps))
    for _ in range(max_steps):
        alive = np.einsum("rs,rst->rt", alive, move)
        ended += np.where(terminal, alive, 0.0).sum(axis=1)
        alive = np.where(terminal, 0.0, alive)
    return ended


def run_engine(setting: Setting, tasks: dict[int, Any], seeds: Sequence[int], timesteps: int,
               threshold: float) -> list[dict[str, Any]]:
    """Every map x seed of one setting in one lockstep batch; one record per run."""
    from gan_transfer.benchmark.methods import engine_settings
    from gan_transfer.engine import run_lockstep
    from gan_transfer.envs.model import optimal_value

    map_seeds = sorted(tasks)
    maps = [tasks[k].map for k in map_seeds]
    max_steps = {tasks[k].max_steps for k in map_seeds}
    if len(max_steps) != 1:
        raise SystemExit(f"the maps have different step limits {sorted(max_steps)}")
    steps = max_steps.pop()
    size = len(maps[0])
    settings = engine_settings(setting.spec(), size, timesteps)
    optimum = optimal_value(maps, "sparse", steps)
    n = len(maps)
    run_maps = np.tile(np.arange(n), len(seeds))
    res = run_lockstep(maps, run_maps, np.repeat(np.asarray(seeds), n), timesteps, timesteps, max_steps=steps,
                       reward="sparse", **settings)
    ends = episode_end_probability(maps, run_maps, res.q_tables, steps)
    records = []
    for i, seed in enumerate(seeds):
        for j, k in enumerate(map_seeds):
            success, best = float(res.success[i * n + j, -1]), float(optimum[j])
            records.append({"setting": setting.name, "map_seed": k, "map_id": "".join(maps[j]), "seed": int(seed),
                            "success": success, "optimum": best, "fraction": success / best if best > 0 else 1.0,
                            "failed": bool(success < threshold * best), "ends": float(ends[i * n + j])})
    return records


def run_agent(setting: Setting, map_seed: int, seed: int, timesteps: int, size: int) -> dict[str, Any]:
    """``QLearning(env, seed=seed, **setting.agent_kwargs).learn(timesteps)``; its exact final success."""
    import torch

    from gan_transfer import QLearning
    from gan_transfer.envs.model import evaluate_greedy, optimal_value
    from gan_transfer.envs.task import frozen_lake_task

    torch.set_num_threads(1)
    env = make_env(map_seed, size)
    task = frozen_lake_task(env)
    start = time.perf_counter()
    agent = QLearning(env, seed=seed, **setting.agent_kwargs).learn(timesteps)
    seconds = time.perf_counter() - start
    success = float(evaluate_greedy([task.map], agent.q_table[None], "sparse", task.max_steps)[0])
    best = float(optimal_value([task.map], "sparse", task.max_steps)[0])
    env.close()
    return {"setting": setting.name, "map_seed": map_seed, "map_id": "".join(task.map), "seed": seed,
            "success": success, "optimum": best, "fraction": success / best if best > 0 else 1.0,
            "seconds": seconds}


def summarise(engine: dict[str, list[dict[str, Any]]], agent: list[dict[str, Any]],
              config: dict[str, Any]) -> tuple[dict[str, Any], str]:
    """The figures: per setting, the failing runs and maps on the engine and for the agent."""
    lines = [f"{config['runs_per_setting']} runs per setting (map seeds {config['map_seeds']} x seeds "
             f"{config['seeds']}, {config['distinct_maps']} distinct maps), {config['timesteps']} timesteps; a run "
             f"fails below {config['threshold']} x the map's optimum"]
    summary: dict[str, Any] = {"engine": {}, "agent": {}}
    for name, records in engine.items():
        failed = [r for r in records if r["failed"]]
        maps = sorted({r["map_seed"] for r in failed})
        mean = float(np.mean([r["success"] for r in records]))
        frac = float(np.mean([r["fraction"] for r in records]))
        looping = sum(r["ends"] < 1e-9 for r in failed)
        summary["engine"][name] = {"failed": len(failed), "runs": len(records), "failed_maps": maps,
                                   "failed_never_ending": looping,
                                   "failed_runs": [[r["map_seed"], r["seed"], round(r["success"], 4),
                                                    round(r["optimum"], 4), round(r["ends"], 4)] for r in failed],
                                   "mean_success": mean, "mean_fraction": frac}
        lines.append(f"engine {name:>10}: {len(failed)}/{len(records)} runs fail, on map seeds {maps} ({looping} of "
                     f"them with a greedy policy that never ends an episode); mean success {mean:.3f}, mean fraction "
                     f"of the optimum {frac:.3f}")
        for r in failed:
            lines.append(f"    map seed {r['map_seed']:>3} seed {r['seed']}: {r['success']:.3f} of {r['optimum']:.3f}, "
                         f"episode ends with probability {r['ends']:.3f}")
    for name in engine:
        runs = [r for r in agent if r["setting"] == name]
        if not runs:
            continue
        failed = [r for r in runs if r["failed"]]
        summary["agent"][name] = {"failed": len(failed), "runs": len(runs),
                                  "failed_runs": [[r["map_seed"], r["seed"], round(r["success"], 4),
                                                   round(r["optimum"], 4)] for r in failed]}
        lines.append(f"agent  {name:>10}: {len(failed)}/{len(runs)} confirmation runs fail"
                     + (": " + ", ".join(f"map seed {r['map_seed']} seed {r['seed']} ({r['success']:.3f} of "
                                         f"{r['optimum']:.3f})" for r in failed) if failed else ""))
    if agent:
        lines.append("agent runs (success / optimum; engine's success on the same map and seed in brackets):")
        for k in sorted({r["map_seed"] for r in agent}):
            cells = []
            for name in engine:
                for r in sorted((r for r in agent if r["map_seed"] == k and r["setting"] == name),
                                key=lambda r: r["seed"]):
                    eng = "" if r["engine_success"] is None else f" [{r['engine_success']:.3f}]"
                    cells.append(f"{name} s{r['seed']} {r['success']:.3f}{eng}")
            opt = next(r["optimum"] for r in agent if r["map_seed"] == k)
            lines.append(f"    map seed {k:>3} (optimum {opt:.3f}): " + "; ".join(cells))
    return summary, "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> None:
    """Parse the arguments, run the engine and the agent's confirmation, write the files."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0],
                                     formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    parser.add_argument("--map-seeds", default="1-100", help="map seeds, e.g. 1-100 or 1,2,5")
    parser.add_argument("--seeds", default="0,1,2", help="agent seeds of the engine's count")
    parser.add_argument("--timesteps", type=int, default=100_000, help="environment steps per run")
    parser.add_argument("--size", type=int, default=4, help="map side (gym.make's size=; 4: no size argument)")
    parser.add_argument("--settings", default=",".join(DEFAULT_SETTINGS), help=f"comma-separated, of {list(SETTINGS)}")
    parser.add_argument("--threshold", type=float, default=0.5, help="a run fails below this fraction of the optimum")
    parser.add_argument("--agent-seeds", default="0,1,2",
                        help="seeds of the agent's confirmation runs on each failing map ('' : no agent runs)")
    parser.add_argument("--agent-cases", default="5",
                        help="map seeds the agent also runs on, failing on the engine or not (the known case)")
    parser.add_argument("--out", type=Path, default=Path("runs/bench_hard_maps"), help="output folder")
    args = parser.parse_args(argv)

    from gan_transfer.outputs import check_output_dir, write_text_atomic

    try:
        map_seeds = parse_range(args.map_seeds, "--map-seeds")
        seeds = parse_range(args.seeds, "--seeds")
        agent_seeds = parse_range(args.agent_seeds, "--agent-seeds")
        agent_cases = parse_range(args.agent_cases, "--agent-cases")
        names = [s.strip() for s in args.settings.split(",") if s.strip()]
        unknown = sorted(set(names) - set(SETTINGS))
        if unknown or not names:
            raise ValueError(f"--settings: unknown {unknown}; expected among {list(SETTINGS)}")
        if not map_seeds or not seeds:
            raise ValueError("--map-seeds and --seeds must name at least one seed each")
        if args.timesteps < 1 or not 0 < args.threshold <= 1 or args.size < 2:
            raise ValueError("--timesteps must be >= 1, --threshold in (0, 1], --size >= 2")
        out = check_output_dir(args.out, "--out")
    except ValueError as err:
        raise SystemExit(f"bench_hard_maps: {err}") from None
    check_agent_defaults()
    from gan_transfer.version import __version__

    tasks = load_tasks(sorted(set(map_seeds) | set(agent_cases)), args.size)
    count_tasks = {k: tasks[k] for k in map_seeds}
    config = {"map_seeds": args.map_seeds, "seeds": seeds, "timesteps": args.timesteps, "size": args.size,
              "threshold": args.threshold, "settings": {n: SETTINGS[n].agent_kwargs for n in names},
              "agent_seeds": agent_seeds, "agent_cases": agent_cases, "runs_per_setting": len(map_seeds) * len(seeds),
              "distinct_maps": len({t.map for t in count_tasks.values()}), "package_version": __version__}
    out.mkdir(parents=True, exist_ok=True)
    config_path = out / "config.json"
    if config_path.exists():
        try:
            previous = json.loads(config_path.read_text())
        except (OSError, ValueError):
            previous = None
        # the agent's seeds and cases may change between runs (its runs are keyed by setting, map and seed)
        core = [k for k in config if k not in ("agent_seeds", "agent_cases", "settings")]
        same = isinstance(previous, dict) and all(previous.get(k) == json.loads(json.dumps(config[k])) for k in core)
        if not same or any(previous["settings"].get(n, v) != v for n, v in config["settings"].items()):
            raise SystemExit(f"bench_hard_maps: {config_path} holds another configuration; use another --out")
        config["settings"] = {**previous["settings"], **config["settings"]}
    write_text_atomic(config_path, json.dumps(config, indent=1) + "\n")

    engine: dict[str, list[dict[str, Any]]] = {}
    expected = {(k, s) for k in map_seeds for s in seeds}
    for name in names:
        path = out / f"engine_{name}.csv"
        rows = read_engine_csv(path, expected) if path.exists() else None
        if rows is None:
            start = time.perf_counter()
            rows = run_engine(SETTINGS[name], count_tasks, seeds, args.timesteps, args.threshold)
            write_text_atomic(path, to_csv(rows, FIELDS_ENGINE))
            print(f"engine {name}: {len(rows)} runs in {time.perf_counter() - start:.0f} s", flush=True)
        else:
            print(f"engine {name}: reused {path}", flush=True)
        engine[name] = rows

    failing_maps = sorted({r["map_seed"] for rows in engine.values() for r in rows if r["failed"]})
    agent_maps = sorted(set(failing_maps) | set(agent_cases)) if agent_seeds else []
    engine_success = {(r["setting"], r["map_seed"], r["seed"]): r["success"] for rows in engine.values() for r in rows}
    json_path = out / "agent_runs.json"
    done: dict[tuple[str, int, int], dict[str, Any]] = {}
    if json_path.exists():
        try:
            for r in json.loads(json_path.read_text())["runs"]:
                done[(str(r["setting"]), int(r["map_seed"]), int(r["seed"]))] = r
        except (OSError, ValueError, KeyError, TypeError):
            raise SystemExit(f"bench_hard_maps: {json_path} is not this script's agent file; use another --out"
                             ) from None
    todo = [(n, k, s) for k in agent_maps for n in names for s in agent_seeds]
    for i, key in enumerate(todo):
        if key not in done:
            name, k, s = key
            record = run_agent(SETTINGS[name], k, s, args.timesteps, args.size)
            record["failed"] = bool(record["success"] < args.threshold * record["optimum"])
            done[key] = record
            print(f"agent {i + 1}/{len(todo)} {name} map seed {k} seed {s}: {record['success']:.3f} of "
                  f"{record['optimum']:.3f} ({record['seconds']:.1f} s)", flush=True)
            write_text_atomic(json_path, json.dumps({"runs": list(done.values())}, indent=1) + "\n")
    agent = []
    for key in todo:
        r = dict(done[key])
        r["engine_success"] = engine_success.get(key)
        agent.append(r)
    if agent:
        rows = [{k: r[k] for k in FIELDS_AGENT} for r in agent]
        write_text_atomic(out / "agent_runs.csv", to_csv(rows, FIELDS_AGENT))
    summary, text = summarise(engine, agent, config)
    write_text_atomic(out / "summary.json", json.dumps({"config": config, **summary}, indent=1) + "\n")
    write_text_atomic(out / "summary.txt", text)
    print(text, end="")


if __name__ == "__main__":
    main()
