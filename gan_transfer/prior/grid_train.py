"""Build the any-size conditional prior's training set, train it, and save the checkpoint, each part timed.

``python -m gan_transfer.prior.grid_train --out PATH`` (or ``gan-transfer train-any-size-prior --out PATH``)
remakes the shipped prior with the recorded settings; the checkpoint's JSON holds the timings of the
training-set build (maps, tables, masks, per size) and of the training itself, the torch threads and
the command.
"""

from __future__ import annotations

import argparse
import shlex
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from gan_transfer import argtypes
from gan_transfer.prior.defaults import ANY_SIZE_TRAIN_SIZES as TRAIN_SIZES

#: The shipped prior's settings (the l1 weight chosen on validation maps: see its selection record).
SHIPPED = {"sizes": TRAIN_SIZES, "n_maps": 1500, "masks_per_map": 8, "steps": 6000, "batch_size": 64,
           "l1_weight": 1000.0, "seed": 0, "max_seconds": 1080.0}
#: upper bounds of the options, with what they keep small: the training set holds, per map cell, its
#: optimal table (float64 while built, float32 kept) and one int8 code per simulated mask
MAX_N_MAPS = 100_000
MAX_MASKS_PER_MAP = 1024
MAX_TRAIN_SIZE = 32
MAX_STEPS = 10_000_000
MAX_BATCH_SIZE = 65_536
MAX_L1_WEIGHT = 1e6
#: a week: a longer budget is a typo
MAX_SECONDS = 7 * 24 * 3600.0
#: cells (maps x states, over every size) of the training set: about 48 bytes each (~800 MB)
MAX_CELLS = 1 << 24
#: mask codes (cells x masks per map): one byte each (~256 MB)
MAX_MASK_CELLS = 1 << 28


def train_grid_prior(
    out: str | Path,
    sizes: Sequence[int] = SHIPPED["sizes"],
    n_maps: int = SHIPPED["n_maps"],
    masks_per_map: int = SHIPPED["masks_per_map"],
    steps: int = SHIPPED["steps"],
    batch_size: int = SHIPPED["batch_size"],
    l1_weight: float = SHIPPED["l1_weight"],
    seed: int = SHIPPED["seed"],
    max_seconds: float | None = SHIPPED["max_seconds"],
    device: str = "cpu",
    command: str | None = None,
    progress_bar: bool = False,
    overwrite: bool = False,
    log: Any = None,
    family: Any = None,
) -> tuple[Any, dict[str, Any]]:
    """Build the training set, fit the prior and save it at ``out`` (a checkpoint stem).

    :param out: the checkpoint stem (``<out>.safetensors`` and ``<out>.json``, named by
        :func:`~gan_transfer.prior.checkpoint.checkpoint_paths`: ``DIR/any.v1`` is ``DIR/any.v1.safetensors``);
        refused if either file exists, unless ``overwrite``.
    :param sizes: training map sides.
    :param n_maps: maps per generated size.
    :param masks_per_map: simulated knowledge masks per map.
    :param steps: optimiser steps.
    :param batch_size: maps per step.
    :param l1_weight: the generator's L1 weight.
    :param seed: seed of everything.
    :param max_seconds: stop training after this long (``None``: every step).
    :param device: torch device of the training.
    :param command: the command line, recorded.
    :param progress_bar: show tqdm bars.
    :param overwrite: replace an existing checkpoint at ``out``.
    :param log: ``print``-like callable for the stages' lines (:class:`~gan_transfer.progress.ProgressLog`), or
        ``None``.
    :param family: a task family on FrozenLake's grid whose training layouts replace FrozenLake's maps at every size
        (:func:`~gan_transfer.prior.grid_data.build_training_set`); ``None`` or the built-in FrozenLake: today's.
    :return: ``(prior, timings)``; timings in seconds: ``build`` (with its per-size parts) and ``train``.
    """
    check_settings(sizes, n_maps, masks_per_map)
    check_family(family, sizes)
    paths = check_out(out, overwrite)
    from gan_transfer.prior.device import resolve_device

    resolve_device(device)  # a CUDA device this machine lacks is refused before the training set is built
    from gan_transfer.prior.grid_conditional import GridConditionalGAN
    from gan_transfer.prior.grid_data import build_training_set
    from gan_transfer.progress import progress_log

    say = progress_log(log)
    t0 = time.perf_counter()
    data = build_training_set(sizes=sizes, n_maps=n_maps, masks_per_map=masks_per_map, seed=seed, log=log,
                              family=family)
    build = time.perf_counter() - t0
    limit = "" if max_seconds is None else f", at most {max_seconds:g} s"
    say(f"training set built in {build:.1f} s; training {steps:,} steps of {batch_size} maps{limit}")
    prior = GridConditionalGAN(l1_weight=l1_weight, device=device)
    t0 = time.perf_counter()
    prior.fit(data, steps=steps, batch_size=batch_size, seed=seed, max_seconds=max_seconds, command=command,
              progress_bar=progress_bar)
    train = time.perf_counter() - t0
    say(f"trained {prior.training_info['steps']:,} steps in {train:.1f} s; saving {out}")
    prior.training_info["build_seconds"] = round(build, 2)
    written = prior.save(out)
    assert tuple(written) == paths, (written, paths)  # the names checked are the names written
    timings = {"build": round(build, 2), "train": round(train, 2),
               "build_by_size": {n: c["seconds"] for n, c in data.config["sizes"].items()}}
    return prior, timings


def check_settings(sizes: Sequence[int], n_maps: int, masks_per_map: int) -> None:
    """Refuse a training set too large for memory, before anything is built.

    :param sizes: training map sides.
    :param n_maps: maps per generated size.
    :param masks_per_map: simulated knowledge masks per map.
    :raises ValueError: naming the options and the bound.
    """
    cells = int(n_maps) * sum(int(n) * int(n) for n in sizes)
    if cells > MAX_CELLS:
        raise ValueError(f"--n-maps {n_maps} over --sizes {','.join(map(str, sizes))} makes {cells:,} map cells; "
                         f"at most {MAX_CELLS:,} fit in memory")
    if cells * int(masks_per_map) > MAX_MASK_CELLS:
        raise ValueError(f"--masks-per-map {masks_per_map} with --n-maps {n_maps} over --sizes "
                         f"{','.join(map(str, sizes))} makes {cells * int(masks_per_map):,} mask codes; at most "
                         f"{MAX_MASK_CELLS:,} fit in memory")


def check_family(family: Any, sizes: Sequence[int]) -> None:
    """Refuse, before any work, a family off FrozenLake's grid or without one of the sizes
    (:func:`~gan_transfer.families.lake_grid.check_lake_grid`); ``None`` and the built-in FrozenLake pass."""
    from gan_transfer.families.lake_grid import check_lake_grid, is_builtin_frozen_lake

    if not is_builtin_frozen_lake(family):
        for n in sizes:
            check_lake_grid(family, int(n), "--family (the any-size prior)")


def check_out(out: str | Path, overwrite: bool = False) -> tuple[Path, Path]:
    """The two files a prior saved at ``out`` will be, checked to be writable and, unless ``overwrite``, new.

    The names come from :func:`~gan_transfer.prior.checkpoint.checkpoint_paths`, the function the save uses.

    :param out: the checkpoint stem.
    :param overwrite: allow replacing existing files.
    :return: ``(tensor file, metadata file)``.
    :raises ValueError: a file exists (without ``overwrite``) or cannot be written.
    """
    from gan_transfer.outputs import check_output_file
    from gan_transfer.prior.paths import checkpoint_paths

    paths = checkpoint_paths(out)
    for path in paths:
        if path.exists() and not overwrite:
            raise ValueError(f"--out: {str(path)!r} exists; choose another --out or pass --overwrite to replace it")
        check_output_file(path, "--out")
    return paths


def add_arguments(p: argparse.ArgumentParser) -> None:
    """The options of ``python -m gan_transfer.prior.grid_train`` and ``gan-transfer train-any-size-prior``."""
    p.add_argument("--out", required=True, type=argtypes.non_empty("path"),
                   help="checkpoint stem to write: <out>.safetensors and <out>.json (refused if either exists, "
                        "unless --overwrite)")
    p.add_argument("--sizes", type=argtypes.int_list(2, MAX_TRAIN_SIZE), default=SHIPPED["sizes"],
                   help="training map sides, comma-separated (4 takes the 4x4 conditional prior's fitted maps)")
    p.add_argument("--n-maps", type=argtypes.bounded_int(2, MAX_N_MAPS), default=SHIPPED["n_maps"],
                   help="maps per generated size")
    p.add_argument("--masks-per-map", type=argtypes.positive_int(MAX_MASKS_PER_MAP), default=SHIPPED["masks_per_map"],
                   help="simulated knowledge masks (partial explorations) per map")
    p.add_argument("--steps", type=argtypes.positive_int(MAX_STEPS), default=SHIPPED["steps"],
                   help="optimiser steps")
    p.add_argument("--batch-size", type=argtypes.positive_int(MAX_BATCH_SIZE), default=SHIPPED["batch_size"],
                   help="maps per optimiser step")
    p.add_argument("--l1-weight", type=argtypes.finite_float(0.0, MAX_L1_WEIGHT), default=SHIPPED["l1_weight"],
                   help="weight of the generator's L1 term against the true tables")
    p.add_argument("--seed", type=argtypes.seed(), default=SHIPPED["seed"],
                   help="seed of the masks, the weights and the noise")
    p.add_argument("--max-seconds", type=argtypes.positive_float(MAX_SECONDS), default=SHIPPED["max_seconds"],
                   help="stop training after this many seconds (the steps done so far are kept)")
    p.add_argument("--device", type=argtypes.device(), default="cpu",
                   help="torch device of the training: cpu, cuda, cuda:<i> or auto")
    p.add_argument("--torch-threads", type=argtypes.positive_int(argtypes.MAX_THREADS), default=None,
                   help="torch CPU threads (default: torch's own choice)")
    p.add_argument("--family", default=None, metavar="NAME|FILE.py:NAME",
                   help="a task family on FrozenLake's grid (4 actions, one state per cell, FrozenLake's rules: "
                        "ClusteredLake) whose training layouts are the maps of every --sizes, 4 included; recorded in "
                        "the checkpoint (default: FrozenLake's maps, as without it; FrozenLake named gives the same)")
    p.add_argument("--overwrite", action="store_true", help="replace an existing checkpoint at --out")
    p.add_argument("--quiet", action="store_true", help="no progress bar or progress lines (on stderr)")


def command_line(args: argparse.Namespace, program: str) -> str:
    """The full command that ``args`` stand for (every option spelt out), as the checkpoint records it."""
    parts = [program, "--out", shlex.quote(str(args.out)), "--sizes", ",".join(map(str, args.sizes)), "--n-maps",
             str(args.n_maps), "--masks-per-map", str(args.masks_per_map), "--steps", str(args.steps),
             "--batch-size", str(args.batch_size), "--l1-weight", f"{args.l1_weight:g}", "--seed", str(args.seed),
             "--max-seconds", f"{args.max_seconds:g}", "--device", args.device]
    if args.torch_threads:
        parts += ["--torch-threads", str(args.torch_threads)]
    from gan_transfer.families.lake_grid import is_builtin_frozen_lake

    family = getattr(args, "family", None)
    builtin = family == "FrozenLake" if isinstance(family, str) else is_builtin_frozen_lake(family)
    if not builtin:  # the built-in FrozenLake named explicitly records today's command
        parts += ["--family", shlex.quote(getattr(args, "family_spec", None) or str(getattr(family, "name", family)))]
    return " ".join(parts)


def run(args: argparse.Namespace, command: str) -> int:
    """Train and save the prior the parsed ``args`` describe; print the timings. Returns the exit status.

    Every check (the settings' size, the output files, the device) comes before the training set is built.

    :raises ValueError: a check failed (the caller prints it as a usage error).
    """
    check_settings(args.sizes, args.n_maps, args.masks_per_map)
    family = getattr(args, "family", None)
    if isinstance(family, str):  # python -m gan_transfer.prior.grid_train: the name as typed (FILE.py:NAME runs)
        from gan_transfer.families.loader import resolve_family

        family = resolve_family(family)
    check_family(family, args.sizes)
    check_out(args.out, args.overwrite)
    import torch

    from gan_transfer.progress import ProgressLog

    if args.torch_threads:
        torch.set_num_threads(args.torch_threads)
    prior, timings = train_grid_prior(args.out, args.sizes, args.n_maps, args.masks_per_map, args.steps,
                                      args.batch_size, args.l1_weight, args.seed, args.max_seconds, args.device,
                                      command, progress_bar=not args.quiet, overwrite=args.overwrite,
                                      log=ProgressLog(program_name(command), enabled=not args.quiet),
                                      family=family)
    print(f"training set built in {timings['build']:.1f} s; prior trained in {timings['train']:.1f} s "
          f"({prior.training_info['steps']} steps, {torch.get_num_threads()} torch threads); saved {args.out}")
    for n, secs in timings["build_by_size"].items():
        print(f"  {n}x{n}: maps {secs['maps']:.1f} s, tables {secs['tables']:.1f} s, masks {secs['masks']:.1f} s")
    return 0


def program_name(command: str) -> str:
    """The command's name for its progress lines: ``train-any-size-prior`` (console script) or the module's."""
    return "train-any-size-prior" if command.startswith("gan-transfer ") else "grid_train"


def build_parser(prog: str = "python -m gan_transfer.prior.grid_train") -> argparse.ArgumentParser:
    """The parser of ``python -m gan_transfer.prior.grid_train`` (defaults shown in ``--help``)."""
    p = argparse.ArgumentParser(prog=prog, description=__doc__.splitlines()[0],
                                formatter_class=argtypes.DefaultsHelpFormatter)
    add_arguments(p)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """The command line: ``python -m gan_transfer.prior.grid_train --out PATH [--steps N] ...``.

    A bad argument or a refused check ends as the usage line and one error line, exit status 2.
    """
    p = build_parser()
    args = p.parse_args(argv)
    try:
        return run(args, command_line(args, "python -m gan_transfer.prior.grid_train"))
    except (ValueError, OSError) as err:
        p.error(str(err))  # exits 2
        raise  # not reached: error() exits


if __name__ == "__main__":
    sys.exit(main())
