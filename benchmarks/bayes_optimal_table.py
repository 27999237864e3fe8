"""The families benchmark's planner rows against the Bayes-optimal limit, on the families whose beliefs can be listed.

For each family (LavaGapS5/S6/S7, LavaCrossingS9N1, SimpleCrossingS9N1): the generator's exact layout
probabilities (:meth:`~gan_transfer.families.minigrid_sampler.EnumeratedSampler.layout_probabilities`), the exact
solution of its belief MDP (:func:`gan_transfer.families.bayes_optimal.solve_bayes_optimal`), then every planner
row of the families benchmark (:data:`gan_transfer.benchmark.bayes_optimal_rows.PLANNER_ROWS`) run by the package's
engine on every layout, at epsilon 0 (the plans' own greedy actions) and at the benchmark's epsilon 0.05. The
objective is expected steps to the first goal, lava (or the step limit) sending the run back to the start with its
knowledge kept, weighted by the generator's probabilities. A deterministic row (the yardstick and the exact
posterior planner at epsilon 0) runs one seed per layout and its figure is exact; the others run ``--seeds`` seeds
per layout (seeds 0 .. n-1), with a 95 % stratified-bootstrap interval.

Writes into ``--out`` (default benchmarks/results/bayes_optimal): ``solver.csv`` (beliefs, pairs, value, seconds),
``per_layout.csv`` (each layout's probability and its steps under a Bayes-optimal policy and under each
deterministic row), ``runs/<family>/<row>__eps<e>__T<steps>__seeds<n>.csv`` (every run: seed, layout, steps; reused
by a rerun with the same name), ``table.csv`` and ``table.md``. Rerun with ``--families`` subsets in parallel, then
once with all of them to assemble the table from the run files.

Run: OMP_NUM_THREADS=1 python benchmarks/bayes_optimal_table.py [--families LavaGapS5 ...] [--seeds N]
     [--out benchmarks/results/bayes_optimal]
"""

from __future__ import annotations

import argparse
import csv
import io
import time
from pathlib import Path

import numpy as np

from gan_transfer.benchmark.bayes_optimal_rows import PLANNER_ROWS, expected_steps, first_goal_steps, is_deterministic
from gan_transfer.families.bayes_optimal import belief_model, solve_bayes_optimal
from gan_transfer.families.minigrid import MiniGridFamily
from gan_transfer.outputs import write_text_atomic

FAMILIES = ("LavaGapS5", "LavaGapS6", "LavaGapS7", "LavaCrossingS9N1", "SimpleCrossingS9N1")
#: seeds per layout of a random row (cheap families get more)
DEFAULT_SEEDS = {"LavaGapS5": 200, "LavaGapS6": 100, "LavaGapS7": 50, "LavaCrossingS9N1": 20,
                 "SimpleCrossingS9N1": 20}
#: steps per run (every run of the published table reached its first goal well within them)
TIMESTEPS = {"LavaGapS5": 300, "LavaGapS6": 300, "LavaGapS7": 300, "LavaCrossingS9N1": 400,
             "SimpleCrossingS9N1": 400}
EPSILONS = (0.0, 0.05)


def _csv(header: list[str], rows: list[list]) -> str:
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(header)
    writer.writerows(rows)
    return buf.getvalue()


def _read_runs(path: Path, ids: list[str], n_seeds: int) -> np.ndarray | None:
    """A run file's steps ``[n_seeds, L]`` when it holds exactly those seeds and layouts, else ``None``."""
    if not path.is_file() or path.stat().st_size > 50_000_000:
        return None
    with path.open() as f:
        rows = list(csv.DictReader(f))
    index = {x: j for j, x in enumerate(ids)}
    out = np.full((n_seeds, len(ids)), -2, dtype=np.int64)
    for r in rows:
        seed, lay = int(r["seed"]), index.get(r["layout_id"])
        if lay is None or not 0 <= seed < n_seeds:
            return None
        out[seed, lay] = int(r["steps"])
    return None if np.any(out == -2) else out


def family_results(name: str, out: Path, seeds: int | None, log) -> tuple[dict, list[list], list[list]]:
    """Solve one family and measure its rows (reusing run files); ``(solver row, per-layout rows, table rows)``."""
    family = MiniGridFamily(name)
    size = family.sizes[0]
    t0 = time.perf_counter()
    probs = family.conditional_sampler(size).layout_probabilities()
    ids = sorted(probs)
    prior = np.array([probs[i] for i in ids])
    model = belief_model(family, ids, prior)
    t_model = time.perf_counter() - t0
    solution = solve_bayes_optimal(model)
    opt_steps, longest = solution.policy_steps()
    log(f"{name}: {len(ids)} layouts, {solution.n_beliefs:,} beliefs, {solution.n_pairs:,} (belief, state) pairs, "
        f"Bayes-optimal {solution.value:.4f} steps ({t_model:.1f} s model, {solution.seconds:.1f} s solve)")
    solver = {"family": name, "n_layouts": len(ids), "n_beliefs": solution.n_beliefs, "n_pairs": solution.n_pairs,
              "bayes_optimal_steps": solution.value, "model_seconds": round(t_model, 2),
              "solve_seconds": round(solution.seconds, 2), "longest_episode": longest, "max_steps": model.max_steps}
    folder = out / "runs" / name
    folder.mkdir(parents=True, exist_ok=True)
    n_random = seeds or DEFAULT_SEEDS[name]
    steps_of: dict[tuple[str, float], np.ndarray] = {}
    table = []
    for eps in EPSILONS:
        for row in PLANNER_ROWS:
            n = 1 if is_deterministic(row, eps) else n_random
            path = folder / f"{row}__eps{eps:g}__T{TIMESTEPS[name]}__seeds{n}.csv"
            steps = _read_runs(path, ids, n)
            if steps is None:
                t1 = time.perf_counter()
                steps = first_goal_steps(family, ids, row, range(n), TIMESTEPS[name], eps)
                runs = [[s, ids[j], int(steps[s, j])] for s in range(n) for j in range(len(ids))]
                write_text_atomic(path, _csv(["seed", "layout_id", "steps"], runs))
                log(f"{name} {row} eps {eps:g}: {n} seeds x {len(ids)} layouts, {time.perf_counter() - t1:.0f} s")
            steps_of[(row, eps)] = steps
            unreached = int((steps < 0).sum())
            if unreached:  # its mean would be a bound only: reported as such, never as a figure
                mean, lo, hi = (float("nan"),) * 3
            else:
                mean, lo, hi = expected_steps(steps, prior)
            v = solution.value
            table.append([name, row, f"{eps:g}", n, "exact" if n == 1 else "monte_carlo", round(mean, 4),
                          round(lo, 4), round(hi, 4), round(v, 4), round(mean / v, 4), round(lo / v, 4),
                          round(hi / v, 4), round(mean - v, 4), round(lo - v, 4), round(hi - v, 4), unreached])
    per_layout = [[name, x, repr(float(p)), int(opt_steps[j]),
                   *(int(steps_of[(r, 0.0)][0, j]) for r in PLANNER_ROWS if is_deterministic(r, 0.0))]
                  for j, (x, p) in enumerate(zip(ids, prior))]
    return solver, per_layout, table


TABLE_HEADER = ["family", "row", "epsilon", "seeds_per_layout", "kind", "expected_steps", "ci_low", "ci_high",
                "bayes_optimal", "ratio", "ratio_low", "ratio_high", "excess_steps", "excess_low", "excess_high",
                "runs_without_goal"]


def markdown(solvers: list[dict], table: list[list]) -> str:
    lines = ["| family | layouts | beliefs | (belief, state) pairs | Bayes-optimal steps | solve s |",
             "|---|---:|---:|---:|---:|---:|"]
    for s in solvers:
        lines.append(f"| {s['family']} | {s['n_layouts']} | {s['n_beliefs']:,} | {s['n_pairs']:,} | "
                     f"{s['bayes_optimal_steps']:.3f} | {s['model_seconds'] + s['solve_seconds']:.1f} |")
    lines += ["", "| family | row | epsilon | seeds / layout | expected steps [95 %] | ratio to Bayes-optimal [95 %] | "
              "excess steps [95 %] |", "|---|---|---:|---:|---:|---:|---:|"]
    for r in table:
        if r[4] == "exact":
            cells = [f"{r[5]:.3f} (exact)", f"{r[9]:.3f}", f"{r[12]:+.3f}"]
        else:
            cells = [f"{r[5]:.3f} [{r[6]:.3f}, {r[7]:.3f}]", f"{r[9]:.3f} [{r[10]:.3f}, {r[11]:.3f}]",
                     f"{r[12]:+.3f} [{r[13]:+.3f}, {r[14]:+.3f}]"]
        if r[15]:
            cells = [f"{r[15]} runs without a goal"] * 3
        lines.append(f"| {r[0]} | {r[1]} | {r[2]} | {r[3]} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def time_solver(names: list[str], repeats: int) -> list[list]:
    """Median and fastest seconds of the model and the solve of each family over ``repeats`` runs."""
    out = []
    for name in names:
        family = MiniGridFamily(name)
        size = family.sizes[0]
        model_s, solve_s = [], []
        for _ in range(repeats):
            t0 = time.perf_counter()
            probs = family.conditional_sampler(size).layout_probabilities()
            ids = sorted(probs)
            model = belief_model(family, ids, [probs[i] for i in ids])
            model_s.append(time.perf_counter() - t0)
            solve_s.append(solve_bayes_optimal(model).seconds)
        total = np.add(model_s, solve_s)
        out.append([name, repeats, round(float(np.median(model_s)), 2), round(float(np.median(solve_s)), 2),
                    round(float(np.median(total)), 2), round(float(total.min()), 2)])
        print(f"{name}: median {np.median(total):.2f} s (model {np.median(model_s):.2f}, solve "
              f"{np.median(solve_s):.2f}), fastest {total.min():.2f} s of {repeats}", flush=True)
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--families", nargs="+", default=list(FAMILIES), choices=list(FAMILIES))
    parser.add_argument("--seeds", type=int, default=None,
                        help="seeds per layout of a random row (default: per family)")
    parser.add_argument("--out", default="benchmarks/results/bayes_optimal")
    parser.add_argument("--time-solver", type=int, default=0, metavar="REPEATS",
                        help="only time the solver (REPEATS runs per family, numba compiled first) into "
                             "solver_timing.csv")
    args = parser.parse_args()
    if args.seeds is not None and args.seeds < 2:
        parser.error("--seeds must be at least 2 (an interval needs two)")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    if args.time_solver:
        time_solver(["LavaGapS5"], 1)  # compiles the kernels (numba's cache) before any timed run
        rows = time_solver(args.families, args.time_solver)
        write_text_atomic(out / "solver_timing.csv", _csv(
            ["family", "repeats", "model_seconds_median", "solve_seconds_median", "total_seconds_median",
             "total_seconds_fastest"], rows))
        return
    solvers, per_layout, table = [], [], []
    for name in args.families:
        s, p, t = family_results(name, out, args.seeds, lambda m: print(m, flush=True))
        solvers.append(s)
        per_layout += p
        table += t
    if set(args.families) != set(FAMILIES):
        print("a subset of the families: run files written, table not (run again with every family)")
        return
    write_text_atomic(out / "solver.csv", _csv(list(solvers[0]), [list(s.values()) for s in solvers]))
    write_text_atomic(out / "per_layout.csv", _csv(
        ["family", "layout_id", "prior", "bayes_optimal_policy_steps",
         *(f"{r}_eps0_steps" for r in PLANNER_ROWS if is_deterministic(r, 0.0))], per_layout))
    write_text_atomic(out / "table.csv", _csv(TABLE_HEADER, table))
    write_text_atomic(out / "table.md", markdown(solvers, table))
    print(markdown(solvers, table))


if __name__ == "__main__":
    main()
