"""Which raw run files of a results folder a rerun changed: per row and seed, exact integers and floats in tolerance.

``python benchmarks/compare_runs.py PUBLISHED RERUN`` reads every ``runs/*.npz`` present in both folders (a
scale folder: every ``size_*`` in both) and prints, per file, ``same`` (integers equal, floats within the tie
rule's 1e-9), or what changed: the episode counts, and the largest change of each float curve. Used to find the
published rows that the tie rule (:mod:`gan_transfer.ties`) changed, before republishing them.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from gan_transfer.benchmark.compare import run_folders

RTOL, ATOL = 1e-9, 1e-12
#: members that say when or where a file was made, not what it holds
SKIP = {"seconds", "config_hash", "prior_id"}


def compare_file(a: Path, b: Path) -> list[str]:
    """What differs between two run files (empty: the same within the tolerance)."""
    lines = []
    with np.load(a, allow_pickle=False) as x, np.load(b, allow_pickle=False) as y:
        for key in sorted((set(x.files) | set(y.files)) - SKIP):
            if key not in x.files or key not in y.files:
                lines.append(f"{key} only in one")
                continue
            u, v = x[key], y[key]
            if u.shape != v.shape:
                lines.append(f"{key} shape {u.shape} vs {v.shape}")
            elif u.dtype.kind == "f":
                if not np.allclose(u, v, rtol=RTOL, atol=ATOL, equal_nan=True):
                    lines.append(f"{key} max |diff| {float(np.nanmax(np.abs(u - v))):.3g}, mean {float(u.mean()):.4f}"
                                 f" -> {float(v.mean()):.4f}")
            elif not np.array_equal(u, v):
                lines.append(f"{key}: {int(np.sum(u != v))} of {u.size} differ")
    return lines


def folders(published: Path, rerun: Path) -> list[tuple[Path, Path]]:
    """The (published, rerun) folder pairs holding runs/: the folders themselves, or their common sub-folders."""
    if (published / "runs").is_dir():
        return [(published, rerun)]
    return [(published / p.name, p) for p in run_folders(rerun) if (published / p.name / "runs").is_dir()]


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("published", type=Path)
    p.add_argument("rerun", type=Path)
    args = p.parse_args(argv)
    changed = total = 0
    for pub, new in folders(args.published, args.rerun):
        for f in sorted((new / "runs").glob("*.npz")):
            old = pub / "runs" / f.name
            if not old.is_file():
                continue
            total += 1
            lines = compare_file(old, f)
            changed += bool(lines)
            print(f"{pub.name}/{f.name}: {'same' if not lines else '; '.join(lines)}")
    print(f"{changed} of {total} run files changed")
    return 0


if __name__ == "__main__":
    sys.exit(main())
