"""The prior-free baselines tuned on a task family's validation layouts, per family, size and budget.

``gan-transfer tune-baselines --family NAME`` (:func:`run_tune_family`) searches each baseline kind (epsilon-greedy
Q-learning, optimistic initial values, UCB; :data:`~gan_transfer.benchmark.tuned.BASELINE_KINDS`) on the family's
*validation* layouts with the grids, fixed settings, inheritance and choice rule of FrozenLake's search
(:mod:`gan_transfer.benchmark.tune_q`: :data:`~gan_transfer.benchmark.tune_q.BASE_GRID`,
:data:`~gan_transfer.benchmark.tune_q.FIXED`, :data:`~gan_transfer.benchmark.tune_q.INHERITED`,
:func:`~gan_transfer.benchmark.tune_q.choose`), each candidate scored by the families benchmark's regret of the exact
success (:func:`gan_transfer.benchmark.families_report.run_regret`). A family too small for three sets (unsplit)
is tuned on all of its layouts, which are also its test layouts: the record says so (``"split": false``).

The record (default ``runs/tune_baselines/tuned_family_baselines.json``) is a file of its own, keyed by family (its
:meth:`~gan_transfer.families.base.TaskFamily.describe`), size and budget; FrozenLake's record
(:data:`~gan_transfer.benchmark.tuned.RECORD`) is never written by it. A search of the same key is replaced, the
others are kept: the record is read, merged and written under its folder's lock (:mod:`gan_transfer.locking`), so
two searches of two families into one record both survive; a second search of the same family, size and budget
fails at once on its work folder's lock. Candidate runs are kept in ``<work>/<family>_<size>_T<budget>/`` so an
interrupted search resumes.
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from gan_transfer.benchmark.families import (
    FAMILY_ROWS,
    FamilyRow,
    config_hash,
    evaluation_grid,
    resolve_family,
    result_path,
    reusable_row_result,
    row_expect,
    run_row,
    write_row_result,
)
from gan_transfer.benchmark.families_report import run_regret
from gan_transfer.benchmark.family_record import (
    FAMILY_TUNED_FORMAT,
    FAMILY_TUNED_FORMAT_VERSION,
    check_family_record,
    search_key,
)
from gan_transfer.benchmark.tune_q import INHERITED, RULE, candidates, choose, parse_grid
from gan_transfer.benchmark.tuned import BASELINE_KINDS
from gan_transfer.families import exact
from gan_transfer.families.base import TaskFamily, layout_id
from gan_transfer.locking import lock_folder
from gan_transfer.outputs import check_output_dir, check_output_file, write_text_atomic

#: where the record goes by default
DEFAULT_RECORD = Path("runs") / "tune_baselines" / "tuned_family_baselines.json"
#: seconds a search waits for another process to finish writing the record (a write takes milliseconds)
RECORD_LOCK_WAIT = 120.0
#: the families benchmark row of each baseline kind
KIND_ROWS: Mapping[str, str] = {"vanilla": "vanilla", "optimistic": "optimistic", "ucb": "ucb"}
#: fixed settings the record flags as never searched: UCB's initial value is a knob of its exploration (the bonus
#: wears off against it), searched for the optimistic kind only
FLAGGED_FIXED: Mapping[str, tuple[str, ...]] = {"ucb": ("q_init_value",)}


def grid_edge_flags(kind: str, found: Mapping[str, Any],
                    vanilla: Mapping[str, Any] | None = None) -> dict[str, str]:
    """Which chosen settings of a kind's search lie at an edge of their grid, are inherited from such a choice, or
    are fixed where they could have been searched (:data:`FLAGGED_FIXED`): a choice at an edge may be better still
    outside the grid.

    Reads only what a record holds (its ``grid``, ``inherited`` and ``chosen``), so it serves the shipped records too.

    :param kind: the baseline kind (``vanilla``, ``optimistic``, ``ucb``).
    :param found: the kind's search (a record's ``baseline_kinds[kind]``).
    :param vanilla: the Q-learning search of the same record, whose flags the inherited settings carry.
    :return: ``{setting: why}``, empty when every choice lies inside its grid.
    """
    from gan_transfer.benchmark.tune_q import FIXED

    chosen = found["chosen"]["settings"]
    out: dict[str, str] = {}
    for key, values in found["grid"].items():
        values = sorted(float(v) for v in values)
        if len(values) < 2 or key not in chosen:  # one value: fixed, not chosen
            continue
        if float(chosen[key]) == values[0]:
            out[key] = f"the smallest of its grid {values}"
        elif float(chosen[key]) == values[-1]:
            out[key] = f"the largest of its grid {values}"
    if vanilla is not None and kind != "vanilla":
        inherited = grid_edge_flags("vanilla", vanilla)
        for key in found.get("inherited", {}):
            if key in inherited:
                out[key] = f"inherited from Q-learning's choice, {inherited[key]}"
    for key in FLAGGED_FIXED.get(kind, ()):
        value = chosen.get(key, FIXED[kind].get(key))
        out[key] = f"fixed at {value}, never searched"
    return out


def validation_layouts(family: TaskFamily, size: int, n: int) -> tuple[list[tuple[str, ...]], bool]:
    """The layouts the search runs on: ``n`` of the validation set, or all of an unsplit family's.

    :return: ``(layouts, split)``.
    """
    if not family.is_split(size):
        return list(family.layout_set(size, "all", 0)), False
    return list(family.layout_set(size, "validation", n)), True


def read_family_record(path: str | os.PathLike) -> dict[str, Any]:
    """A family tuning record, every search checked (an empty one when the file does not exist).

    :raises ValueError: a damaged record (:func:`~gan_transfer.benchmark.family_record.check_family_record`),
        naming the file, the search and the field.
    """
    from gan_transfer.jsonio import read_json

    path = Path(path)
    if not path.exists():
        return {"format": FAMILY_TUNED_FORMAT, "format_version": FAMILY_TUNED_FORMAT_VERSION, "searches": []}
    return check_family_record(read_json(path, "families tuned-baselines record", max_bytes=16 << 20), str(path))


def find_family_search(record: str | os.PathLike, family: TaskFamily, size: int,
                       budget: int) -> dict[str, Any] | None:
    """A family tuning record's search of this family (its describe(), or a legacy identity of it), size and
    budget, or ``None`` when the record holds no search of the family's name at that size and budget.

    :raises ValueError: the record holds a search of the family's name, size and budget made for another identity
        of it (another version, other parameters or layouts), naming both: never silently ignored, which would
        leave the learning rows untuned.
    """
    from gan_transfer.families.identity import check_identity, same_family

    searches = _searches_of(read_family_record(record), family.name, size, budget)
    exact = [s for s in searches if s["family"] == family.describe()]
    legacy = [s for s in searches if same_family(s["family"], family)]
    if exact or legacy:
        return (exact or legacy)[0]
    if searches:  # of the family's name, size and budget, but another identity of it
        check_identity(searches[0]["family"], family, f"the search of {family.name} {size}x{size} T={budget:,} in "
                       f"{record}")
    return None


def _searches_of(rec: Mapping[str, Any], name: str, size: int, budget: int) -> list[dict[str, Any]]:
    """A checked record's searches of a family's name, size and budget (under any identity)."""
    return [s for s in rec["searches"]
            if s["family"].get("family") == name and s["size"] == int(size) and s["budget"] == int(budget)]


def holds_search(record: str | os.PathLike, family: TaskFamily, size: int, budget: int) -> bool:
    """Whether a family tuning record holds a search of this family (its describe()), size and budget."""
    return find_family_search(record, family, size, budget) is not None


def family_tuned_settings(record: str | os.PathLike, family: TaskFamily, kind: str, size: int,
                          budget: int) -> dict[str, Any]:
    """The settings chosen for one baseline kind on one family, size and budget.

    :raises ValueError: an unknown kind, a damaged record, or a key the record holds no search of (naming the
        command to run).
    """
    if kind not in BASELINE_KINDS:
        raise ValueError(f"unknown baseline kind {kind!r}; expected one of {BASELINE_KINDS}")
    search = find_family_search(record, family, size, budget)
    if search is not None:
        return dict(search["baseline_kinds"][kind]["chosen"]["settings"])
    raise ValueError(f"the record {record} holds no search of task family {family.name!r} at {size}x{size} and "
                     f"{budget:,} timesteps; run `gan-transfer tune-baselines "
                     f"--family {family.name} --sizes {size} --budget {budget}`")


def tuned_row(row: FamilyRow, settings: Mapping[str, Any]) -> FamilyRow:
    """A learning row with the given Q-learning settings (its configuration hash covers them)."""
    from dataclasses import replace

    spec = replace(row.spec, q_overrides=tuple(sorted(settings.items())))
    label = _TUNED_LABELS[row.name].format(**settings) if row.name in _TUNED_LABELS else row.label.split(" (")[0]
    return replace(row, spec=spec, label=f"{label} (tuned on validation layouts)")


#: a tuned learning row's label names the value chosen where the untuned one names its default
_TUNED_LABELS: Mapping[str, str] = {"optimistic": "Q-learning from optimistic initial values {q_init_value:g}",
                                    "ucb": "UCB Q-learning, bonus {ucb_bonus:g}"}


def _candidate_row(kind: str, cand: Any) -> FamilyRow:
    from dataclasses import replace

    base = FAMILY_ROWS[KIND_ROWS[kind]]
    return replace(base, name=cand.name, spec=replace(base.spec, name=cand.name, q_overrides=cand.settings))


def _adopt_legacy(work: Path, name: str, seeds: int, family: TaskFamily, row: FamilyRow, budget: int,
                  tgrid: np.ndarray, ids: list[str], chash: str) -> None:
    """Give a candidate's run files made under a legacy identity of the family its hash today (they are reused)."""
    from gan_transfer.benchmark.families import row_hash
    from gan_transfer.benchmark.family_results import read_row_result, rehash_row_result
    from gan_transfer.families.identity import legacy_identities

    paths = [p for p in (result_path(work, name, s) for s in range(seeds)) if p.exists()]
    if not paths:
        return
    olds = [row_hash(o, json.loads(json.dumps(row.settings(), default=str)), budget, tgrid, ids)
            for o in legacy_identities(family)]
    for path in paths:
        try:
            if str(read_row_result(path)["config_hash"]) in olds:
                rehash_row_result(path, olds, chash)
        except ValueError:
            pass  # damaged: reusable_row_result names it and recomputes it


def _search_kind(family: TaskFamily, kind: str, grid: Mapping[str, Sequence[Any]], inherited: Mapping[str, Any],
                 layouts: list, ids: list[str], seeds: int, budget: int, work: Path, opt: np.ndarray,
                 log: Any) -> dict[str, Any]:
    cands = list(candidates(kind, grid, inherited))
    tgrid = evaluation_grid(budget)
    expect = row_expect(family, layouts, ids, tgrid)
    regrets, rows = [], []
    for i, c in enumerate(cands, 1):
        t0 = time.perf_counter()
        row = _candidate_row(kind, c)
        chash = config_hash(family, row, budget, tgrid, ids)
        _adopt_legacy(work, c.name, seeds, family, row, budget, tgrid, ids, chash)
        # a damaged candidate file is recomputed (named in a warning), one of another configuration refused
        per_seed = {s: reusable_row_result(result_path(work, c.name, s), chash, expect) for s in range(seeds)}
        missing = [s for s, r in per_seed.items() if r is None]
        if missing:
            for s, arrays in run_row(family, row, layouts, missing, tgrid).items():
                write_row_result(result_path(work, c.name, s), chash, ids, tgrid, arrays)
                per_seed[s] = arrays
        succ = np.stack([per_seed[s]["success"] for s in range(seeds)], axis=1)  # [M, S, T]
        m = succ.shape[0]
        regret = run_regret(tgrid, succ.reshape(m * seeds, -1), np.repeat(opt, seeds)).reshape(m, seeds)
        regrets.append(regret)
        rows.append({"name": c.name, "searched": dict(c.searched), "settings": dict(c.settings),
                     "regret": round(float(regret.mean()), 6),
                     "final_fraction_of_optimum": round(float((succ[:, :, -1] / opt[:, None]).mean()), 6)})
        if log is not None:
            log(f"{family.name} {len(layouts[0])}x{len(layouts[0])} {kind} candidate {i} of {len(cands)} {c.name}: "
                f"regret {regret.mean():.4f} ({len(missing)} of {seeds} seeds computed, "
                f"{time.perf_counter() - t0:.1f} s)")
    chosen, diffs = choose(regrets)
    for r, d in zip(rows, diffs):
        r["regret_minus_lowest"] = {"mean": round(d.value, 6), "low": round(d.low, 6), "high": round(d.high, 6)}
    return {"grid": {k: list(v) for k, v in grid.items()}, "inherited": dict(inherited),
            "chosen": {"name": cands[chosen].name, "settings": dict(cands[chosen].settings)}, "candidates": rows}


def run_tune_family(family: str | TaskFamily, size: int, budget: int, record: str | os.PathLike = DEFAULT_RECORD,
                    work: str | os.PathLike | None = None, n_layouts: int = 10, seeds: int = 2,
                    grid: str | Mapping[str, Any] | None = None, publish: bool = False,
                    log: Any = None) -> dict[str, Any]:
    """Search every baseline kind on one family at one size and budget; write (or update) the record.

    :param family: a family, a registered name or ``FILE.py:NAME``.
    :param size: the layouts' side.
    :param budget: the timesteps of every run.
    :param record: the record's file (default under ``runs/``).
    :param work: the candidates' runs (default ``<record's folder>/work``).
    :param n_layouts: validation layouts (an unsplit family: all of its layouts).
    :param seeds: seeds per layout.
    :param grid: JSON text or a mapping replacing kinds of the default grid (:func:`~gan_transfer.benchmark.
        tune_q.parse_grid`).
    :param publish: allow the record inside the published results or the package.
    :param log: ``print``-like callable for a line per candidate (:class:`~gan_transfer.progress.ProgressLog`), or
        ``None``.
    :return: the search written.
    """
    from gan_transfer.publishing import check_publish

    family = resolve_family(family)
    size = family.check_size(size)
    for label, value in (("budget", budget), ("n_layouts", n_layouts), ("seeds", seeds)):
        if isinstance(value, bool) or not isinstance(value, int) or value < 1:
            raise ValueError(f"{label} is {value!r}; expected a positive integer")
    record = Path(record)
    check_publish(record, publish, "tuned-baselines record")
    check_output_file(record, "tuned-baselines record")
    rec = read_family_record(record)  # a damaged record fails before any work
    grids = parse_grid(grid, size)
    layouts, split = validation_layouts(family, size, n_layouts)
    ids = [layout_id(x) for x in layouts]
    work_dir = check_output_dir(Path(work) if work is not None else record.parent / "work", "tuning work folder")
    work_dir = work_dir / f"{family.name}_{size}_T{budget}"
    opt = exact.optimal_value(family.exact_model(layouts), "success")
    with lock_folder(work_dir, "tuning work folder"):  # one search per family, size and budget: a second fails at once
        kinds: dict[str, Any] = {"vanilla": _search_kind(family, "vanilla", grids["vanilla"], {}, layouts, ids,
                                                         seeds, budget, work_dir, opt, log)}
        for kind in BASELINE_KINDS[1:]:
            inherited = {k: kinds["vanilla"]["chosen"]["settings"][k] for k in INHERITED[kind]}
            kinds[kind] = _search_kind(family, kind, grids[kind], inherited, layouts, ids, seeds, budget, work_dir,
                                       opt, log)
    for kind, found in kinds.items():  # a choice at a grid's edge is said in the record (it may lie outside)
        found["at_grid_edge"] = grid_edge_flags(kind, found, kinds["vanilla"])
    desc = family.describe()
    search = {"family": desc, "family_name": family.name, "size": size, "budget": budget, "split": split,
              "layouts": "the family's validation set" if split else
              "all of the family's layouts (unsplit: they are also its test layouts)",
              "layout_ids": ids, "seeds": seeds, "rule": RULE, "baseline_kinds": kinds}
    # read, merge and write under the record folder's lock: a search another process wrote meanwhile is kept
    with lock_folder(record.parent, "tuned-baselines record folder", wait=RECORD_LOCK_WAIT):
        rec = read_family_record(record)  # checked again: another process may have written it meanwhile
        from gan_transfer.families.identity import same_family

        replaced = [s for s in _searches_of(rec, family.name, size, budget) if same_family(s["family"], family)]
        rec["searches"] = [*(s for s in rec["searches"] if search_key(s) != search_key(search)
                             and not any(s is r for r in replaced)), search]  # a legacy identity's search too
        write_text_atomic(record, json.dumps(rec, indent=1, sort_keys=True, default=str) + "\n")
    return search


def default_budget(family: TaskFamily, size: int) -> int:
    """The families preset's budget of a family at a size (:data:`~gan_transfer.benchmark.families.FAMILIES_PRESET`).

    :raises ValueError: a family and size the preset does not hold (pass a budget).
    """
    from gan_transfer.benchmark.families import FAMILIES_PRESET

    for e in FAMILIES_PRESET.entries:
        if e.family.split(":")[-1] == family.name and e.size == size:
            return e.timesteps
    raise ValueError(f"the families preset holds no budget of task family {family.name!r} at {size}x{size}: pass "
                     "--budget")


def run_from_args(args: Any) -> int:
    """``gan-transfer tune-baselines --family NAME``: every size given (default the family's), then the choices."""
    if args.eval_every is not None or args.prior_4x4 is not None:
        raise ValueError("--eval-every and --prior-4x4 do not apply to --family (the families benchmark's grid, the "
                         "family's own validation layouts)")
    family = resolve_family(args.family)
    from gan_transfer.progress import ProgressLog

    record = Path(args.record) if args.record is not None else DEFAULT_RECORD
    sizes = list(args.sizes or family.sizes)
    log = ProgressLog("tune-baselines", enabled=not args.quiet)
    for k, size in enumerate(sizes, 1):
        budget = args.budget or default_budget(family, size)
        log(f"{family.name} {size}x{size} (size {k} of {len(sizes)}), {budget:,} timesteps: "
            f"{', '.join(BASELINE_KINDS)} searched in turn")
        search = run_tune_family(family, size, budget, record, args.work, args.n_maps, args.seeds, args.grid,
                                 args.publish, log=log)
        where = "validation layouts" if search["split"] else "all layouts (unsplit)"
        for kind, found in search["baseline_kinds"].items():
            edges = "".join(f"; {k} {v}" for k, v in found["at_grid_edge"].items())
            print(f"{family.name} {size}x{size} T={budget:,} on {len(search['layout_ids'])} {where}: {kind} -> "
                  f"{found['chosen']['name']}{edges}")
    print(f"record   {record}")
    return 0
