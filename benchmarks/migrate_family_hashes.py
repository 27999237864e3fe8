"""Migrate families results, tuned records and layout priors from the legacy family identity to the explicit one.

Until family versions, a family's identity (``TaskFamily.describe()``) held its source file's sha256, so a comment
in ``gan_transfer/families/minigrid.py`` changed every configuration hash of its rows. This script rewrites what
was made under a legacy identity (:mod:`gan_transfer.benchmark.family_migrate`), and records in the repository's
``gan_transfer/families/identity_map.json`` each shipped family's legacy identity beside its identity today and
the old and new hash of every row of every published folder it migrated. It is idempotent: rerun it after run
files were added under the legacy identity (another branch merged) and it migrates only those.

    python benchmarks/migrate_family_hashes.py            # every published folder, record and prior
    python benchmarks/migrate_family_hashes.py runs/benchmark/families --record none --prior none

FOLDER is a families results root (its ``<family>_<size>/`` folders), one such folder, a tuning work root (its
``<family>_<size>_T<budget>/`` folders, migrated against the searches of ``--record``) or the output of
``benchmarks/search_yardstick_ties.py`` (its ``search.json`` and ``<family>_<size>/`` folders, whose hashes
``search.json`` records too). A family is resolved by the
name its files record: a registered name, the repository's example (``ClusteredLake``), or one named with
``--family FILE.py:NAME``.
"""

from __future__ import annotations

import argparse
import json
import re
import sys
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from gan_transfer.benchmark import families as fb  # noqa: E402
from gan_transfer.benchmark.family_migrate import (  # noqa: E402
    migrate_family_folder,
    migrate_family_record,
    migrate_prior_metadata,
    migrate_run_folder,
    migrate_tune_folder,
)
from gan_transfer.families.base import TaskFamily  # noqa: E402
from gan_transfer.families.identity import MAP_FILE, is_legacy, read_identity_map  # noqa: E402
from gan_transfer.families.loader import resolve_registered  # noqa: E402
from gan_transfer.outputs import write_text_atomic  # noqa: E402

#: what the script migrates when given nothing
DEFAULT_FOLDERS = ("benchmarks/results/families", "benchmarks/results/tune_baselines/families",
                   "benchmarks/results/yardstick_ties")
TUNE_FOLDER = re.compile(r"(?P<name>.+)_(?P<size>\d+)_T(?P<budget>\d+)")
#: where published results live: their rows' hashes are recorded in the map
RESULTS = REPO / "benchmarks" / "results"


def default_priors() -> list[Path]:
    """The shipped layout priors' metadata and the example's."""
    from gan_transfer.prior.family_shipped import shipped_family_priors
    from gan_transfer.prior.paths import METADATA_SUFFIX

    stems = [Path(stem) for stem in shipped_family_priors().values()]
    stems.append(REPO / "examples" / "family_ClusteredLake")
    return [Path(f"{stem}{METADATA_SUFFIX}") for stem in stems]


class Families:
    """Families by the name a file records, resolved once each (the example from the repository)."""

    def __init__(self, extra: list[str]) -> None:
        self.cache: dict[str, TaskFamily] = {}
        for spec in extra:
            family = fb.resolve_family(spec)
            self.cache[family.name] = family
        #: a user's families: their identities are not the repository's to record
        self.users = set(self.cache)

    def __call__(self, name: str) -> TaskFamily:
        if name not in self.cache:
            example = fb.EXAMPLE_FAMILY.rpartition(":")[2]
            self.cache[name] = fb.resolve_family(fb.EXAMPLE_FAMILY) if name == example else resolve_registered(name)
        return self.cache[name]


def record_pair(identity_map: dict[str, Any], stored: Any, family: TaskFamily, families: Families) -> None:
    """Pair a legacy identity found in a file with a shipped family's identity today (once)."""
    if family.name in families.users or not is_legacy(stored, family, identity_map):
        return
    pair = {"old": stored, "new": family.describe()}
    if pair not in identity_map["identities"]:
        identity_map["identities"].append(pair)


def published_key(folder: Path) -> str | None:
    """A published folder's key in the map (its path in the repository), or ``None`` for a folder elsewhere."""
    try:
        folder.resolve().relative_to(RESULTS)
    except ValueError:
        return None
    return folder.resolve().relative_to(REPO).as_posix()


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("folders", nargs="*", default=list(DEFAULT_FOLDERS))
    parser.add_argument("--record", nargs="+", default=[str(fb.SHIPPED_FAMILY_RECORD)],
                        help="families tuned-baselines records to migrate (and whose searches the tuning folders "
                             "follow); 'none' for none")
    parser.add_argument("--prior", nargs="+", default=None,
                        help="layout priors' metadata files (STEM.json); default the shipped ones and the example's; "
                             "'none' for none")
    parser.add_argument("--family", nargs="+", default=[], help="families defined in files: FILE.py:NAME")
    parser.add_argument("--map", default=str(MAP_FILE), help="the identity map to update (default the repository's)")
    args = parser.parse_args(argv)
    families = Families(args.family)
    map_path = Path(args.map)
    identity_map = read_identity_map(map_path)
    records = [] if args.record == ["none"] else [Path(r) for r in args.record]
    priors = [] if args.prior == ["none"] else [Path(p) for p in args.prior] if args.prior else default_priors()

    # 1. every stored legacy identity paired with its family's identity today (the map the readers use)
    from gan_transfer.benchmark.tune_family import read_family_record
    from gan_transfer.jsonio import read_json

    searches = []
    for record in records:
        for search in read_family_record(record)["searches"]:
            record_pair(identity_map, search["family"], families(search["family"]["family"]), families)
            searches.append(search)
    family_folders, tune_folders, tie_searches = [], [], []
    for folder in map(Path, args.folders):
        if (folder / "search.json").is_file():  # benchmarks/search_yardstick_ties.py's output
            tie_searches.append(folder)
            continue
        subs = [folder] if (folder / "config.json").is_file() else sorted(p for p in folder.iterdir() if p.is_dir())
        for sub in subs:
            if (sub / "config.json").is_file():
                config = json.loads((sub / "config.json").read_text())
                family = families(config["family"]["family"])
                record_pair(identity_map, config["family"], family, families)
                family_folders.append((sub, family))
            elif (sub / "runs").is_dir() and TUNE_FOLDER.fullmatch(sub.name):
                tune_folders.append(sub)
    for prior in priors:
        meta = read_json(prior, "prior metadata")
        record_pair(identity_map, meta.get("family_describe"), families(meta["family"]), families)

    # 2. the files, each against the map
    rows: dict[str, dict[str, list[str]]] = identity_map["rows"]
    for folder, family in family_folders:
        hashes = migrate_family_folder(folder, family, identity_map, log=print)
        _remember(rows, folder, hashes)
        print(f"{folder}: {len(hashes)} rows at task family {family.name!r}'s identity")
    for folder in tune_folders:
        m = TUNE_FOLDER.fullmatch(folder.name)
        family = families(m["name"])
        search = next((s for s in searches if s["family"]["family"] == family.name and s["size"] == int(m["size"])
                       and s["budget"] == int(m["budget"])), None)
        if search is None:
            raise SystemExit(f"{folder}: no search of {family.name} {m['size']}x{m['size']} T={m['budget']} in the "
                             f"records {[str(r) for r in records]} (name its record with --record)")
        hashes = migrate_tune_folder(folder, family, search, identity_map)
        _remember(rows, folder, hashes)
        print(f"{folder}: {len(hashes)} candidates at task family {family.name!r}'s identity")
    for folder in tie_searches:
        migrate_tie_search(folder, families, identity_map, rows)
    for record in records:
        print(f"{record}: {migrate_family_record(record, families, identity_map)} searches migrated")
    for prior in priors:
        family = families(read_json(prior, "prior metadata")["family"])
        print(f"{prior}: {'migrated' if migrate_prior_metadata(prior, family, identity_map) else 'unchanged'}")
    identity_map["identities"].sort(key=lambda p: json.dumps(p, sort_keys=True))
    text = json.dumps(identity_map, indent=1, sort_keys=True) + "\n"
    if not map_path.is_file() or map_path.read_text() != text:
        write_text_atomic(map_path, text)
    print(f"map      {map_path} ({len(identity_map['identities'])} identities, "
          f"{sum(len(v) for v in rows.values())} published rows)")
    return 0


def migrate_tie_search(folder: Path, families: Families, identity_map: dict[str, Any],
                       rows: dict[str, dict[str, list[str]]]) -> None:
    """The yardstick's tie-order search: each family's run files and the hashes ``search.json`` records."""
    from dataclasses import replace

    from gan_transfer.jsonio import read_json

    record = read_json(folder / "search.json", "tie-order search record")
    for search in record["searches"]:
        family = families(search["family"])
        size = int(round(len(search["layout_ids"][0]) ** 0.5))
        base = fb.FAMILY_ROWS[record["base_row"]]
        settings = {f"ties_{o}": replace(base, name=f"ties_{o}", ties=o).settings() for o in search["orders"]}
        sub = fb.family_folder(folder, family, size)
        hashes = migrate_run_folder(sub, family, settings, int(search["budget"]), search["layout_ids"], identity_map)
        for order, found in search["orders"].items():
            old, new = hashes[f"ties_{order}"]
            if found["config_hash"] not in (old, new):
                raise SystemExit(f"{folder}/search.json: {family.name}'s order {order} records hash "
                                 f"{found['config_hash']}, neither {old} nor {new}")
            found["config_hash"] = new
        _remember(rows, sub, hashes)
        print(f"{sub}: {len(hashes)} orders at task family {family.name!r}'s identity")
    text = json.dumps(record, indent=1, sort_keys=True) + "\n"
    if (folder / "search.json").read_text() != text:
        write_text_atomic(folder / "search.json", text)


def _remember(rows: dict[str, dict[str, list[str]]], folder: Path, hashes: dict[str, tuple[str | None, str]]) -> None:
    """Record a published folder's old -> new hashes (a row whose old hash is known: kept from an earlier run)."""
    key = published_key(folder)
    if key is None:
        return
    known = rows.setdefault(key, {})
    for row, (old, new) in hashes.items():
        if old is not None:
            known[row] = [old, new]
        elif row in known and known[row][1] != new:
            raise SystemExit(f"{folder}: row {row!r} was recorded as {known[row]}; its hash today is {new}")


if __name__ == "__main__":
    raise SystemExit(main())
