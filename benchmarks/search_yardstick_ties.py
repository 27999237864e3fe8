"""The yardstick's order among tied actions, chosen on each MiniGrid family's validation layouts.

The families benchmark's yardstick (``model_based``: planning on what the run knows, unknown cells free) takes the
first of its tied actions, which on MiniGrid turns before it moves forward. This script runs the yardstick with each
order of :data:`gan_transfer.engine.tie_order.TIE_ORDERS` (``first``, today's; ``forward``; ``random``, from the
run's seed) on the *validation* layouts of the six MiniGrid entries of the families preset, at the entry's budget and
on the benchmark's evaluation grid, and scores each by the benchmark's measure, the regret of the greedy policy's
exact success (:func:`gan_transfer.benchmark.families_report.run_regret`). One order is chosen for all six
families (:data:`RULE`): the one of lowest geometric mean, over the families, of its regret over today's order's (a
family's noise cannot pick a row of its own; per family the differences between two orders can be a percent). The
record also gives each family's own lowest order, and each order's regret over today's with its 95 % paired
bootstrap interval over layouts. No test layout is read.

Raw per-run files go to ``<out>/<family>_<size>/runs/ties_<order>__seed<k>.npz`` (the benchmark's format, with each
candidate's configuration hash, so an interrupted search resumes and a changed one is refused), the record to
``<out>/search.json``::

    python benchmarks/search_yardstick_ties.py --out runs/yardstick_ties
    python benchmarks/search_yardstick_ties.py --out benchmarks/results/yardstick_ties --publish
"""

from __future__ import annotations

import argparse
import json
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from gan_transfer.benchmark.families import (
    FAMILIES_PRESET,
    FAMILY_ROWS,
    config_hash,
    evaluation_grid,
    family_folder,
    resolve_family,
    result_path,
    reusable_row_result,
    row_expect,
    run_row,
    write_row_result,
)
from gan_transfer.benchmark.families_report import paired_ratio, run_regret
from gan_transfer.benchmark.tune_family import validation_layouts
from gan_transfer.engine.tie_order import DEFAULT_TIE_ORDER, TIE_ORDERS
from gan_transfer.families import exact
from gan_transfer.families.base import layout_id
from gan_transfer.outputs import check_output_dir, write_text_atomic

#: the yardstick row whose order is searched
BASE_ROW = "model_based"
#: validation layouts per family and seeds per layout (the benchmark's 20 x 5 on its test layouts)
N_LAYOUTS, SEEDS = 20, 5
#: bootstrap replicates of each interval (the report's)
N_BOOT = 2000
RULE = ("one order for all six MiniGrid families: the order of lowest geometric mean, over the families, of its mean "
        "regret of the greedy policy's exact success over today's order's ('first'), each on the family's "
        "validation layouts x seeds; per family, the order of lowest mean regret and every order's regret over "
        "today's with a 95 % paired bootstrap interval over layouts are recorded beside it")


def minigrid_entries() -> list[Any]:
    """The families preset's MiniGrid entries (the example family has no forward action)."""
    return [e for e in FAMILIES_PRESET.entries if ":" not in e.family]


def search_family(entry: Any, out: Path, n_layouts: int, seeds: int, log: Any = print) -> dict[str, Any]:
    """Every order on one family's validation layouts: their regrets, the choice, the ratios over today's."""
    family = resolve_family(entry.family)
    layouts, split = validation_layouts(family, entry.size, n_layouts)
    if not split:
        raise ValueError(f"task family {family.name!r} is unsplit: it has no validation layouts to search on")
    ids = [layout_id(x) for x in layouts]
    grid = evaluation_grid(entry.timesteps)
    expect = row_expect(family, layouts, ids, grid)
    opt = exact.optimal_value(family.exact_model(layouts), "success")
    folder = family_folder(out, family, entry.size)
    regrets: dict[str, np.ndarray] = {}
    rows: dict[str, Any] = {}
    for order in TIE_ORDERS:
        name = f"ties_{order}"
        row = replace(FAMILY_ROWS[BASE_ROW], name=name, ties=order)
        chash = config_hash(family, row, entry.timesteps, grid, ids)
        per_seed = {s: reusable_row_result(result_path(folder, name, s), chash, expect) for s in range(seeds)}
        missing = [s for s, r in per_seed.items() if r is None]
        t0 = time.perf_counter()
        if missing:
            for s, arrays in run_row(family, row, layouts, missing, grid).items():
                write_row_result(result_path(folder, name, s), chash, ids, grid, arrays)
                per_seed[s] = arrays
        success = np.stack([per_seed[s]["success"] for s in range(seeds)], axis=1)  # [M, S, T]
        m = success.shape[0]
        regrets[order] = run_regret(grid, success.reshape(m * seeds, -1), np.repeat(opt, seeds)).reshape(m, seeds)
        first_goal = (success > 0).argmax(axis=2)  # the first grid point whose greedy policy reaches the goal
        rows[order] = {"config_hash": chash, "regret": float(regrets[order].mean()),
                       "first_greedy_success_step_mean": float(grid[first_goal].mean()),
                       "final_fraction_of_optimum": float((success[:, :, -1] / opt[:, None]).mean())}
        log(f"{family.name} {entry.size}x{entry.size} ties {order}: regret {regrets[order].mean():.6f} "
            f"({len(missing)} of {seeds} seeds computed, {time.perf_counter() - t0:.1f} s)")
    for order in TIE_ORDERS:
        r, lo, hi = paired_ratio(regrets[order], regrets[DEFAULT_TIE_ORDER], N_BOOT)
        rows[order]["over_first"] = {"ratio": r, "low": lo, "high": hi}
    lowest = min(TIE_ORDERS, key=lambda o: (regrets[o].mean(), TIE_ORDERS.index(o)))
    return {"family": family.name, "size": entry.size, "budget": entry.timesteps, "layouts": "validation",
            "layout_ids": ids, "seeds": seeds, "orders": rows, "lowest": lowest}


def main(argv: list[str] | None = None) -> int:
    from gan_transfer.publishing import check_publish

    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", default="runs/yardstick_ties")
    parser.add_argument("--family", action="append", help="only these MiniGrid ids (default: the preset's six)")
    parser.add_argument("--n-layouts", type=int, default=N_LAYOUTS)
    parser.add_argument("--seeds", type=int, default=SEEDS)
    parser.add_argument("--publish", action="store_true", help="allow --out inside the published results")
    args = parser.parse_args(argv)
    out = Path(args.out)
    check_publish(out, args.publish, "yardstick ties search folder")
    check_output_dir(out, "yardstick ties search folder")
    entries = [e for e in minigrid_entries() if args.family is None or e.family in args.family]
    t0 = time.perf_counter()
    searches = [search_family(e, out, args.n_layouts, args.seeds) for e in entries]
    geomean = {o: float(np.exp(np.mean([np.log(s["orders"][o]["regret"] / s["orders"][DEFAULT_TIE_ORDER]["regret"])
                                        for s in searches]))) for o in TIE_ORDERS}
    chosen = min(TIE_ORDERS, key=lambda o: (geomean[o], TIE_ORDERS.index(o)))
    record = {"rule": RULE, "base_row": BASE_ROW, "orders": list(TIE_ORDERS), "searches": searches,
              "geometric_mean_over_first": geomean, "chosen_for_all": chosen,
              "seconds": round(time.perf_counter() - t0)}
    write_text_atomic(out / "search.json", json.dumps(record, indent=1, sort_keys=True) + "\n")
    for s in searches:
        print(f"{s['family']} {s['size']}x{s['size']}: " + ", ".join(
            f"{o} {v['regret']:.6f} ({v['over_first']['ratio']:.2f} [{v['over_first']['low']:.2f}, "
            f"{v['over_first']['high']:.2f}] x first)" for o, v in s["orders"].items()) + f"; lowest {s['lowest']}")
    print("geometric mean over first: " + ", ".join(f"{o} {v:.3f}" for o, v in geomean.items())
          + f" -> {chosen} for all")
    print(f"record   {out / 'search.json'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
