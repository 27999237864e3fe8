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


SUBCOMMANDS: list[SubcommandSetup] = [_setup_info]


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
