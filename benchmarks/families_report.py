"""The cross-family report of the families benchmark, rebuilt from finished family folders.

``gan-transfer benchmark --preset families`` writes the report of the families of one call; families run with
different budgets (MiniGrid at 50,000 steps, the example family at 20,000) are separate calls. This script reads
every ``<family>_<size>/`` folder under ``SOURCE`` (their ``config.json`` gives the family, size, budget, grid and
layouts; their run files are read as untrusted input and checked against the rows' configuration hashes) and
writes one ``report.md``, ``summary.csv`` and the plots over all of them into ``--out``, the preset's entries in
the preset's order, then any other folder by name::

    python benchmarks/families_report.py benchmarks/results/families \\
        --family examples/clustered_lake.py:ClusteredLake --out runs/benchmark/families_report

A family is code: a folder of a family that is not registered is read only when that family is named by
``--family`` here (never loaded from the folder). Writing into ``benchmarks/results/`` needs ``--publish``.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from gan_transfer.benchmark.families import (
    FAMILIES_PRESET,
    FAMILY_ROWS,
    FamilyRun,
    config_hash,
    evaluation_grid,
    resolve_family,
    resolved_rows,
)
from gan_transfer.benchmark.families_report import write_families_report
from gan_transfer.jsonio import read_json
from gan_transfer.publishing import check_publish


def family_run(folder: Path, named: dict[str, object]) -> FamilyRun:
    """The finished run in ``folder``, its rows' hashes recomputed from its configuration."""
    config = read_json(folder / "config.json", "a families benchmark config")
    described = config.get("family") if isinstance(config, dict) else None
    name = described.get("family") if isinstance(described, dict) else None
    if not isinstance(name, str):
        raise ValueError(f"{folder}/config.json: its 'family' names no family (expected {{'family': NAME, ...}})")
    # a name read from a file: registered families only (a FILE.py:NAME here would run a file the folder chose)
    family = named.get(name) or resolve_family(name, allow_file=False)
    if family.describe() != config["family"]:
        raise ValueError(f"{folder}/config.json was made for task family identity "
                         f"{json.dumps(config['family'], sort_keys=True)}; family {name!r} is now "
                         f"{json.dumps(family.describe(), sort_keys=True)} (a folder of its legacy identity is "
                         "migrated by python benchmarks/migrate_family_hashes.py FOLDER)")
    timesteps, size, ids = int(config["timesteps"]), int(config["size"]), [str(i) for i in config["layout_ids"]]
    grid = evaluation_grid(timesteps)
    if [int(t) for t in grid] != [int(t) for t in config["grid"]]:
        raise ValueError(f"{folder}/config.json: its evaluation grid is not the preset's for {timesteps:,} steps")
    run = FamilyRun(folder, family, size, ids, grid)
    recorded = config.get("rows")
    if not isinstance(recorded, dict):
        raise ValueError(f"{folder}/config.json: its 'rows' is not a mapping of the rows it ran")
    # the rows the folder ran (a family without a layout prior has no prior row to resolve)
    rows = resolved_rows(family, size, timesteps, [n for n in FAMILY_ROWS if n in recorded])
    run.hashes = {n: config_hash(family, row, timesteps, grid, ids) for n, row in rows.items()}
    run.labels = {n: row.label for n, row in rows.items()}
    return run


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                     formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    parser.add_argument("source", type=Path, help="the folder holding the <family>_<size>/ folders")
    parser.add_argument("--family", action="append", default=[],
                        help="a family that is not registered, as FILE.py:NAME (code you choose to run)")
    parser.add_argument("--out", type=Path, default=Path("runs/benchmark/families_report"),
                        help="where the report, summary.csv and the plots go")
    parser.add_argument("--publish", action="store_true", help="allow writing into benchmarks/results/")
    parser.add_argument("--n-boot", type=int, default=2000, help="bootstrap replicates of each interval")
    args = parser.parse_args(argv)
    try:
        check_publish(args.out, args.publish, "--out")
        named = {f.name: f for f in (resolve_family(text) for text in args.family)}
        # the preset's entries in its order (the order `benchmark --preset families` reports them in), then the rest
        order = {f"{e.family.split(':')[-1]}_{e.size}": i for i, e in enumerate(FAMILIES_PRESET.entries)}
        folders = sorted((p for p in args.source.iterdir() if (p / "config.json").is_file() and (p / "runs").is_dir()),
                         key=lambda p: (order.get(p.name, len(order)), p.name))
        if not folders:
            raise ValueError(f"{args.source} holds no <family>_<size>/ folder with config.json and runs/")
        runs = [family_run(folder, named) for folder in folders]
    except (ValueError, OSError, KeyError, TypeError) as err:
        parser.error(str(err))
    args.out.mkdir(parents=True, exist_ok=True)
    print(write_families_report(args.out, runs, tuple(FAMILY_ROWS), args.n_boot))


if __name__ == "__main__":
    main()
