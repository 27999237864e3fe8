"""The ``gan-transfer`` console script: one command with subcommands.

Every subcommand checks its arguments (their types and bounds, as argparse parses them:
:mod:`gan_transfer.argtypes`) and its output paths before any work, and every bad input (an argument,
a file, an address) ends as argparse's usage line and ``gan-transfer <command>: error: <message>``,
exit status 2, no traceback. Building the parser imports neither torch nor the benchmark's machinery,
so ``--help`` is quick; each command imports what it needs when it runs.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import platform
import re
import sys
import warnings
import zipfile
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any

from gan_transfer import argtypes as at
from gan_transfer.distributed import EXECUTORS, JobFailed
from gan_transfer.families.loader import FAMILY_HELP
from gan_transfer.outputs import check_output_dir, check_output_file
from gan_transfer.prior import defaults as prior_defaults
from gan_transfer.version import __version__

#: the shipped 4x4-only conditional prior's name (gan_transfer.prior.registry.CONDITIONAL_4X4), the default of the
#: ``cond_`` rows
CONDITIONAL_4X4 = "conditional_4x4"

SubcommandSetup = Callable[[argparse._SubParsersAction], None]

#: errors that come from what the user gave (arguments, files, addresses, the environment): a message, rc 2
USER_ERRORS: tuple[type[BaseException], ...] = (ValueError, OSError, ImportError, RecursionError,
                                                zipfile.BadZipFile, EOFError)
#: ANSI escape sequences (colours, cursor moves), dropped when the output is not a terminal
_ANSI = re.compile(r"\x1b\[[0-9;?]*[ -/]*[@-~]")

# upper bounds of the options (the process stays well under 4 GiB of memory at any of them)
#: epochs or EM iterations
MAX_EPOCHS = 1_000_000
#: timesteps of one run (time, not memory: the curves hold one point per evaluation)
MAX_TIMESTEPS = 1_000_000_000
#: evaluation points of one run (timesteps / eval-every)
MAX_EVALUATIONS = 100_000
#: seeds of a benchmark or a search
MAX_SEEDS = 1_000
#: maps of a benchmark or a search
MAX_BENCH_MAPS = 100_000
#: a network's hidden width, its noise size, a GAN's batch (activations of batch x width floats stay small)
MAX_WIDTH = 4_096
MAX_BATCH = 4_096
#: generated and random tables of verify-prior, and (with the test maps) the entries of its value tables
MAX_SAMPLES = 100_000
MAX_VERIFY_VALUES = 1 << 25
#: mixture components (a mixture's precisions are also capped by gan_transfer.prior.limits for the map size)
MAX_COMPONENTS = 10_000
#: states over all maps of a dataset (its tables: 4 float64 values per state)
MAX_DATASET_STATES = 1 << 24
#: how many valid maps each enumerable side has (gan_transfer.envs.maps.all_valid_maps; a test ties them)
VALID_MAPS = {2: 3, 3: 51, 4: 3_828, 5: 1_225_194}
#: simulated knowledge masks per map (the conditional prior's training set)
MAX_MASKS_PER_MAP = 1_024
#: an L1 or regularisation weight
MAX_WEIGHT = 1e6
#: the families preset's rows (gan_transfer.benchmark.families.FAMILY_ROWS, which imports the engine: a test ties
#: them), listed by ``benchmark --help``
FAMILIES_ROWS = ("vanilla", "optimistic", "ucb", "model_based", "model_based_forward", "psrl", "posterior_planner",
                 "prior", "exact_posterior_planner")
#: tune-baselines' validation maps per size and seeds per candidate (gan_transfer.benchmark.tune_q.N_MAPS, SEEDS;
#: a test ties them: that module imports the benchmark's machinery, which --help must not)
TUNE_BASELINES_N_MAPS, TUNE_BASELINES_SEEDS = 10, 2


def use_colour(stream: Any = None) -> bool:
    """Whether ``stream`` (default ``sys.stdout``) should get ANSI colours: a terminal, without ``NO_COLOR``
    (https://no-color.org) or ``TERM=dumb``."""
    stream = sys.stdout if stream is None else stream
    isatty = getattr(stream, "isatty", None)
    return bool(isatty and isatty()) and not os.environ.get("NO_COLOR") and os.environ.get("TERM") != "dumb"


def plain(text: str, stream: Any = None) -> str:
    """``text`` as is on a terminal, without its ANSI escape codes otherwise (a pipe, a file)."""
    return text if use_colour(stream) else _ANSI.sub("", text)


def _executor_arg(value: str) -> str:
    """``--executor``: ``local`` (the benchmark's old name) still means ``process``, with a notice."""
    if value == "local":
        print("gan-transfer: warning: --executor local is deprecated; use --executor process (the same)",
              file=sys.stderr)
        return "process"
    return value


def _network_arguments(p: argparse.ArgumentParser, generator: Sequence[int], discriminator: Sequence[int],
                       z_dim: int) -> None:
    """``--generator-hidden``, ``--discriminator-hidden`` and ``--z-dim`` of a GAN prior, with these defaults."""
    p.add_argument("--generator-hidden", type=at.positive_int(MAX_WIDTH), nargs="+", default=list(generator),
                   metavar="WIDTH", help="the generator's hidden layer widths")
    p.add_argument("--discriminator-hidden", type=at.positive_int(MAX_WIDTH), nargs="+", default=list(discriminator),
                   metavar="WIDTH", help="the discriminator's hidden layer widths")
    p.add_argument("--z-dim", type=at.positive_int(MAX_WIDTH), default=z_dim, help="size of the generator's noise")


def _check_network(args: argparse.Namespace, n_states: int, conditional: bool) -> None:
    """Refuse a GAN whose layers or parameters exceed the checkpoint caps (:mod:`gan_transfer.prior.limits`),
    before it is built: the caps every saved prior must meet."""
    from gan_transfer.prior.limits import MAX_HIDDEN_LAYERS, MAX_NETWORK_PARAMS, mlp_params

    s4 = 4 * n_states
    g_in, d_in = (args.z_dim + s4, 2 * s4) if conditional else (args.z_dim, s4)
    for flag, widths, chain in (
        ("--generator-hidden", args.generator_hidden, [g_in, *args.generator_hidden, s4]),
        ("--discriminator-hidden", args.discriminator_hidden, [d_in, *args.discriminator_hidden, 1]),
    ):
        if len(widths) > MAX_HIDDEN_LAYERS:
            raise ValueError(f"{flag} gives {len(widths)} layers; at most {MAX_HIDDEN_LAYERS}")
        if mlp_params(chain) > MAX_NETWORK_PARAMS:
            raise ValueError(f"{flag} {' '.join(map(str, widths))} (with --z-dim {args.z_dim} on {n_states}-state "
                             f"maps) makes {mlp_params(chain):,} parameters; at most {MAX_NETWORK_PARAMS:,}")


def _check_checkpoint(paths: Sequence[Path], overwrite: bool) -> None:
    """The files a command will write (named by the function its save uses): writable, and new unless
    ``--overwrite``."""
    for path in paths:
        if path.exists() and not overwrite:
            raise ValueError(f"--out: {str(path)!r} exists; pass --overwrite to replace it")
        check_output_file(path, "--out")


def _cmd_info(args: argparse.Namespace) -> int:
    import gymnasium as gym

    import gan_transfer

    # the example map first: a bad --size is refused before anything is printed
    env = gym.make(gan_transfer.ENV_ID, size=args.size, map_seed=args.map_seed, render_mode="ansi")
    env.reset(seed=0)
    print(f"gan_transfer {gan_transfer.__version__}")
    print(f"python       {platform.python_version()}")
    from importlib.metadata import PackageNotFoundError, version

    # the installed distributions' versions, read from their metadata (importing torch, numba or ray takes seconds)
    for name, dist in (("gymnasium", "gymnasium"), ("stable_baselines3", "stable-baselines3"), ("torch", "torch"),
                       ("numpy", "numpy"), ("numba", "numba"), ("ray", "ray")):
        try:
            print(f"{name:<12} {version(dist)}")
        except PackageNotFoundError:
            print(f"{name:<12} not installed")
    spec = gym.spec(gan_transfer.ENV_ID)
    print(f"env          {spec.id} -> {spec.entry_point} (step limit 25 per side: {env.spec.max_episode_steps} here)")
    print(f"map          {env.unwrapped.map_id} (size {args.size}, map_seed {args.map_seed})")
    print(plain(env.render()))  # the start is highlighted in colour on a terminal only
    _print_shipped_priors()
    return 0


def _print_shipped_priors() -> None:
    """The shipped priors: the name that opens each, its map sizes, its files and what it is for."""
    from gan_transfer.prior.registry import shipped_priors

    print("shipped priors (prior=NAME in GANQLearning, --prior/--conditional-prior NAME on the command line):")
    for entry in shipped_priors():
        print(f"  {entry['name']:<16} {entry['sizes']:<28} {entry['kib']:>6,} KiB  sha256 {entry['sha256'][:12]}  "
              f"{entry['file']}")
        print(f"  {'':<16} {entry['purpose']}")


def _setup_info(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("info", help="print versions, the registered environment, an example map and the shipped "
                                    "priors")
    p.add_argument("--size", type=at.map_size(), default=4, help="side of the example map shown")
    p.add_argument("--map-seed", type=at.seed(), default=0, help="seed of the example map shown")
    p.set_defaults(func=_cmd_info)


def _is_frozen_lake(family: Any) -> bool:
    """Whether ``--family`` is the package's own FrozenLake (today's datasets), not another family."""
    from gan_transfer.families.frozen_lake import FrozenLakeFamily

    return type(family) is FrozenLakeFamily


def _cmd_family_dataset(args: argparse.Namespace) -> int:
    """``gan-transfer dataset --family NAME``: a task family's layouts, exact Q* and simulated knowledge masks."""
    from gan_transfer.dataset.family import build_family_dataset

    family = args.family
    out = check_output_dir(args.out, "--out")
    if args.n_maps is not None:
        raise ValueError(f"--n-maps counts FrozenLake maps; task family {family.name!r} takes --n-layouts")
    size = args.size if args.size is not None else (family.sizes[0] if len(family.sizes) == 1 else None)
    if size is None:
        raise ValueError(f"task family {family.name!r} supports sizes {list(family.sizes)}: pass --size")
    ds = build_family_dataset(out, family, size, args.n_layouts, gamma=args.gamma, seed=args.seed,
                              masks_per_layout=args.masks_per_layout, mask_max_timesteps=args.mask_max_timesteps,
                              split_seed=args.split_seed, test_fraction=args.test_fraction, overwrite=args.overwrite)
    print(f"dataset {ds.path}: task family {family.name}, {ds.n_layouts} layouts of size {ds.size} "
          f"({len(ds.train_idx)} train, {len(ds.test_idx)} test), exact Q*, {len(ds.knowledge)} knowledge masks")
    print(f"  mean greedy success {ds.greedy_success.mean():.4f} (optimum {ds.optimal_success.mean():.4f}), "
          f"return {ds.greedy_return.mean():.4f} (optimum {ds.optimal_return.mean():.4f}); "
          f"sha256 {ds.meta.get('data_sha256', '?')}")
    return 0


def _cmd_dataset(args: argparse.Namespace) -> int:
    from gan_transfer.distributed import check_ray_address, resolve_executor
    from gan_transfer.jsonio import read_json

    family = None if _is_frozen_lake(args.family) else args.family
    if family is not None and args.n_maps is None:
        return _cmd_family_dataset(args)
    if args.n_layouts is not None:
        raise ValueError("--n-layouts counts a task family's layouts; FrozenLake's dataset takes --n-maps (as does "
                         "the thesis's dataset of a family on FrozenLake's grid)")
    if family is not None:  # the thesis's dataset on a family's layouts: refused before any work off the grid
        _check_family_policy_dataset(args, family)
    args.size = 4 if args.size is None else args.size
    out = check_output_dir(args.out, "--out")
    n_states = args.size * args.size
    if args.n_maps is not None and args.n_maps * n_states > MAX_DATASET_STATES:
        raise ValueError(f"--n-maps {args.n_maps:,} maps of --size {args.size} hold {args.n_maps * n_states:,} states; "
                         f"at most {MAX_DATASET_STATES:,} fit in memory")
    every = VALID_MAPS.get(args.size, 0)
    if args.n_maps is None and every * n_states > MAX_DATASET_STATES:
        raise ValueError(f"--size {args.size} without --n-maps takes all {every:,} valid maps, "
                         f"{every * n_states:,} states; at most {MAX_DATASET_STATES:,} fit in memory: pass --n-maps")
    if resolve_executor(args.executor, args.address) == "ray":
        check_ray_address(args.address)  # a dead cluster fails now, not after the maps are drawn
    if (out / "dataset.json").is_file():  # a damaged description is named here, not met deep in the build
        read_json(out / "dataset.json", "dataset description")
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
        family=family,
    )
    timings = ds.meta.get("timings", {})
    source = "" if family is None else f" of task family {family.name}"
    print(
        f"dataset {ds.path}: {ds.n_maps} maps{source} ({len(ds.train_idx)} train, {len(ds.test_idx)} test), "
        f"solver {ds.config['solver']}, {timings.get('total_s', '?')} s"
    )
    print(
        f"  mean greedy success {ds.greedy_value['sparse'].mean():.4f} "
        f"(optimum {ds.optimal_value['sparse'].mean():.4f}); sha256 {ds.meta.get('data_sha256', '?')}"
    )
    return 0


def _check_family_policy_dataset(args: argparse.Namespace, family: Any) -> None:
    """``dataset --family F --n-maps N``: the thesis's Q-learning dataset on F's training layouts, for a family on
    FrozenLake's grid only (:func:`gan_transfer.families.lake_grid.check_lake_grid`), refused before any work."""
    from gan_transfer.families.lake_grid import check_lake_grid

    if args.size is None:
        if len(family.sizes) != 1:
            raise ValueError(f"task family {family.name!r} supports sizes {list(family.sizes)}: pass --size")
        args.size = family.sizes[0]
    try:
        check_lake_grid(family, args.size, "--n-maps")
    except ValueError as err:
        raise ValueError(f"{err}; the family's own dataset (exact Q* and knowledge masks, for train-family-prior) "
                         "takes --n-layouts") from None
    for flag, value, default in (("--p", args.p, 0.8), ("--schedule", args.schedule, "thesis"),
                                 ("--map-seed", args.map_seed, None)):
        if value != default:
            raise ValueError(f"{flag} draws FrozenLake's maps; task family {family.name!r} draws its own layouts")


def _setup_dataset(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("dataset", help="solve every map (Q-learning or value iteration) and save the policy dataset")
    p.add_argument("--out", required=True, help="output folder (dataset.npz + dataset.json); a rerun of the same "
                                                "configuration resumes it")
    p.add_argument("--family", default="FrozenLake",
                   help=f"{FAMILY_HELP}; default FrozenLake: the solved maps below. Another family's dataset holds "
                        "--n-layouts layouts of its train set (an unsplit family: all of them), their exact Q* "
                        "(--gamma), --masks-per-layout simulated knowledge masks, and a --test-fraction split; the "
                        "Q-learning and map options are FrozenLake's. With --n-maps instead, a family on FrozenLake's "
                        "grid (4 actions, one state per cell, FrozenLake's rules: ClusteredLake) gets the thesis's "
                        "dataset of those maps (its first --n-maps train layouts, less its first 100 test layouts), "
                        "which train-prior and the other train-* commands take")
    p.add_argument("--size", type=at.map_size(), default=None,
                   help="map side (every valid map of it, or --n-maps sampled ones); default 4, or a family's only "
                        "size")
    p.add_argument("--n-layouts", type=at.positive_int(10_000_000), default=None,
                   help="a task family's layouts (its train set's first ones; default: all, on an unsplit family)")
    p.add_argument("--masks-per-layout", type=at.bounded_int(0, 1000, "masks_per_layout"), default=4,
                   help="a task family's simulated knowledge masks per layout (default 4)")
    p.add_argument("--mask-max-timesteps", type=at.positive_int(10_000_000), default=2000,
                   help="longest exploration of a simulated agent (default 2000)")
    p.add_argument("--solver", choices=("q-learning", "value-iteration"), default="q-learning",
                   help="how each map's table is made: the thesis's Q-learning runs, or exact value iteration")
    p.add_argument("--episodes", type=at.positive_int(10_000_000), default=10_000,
                   help="Q-learning: training episodes per run")
    p.add_argument("--timesteps", type=at.positive_int(MAX_TIMESTEPS), default=None,
                   help="Q-learning: a budget of steps per run instead of --episodes (default: none, use --episodes)")
    p.add_argument("--restarts", type=at.positive_int(1_000), default=6,
                   help="Q-learning: runs per map; the best by training score is kept")
    p.add_argument("--reward", choices=("sparse", "inverse_steps"), default="sparse",
                   help="reward of the runs: 1 at the goal (sparse), or 2(size-1)/t on reaching it in t steps "
                        "(inverse_steps)")
    p.add_argument("--learning-rate", type=at.finite_float(0.0, 1.0, low_open=True), default=0.8,
                   help="Q-learning: the TD step size")
    p.add_argument("--gamma", type=at.finite_float(0.0, 1.0, low_open=True), default=0.95,
                   help="discount (both solvers)")
    p.add_argument("--epsilon", type=at.fraction(), default=0.1, help="Q-learning: exploration probability")
    p.add_argument("--max-steps", type=at.positive_int(100_000), default=None,
                   help="step limit of an episode (default: 100; 200 from 8x8 up)")
    p.add_argument("--no-failure-penalty", action="store_true", help="drop the author's -0.01 on failed episodes")
    p.add_argument("--seed", type=at.seed(), default=0, help="seed of the runs (each map's stream comes from it)")
    p.add_argument("--split-seed", type=at.seed(), default=0, help="seed of the train/test split of the maps")
    p.add_argument("--test-fraction", type=at.finite_float(0.0, 1.0, low_open=True), default=0.2,
                   help="share of the maps held out as test maps")
    p.add_argument("--n-maps", type=at.positive_int(10_000_000), default=None,
                   help="sample this many distinct maps (default: every valid map, 4x4 and smaller only)")
    p.add_argument("--p", type=at.finite_float(0.0, 1.0, low_open=True), default=0.8,
                   help="frozen-tile probability of sampled maps")
    p.add_argument("--schedule", choices=("thesis", "fixed"), default="thesis",
                   help="generate_map schedule of sampled maps: thesis (p grows 5 %% after each invalid draw) or fixed")
    p.add_argument("--map-seed", type=at.seed(), default=None, help="seed of sampled maps (default: --seed)")
    p.add_argument("--workers", type=at.positive_int(at.MAX_THREADS), default=None,
                   help="parallel workers (default: every CPU)")
    p.add_argument("--executor", type=_executor_arg, choices=EXECUTORS, default="process",
                   help="process: a pool of processes on this machine; ray: Ray tasks (a cluster with --address)")
    p.add_argument("--address", default=None,
                   help="Ray cluster address HOST:PORT or ray://HOST:PORT (with --executor ray; default RAY_ADDRESS, "
                        "else a local Ray); one that does not answer fails within a minute")
    p.add_argument("--chunk-size", type=at.positive_int(100_000), default=128,
                   help="maps per unit of work and per resumable chunk")
    p.add_argument("--overwrite", action="store_true", help="replace a dataset of another configuration")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_cmd_dataset)


def _dataset_command(config: dict, path: str) -> str:
    """The ``gan-transfer dataset`` command line that reproduces a dataset's resolved config."""
    c = config
    parts = ["gan-transfer dataset", f"--size {c['size']}", f"--solver {c['solver']}"]
    if c.get("solver") == "q-learning":
        parts.append(f"--episodes {c['episodes']}" if c.get("timesteps") is None else f"--timesteps {c['timesteps']}")
        parts += [f"--restarts {c['restarts']}", f"--learning-rate {c['learning_rate']}", f"--epsilon {c['epsilon']}"]
        parts += [] if c["failure_penalty"] else ["--no-failure-penalty"]
    parts += [f"--reward {c['reward']}", f"--gamma {c['gamma']}", f"--max-steps {c['max_steps']}"]
    parts += [f"--seed {c['seed']}", f"--split-seed {c['split_seed']}", f"--test-fraction {c['test_fraction']}"]
    maps = c.get("maps", {})
    if maps.get("source") == "sampled":
        parts += [f"--n-maps {maps['n_maps']}", f"--p {maps['p']}", f"--schedule {maps['schedule']}"]
        parts += [f"--map-seed {maps['map_seed']}"]
    if maps.get("source") == "family":  # the family by its recorded name (a FILE.py:NAME is named as the user wrote it)
        parts += [f"--family {maps['family'].get('family')}", f"--n-maps {maps['n_maps']}"]
    return " ".join(parts + [f"--out {path}"])


def _family_argument(p: argparse.ArgumentParser) -> None:
    """``--family`` of a command that trains a thesis prior on a dataset."""
    p.add_argument("--family", default=None, metavar="NAME|FILE.py:NAME",
                   help=f"{FAMILY_HELP}. The task family of --dataset, on FrozenLake's grid (4 actions, one state per "
                        "cell, FrozenLake's rules: FrozenLake, ClusteredLake): checked against the family the dataset "
                        "records before training (default: the dataset's own). The prior records the family and is "
                        "refused on any other")


def _check_family_arg(args: argparse.Namespace, ds: Any = None) -> str:
    """``--family`` of a train-* command: on FrozenLake's grid (checked before the dataset is read), then (with the
    loaded ``ds``) the family the dataset records. Returns the part of the command line it adds (the built-in
    FrozenLake named explicitly adds nothing: today's command and prior)."""
    from gan_transfer.families.lake_grid import check_lake_grid, check_same_family, is_builtin_frozen_lake

    family = args.family
    if family is None:
        return ""
    check_lake_grid(family, None if ds is None else ds.size, "--family")
    if ds is not None:
        check_same_family(ds.family, family, f"--dataset {args.dataset}")
    return "" if is_builtin_frozen_lake(family) else f" --family {getattr(args, 'family_spec', family.name)}"


def _cmd_train_prior(args: argparse.Namespace) -> int:
    import torch

    from gan_transfer.dataset import load_dataset
    from gan_transfer.prior import PolicyGAN
    from gan_transfer.prior.checkpoint import checkpoint_paths
    from gan_transfer.prior.device import resolve_device

    out = check_output_dir(args.out, "--out")
    if not args.no_tensorboard:
        check_output_dir(out / "tensorboard", "the TensorBoard folder")
    resolve_device(args.device)
    _check_family_arg(args)
    if args.threads is not None:
        torch.set_num_threads(args.threads)
    ds = load_dataset(args.dataset)
    family_flag = _check_family_arg(args, ds)
    _check_network(args, ds.size * ds.size, conditional=False)
    stem = out / f"policy_gan_{ds.size}x{ds.size}"
    _check_checkpoint(checkpoint_paths(stem), args.overwrite)
    q_range = "auto" if args.q_range == "auto" else (-1.0, 1.0)
    prior = PolicyGAN(
        size=ds.size,
        generator_hidden=args.generator_hidden,
        discriminator_hidden=args.discriminator_hidden,
        z_dim=args.z_dim,
        q_range=q_range,
        device=args.device,
    )
    command = (
        f"gan-transfer train-prior --dataset {args.dataset} --epochs {args.epochs} --batch-size {args.batch_size} "
        f"--seed {args.seed} --q-range {args.q_range} --generator-hidden {' '.join(map(str, args.generator_hidden))} "
        f"--discriminator-hidden {' '.join(map(str, args.discriminator_hidden))} --z-dim {args.z_dim} --out {args.out}"
    ) + (f" --threads {args.threads}" if args.threads is not None else "") + family_flag
    prior.fit(
        ds,
        epochs=args.epochs,
        batch_size=args.batch_size,
        seed=args.seed,
        log_dir=None if args.no_tensorboard else out / "tensorboard",
        progress_bar=not args.quiet,
        command=command,
    )
    prior.dataset_info["command"] = _dataset_command(ds.config, args.dataset)
    tensor_path, meta_path = prior.save(stem)
    final = prior.training_info["final"]
    print(f"prior {tensor_path} + {meta_path.name}: {args.epochs} epochs in {prior.training_info['seconds']} s")
    print("  final " + ", ".join(f"{k} {v:.4f}" for k, v in final.items() if v is not None))
    return 0


def _setup_train_prior(sub: argparse._SubParsersAction) -> None:
    d = prior_defaults
    p = sub.add_parser("train-prior", help="train the Policy GAN prior on a dataset's train split")
    p.add_argument("--dataset", required=True, help="dataset folder (gan-transfer dataset --out)")
    p.add_argument("--out", required=True, help="output folder (policy_gan_<n>x<n>.safetensors/.json, tensorboard/)")
    _family_argument(p)
    p.add_argument("--epochs", type=at.positive_int(MAX_EPOCHS), default=1000, help="passes over the train tables")
    p.add_argument("--batch-size", type=at.positive_int(MAX_BATCH), default=d.POLICY_GAN_BATCH_SIZE,
                   help="real tables per optimiser step")
    p.add_argument("--seed", type=at.seed(), default=0, help="seed of the weights, the batches and the noise")
    p.add_argument("--q-range", choices=("identity", "auto"), default="identity",
                   help="Q values fed as they are (thesis), or scaled from the train tables' range")
    _network_arguments(p, d.POLICY_GAN_GENERATOR_HIDDEN, d.POLICY_GAN_DISCRIMINATOR_HIDDEN, d.POLICY_GAN_Z_DIM)
    p.add_argument("--threads", type=at.positive_int(at.MAX_THREADS), default=1,
                   help="torch CPU threads (1 is robust on a shared machine)")
    p.add_argument("--device", type=at.device(), default="cpu",
                   help="torch device: cpu, cuda, cuda:<i> or auto (a GPU when present)")
    p.add_argument("--no-tensorboard", action="store_true", help="no TensorBoard scalars")
    p.add_argument("--overwrite", action="store_true", help="replace an existing checkpoint in --out")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_cmd_train_prior)


def _cmd_verify_prior(args: argparse.Namespace) -> int:
    import json

    from gan_transfer.dataset import load_dataset
    from gan_transfer.outputs import write_text_atomic
    from gan_transfer.prior import load_prior
    from gan_transfer.prior.verify import format_report, verify_dataset

    if args.json:
        check_output_file(args.json, "--json")
        if Path(args.json).exists() and not args.overwrite:
            raise ValueError(f"--json: {args.json!r} exists; pass --overwrite to replace it")
    ds = load_dataset(args.dataset)
    values = len(ds.test_idx) * args.samples
    if values > MAX_VERIFY_VALUES:
        raise ValueError(f"--samples {args.samples:,} on {len(ds.test_idx):,} test maps makes {values:,} exact values "
                         f"per kind of table; at most {MAX_VERIFY_VALUES:,} (use fewer --samples)")
    prior = load_prior(args.prior, expected_n_states=ds.size * ds.size)
    from gan_transfer.families.lake_grid import check_identities

    check_identities(getattr(prior, "family", None), ds.family, f"--prior {args.prior} (on --dataset {args.dataset})")
    print(f"prior {args.prior} on dataset {args.dataset} (solver {ds.config.get('solver')})")
    result = verify_dataset(prior, ds, n_samples=args.samples, seed=args.seed, progress=not args.quiet)
    print(format_report(result))
    if args.json:
        write_text_atomic(args.json, json.dumps(result.as_dict(), indent=2) + "\n")
    return 0


def _setup_verify_prior(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("verify-prior", help="the thesis's checks of a prior beside ours, exactly evaluated")
    p.add_argument("--prior", type=at.non_empty("path"), default="default",
                   help="a Policy GAN checkpoint (stem, file or folder), or 'default' (the shipped 4x4 one)")
    p.add_argument("--dataset", required=True, help="dataset folder whose test split the checks use")
    p.add_argument("--samples", type=at.positive_int(MAX_SAMPLES), default=1000,
                   help="generated and uniform random tables, each")
    p.add_argument("--seed", type=at.seed(), default=0,
                   help="seed of the samples, the random tables and the half-trained runs")
    p.add_argument("--json", default=None, help="also write the figures to this JSON file (default: none)")
    p.add_argument("--overwrite", action="store_true", help="replace an existing --json file")
    p.add_argument("--quiet", action="store_true", help="no progress lines")
    p.set_defaults(func=_cmd_verify_prior)


def _print_benchmark(result) -> None:
    from gan_transfer.benchmark.report import text_table

    names = [n for n in result.tables if not n.startswith("_")]
    print(text_table(result.tables, names))
    print(f"\nreport   {result.report}")
    print(f"curves   {result.csv} (raw), {result.summary} (metrics with 95 % intervals), {result.out}/runs/ (per run)")
    print(f"plots    {', '.join(str(p) for p in result.plots)}")
    done = f"{len(result.computed)} method x seed results computed"
    if result.reused:  # said only when true: a fresh folder reuses nothing
        done += f", reused {len(result.reused)} finished results"
    print(f"time     {result.seconds:.0f} s ({done})")


def _extra_priors(items: Sequence[str] | None) -> dict[str, str] | None:
    """``--extra-prior NAME=PATH`` (repeatable) as ``{NAME: PATH}``."""
    if not items:
        return None
    if any("=" not in item for item in items):
        raise ValueError("--extra-prior takes NAME=PATH")
    extra = dict(item.split("=", 1) for item in items)
    if any(not k or not v for k, v in extra.items()):
        raise ValueError("--extra-prior takes NAME=PATH")
    return extra


def _cmd_cross_check(args: argparse.Namespace) -> int:
    from gan_transfer.benchmark.crosscheck import MIN_PAIRED_RUNS, TOLERANCE, format_checks, run_cross_check

    methods = list(args.methods) if args.methods else ["vanilla", "vanilla_tuned"]
    checks, ran = run_cross_check(methods, n_maps=args.cross_check, seeds=args.seeds or 3,
                                  timesteps=args.timesteps or 20_000, prior=args.prior,
                                  conditional_prior=args.conditional_prior or CONDITIONAL_4X4,
                                  any_size_prior=args.any_size_prior or "conditional",
                                  mixture_prior=args.mixture_prior,
                                  extra_priors=_extra_priors(args.extra_prior), device=args.device, preset=args.preset)
    print(f"cross-check: {len(ran['maps'])} held-out maps x {len(ran['seeds'])} seeds x {ran['timesteps']:,} "
          "timesteps; final exact success of the SB3 agent and of the lockstep engine, configured from the same "
          "row (means over maps x seeds), and their paired difference with its 95 % bootstrap interval")
    print(format_checks(checks))
    undecided = [c.method for c in checks if not c.decided]
    if undecided:  # a verdict from a handful of runs is noise: none is given, and that is not a failure
        print(f"\nno verdict for {', '.join(undecided)}: {checks[0].n_runs} paired runs, fewer than the "
              f"{MIN_PAIRED_RUNS} a verdict needs (use --cross-check N and --seeds S with N x S >= {MIN_PAIRED_RUNS})")
        if len(undecided) == len(checks):
            return 0
    failed = [c.method for c in checks if not c.passed]
    if failed:
        print(f"\nFAILED for {', '.join(failed)}: the interval excludes 0 and the difference exceeds {TOLERANCE}")
        return 1
    print(f"\nevery row {'with a verdict ' if undecided else ''}agrees (no interval that excludes 0 with a "
          f"difference above {TOLERANCE})")
    return 0


def _cmd_scale(args: argparse.Namespace) -> int:
    from gan_transfer.benchmark.executor import command_workers
    from gan_transfer.benchmark.scale import PRIOR_4X4, run_scale
    from gan_transfer.benchmark.scale_report import psrl_lines, target_lines

    for flag, value in (("--mixture-prior", args.mixture_prior), ("--extra-prior", args.extra_prior),
                        ("--cross-check", args.cross_check or None)):
        if value is not None:
            raise ValueError(f"{flag} does not apply to --preset scale (its rows and priors are fixed per size)")
    methods = list(args.methods) if args.methods else None
    result = run_scale(args.out or "runs/benchmark/scale", sizes=args.sizes, seeds=args.seeds,
                       n_maps=args.n_maps, timesteps=args.timesteps, eval_every=args.eval_every, methods=methods,
                       any_size_prior=args.any_size_prior or "conditional",
                       conditional_prior=args.conditional_prior or args.prior_4x4 or PRIOR_4X4,
                       executor=args.executor, address=args.address, device=args.device,
                       torch_threads=args.torch_threads, progress=not args.quiet, tuned_record=args.tuned_record,
                       publish=args.publish, workers=command_workers(args.workers))
    print("\n".join(target_lines(result.summary["targets"])).replace("**", ""))
    print("\n".join(psrl_lines(result.summary["psrl_gap"])).replace("**", ""))
    for n, res in result.sizes.items():
        print(f"size {n}x{n}  {res.out} ({len(res.computed)} method x seed results computed, {len(res.reused)} reused)")
    print(f"\nreport   {result.report}")
    print(f"plots    {', '.join(str(p) for p in result.plots)}")
    print(f"time     {result.seconds:.0f} s")
    _print_comparison(result.out, args.compare)
    return 0


def _print_comparison(out: Any, published: str | None) -> None:
    """``--compare PUBLISHED``: this run's figures beside the published ones (also in ``<out>/compare.txt``)."""
    if published is None:
        return
    from gan_transfer.benchmark.compare import write_comparison

    text, path = write_comparison(out, published)
    print(f"\n{text}\n\ncompare  {path}")


def _cmd_benchmark(args: argparse.Namespace) -> int:
    if args.preset == "families":  # its own flags checked first, before the benchmark's machinery (torch) loads
        from gan_transfer.benchmark.families import run_from_args

        return run_from_args(args)
    from gan_transfer.benchmark import run_benchmark
    from gan_transfer.benchmark.executor import command_workers

    if args.timesteps is not None and args.eval_every is not None \
            and args.timesteps // args.eval_every > MAX_EVALUATIONS:
        raise ValueError(f"--timesteps {args.timesteps:,} / --eval-every {args.eval_every:,} makes "
                         f"{args.timesteps // args.eval_every:,} evaluations per run; at most {MAX_EVALUATIONS:,}")
    if args.preset == "scale":
        return _cmd_scale(args)
    if args.family is not None:
        raise ValueError("--family applies to --preset families only")
    if args.sizes is not None or args.prior_4x4 is not None:
        raise ValueError("--sizes and --prior-4x4 apply to --preset scale only")
    if args.cross_check and (args.compare is not None or args.publish):
        raise ValueError("--compare and --publish do not apply to --cross-check (it writes no results folder)")
    if args.cross_check and args.workers is not None:
        raise ValueError("--workers does not apply to --cross-check (it runs in one process)")
    if args.cross_check:
        return _cmd_cross_check(args)
    methods = list(args.methods) if args.methods else None
    result = run_benchmark(args.preset, out=args.out, prior=args.prior, executor=args.executor, methods=methods,
                           seeds=args.seeds, n_maps=args.n_maps, timesteps=args.timesteps, eval_every=args.eval_every,
                           progress=not args.quiet, torch_threads=args.torch_threads,
                           mixture_prior=args.mixture_prior, device=args.device, address=args.address,
                           conditional_prior=args.conditional_prior or CONDITIONAL_4X4,
                           any_size_prior=args.any_size_prior or "conditional",
                           extra_priors=_extra_priors(args.extra_prior), tuned_record=args.tuned_record,
                           publish=args.publish, workers=command_workers(args.workers))
    _print_benchmark(result)
    _print_comparison(result.out, args.compare)
    return 0


def _setup_benchmark(sub: argparse._SubParsersAction) -> None:
    from gan_transfer.benchmark.specs import METHOD_SPECS, PRESETS

    p = sub.add_parser("benchmark", help="every transfer method on held-out maps: metrics, report, plots")
    p.add_argument("--family", action="append", default=None, metavar="NAME|FILE.py:NAME",
                   help="--preset families: run only this family (repeatable; a registered name, or FILE.py:NAME, "
                        "code you chose to run, taken only from the command line; default: the preset's)")
    p.add_argument("--preset", choices=(*PRESETS, "scale", "families"), default="quick",
                   help="quick (minutes), standard (under an hour on 2 cores), thesis (765 maps, 500k steps), "
                        "8x8 (needs an 8x8 --prior), conditional (the conditional prior's rows and the yardstick "
                        "beside both vanillas: 100 maps x 5 seeds x 50k steps), scale (the tuned baselines, PSRL, "
                        "the yardstick and cond_any on 4x4 to 12x12 maps and a 16x16 smoke row, one folder per size "
                        "in --out, default runs/benchmark/scale, and a report against map size); default quick")
    p.add_argument("--sizes", type=at.int_list(2, at.MAX_MAP_SIZE), default=None,
                   help="--preset scale: comma-separated map sizes (default 4,6,8,10,12,16); --preset families: "
                        "only these layout sides of each --family (needed for a family of your own that supports "
                        "several sizes; default the preset's size of each entry, or a family's only size)")
    p.add_argument("--prior-4x4", type=at.non_empty("path"), default=None,
                   help="--preset scale: the older name of --conditional-prior there (the 4x4-only prior of the 4x4 "
                        "comparison, whose test maps are the 4x4 maps; default the shipped one)")
    p.add_argument("--executor", type=_executor_arg, choices=EXECUTORS, default="process",
                   help="every preset, families included, cuts its work into jobs of one row on every map for one "
                        "seed; process: a pool of --workers local processes (one: this process); ray: one Ray task "
                        "per job (a cluster with --address). The run files are the same with either; 'local' is the "
                        "deprecated name of 'process'")
    p.add_argument("--workers", type=at.positive_int(at.MAX_THREADS), default=None,
                   help="processes of the pool, each with one torch and one numba thread (or the CPUs of a new local "
                        "Ray; default: every core this process may run on)")
    p.add_argument("--address", default=None,
                   help="Ray cluster address HOST:PORT or ray://HOST:PORT (with --executor ray; default RAY_ADDRESS, "
                        "else a local Ray); one that does not answer fails within a minute")
    p.add_argument("--out", type=at.non_empty("path"), default=None,
                   help="results folder (default runs/benchmark/<preset>); reruns resume")
    p.add_argument("--prior", type=at.non_empty("path"), default="default",
                   help="the unconditional GAN of the l2_/disc_/search_/hybrid rows: a checkpoint (stem, file or "
                        "folder), or 'default'")
    p.add_argument("--conditional-prior", type=at.non_empty("path"), default=None,
                   help="the experience-conditioned prior of every cond_ row but cond_any, in every preset (scale: "
                        "of its 4x4 comparison): a checkpoint or a shipped prior's name (default 'conditional_4x4', "
                        "the shipped 4x4-only prior)")
    p.add_argument("--any-size-prior", type=at.non_empty("path"), default=None,
                   help="the any-size experience-conditioned prior of the row cond_any, in every preset: a checkpoint "
                        "or a shipped prior's name (default 'conditional', the shipped any-size prior that "
                        "GANQLearning(env, prior='conditional') loads)")
    p.add_argument("--tuned-record", type=at.non_empty("path"), default=None,
                   help="the tuned-baselines record the *_sized rows read, e.g. one tune-baselines wrote under runs/ "
                        "(default: the shipped gan_transfer/benchmark/tuned_baselines.json)")
    p.add_argument("--compare", type=at.non_empty("path"), default=None, metavar="PUBLISHED",
                   help="after the run, print its figures beside those of this published results folder (e.g. "
                        "benchmarks/results/scale) with their difference, also written to <out>/compare.txt "
                        "(default: no comparison)")
    p.add_argument("--publish", action="store_true",
                   help="allow --out inside benchmarks/results/ or the package (maintainers replacing published "
                        "results; default: refused)")
    p.add_argument("--mixture-prior", type=at.non_empty("path"), default=None,
                   help="a Gaussian-mixture prior checkpoint (train-mixture-prior): adds its rows to the preset's "
                        "(default: none)")
    p.add_argument("--extra-prior", action="append", default=None, metavar="NAME=PATH",
                   help="also run cond_pull with this conditional prior, as the row cond_pull_NAME (repeatable; "
                        "default: none)")
    p.add_argument("--methods", type=at.name_list("methods"), default=None,
                   help=f"comma-separated rows (default: the preset's), any mix of: {', '.join(METHOD_SPECS)}. "
                        f"--preset families takes its own rows: {', '.join(FAMILIES_ROWS)} (prior needs the "
                        "family's layout prior: a MiniGrid family's shipped one, or family_<NAME> beside a family's "
                        "file, as train-family-prior --out writes it), and, on a family on FrozenLake's grid, the "
                        "thesis's prior rows above (l2_*, disc_*, mix_*, cond_*, not search or sized ones) with a "
                        "prior trained on the family's dataset, given by the row's prior flag (--prior, "
                        "--conditional-prior, --any-size-prior, --mixture-prior)")
    p.add_argument("--seeds", type=at.positive_int(MAX_SEEDS), default=None,
                   help="override the preset's number of seeds (scale: every size's; default: the preset's)")
    p.add_argument("--n-maps", type=at.positive_int(MAX_BENCH_MAPS), default=None,
                   help="override the preset's number of test maps (scale: every size's; default: the preset's)")
    p.add_argument("--timesteps", type=at.positive_int(MAX_TIMESTEPS), default=None,
                   help="override the preset's budget per run (default: the preset's)")
    p.add_argument("--eval-every", type=at.positive_int(MAX_TIMESTEPS), default=None,
                   help="override the preset's evaluation interval (default: the preset's)")
    p.add_argument("--torch-threads", type=at.positive_int(at.MAX_THREADS), default=1,
                   help="torch threads for the priors' batched calls")
    p.add_argument("--device", type=at.device(), default=None,
                   help="torch device of the priors' batched calls: cpu, cuda, cuda:<i> or auto (default cpu)")
    p.add_argument("--cross-check", type=at.non_negative_int(MAX_BENCH_MAPS), default=0, metavar="N",
                   help="instead: run every --methods row (default vanilla,vanilla_tuned) with the SB3 agent and the "
                        "lockstep engine on N held-out maps x --seeds (default 3) x --timesteps (default 20000); "
                        "exit 1 when a row's paired difference of final success has a 95 %% interval that excludes 0 "
                        "and exceeds 0.05; no verdict (exit 0) below 10 paired runs (N x seeds); default 0: off. "
                        "--preset families: N held-out layouts per family x --seeds (default 2), rows --methods "
                        "(default vanilla,optimistic,ucb,prior), each at a mid-learning budget found on the engine; "
                        "outputs in <out>/crosscheck/")
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    p.set_defaults(func=_cmd_benchmark)


def _cmd_demo(args: argparse.Namespace) -> int:
    from gan_transfer.benchmark.demo import DEMO_METHODS, demo_text, run_demo
    from gan_transfer.benchmark.executor import command_workers

    print(f"gan-transfer demo: the quick benchmark ({', '.join(DEMO_METHODS)}) with the shipped priors, then one "
          f"GANQLearning(env, prior='conditional') run with TensorBoard; results in {args.out}")
    print(demo_text(run_demo(args.out, args.tb_timesteps, progress=not args.quiet, publish=args.publish,
                                    workers=command_workers(None))))
    return 0


def _setup_demo(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("demo", help="the quick benchmark with the shipped priors, plus a TensorBoard example run")
    p.add_argument("--out", type=at.non_empty("path"), default="runs/demo",
                   help="results folder (a rerun resumes it)")
    p.add_argument("--tb-timesteps", type=at.positive_int(MAX_TIMESTEPS), default=20_000,
                   help="timesteps of the TensorBoard example run")
    p.add_argument("--publish", action="store_true",
                   help="allow --out inside benchmarks/results/ or the package (default: refused)")
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    p.set_defaults(func=_cmd_demo)


def _cmd_train_conditional_prior(args: argparse.Namespace) -> int:
    import torch

    from gan_transfer.dataset import load_dataset
    from gan_transfer.prior.checkpoint import checkpoint_paths
    from gan_transfer.prior.conditional_gan import ConditionalPolicyGAN
    from gan_transfer.prior.device import resolve_device
    from gan_transfer.publishing import check_publish

    check_publish(args.out, args.publish, "--out")  # the shipped priors' folder is the package's: maintainers only
    check_output_dir(args.out, "--out")
    if args.selection_record is not None and args.threads is None:
        raise ValueError("--selection-record needs --threads: the record's priors were trained with a fixed number "
                         "of torch threads")
    resolve_device(args.device)
    _check_family_arg(args)
    if args.threads is not None:
        torch.set_num_threads(args.threads)
    ds = load_dataset(args.dataset)
    family_flag = _check_family_arg(args, ds)
    _check_network(args, ds.size * ds.size, conditional=True)
    stem = Path(args.out) / f"{args.name or f'conditional_{ds.size}x{ds.size}'}"
    _check_checkpoint(checkpoint_paths(stem), args.overwrite)
    command = (
        f"gan-transfer train-conditional-prior --dataset {args.dataset} --epochs {args.epochs} "
        f"--batch-size {args.batch_size} --seed {args.seed} --l1-weight {args.l1_weight} "
        f"--learning-rate {args.learning_rate} --val-fraction {args.val_fraction} --masks-per-map {args.masks_per_map} "
        f"--generator-hidden {' '.join(map(str, args.generator_hidden))} "
        f"--discriminator-hidden {' '.join(map(str, args.discriminator_hidden))} --z-dim {args.z_dim} "
        f"--threads {args.threads} --out {args.out}" + (f" --name {args.name}" if args.name else "")
    ) + (f" --selection-record {args.selection_record}" if args.selection_record else "") + family_flag
    selection = _selection_fields(args, ds) if args.selection_record else {}
    prior = ConditionalPolicyGAN(size=ds.size, generator_hidden=args.generator_hidden,
                                 discriminator_hidden=args.discriminator_hidden, z_dim=args.z_dim,
                                 l1_weight=args.l1_weight, device=args.device)
    prior.fit(ds, epochs=args.epochs, batch_size=args.batch_size, seed=args.seed, val_fraction=args.val_fraction,
              masks_per_map=args.masks_per_map, learning_rate=args.learning_rate, progress_bar=not args.quiet,
              command=command)
    prior.dataset_info["command"] = _dataset_command(ds.config, args.dataset)
    prior.training_info.update(selection)
    tensor_path, meta_path = prior.save(stem)
    final = prior.training_info["final"]
    seconds = prior.training_info["seconds"]
    print(f"conditional prior {tensor_path} + {meta_path.name}: {args.epochs} epochs in {seconds} s")
    print("  final " + ", ".join(f"{k} {v:.4f}" for k, v in final.items() if v is not None))
    return 0


def _cmd_train_any_size_prior(args: argparse.Namespace) -> int:
    from gan_transfer.prior import grid_train

    return grid_train.run(args, grid_train.command_line(args, "gan-transfer train-any-size-prior"))


def _setup_train_any_size_prior(sub: argparse._SubParsersAction) -> None:
    from gan_transfer.prior import grid_train

    p = sub.add_parser("train-any-size-prior",
                       help="build the training tables and train the any-size conditional prior (the shipped "
                            "settings by default)")
    grid_train.add_arguments(p)
    p.set_defaults(func=_cmd_train_any_size_prior)


def _cmd_train_family_prior(args: argparse.Namespace) -> int:
    from gan_transfer.prior import family_cli

    return family_cli.run(args, family_cli.command_line(args))


def _setup_train_family_prior(sub: argparse._SubParsersAction) -> None:
    from gan_transfer.prior import family_cli

    p = sub.add_parser("train-family-prior",
                       help="train a task family's layout prior (a belief over unknown cells, planned on with the "
                            "family's rules) on its training layouts")
    family_cli.add_arguments(p)
    p.set_defaults(func=_cmd_train_family_prior)


def _cmd_check_family(args: argparse.Namespace) -> int:
    from gan_transfer.families.check import run

    return run(args)


def _setup_check_family(sub: argparse._SubParsersAction) -> None:
    from gan_transfer.families.check_args import add_arguments

    p = sub.add_parser("check-family",
                       help="put a task family through the contract (its sets, exact model and optimum, the model "
                            "against its env over whole episodes, its knowledge rule); ends with a PASS or FAIL line "
                            "(exit 0 or 1)")
    add_arguments(p)
    p.set_defaults(func=_cmd_check_family)


def _conditional_training_arguments(p: argparse.ArgumentParser, l1_weight: float | None, threads: int | None) -> None:
    """The 4x4 conditional prior's training options (``train-conditional-prior`` and ``tune``), with the
    shipped prior's command as defaults."""
    d = prior_defaults
    p.add_argument("--epochs", type=at.positive_int(MAX_EPOCHS), default=d.CONDITIONAL_TRAINING["epochs"],
                   help="passes over the fitted maps")
    p.add_argument("--batch-size", type=at.positive_int(MAX_BATCH), default=d.CONDITIONAL_TRAINING["batch_size"],
                   help="real (table, knowledge) pairs per optimiser step")
    p.add_argument("--seed", type=at.seed(), default=d.CONDITIONAL_TRAINING["seed"],
                   help="seed of the weights, the validation split, the masks and the noise")
    if l1_weight is not None:
        p.add_argument("--l1-weight", type=at.finite_float(0.0, MAX_WEIGHT), default=l1_weight,
                       help="weight of the generator's L1 term")
    p.add_argument("--learning-rate", type=at.positive_float(1.0), default=d.CONDITIONAL_TRAINING["learning_rate"],
                   help="Adam step size of both networks")
    p.add_argument("--val-fraction", type=at.finite_float(0.0, 0.9), default=d.CONDITIONAL_TRAINING["val_fraction"],
                   help="share of the train maps held out as validation maps")
    p.add_argument("--masks-per-map", type=at.positive_int(MAX_MASKS_PER_MAP),
                   default=d.CONDITIONAL_TRAINING["masks_per_map"], help="simulated exploration masks per map")
    _network_arguments(p, d.CONDITIONAL_GENERATOR_HIDDEN, d.CONDITIONAL_DISCRIMINATOR_HIDDEN, d.CONDITIONAL_Z_DIM)
    p.add_argument("--threads", type=at.positive_int(at.MAX_THREADS), default=threads,
                   help="torch CPU threads while training" + ("" if threads is not None else " (default: torch's)"))


def _setup_train_conditional_prior(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("train-conditional-prior",
                       help="train the experience-conditioned prior on a dataset's train split (minus validation maps)")
    p.add_argument("--dataset", required=True, help="dataset folder (gan-transfer dataset --out)")
    p.add_argument("--out", required=True, help="output folder (<name>.safetensors/.json, see --name)")
    p.add_argument("--name", type=at.file_name(), default=None, help="checkpoint stem (default conditional_<n>x<n>)")
    _family_argument(p)
    _conditional_training_arguments(p, l1_weight=100.0, threads=None)
    p.add_argument("--device", type=at.device(), default="cpu", help="torch device: cpu, cuda, cuda:<i> or auto")
    p.add_argument("--overwrite", action="store_true", help="replace an existing checkpoint")
    p.add_argument("--publish", action="store_true",
                   help="allow --out inside the package (gan_transfer/prior/pretrained: replacing a shipped prior, "
                        "for maintainers) or benchmarks/results/ (default: refused)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--selection-record", default=None, metavar="RECORD",
                   help="the tune record whose winner this trains (a path relative to the repository root): checked "
                        "against these arguments and the dataset, then named in the prior's JSON with its sha256 "
                        "(default: none)")
    p.set_defaults(func=_cmd_train_conditional_prior)


def _selection_fields(args: argparse.Namespace, ds: Any) -> dict[str, str]:
    """``--selection-record``: the record's name and sha256, once this command is checked to train its winner."""
    from gan_transfer.benchmark.tune import PriorTraining, selection_fields
    from gan_transfer.prior.base import data_sha256

    training = PriorTraining(epochs=args.epochs, batch_size=args.batch_size, seed=args.seed,
                             learning_rate=args.learning_rate, val_fraction=args.val_fraction,
                             masks_per_map=args.masks_per_map, generator_hidden=tuple(args.generator_hidden),
                             discriminator_hidden=tuple(args.discriminator_hidden), z_dim=args.z_dim,
                             threads=args.threads)
    return selection_fields(args.selection_record, args.l1_weight, training,
                            data_sha256(ds.q_tables, [str(i) for i in ds.map_ids]))


def _tune_command(args: argparse.Namespace) -> str:
    """The ``gan-transfer tune`` command line of these arguments (the grid as parsed), as the record keeps it."""
    import json
    import shlex

    from gan_transfer.benchmark.tune import parse_grid

    grid = json.dumps(parse_grid(args.grid), separators=(",", ":"))
    parts = ["gan-transfer tune", f"--dataset {args.dataset}", f"--grid {shlex.quote(grid)}",
             f"--timesteps {args.timesteps}", f"--eval-every {args.eval_every}", f"--seeds {args.seeds}"]
    for flag, value in (("--n-maps", args.n_maps), ("--work", args.work), ("--record", args.record),
                        ("--name", args.name), ("--note", args.note)):
        if value is not None:
            parts.append(f"{flag} {shlex.quote(str(value))}")
    parts += [f"--epochs {args.epochs}", f"--batch-size {args.batch_size}", f"--seed {args.seed}",
              f"--learning-rate {args.learning_rate}", f"--val-fraction {args.val_fraction}",
              f"--masks-per-map {args.masks_per_map}",
              f"--generator-hidden {' '.join(map(str, args.generator_hidden))}",
              f"--discriminator-hidden {' '.join(map(str, args.discriminator_hidden))}", f"--z-dim {args.z_dim}",
              f"--threads {args.threads}"]
    return " ".join(parts)


def _cmd_tune(args: argparse.Namespace) -> int:
    from gan_transfer.benchmark.tune import PriorTraining, format_record, run_tune
    from gan_transfer.dataset import load_dataset

    training = PriorTraining(epochs=args.epochs, batch_size=args.batch_size, seed=args.seed,
                             learning_rate=args.learning_rate, val_fraction=args.val_fraction,
                             masks_per_map=args.masks_per_map, generator_hidden=tuple(args.generator_hidden),
                             discriminator_hidden=tuple(args.discriminator_hidden), z_dim=args.z_dim,
                             threads=args.threads)
    command = _tune_command(args)  # a bad --grid is refused before the dataset is read
    ds = load_dataset(args.dataset)
    if ds.family is not None:  # its priors would serve that family only, and tune runs on FrozenLake's maps
        raise ValueError(f"--dataset {args.dataset} holds task family {ds.family.get('family')!r}'s layouts; tune "
                         "searches on FrozenLake's validation maps, so it takes a FrozenLake dataset")
    result = run_tune(ds, grid=args.grid, training=training, timesteps=args.timesteps, eval_every=args.eval_every,
                      seeds=args.seeds, n_maps=args.n_maps, work=args.work, record=args.record, name=args.name,
                      command=command, dataset_command=_dataset_command(ds.config, args.dataset), note=args.note,
                      progress=not args.quiet, publish=args.publish, overwrite=args.overwrite)
    rec = result.record
    budget = rec["budget"]
    print(f"tune: {len(rec['settings'])} settings x {budget['n_maps']} validation maps x {len(budget['seeds'])} "
          f"seeds x {budget['timesteps']:,} timesteps ({len(result.computed)} runs computed, {len(result.reused)} "
          f"reused; {len(result.trained)} priors trained)")
    print(format_record(rec))
    print(f"\nwinner   {result.winner.name} (* above; shipped: {rec['winner']['shipped']})")
    print(f"rule     {rec['rule']}")
    print(f"record   {result.path}" + (f" (curves {result.curves})" if result.curves else ""))
    print(f"remake   {rec['winner']['remake_command']}")
    return 0


def _setup_tune(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("tune", help="search the conditional prior's and cond_pull's settings on validation maps; "
                                    "write the search to a record")
    p.add_argument("--dataset", required=True, help="dataset folder the priors train on (gan-transfer dataset --out)")
    p.add_argument("--grid", default=None,
                   help="JSON object (or a file holding one) of value lists for l1_weight, proposal_beta, "
                        "requery_every, requery_samples; a key left out takes the shipped value (default "
                        '{"l1_weight": [100, 1000], "proposal_beta": [0.05, 0.1, 0.2], "requery_every": [10], '
                        '"requery_samples": [8]})')
    p.add_argument("--timesteps", type=at.positive_int(MAX_TIMESTEPS), default=20_000,
                   help="budget T of every run (regret over 0-T)")
    p.add_argument("--eval-every", type=at.positive_int(MAX_TIMESTEPS), default=1000,
                   help="timesteps between exact evaluations")
    p.add_argument("--seeds", type=at.positive_int(MAX_SEEDS), default=2, help="seeds per setting")
    p.add_argument("--n-maps", type=at.positive_int(MAX_BENCH_MAPS), default=None,
                   help="a fixed random subset of the validation maps (default all)")
    p.add_argument("--work", default=None, help="folder of the priors and runs, reused on a rerun (default "
                                                "runs/tune/<name>)")
    p.add_argument("--record", default=None, help="the record's JSON file (default <work>/<name>_selection.json)")
    p.add_argument("--name", type=at.file_name(), default=None,
                   help="the prior's checkpoint stem (default conditional_<n>x<n>)")
    p.add_argument("--note", default=None, help="a note recorded with the budget, e.g. why it was reduced "
                                                "(default: none)")
    # the priors' training: the shipped prior's command (its l1 weight is the grid's)
    _conditional_training_arguments(p, l1_weight=None, threads=1)
    p.add_argument("--publish", action="store_true",
                   help="allow --work or --record inside benchmarks/results/ or the package, e.g. the shipped "
                        "prior's selection record (maintainers; default: refused)")
    p.add_argument("--overwrite", action="store_true",
                   help="replace a record of another search at --record (a rerun of the same search resumes it)")
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    p.set_defaults(func=_cmd_tune)


def _cmd_tune_baselines(args: argparse.Namespace) -> int:
    if args.family is not None:  # first: the FrozenLake search's modules import torch, a family's checks do not
        from gan_transfer.benchmark.tune_family import run_from_args

        return run_from_args(args)
    from gan_transfer.benchmark.scale import DEFAULT_SIZES
    from gan_transfer.benchmark.tune_q import format_search, run_tune_q, tune_command
    from gan_transfer.progress import ProgressLog

    sizes = args.sizes
    command = tune_command(sizes or DEFAULT_SIZES, args.budget, args.n_maps, args.seeds, args.grid, args.work,
                           args.record)
    prior_4x4 = None
    if args.prior_4x4 is not None:
        from gan_transfer.benchmark.priors import load_slot

        prior_4x4 = load_slot(args.prior_4x4, "--prior-4x4", "conditional")
    result = run_tune_q(sizes, budget=args.budget, eval_every=args.eval_every, n_maps=args.n_maps, seeds=args.seeds,
                        grid=args.grid, work=args.work, record=args.record, prior_4x4=prior_4x4,
                        command=command, progress=not args.quiet, publish=args.publish,
                        log=ProgressLog("tune-baselines", enabled=not args.quiet))
    for search in result.searches:
        print(format_search(search) + "\n")
    print(f"tune-baselines: {len(result.computed)} runs computed, {len(result.reused)} reused (* = chosen)")
    print(f"rule     {result.record['rule']}")
    print(f"record   {result.path}")
    return 0


def _setup_tune_baselines(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("tune-baselines",
                       help="search the prior-free baselines (Q-learning, optimistic, UCB) for each map size and "
                            "budget on validation maps; write the search to a record the *_sized rows can read "
                            "(benchmark --tuned-record)")
    p.add_argument("--sizes", type=at.int_list(2, at.MAX_MAP_SIZE), default=None,
                   help="comma-separated map sizes (default the scale preset's: 4,6,8,10,12,16)")
    p.add_argument("--budget", type=at.positive_int(MAX_TIMESTEPS), default=None,
                   help="timesteps of every run (default each size's budget in the scale preset)")
    p.add_argument("--eval-every", type=at.positive_int(MAX_TIMESTEPS), default=None,
                   help="timesteps between exact evaluations (default the scale preset's for the size)")
    p.add_argument("--n-maps", type=at.positive_int(MAX_BENCH_MAPS), default=TUNE_BASELINES_N_MAPS,
                   help="validation maps per size")
    p.add_argument("--seeds", type=at.positive_int(MAX_SEEDS), default=TUNE_BASELINES_SEEDS,
                   help="seeds per candidate")
    p.add_argument("--grid", default=None,
                   help='JSON {baseline kind: {setting: [values]}} replacing kinds of the default grid, e.g. '
                        '\'{"ucb": {"ucb_bonus": [0.1, 0.3]}}\' (default: none, the default grid as it is)')
    p.add_argument("--work", default=None, help="folder of the runs, reused on a rerun (default runs/tune_baselines)")
    p.add_argument("--record", default=None,
                   help="the record (default <work>/tuned_baselines.json; run the *_sized rows from it with "
                        "benchmark --tuned-record); its searches of other sizes and budgets are kept. The shipped "
                        "gan_transfer/benchmark/tuned_baselines.json needs --publish")
    p.add_argument("--publish", action="store_true",
                   help="allow --work or --record inside benchmarks/results/ or the package (maintainers replacing "
                        "the shipped record; default: refused)")
    p.add_argument("--prior-4x4", type=at.non_empty("path"), default=None,
                   help="the 4x4-only conditional prior whose validation maps the 4x4 search uses: a checkpoint "
                        "(default: the shipped conditional_4x4)")
    p.add_argument("--family", default=None, metavar="NAME|FILE.py:NAME",
                   help=f"{FAMILY_HELP}: tune on this task family's validation layouts (an unsplit family: all of "
                        "its layouts, said in the record) for the families benchmark, at --sizes (default the "
                        "family's sizes) and --budget (default the families preset's); record default "
                        "runs/tune_baselines/tuned_family_baselines.json, keyed by family, size and budget "
                        "(FrozenLake's record untouched)")
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    p.set_defaults(func=_cmd_tune_baselines)


def _cmd_train_mixture_prior(args: argparse.Namespace) -> int:
    from gan_transfer.dataset import load_dataset
    from gan_transfer.prior.checkpoint import checkpoint_paths
    from gan_transfer.prior.limits import MAX_MIXTURE_PARAMS
    from gan_transfer.prior.mixture import MixturePrior

    check_output_dir(args.out, "--out")
    _check_family_arg(args)
    ds = load_dataset(args.dataset)
    family_flag = _check_family_arg(args, ds)
    dim = 4 * ds.size * ds.size
    if args.components * (1 + dim + dim * dim) > MAX_MIXTURE_PARAMS:
        most = MAX_MIXTURE_PARAMS // (1 + dim + dim * dim)
        raise ValueError(f"--components {args.components:,} on {ds.size}x{ds.size} maps makes "
                         f"{args.components * (1 + dim + dim * dim):,} parameters; at most {most:,} components fit "
                         f"the {MAX_MIXTURE_PARAMS:,}-parameter cap")
    stem = Path(args.out) / f"mixture_{ds.size}x{ds.size}"
    _check_checkpoint(checkpoint_paths(stem), args.overwrite)
    command = (f"gan-transfer train-mixture-prior --dataset {args.dataset} --components {args.components} "
               f"--seed {args.seed} --reg-covar {args.reg_covar} --max-iter {args.max_iter} --n-init {args.n_init} "
               f"--out {args.out}") + family_flag
    prior = MixturePrior(size=ds.size, n_components=args.components, reg_covar=args.reg_covar)
    prior.fit(ds, seed=args.seed, max_iter=args.max_iter, n_init=args.n_init, command=command)
    prior.dataset_info["command"] = _dataset_command(ds.config, args.dataset)
    tensor_path, meta_path = prior.save(stem)
    info = prior.training_info
    print(f"mixture prior {tensor_path} + {meta_path.name}: {args.components} components, {info['n_iter']} EM "
          f"iterations (converged {info['converged']}) in {info['seconds']} s")
    print("  final " + ", ".join(f"{k} {v:.4f}" for k, v in info["final"].items() if v is not None))
    return 0


def _setup_train_mixture_prior(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("train-mixture-prior",
                       help="fit the Gaussian-mixture prior (the non-adversarial baseline) on a dataset's train split")
    p.add_argument("--dataset", required=True, help="dataset folder (gan-transfer dataset --out)")
    p.add_argument("--out", required=True, help="output folder (mixture_<n>x<n>.safetensors/.json)")
    _family_argument(p)
    p.add_argument("--components", type=at.positive_int(MAX_COMPONENTS), default=8, help="Gaussians in the mixture")
    p.add_argument("--seed", type=at.seed(), default=0, help="seed of the k-means initialisation")
    p.add_argument("--reg-covar", type=at.positive_float(MAX_WEIGHT), default=prior_defaults.MIXTURE_REG_COVAR,
                   help="variance added to every covariance's diagonal (Q scale)")
    p.add_argument("--max-iter", type=at.positive_int(MAX_EPOCHS), default=200, help="EM iterations at most")
    p.add_argument("--n-init", type=at.positive_int(1_000), default=1, help="EM runs from different starts (best kept)")
    p.add_argument("--overwrite", action="store_true", help="replace an existing checkpoint in --out")
    p.set_defaults(func=_cmd_train_mixture_prior)


SUBCOMMANDS: list[SubcommandSetup] = [_setup_info, _setup_dataset, _setup_train_prior, _setup_verify_prior,
                                      _setup_benchmark, _setup_demo, _setup_train_conditional_prior,
                                      _setup_train_any_size_prior, _setup_train_mixture_prior, _setup_tune,
                                      _setup_tune_baselines, _setup_train_family_prior, _setup_check_family]


def build_parser() -> argparse.ArgumentParser:
    """The ``gan-transfer`` parser with every subcommand. Building it imports neither torch nor the benchmark's
    machinery (each command imports what it needs when it runs), so ``--help`` is quick. Every option's help
    shows its default (:class:`~gan_transfer.argtypes.DefaultsHelpFormatter`); a subcommand's description is its
    one-line summary."""
    parser = argparse.ArgumentParser(
        prog="gan-transfer", formatter_class=at.DefaultsHelpFormatter,
        description="Transfer learning in RL with GAN priors: datasets of solved maps, priors trained on them, "
                    "agents that learn with them, and a benchmark.",
        epilog="Run 'gan-transfer <command> --help' for a command's options and their defaults.")
    parser.add_argument("--version", action="version", version=f"gan-transfer {__version__}",
                        help="print the package version and exit")
    sub = parser.add_subparsers(dest="command", metavar="<command>")
    for setup in SUBCOMMANDS:
        setup(sub)
    for summary in sub._choices_actions:
        command = sub.choices[summary.dest]
        command.formatter_class = at.DefaultsHelpFormatter
        if not command.description and summary.help:
            command.description = summary.help[:1].upper() + summary.help[1:] + "."
    return parser


def _subparser(parser: argparse.ArgumentParser, command: str) -> argparse.ArgumentParser:
    """The parser of one subcommand (its usage line heads the command's error messages)."""
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            return action.choices[command]
    return parser


def _message(err: BaseException) -> str:
    """One line for an error: an OS error as 'reason: path', nesting too deep said plainly."""
    if isinstance(err, OSError) and err.strerror and err.filename is not None:
        paths = " -> ".join(repr(str(p)) for p in (err.filename, err.filename2) if p is not None)
        return f"{err.strerror}: {paths}"
    if isinstance(err, RecursionError):
        return f"an input nests too deeply to be read ({err})"
    if isinstance(err, zipfile.BadZipFile):
        return f"a file is not a valid zip archive ({err})"
    return str(err) or type(err).__name__


@contextlib.contextmanager
def _warnings_as_lines(command: str) -> Iterator[None]:
    """Warnings printed as ``gan-transfer <command>: warning: <message>`` (no file and line of the package)."""

    def show(message: Any, category: type[Warning], filename: str, lineno: int, file: Any = None,
             line: str | None = None) -> None:
        print(f"gan-transfer {command}: warning: {message}", file=sys.stderr)

    with warnings.catch_warnings():
        warnings.showwarning = show
        yield


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``gan-transfer`` with ``argv`` (default ``sys.argv[1:]``).

    No arguments print the help. A bad input prints the command's usage line and one
    ``gan-transfer <command>: error: <message>`` line on stderr. argparse's own exits (``--help``,
    ``--version``, a bad argument) are returned as the status, not raised.

    :param argv: the arguments after the program name.
    :return: the exit status: 0, 2 for a bad input (argument, file, address), 130 when interrupted.
    """
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as done:  # --help, --version (0) or a bad argument (2: argparse printed usage and error)
        return done.code if isinstance(done.code, int) else 2
    if args.command is None:  # no subcommand: what the command can do
        parser.print_help()
        return 0
    with _warnings_as_lines(args.command):
        try:
            if isinstance(getattr(args, "family", None), str):  # --family, resolved once, here (FILE.py:NAME runs)
                from gan_transfer.families.loader import resolve_family

                args.family_spec = args.family  # as given (a FILE.py:NAME), for the commands a run records
                args.family = resolve_family(args.family)
            return int(args.func(args) or 0)
        except KeyboardInterrupt:
            print(f"gan-transfer {args.command}: interrupted; finished results are kept, rerun to resume",
                  file=sys.stderr)
            return 130
        except BrokenPipeError:  # `gan-transfer info | head -1`: the reader left, nothing to report
            with contextlib.suppress(OSError):
                os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
            return 1
        except JobFailed as err:  # a job's own failure: its traceback, then the line naming its row and seed
            if err.details:
                print(err.details.rstrip(), file=sys.stderr)
            print(f"gan-transfer {args.command}: error: {err}", file=sys.stderr)
            return 1
        except USER_ERRORS as err:  # as argparse reports a bad argument: the usage, then one line
            _subparser(parser, args.command).print_usage(sys.stderr)
            print(f"gan-transfer {args.command}: error: {_message(err)}", file=sys.stderr)
            return 2


if __name__ == "__main__":
    raise SystemExit(main())
