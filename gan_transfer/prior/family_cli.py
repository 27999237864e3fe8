"""The command line of the task-family layout prior: ``gan-transfer train-family-prior`` (no torch at import).

:func:`add_arguments` defines its options (the shipped priors' own: their JSONs' commands), :func:`run` checks
every argument and the output (writable, ``--overwrite``, ``--publish`` for the package's folder) before any work,
locks ``--out`` (:mod:`gan_transfer.locking`: a second run into it fails at once), then trains with
:func:`gan_transfer.prior.family_train.train_family_prior` and saves the checkpoint's two files, both or neither.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from pathlib import Path

from gan_transfer.argtypes import bounded_int, map_size
from gan_transfer.families.base import TaskFamily
from gan_transfer.locking import lock_folder
from gan_transfer.outputs import check_output_dir, check_output_file
from gan_transfer.prior.family_limits import MAX_DEPTH, MAX_TRAINING_MASKS, MAX_WIDTH


def add_arguments(p: argparse.ArgumentParser) -> None:
    """The options of ``gan-transfer train-family-prior`` (the shipped priors' own settings: their JSONs' commands)."""
    p.add_argument("--family", required=True, help="a registered family name, or FILE.py:NAME (code you trust)")
    p.add_argument("--out", required=True,
                   help="output folder (writes <out>/family_<FAMILY>.safetensors and .json, e.g. runs/prior/NAME)")
    p.add_argument("--sizes", type=map_size(), nargs="+", default=None,
                   help="sides to serve (default: all of the family's)")
    p.add_argument("--n-train", type=bounded_int(1, 100_000, "count"), default=1000, help="training layouts per size")
    p.add_argument("--n-validation", type=bounded_int(1, 100_000, "count"), default=50,
                   help="validation layouts per size")
    p.add_argument("--masks-per-layout", type=bounded_int(1, 1000, "count"), default=24,
                   help="simulated knowledge masks per layout")
    p.add_argument("--widths", type=bounded_int(1, MAX_WIDTH, "width"), nargs="+", default=[16, 32],
                   help="candidate widths, the one of lowest validation log-loss kept")
    p.add_argument("--depth", type=bounded_int(0, MAX_DEPTH, "depth"), default=6, help="residual blocks")
    p.add_argument("--epochs", type=bounded_int(1, 10_000, "count"), default=8, help="passes over the training masks")
    p.add_argument("--seed", type=bounded_int(0, 2**31 - 1, "seed"), default=0,
                   help="seed of the masks and of training")
    p.add_argument("--planner-runs", type=bounded_int(0, 100, "count"), default=0,
                   help="yardstick-planner runs per layout whose knowledge states join the explorers' masks "
                        "(training and validation layouts; 0: none)")
    p.add_argument("--refine-runs", type=bounded_int(0, 100, "count"), default=0,
                   help="after a width's first training, its own planner's runs per training layout whose states "
                        "join the training masks, then --refine-epochs more epochs (a candidate of its own)")
    p.add_argument("--refine-epochs", type=bounded_int(0, 10_000, "count"), default=0,
                   help="epochs of the refinement (with --refine-runs)")
    p.add_argument("--select-by", choices=("log_loss", "planning_regret"), default="log_loss",
                   help="what chooses among the candidates on validation layouts: their log-loss, or the regret of "
                        "the planner on their belief (default: %(default)s)")
    p.add_argument("--validation-runs", type=bounded_int(1, 100, "count"), default=4,
                   help="planner runs per validation layout of --select-by planning_regret")
    p.add_argument("--augment-transpose", action="store_true",
                   help="also train on the transposed masks and layouts (for a family whose layouts are as likely "
                        "as their transposes, as MiniGrid's crossings)")
    p.add_argument("--overwrite", action="store_true", help="replace an existing checkpoint")
    p.add_argument("--quiet", action="store_true", help="no progress lines (on stderr)")
    p.add_argument("--publish", action="store_true",
                   help="allow --out inside the package (gan_transfer/prior/pretrained: replacing a shipped prior, "
                        "for maintainers; default: refused)")


def checkpoint_stem(out: str | Path, family: TaskFamily) -> Path:
    """The checkpoint's stem in an output folder: ``<out>/family_<name>`` (a name unsafe in a path is refused)."""
    from gan_transfer.families.loader import check_family_name

    return Path(out) / f"family_{check_family_name(family.name)}"


def _check_replace(stem: Path, overwrite: bool) -> None:
    """Refuse to replace a checkpoint at ``stem`` unless ``overwrite``; half of one (a file without its pair, which
    no loader accepts: left by an older version's crash) is not a checkpoint and is replaced."""
    from gan_transfer.prior.paths import checkpoint_paths

    if all(p.exists() for p in checkpoint_paths(stem)) and not overwrite:
        raise ValueError(f"--out: the checkpoint {str(stem)}.safetensors/.json exists; pass --overwrite to replace "
                         "it, or choose another --out")


def run(args: argparse.Namespace, command: str) -> int:
    """Check every argument and the output, then train and save (``gan-transfer train-family-prior``)."""
    from gan_transfer.families.limits import check_training_size
    from gan_transfer.families.loader import resolve_family
    from gan_transfer.prior.paths import checkpoint_paths
    from gan_transfer.publishing import check_publish

    family = resolve_family(args.family) if isinstance(args.family, str) else args.family
    check_publish(args.out, args.publish, "--out")
    sizes = tuple(family.check_size(s) for s in args.sizes) if args.sizes else family.sizes
    if (args.refine_runs > 0) != (args.refine_epochs > 0):
        raise ValueError(f"--refine-runs {args.refine_runs} and --refine-epochs {args.refine_epochs}: give both or "
                         "neither")
    # the masks (the planners' at their most states) and planner runs by their memory, before torch is imported
    check_training_size(family, tuple(sizes), args.n_train, args.n_validation, args.masks_per_layout,
                        tuple(args.widths), args.augment_transpose, args.planner_runs, args.refine_runs,
                        args.validation_runs if args.select_by == "planning_regret" else 0)
    # a planner run keeps at most one state per cell it learns, and its start: side * side + 1
    n_masks = sum(args.n_train * (args.masks_per_layout + (s * s + 1) * (args.planner_runs + args.refine_runs))
                  for s in sizes) * (2 if args.augment_transpose else 1)
    if n_masks > MAX_TRAINING_MASKS:
        doubled = " x 2 (--augment-transpose)" if args.augment_transpose else ""
        raise ValueError(f"--n-train x (--masks-per-layout + (side x side + 1) x (--planner-runs + --refine-runs)), "
                         f"summed over sizes{doubled}, is {n_masks:,} training masks; at most "
                         f"{MAX_TRAINING_MASKS:,} (memory)")
    stem = checkpoint_stem(args.out, family)
    check_output_dir(args.out, "--out")  # a read-only folder, a file or /dev/null: refused before training
    for path in checkpoint_paths(stem):
        check_output_file(path, "--out")
    _check_replace(stem, args.overwrite)
    from gan_transfer.prior.family_train import check_training_arguments, train_family_prior
    from gan_transfer.progress import ProgressLog

    kwargs = dict(sizes=args.sizes, n_train=args.n_train, n_validation=args.n_validation,
                  masks_per_layout=args.masks_per_layout, widths=tuple(args.widths), depth=args.depth,
                  epochs=args.epochs, seed=args.seed, augment_transpose=args.augment_transpose,
                  planner_runs=args.planner_runs, refine_runs=args.refine_runs, refine_epochs=args.refine_epochs,
                  select_by=args.select_by, validation_runs=args.validation_runs, command=command,
                  log=ProgressLog("train-family-prior", enabled=not getattr(args, "quiet", False)))
    check_training_arguments(family, args.sizes, args.n_train, args.n_validation, args.masks_per_layout, 2000,
                             args.widths, args.depth, args.epochs, 128, 3e-3, args.seed, args.planner_runs,
                             args.refine_runs, args.refine_epochs, args.select_by,
                             args.validation_runs, args.augment_transpose)  # before any work
    with lock_folder(args.out, "family prior folder"):  # one writer: a second run into --out fails at once
        _check_replace(stem, args.overwrite)  # under the lock: no other run wrote it since the check above
        prior = train_family_prior(family, **kwargs)
        _check_replace(stem, args.overwrite)  # another command (not locking) may have written it while this trained
        tensor_path, _ = prior.save(stem)  # both files or neither (gan_transfer.outputs.atomic_write_all)
    t = prior.metadata["training"]
    key = "validation_planning_regret" if args.select_by == "planning_regret" else "validation_log_loss"
    print(f"family prior {tensor_path}: width {prior.metadata['width']} chosen on {key.replace('_', ' ')} "
          f"{[c[key] for c in prior.metadata['selection']['candidates']]}, {t['seconds']} s")
    return 0


def command_line(args: argparse.Namespace, prog: str = "gan-transfer train-family-prior") -> str:
    """The command that reproduces a run (recorded in the checkpoint's JSON)."""
    family = args.family if isinstance(args.family, str) else getattr(args, "family_spec", args.family.name)
    parts = [prog, "--family", str(family), "--out", str(args.out)]
    if args.sizes:
        parts += ["--sizes", *map(str, args.sizes)]
    parts += ["--n-train", str(args.n_train), "--n-validation", str(args.n_validation), "--masks-per-layout",
              str(args.masks_per_layout), "--widths", *map(str, args.widths), "--depth", str(args.depth),
              "--epochs", str(args.epochs), "--seed", str(args.seed)]
    if args.planner_runs:
        parts += ["--planner-runs", str(args.planner_runs)]
    if args.refine_runs or args.refine_epochs:
        parts += ["--refine-runs", str(args.refine_runs), "--refine-epochs", str(args.refine_epochs)]
    if args.select_by != "log_loss":
        parts += ["--select-by", args.select_by, "--validation-runs", str(args.validation_runs)]
    parts += ["--augment-transpose"] if args.augment_transpose else []
    return " ".join(parts) + (" --publish" if args.publish else "")


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m gan_transfer.prior.family_train``: the same as ``gan-transfer train-family-prior``."""
    p = argparse.ArgumentParser(prog="python -m gan_transfer.prior.family_train",
                                description="Train a task family's layout prior on its training layouts.")
    add_arguments(p)
    args = p.parse_args(argv)
    return run(args, command_line(args))


if __name__ == "__main__":
    raise SystemExit(main())
