"""Move results, tuned records and layout priors made under a family's legacy identity to its identity today.

Until family versions (:mod:`gan_transfer.families.identity`), a family's identity held its source file's sha256,
so every configuration hash, tuned record, dataset and prior of a family changed with any edit of its file. The
identity is now explicit; this module rewrites what was made under a legacy identity the family still has
(:func:`~gan_transfer.families.identity.legacy_identities`) and leaves everything else alone:

- :func:`migrate_family_folder`: a families results folder (``<out>/<family>_<size>/``): each row's hash is
  recomputed from what ``config.json`` records (its settings, the budget, the grid, the layouts) under the legacy
  identity, which must give the stored hash, and under the identity today; the run files of the row get the new
  hash (:func:`~gan_transfer.benchmark.family_results.rehash_row_result`, their arrays unchanged), then
  ``config.json`` gets the new identity and hashes. A resumed run does this itself
  (:func:`~gan_transfer.benchmark.families.run_family`);
- :func:`migrate_tune_folder`: a tuning search's candidate runs (``<work>/<family>_<size>_T<budget>/runs``), each
  candidate's hash recomputed from its record's grid and inherited settings;
- :func:`migrate_run_folder`: run files whose rows a script's record names with their settings (the yardstick's
  tie-order search, ``benchmarks/search_yardstick_ties.py``);
- :func:`migrate_family_record` and :func:`migrate_prior_metadata`: a families tuned-baselines record's searches and
  a layout prior's ``family_describe`` (its tensors, and so its ``tensors_sha256``, are untouched).

Every step is idempotent: what already carries the identity today is left as it is, so a rerun (after more run
files were added under the legacy identity) migrates only those. Anything of another identity is a ``ValueError``
naming both identities, before the folder's files are touched.
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from gan_transfer.families.base import TaskFamily
from gan_transfer.families.identity import MIGRATE_COMMAND, legacy_identities, read_identity_map
from gan_transfer.outputs import write_text_atomic

#: ``{row: (old hash or None, new hash)}`` of one migrated folder
HashMap = dict[str, tuple[str | None, str]]


def _canon(value: Any) -> str:
    return json.dumps(value, sort_keys=True, default=str)


def legacy_for(stored: Any, family: TaskFamily, identity_map: Mapping[str, Any] | None,
               what: str) -> list[dict[str, Any]]:
    """The legacy identities of a family, with the stored one checked to be one of them or its identity today.

    :raises ValueError: naming both identities when the stored one is neither.
    """
    legacy = legacy_identities(family, identity_map)
    known = {_canon(family.describe()), *(_canon(o) for o in legacy)}
    if _canon(stored) not in known:
        raise ValueError(f"{what} was made for task family identity {_canon(stored)}, which is neither task family "
                         f"{family.name!r}'s identity today ({_canon(family.describe())}) nor a legacy one of it: "
                         "it cannot be migrated (another family, other parameters, or a source that changed since)")
    return legacy


def _paired_old(family: TaskFamily, identity_map: Mapping[str, Any] | None) -> list[dict[str, Any]]:
    """The legacy identities the map pairs with the family's identity today (the published ones)."""
    pairs = (identity_map if identity_map is not None else read_identity_map())["identities"]
    current = _canon(family.describe())
    return [p["old"] for p in pairs if _canon(p["new"]) == current]


def _row_hashes(family: TaskFamily, legacy: Sequence[Mapping[str, Any]], settings: Mapping[str, Any],
                timesteps: int, grid: Sequence[int], ids: Sequence[str]) -> tuple[list[str], str]:
    from gan_transfer.benchmark.families import row_hash

    return ([row_hash(o, settings, timesteps, grid, ids) for o in legacy],
            row_hash(family.describe(), settings, timesteps, grid, ids))


def _rehash_files(runs: Path, plan: Sequence[tuple[str, Sequence[str], str]]) -> int:
    """Rewrite the run files of each ``(row, legacy hashes, new hash)``, every file checked before any is rewritten."""
    import numpy as np

    from gan_transfer.benchmark.family_results import read_row_result, rehash_row_result

    todo = []
    for row, olds, new in plan:
        for path in sorted(runs.glob(f"{row}__seed*.npz")):
            if path.stem.rpartition("__seed")[0] != row or not path.stem.rpartition("__seed")[2].isdigit():
                continue
            stored = str(np.asarray(read_row_result(path)["config_hash"]))
            if stored not in (new, *olds):
                raise ValueError(f"result file {str(path)!r} carries configuration hash {stored}, neither its row's "
                                 f"hash today ({new}) nor a legacy one ({', '.join(olds) or 'none'})")
            if stored != new:
                todo.append((path, olds, new))
    return sum(rehash_row_result(path, olds, new) for path, olds, new in todo)


def migrate_family_folder(folder: str | os.PathLike, family: TaskFamily,
                          identity_map: Mapping[str, Any] | None = None, log: Any = None) -> HashMap:
    """Migrate one families results folder (module docs); a folder already migrated is left as it is.

    :param folder: ``<out>/<family>_<size>`` (its ``config.json`` and ``runs/``).
    :param family: its family.
    :param identity_map: the identity map (default :data:`~gan_transfer.families.identity.MAP_FILE`'s).
    :param log: ``print``-like callable for one line, or ``None``.
    :return: ``{row: (old hash, new hash)}``; the old one is ``None`` for a row that never had a legacy hash.
    :raises ValueError: a config of another identity, or a row whose recorded settings do not give its stored
        hash (a damaged config), or a run file of another configuration, all before any file is rewritten.
    """
    from gan_transfer.benchmark.family_results import MAX_CONFIG_BYTES, _config_problem
    from gan_transfer.jsonio import read_json

    folder = Path(folder)
    path = folder / "config.json"
    config = read_json(path, "families config", max_bytes=MAX_CONFIG_BYTES, expect=None)
    problem = _config_problem(config)
    if problem is not None:
        raise ValueError(f"families config {str(path)!r} is damaged: {problem}")
    legacy = legacy_for(config["family"], family, identity_map, f"families config {str(path)!r}")
    paired = {_canon(o) for o in _paired_old(family, identity_map)}
    out: HashMap = {}
    plan = []
    for name, row in config["rows"].items():
        if not isinstance(row.get("settings"), dict):
            raise ValueError(f"families config {str(path)!r}: row {name!r} records no settings; its hash cannot be "
                             "recomputed")
        olds, new = _row_hashes(family, legacy, row["settings"], config["timesteps"], config["grid"],
                                config["layout_ids"])
        stored = row["config_hash"]
        if stored not in (new, *olds):
            raise ValueError(f"families config {str(path)!r}: row {name!r} records hash {stored}, which its recorded "
                             "settings give under no identity of the family (today's or a legacy one): damaged")
        old = stored if stored != new else next((h for o, h in zip(legacy, olds) if _canon(o) in paired), None)
        out[name] = (old, new)
        plan.append((name, olds, new))
    changed = _rehash_files(folder / "runs", plan)
    migrated = {**config, "family": family.describe(),
                "rows": {name: {**row, "config_hash": out[name][1]} for name, row in config["rows"].items()}}
    if _canon(migrated) != _canon(config):
        write_text_atomic(path, json.dumps(migrated, indent=2, sort_keys=True, default=str) + "\n")
        changed += 1
    if log is not None and changed:
        log(f"{folder}: migrated to task family {family.name!r}'s identity today ({changed} files rewritten; "
            f"{MIGRATE_COMMAND} does the same for a folder not resumed)")
    return out


def migrate_tune_folder(folder: str | os.PathLike, family: TaskFamily, search: Mapping[str, Any],
                        identity_map: Mapping[str, Any] | None = None) -> HashMap:
    """Migrate a tuning search's candidate runs (``<work>/<family>_<size>_T<budget>``) of a record's search.

    :param folder: the search's work folder (its ``runs/``).
    :param family: its family.
    :param search: the record's search (its layouts, budget and every kind's grid and inherited settings), under
        either identity.
    :return: ``{candidate: (old hash, new hash)}``.
    :raises ValueError: as :func:`migrate_family_folder`.
    """
    from gan_transfer.benchmark.tune_family import _candidate_row
    from gan_transfer.benchmark.tune_q import candidates, parse_grid
    from gan_transfer.benchmark.tuned import BASELINE_KINDS

    folder = Path(folder)
    legacy_for(search["family"], family, identity_map, f"the tuning search of {folder}")
    default = parse_grid(None, int(search["size"]))
    rows = {}
    for kind in BASELINE_KINDS:
        found = search["baseline_kinds"][kind]
        # the record's JSON sorts the grid's keys; a candidate's name follows the grid's own order (the default's)
        order = [k for k in default[kind] if k in found["grid"]] + sorted(set(found["grid"]) - set(default[kind]))
        for cand in candidates(kind, {k: found["grid"][k] for k in order}, found["inherited"]):
            rows[cand.name] = _candidate_row(kind, cand).settings()
    return migrate_run_folder(folder, family, rows, int(search["budget"]), search["layout_ids"], identity_map)


def migrate_run_folder(folder: str | os.PathLike, family: TaskFamily, rows: Mapping[str, Mapping[str, Any]],
                       timesteps: int, ids: Sequence[str], identity_map: Mapping[str, Any] | None = None) -> HashMap:
    """Migrate a folder of run files whose rows a script's record names (``<folder>/runs/<row>__seed<k>.npz``, no
    ``config.json``), each row's hashes recomputed from its settings.

    :param folder: the folder.
    :param family: its family.
    :param rows: ``{row: settings}`` (``FamilyRow.settings()``), every row of the folder's files.
    :param timesteps: the runs' budget (the grid is the families benchmark's of it).
    :param ids: the runs' layout ids.
    :return: ``{row: (old hash under the published legacy identity, new hash)}``.
    :raises ValueError: a run file of no row or of another configuration, before any file is rewritten.
    """
    from gan_transfer.benchmark.families import evaluation_grid

    folder = Path(folder)
    legacy = legacy_identities(family, identity_map)
    paired = [o for o in legacy if _canon(o) in {_canon(p) for p in _paired_old(family, identity_map)}]
    grid = [int(t) for t in evaluation_grid(int(timesteps))]
    out: HashMap = {}
    plan = []
    for name, settings in rows.items():
        settings = json.loads(json.dumps(settings, default=str))
        olds, new = _row_hashes(family, legacy, settings, timesteps, grid, ids)
        paired_olds, _ = _row_hashes(family, paired, settings, timesteps, grid, ids)
        out[name] = (paired_olds[0] if paired_olds else None, new)
        plan.append((name, olds, new))
    strays = sorted(p.name for p in (folder / "runs").glob("*.npz") if p.stem.rpartition("__seed")[0] not in out)
    if strays:  # before any file is rewritten
        raise ValueError(f"{folder}: run files of no row of its record: {strays[:5]}")
    _rehash_files(folder / "runs", plan)
    return out


def migrate_family_record(path: str | os.PathLike, resolve: Any,
                          identity_map: Mapping[str, Any] | None = None) -> int:
    """Give every search of a families tuned-baselines record its family's identity today.

    :param path: the record.
    :param resolve: ``name -> TaskFamily`` for each search's family.
    :return: how many searches changed.
    :raises ValueError: a search of another identity (naming both), before the record is rewritten.
    """
    from gan_transfer.benchmark.tune_family import read_family_record

    path = Path(path)
    rec = read_family_record(path)
    changed = 0
    for i, search in enumerate(rec["searches"]):
        family = resolve(search["family"]["family"])
        legacy_for(search["family"], family, identity_map, f"{path}: search {i}")
        if _canon(search["family"]) != _canon(family.describe()):
            search["family"], changed = family.describe(), changed + 1
    if changed:
        write_text_atomic(path, json.dumps(rec, indent=1, sort_keys=True, default=str) + "\n")
    return changed


def migrate_prior_metadata(path: str | os.PathLike, family: TaskFamily,
                           identity_map: Mapping[str, Any] | None = None) -> bool:
    """Give a layout prior's metadata (``<stem>.json``) its family's identity today (``family_describe``).

    :return: whether the file changed.
    :raises ValueError: a prior of another identity (naming both).
    """
    from gan_transfer.jsonio import read_json
    from gan_transfer.prior.checkpoint import MAX_METADATA_BYTES

    path = Path(path)
    meta = read_json(path, "prior metadata", max_bytes=MAX_METADATA_BYTES)
    legacy_for(meta.get("family_describe"), family, identity_map, f"the layout prior {path}")
    if _canon(meta["family_describe"]) == _canon(family.describe()):
        return False
    meta["family_describe"] = family.describe()
    write_text_atomic(path, json.dumps(meta, indent=2, sort_keys=True, allow_nan=False) + "\n")
    return True


def migrate_if_legacy(folder: str | os.PathLike, family: TaskFamily, log: Any = None) -> bool:
    """Migrate a families results folder whose ``config.json`` names a legacy identity of the family (a resumed
    run's first step); a folder of the identity today, of another family or without a config is left as it is
    (:func:`~gan_transfer.benchmark.family_results.check_family_config` judges it next).

    :return: whether it was migrated.
    """
    from gan_transfer.benchmark.family_results import MAX_CONFIG_BYTES
    from gan_transfer.families.identity import is_legacy
    from gan_transfer.jsonio import read_json

    path = Path(folder) / "config.json"
    if not path.is_file():
        return False
    try:
        config = read_json(path, "families config", max_bytes=MAX_CONFIG_BYTES, expect=None)
    except ValueError:
        return False  # damaged: check_family_config names it
    if not isinstance(config, dict) or not is_legacy(config.get("family"), family):
        return False
    migrate_family_folder(folder, family, log=log)
    return True
