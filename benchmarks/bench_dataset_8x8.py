"""Cost of the 8x8 policy dataset against the 4x4 one, both built in this run.

The 8x8 build: ``--n-maps`` (default 20,000) distinct maps sampled with the env's generator (p 0.8,
the thesis's schedule), the thesis author's Q-learning (10,000 episodes, lr 0.8, gamma 0.95, epsilon
0.1, the -0.01 failure penalty), 1 restart, gymnasium's 200-step limit, exact greedy values and
optimum included, files written: the whole ``gan-transfer dataset`` command in a fresh process.
The baseline: the same command on all 3,828 4x4 maps (100-step limit), 1 restart. Each build runs
``--repeats`` times (a fresh empty folder each time); medians are printed, with the cost per map,
the environment steps per map (from the dataset), the cost per step and the 8x8 / 4x4 ratios.
Target: the 20k-map 8x8 build in at most 10 minutes on this machine (2 cores).

    python benchmarks/bench_dataset_8x8.py [--repeats 1] [--repeats-4x4 3] [--n-maps 20000] [--workers 2]
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time

import numpy as np

from gan_transfer.dataset import load_dataset


def build(size: int, n_maps: int | None, workers: int) -> tuple[float, int, float]:
    """Wall seconds of one cold ``gan-transfer dataset`` build, its map count and mean steps per map."""
    with tempfile.TemporaryDirectory() as tmp:
        cmd = [sys.executable, "-m", "gan_transfer.cli", "dataset", "--size", str(size), "--episodes", "10000",
               "--restarts", "1", "--workers", str(workers), "--quiet", "--out", tmp]
        if n_maps is not None:
            cmd += ["--n-maps", str(n_maps)]
        start = time.time()
        subprocess.run(cmd, check=True, capture_output=True)
        seconds = time.time() - start
        ds = load_dataset(tmp)
        return seconds, ds.n_maps, float(np.mean(ds.timesteps))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repeats", type=int, default=1, help="8x8 builds (each about 10 minutes at 20k maps)")
    parser.add_argument("--repeats-4x4", type=int, default=3, help="4x4 builds (the baseline)")
    parser.add_argument("--n-maps", type=int, default=20_000, help="sampled 8x8 maps")
    parser.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    args = parser.parse_args()
    if min(args.repeats, args.repeats_4x4, args.n_maps, args.workers) < 1:
        raise SystemExit("--repeats, --repeats-4x4, --n-maps and --workers must be positive")
    print(f"load average at start: {os.getloadavg()[0]:.2f} on {os.cpu_count()} CPUs (timings are noisy when shared)")
    rows = {}
    for label, size, n in (("4x4 all maps", 4, None), (f"8x8 {args.n_maps} sampled", 8, args.n_maps)):
        runs = [build(size, n, args.workers) for _ in range(args.repeats_4x4 if size == 4 else args.repeats)]
        secs = statistics.median(r[0] for r in runs)
        maps, steps = runs[0][1], runs[0][2]
        rows[size] = (secs, maps, steps)
        print(f"{label:<20} {secs:8.1f} s (median of {len(runs)}: {', '.join(f'{r[0]:.1f}' for r in runs)}); "
              f"{maps} maps, {1e3 * secs / maps:7.2f} ms/map, {steps:,.0f} steps/map, "
              f"{1e9 * secs / (maps * steps):6.1f} ns/step")
    (s4, m4, t4), (s8, m8, t8) = rows[4], rows[8]
    print(f"8x8 / 4x4: {(s8 / m8) / (s4 / m4):.1f}x the cost per map, {t8 / t4:.1f}x the steps per map, "
          f"{(s8 / (m8 * t8)) / (s4 / (m4 * t4)):.2f}x the cost per step")
    full = s8 if m8 >= 20_000 else s8 * 20_000 / m8
    how = "measured" if m8 >= 20_000 else f"projected from {m8} maps at {1e3 * s8 / m8:.2f} ms/map"
    print(f"target: 20k-map 8x8 build <= 600 s -> {'met' if full <= 600 else 'NOT met'} ({full:.0f} s {how}, "
          f"{args.workers} workers, load average now {os.getloadavg()[0]:.2f})")


if __name__ == "__main__":
    main()
