"""Cost per lockstep iteration of the families benchmark's rows, beside the vanilla row measured in the same run.

Each row runs as the families preset runs it (:func:`gan_transfer.benchmark.families.run_row`): the family's first
``--layouts`` held-out test layouts x ``--seeds`` seeds in one lockstep batch for ``--timesteps`` steps, evaluated
exactly on the preset's grid (:func:`~gan_transfer.benchmark.families.evaluation_grid`). One iteration is one step
of every run of the batch; its cost is the row's wall time over the budget (the grid's evaluations and the
planners' first plans included, as in the preset). Every row first runs once on a small budget, untimed (numba's
compilation, the samplers' caches); then the rows run in turn, ``--repeats`` rounds, so that a load change on the
machine touches every row alike. It prints each row's median and fastest microseconds per iteration, the median's
ratio to the vanilla row's median of the same run, and the mean final success (a sanity check, not a result). With
``--steady`` each row also runs on a quarter of the budget in every round: the difference of the two runs over the
steps between them is the cost of a late iteration (after the planners have converged, the grid's evaluation count
alike), its ``steady`` column, what a budget of a million steps mostly pays. The learning rows use the
tuned-vanilla settings (not a shipped tuned record), so two checkouts compare alike.

Run: OMP_NUM_THREADS=1 python benchmarks/bench_family_rows.py [--family LavaCrossingS9N2] [--size 9]
     [--timesteps 100000] [--layouts 20] [--seeds 5] [--repeats 3] [--steady]
     [--rows vanilla model_based psrl posterior_planner]
"""

from __future__ import annotations

import argparse
import os
import time
from dataclasses import replace

import numpy as np

from gan_transfer.benchmark.families import FAMILY_ROWS, evaluation_grid, held_out_layouts, resolve_family, run_row

DEFAULT_ROWS = ("vanilla", "model_based", "psrl", "posterior_planner")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--family", default="LavaCrossingS9N2")
    parser.add_argument("--size", type=int, default=9)
    parser.add_argument("--timesteps", type=int, default=100_000)
    parser.add_argument("--layouts", type=int, default=20)
    parser.add_argument("--seeds", type=int, default=5)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--rows", nargs="+", default=list(DEFAULT_ROWS), choices=list(FAMILY_ROWS))
    parser.add_argument("--steady", action="store_true",
                        help="also run each row on a quarter of the budget: the steps after it cost (us/iter)")
    args = parser.parse_args()
    if args.timesteps < 100 or args.repeats < 1 or args.layouts < 1 or args.seeds < 1:
        parser.error("--timesteps must be at least 100 and --repeats, --layouts, --seeds at least 1")
    family = resolve_family(args.family)
    layouts = held_out_layouts(family, args.size, args.layouts)
    # the rows as listed (the learning rows with the tuned-vanilla settings, whatever tuned record is shipped, so
    # that two checkouts compare alike); only the prior row is resolved (its layout prior)
    rows = {name: FAMILY_ROWS[name] for name in dict.fromkeys(["vanilla", *args.rows])}
    if any(row.planner == "prior" for row in rows.values()):
        from gan_transfer.benchmark.families import family_layout_prior

        for name, row in rows.items():
            if row.planner == "prior":
                stem, prior = family_layout_prior(family, args.size, name)
                rows[name] = replace(row, prior=str(stem), prior_sha256=str(prior.metadata["tensors_sha256"]))
    seeds = list(range(args.seeds))
    grid = evaluation_grid(args.timesteps)
    print(f"OMP_NUM_THREADS={os.environ.get('OMP_NUM_THREADS', 'unset')}, {family.name} {args.size}x{args.size}, "
          f"{len(layouts)} layouts x {len(seeds)} seeds = {len(layouts) * len(seeds)} runs, {args.timesteps:,} steps, "
          f"{args.repeats} rounds")
    for row in rows.values():  # untimed: compilation and caches
        run_row(family, row, layouts[:2], [0], evaluation_grid(100))
    times: dict[str, list[float]] = {name: [] for name in rows}
    steady: dict[str, list[float]] = {name: [] for name in rows}
    success: dict[str, float] = {}
    short = args.timesteps // 4
    for _ in range(args.repeats):
        for name, row in rows.items():
            t0 = time.perf_counter()
            out = run_row(family, row, layouts, seeds, grid)
            seconds = time.perf_counter() - t0
            times[name].append(seconds / args.timesteps * 1e6)
            success[name] = float(np.mean([out[s]["success"][:, -1].mean() for s in seeds]))
            if args.steady:  # the same row on a quarter of the budget: the difference is the later steps' cost
                t0 = time.perf_counter()
                run_row(family, row, layouts, seeds, evaluation_grid(short))
                steady[name].append((seconds - (time.perf_counter() - t0)) / (args.timesteps - short) * 1e6)
    base = float(np.median(times["vanilla"]))
    head = f"{'row':<20} {'us/iter':>9} {'fastest':>9} {'x vanilla':>9}"
    if args.steady:
        head += f" {'steady':>9} {'x vanilla':>9}"
        steady_base = float(np.median(steady["vanilla"]))
    print(head + f" {'success':>8}")
    for name in rows:
        med = float(np.median(times[name]))
        line = f"{name:<20} {med:>9.1f} {min(times[name]):>9.1f} {med / base:>9.2f}"
        if args.steady:
            late = float(np.median(steady[name]))
            line += f" {late:>9.1f} {late / steady_base:>9.2f}"
        print(line + f" {success[name]:>8.2f}")


if __name__ == "__main__":
    main()
