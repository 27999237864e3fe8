"""Wall time of the ``scale`` preset on the process pool against one process, the same run.

Each repeat runs the same sizes of the scale preset (its rows, maps, seeds and budgets; by default sizes 6 and 8,
a fixed representative subset: 2 sizes x 6 rows x 5 seeds = 60 row x seed jobs of 20 maps, about a tenth of the
whole preset's work) twice into empty folders: once with ``workers=1`` (every job in this process, one after
another) and once on the pool (``--workers``, default one per core this process may run on), interleaved. The pool's
time includes starting its workers. The two runs' files are compared (they must be the same, the wall-clock
``seconds`` aside). The script prints each run, the medians, the ratio of the medians (target on 2 cores: at most
0.6) and the load average before and after: a load above the core count means other processes competed for the
cores, and the ratio is then not reliable.

    OMP_NUM_THREADS=1 python benchmarks/bench_executor.py [--sizes 6,8] [--workers N] [--repeats 3]

The whole preset: ``--sizes 4,6,8,10,12,16 --repeats 1``.
"""

from __future__ import annotations

import argparse
import os
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np

from gan_transfer.benchmark.executor import default_workers
from gan_transfer.benchmark.scale import run_scale


def run_files(root: Path) -> dict[str, dict[str, np.ndarray]]:
    """Every run file under ``root``: its arrays but the wall-clock ``seconds``."""
    out = {}
    for path in sorted(root.rglob("runs/*.npz")):
        with np.load(path, allow_pickle=False) as z:
            out[str(path.relative_to(root))] = {k: z[k] for k in z.files if k != "seconds"}
    return out


def same_files(a: dict[str, dict[str, np.ndarray]], b: dict[str, dict[str, np.ndarray]]) -> bool:
    """Whether two runs wrote the same files with the same arrays (NaN equal to NaN)."""
    return sorted(a) == sorted(b) and all(
        sorted(a[f]) == sorted(b[f]) and all(np.array_equal(v, b[f][k], equal_nan=v.dtype.kind == "f")
                                             for k, v in a[f].items()) for f in a)


def timed(out: Path, sizes: tuple[int, ...], workers: int) -> float:
    """Wall seconds of one scale run into an empty folder (no report: the jobs only)."""
    t0 = time.perf_counter()
    run_scale(out, sizes=sizes, workers=workers, report=False, progress=False)
    return time.perf_counter() - t0


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--sizes", default="6,8", help="comma-separated sizes of the scale preset (default 6,8)")
    parser.add_argument("--workers", type=int, default=None, help="the pool's workers (default: every usable core)")
    parser.add_argument("--repeats", type=int, default=3, help="interleaved pairs of runs (default 3)")
    args = parser.parse_args()
    sizes = tuple(int(s) for s in args.sizes.split(","))
    workers = args.workers or default_workers()
    cores = default_workers()
    print(f"scale preset, sizes {list(sizes)}: one process against a pool of {workers} workers ({cores} usable "
          f"cores), {args.repeats} repeats; OMP_NUM_THREADS={os.environ.get('OMP_NUM_THREADS')}")
    load_before = os.getloadavg()
    print(f"load average before: {load_before[0]:.2f} {load_before[1]:.2f} {load_before[2]:.2f}", flush=True)
    one, pool, identical = [], [], True
    with tempfile.TemporaryDirectory(prefix="bench_executor_") as tmp:
        for r in range(args.repeats):
            one.append(timed(Path(tmp) / f"one_{r}", sizes, 1))
            pool.append(timed(Path(tmp) / f"pool_{r}", sizes, workers))
            identical &= same_files(run_files(Path(tmp) / f"one_{r}"), run_files(Path(tmp) / f"pool_{r}"))
            print(f"repeat {r}: one process {one[-1]:7.1f} s   pool {pool[-1]:7.1f} s   ratio "
                  f"{pool[-1] / one[-1]:.3f}   load {os.getloadavg()[0]:.2f}", flush=True)
    load_after = os.getloadavg()
    ratio = statistics.median(pool) / statistics.median(one)
    print(f"median: one process {statistics.median(one):.1f} s, pool {statistics.median(pool):.1f} s; "
          f"ratio of the medians {ratio:.3f} (target <= 0.6 on 2 cores); median of the per-repeat ratios "
          f"{statistics.median(p / o for p, o in zip(pool, one)):.3f}")
    print(f"same run files: {'yes' if identical else 'NO'}")
    print(f"load average after: {load_after[0]:.2f} {load_after[1]:.2f} {load_after[2]:.2f}")
    busiest = max(load_before[0], load_after[0])
    print("reliable: " + ("yes (load below the cores)" if busiest < cores else
                          f"no: the load ({busiest:.1f}) is at or above the {cores} cores, other processes competed"))


if __name__ == "__main__":
    main()
