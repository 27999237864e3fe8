"""The ``gan-transfer`` console script: one command with subcommands."""

from __future__ import annotations

import argparse
import platform
import sys
from collections.abc import Callable, Sequence

SubcommandSetup = Callable[[argparse._SubParsersAction], None]


def _cmd_info(args: argparse.Namespace) -> int:
    import gymnasium as gym

    import gan_transfer

    print(f"gan_transfer {gan_transfer.__version__}")
    print(f"python       {platform.python_version()}")
    for name in ("gymnasium", "stable_baselines3", "torch", "numpy", "numba", "ray"):
        try:
            module = __import__(name)
            print(f"{name:<12} {module.__version__}")
        except ImportError:
            print(f"{name:<12} not installed")
    spec = gym.spec(gan_transfer.ENV_ID)
    print(f"env          {spec.id} -> {spec.entry_point} (max_episode_steps={spec.max_episode_steps})")
    env = gym.make(gan_transfer.ENV_ID, size=args.size, map_seed=args.map_seed, render_mode="ansi")
    env.reset(seed=0)
    print(f"map          {env.unwrapped.map_id} (size {args.size}, map_seed {args.map_seed})")
    print(env.render())
    return 0


def _setup_info(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("info", help="print versions and the registered environment")
    p.add_argument("--size", type=int, default=4, help="size of the example map shown")
    p.add_argument("--map-seed", type=int, default=0, help="seed of the example map shown")
    p.set_defaults(func=_cmd_info)


def _cmd_dataset(args: argparse.Namespace) -> int:
    from gan_transfer.dataset import build_dataset

    ds = build_dataset(
        args.out,
        size=args.size,
        episodes=args.episodes,
        timesteps=args.timesteps,
        restarts=args.restarts,
        reward=args.reward,
        solver=args.solver,
        learning_rate=args.learning_rate,
        gamma=args.gamma,
        epsilon=args.epsilon,
        max_steps=args.max_steps,
        failure_penalty=not args.no_failure_penalty,
        seed=args.seed,
        split_seed=args.split_seed,
        test_fraction=args.test_fraction,
        n_maps=args.n_maps,
        p=args.p,
        schedule=args.schedule,
        map_seed=args.map_seed,
        workers=args.workers,
        executor=args.executor,
        address=args.address,
        chunk_size=args.chunk_size,
        progress=not args.quiet,
        overwrite=args.overwrite,
    )
    timings = ds.meta.get("timings", {})
    print(
        f"dataset {ds.path}: {ds.n_maps} maps ({len(ds.train_idx)} train, {len(ds.test_idx)} test), "
        f"solver {ds.config['solver']}, {timings.get('total_s', '?')} s"
    )
    print(
        f"  mean greedy success {ds.greedy_value['sparse'].mean():.4f} "
        f"(optimum {ds.optimal_value['sparse'].mean():.4f}); sha256 {ds.meta.get('data_sha256', '?')}"
    )
    return 0


def _setup_dataset(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("dataset", help="solve every map (Q-learning or value iteration) and save the policy dataset")
    p.add_argument("--out", required=True, help="output folder (dataset.npz + dataset.json)")
    p.add_argument("--size", type=int, default=4, help="map side")
    p.add_argument("--solver", choices=("q-learning", "value-iteration"), default="q-learning")
    p.add_argument("--episodes", type=int, default=10_000, help="training episodes per run")
    p.add_argument("--timesteps", type=int, default=None, help="a budget of steps per run instead of episodes")
    p.add_argument("--restarts", type=int, default=6, help="runs per map; the best by training score is kept")
    p.add_argument("--reward", choices=("sparse", "inverse_steps"), default="sparse")
    p.add_argument("--learning-rate", type=float, default=0.8)
    p.add_argument("--gamma", type=float, default=0.95, help="discount (both solvers)")
    p.add_argument("--epsilon", type=float, default=0.1)
    p.add_argument("--max-steps", type=int, default=None, help="step limit (default 100; 200 from 8x8 up)")
    p.add_argument("--no-failure-penalty", action="store_true", help="drop the author's -0.01 on failed episodes")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--split-seed", type=int, default=0)
    p.add_argument("--test-fraction", type=float, default=0.2)
    p.add_argument("--n-maps", type=int, default=None, help="sample this many distinct maps instead of all")
    p.add_argument("--p", type=float, default=0.8, help="frozen-tile probability of sampled maps")
    p.add_argument("--schedule", choices=("thesis", "fixed"), default="thesis", help="generate_map schedule")
    p.add_argument("--map-seed", type=int, default=None, help="seed of sampled maps (default: --seed)")
    p.add_argument("--workers", type=int, default=None, help="parallel workers (default: every CPU)")
    p.add_argument("--executor", choices=("process", "ray"), default="process")
    p.add_argument("--address", default=None, help="Ray cluster address (with --executor ray)")
    p.add_argument("--chunk-size", type=int, default=128, help="maps per unit of work and per resumable chunk")
    p.add_argument("--overwrite", action="store_true", help="replace a dataset of another configuration")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_cmd_dataset)


SUBCOMMANDS: list[SubcommandSetup] = [_setup_info, _setup_dataset]


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="gan-transfer", description="Transfer learning in RL with GAN priors.")
    sub = parser.add_subparsers(dest="command", required=True)
    for setup in SUBCOMMANDS:
        setup(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except (ValueError, FileNotFoundError, FileExistsError, PermissionError) as err:
        print(f"gan-transfer {args.command}: error: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    raise SystemExit(main())
