"""The prior-free baselines' settings tuned for each map size and budget, read from their search's record.

``gan-transfer tune-baselines`` (:func:`gan_transfer.benchmark.tune_q.run_tune_q`) searches each *baseline kind*
(:data:`BASELINE_KINDS`: epsilon-greedy Q-learning, optimistic initial values, a UCB-style bonus) on validation
maps for each (size, budget) and writes the search to a record (by default
``runs/tune_baselines/tuned_baselines.json``; the shipped one, :data:`RECORD`, package data, only with
``--publish``). :func:`tuned_settings` reads the setting chosen there; the benchmark's ``*_sized`` rows take
their Q-learning settings from :data:`RECORD`, or from a user's record (``benchmark --tuned-record PATH``), so
every tuned baseline is tuned for the budget it runs at. (A baseline kind is not a *task family*, the generator
of layouts of :mod:`gan_transfer.families`; the record's JSON keeps its key ``"families"`` for the kinds, so
records written before the rename read unchanged. A task family's own search is
:mod:`gan_transfer.benchmark.tune_family`.)
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

#: the kinds of prior-free baseline, named as the benchmark's rows are (``<kind>_sized``)
BASELINE_KINDS = ("vanilla", "optimistic", "ucb")
#: the former name of :data:`BASELINE_KINDS` (kept for callers)
FAMILIES = BASELINE_KINDS
#: the record's key of a search's baseline kinds (its name before the rename: the file format is unchanged)
RECORD_KINDS_KEY = "families"
#: the shipped record of the search
RECORD = Path(__file__).resolve().with_name("tuned_baselines.json")
TUNED_FORMAT = "gan_transfer.tuned_baselines"
TUNED_FORMAT_VERSION = 1
#: the command that writes the record (the lead's full search; see the record's own ``command``)
SEARCH_COMMAND = "gan-transfer tune-baselines"

_CACHE: dict[tuple[str, int], dict[str, Any]] = {}


def read_tuned_record(path: str | os.PathLike | None = None) -> dict[str, Any]:
    """The search's record, every field checked (:func:`gan_transfer.benchmark.tuned_record.check_tuned_record`;
    read once per file version).

    :param path: the record (default :data:`RECORD`).
    :return: the record.
    :raises ValueError: missing, unreadable, or not a record of this format (the file and field named).
    """
    from gan_transfer.jsonio import read_json

    path = Path(path) if path is not None else RECORD
    if not path.is_file():
        raise ValueError(f"no tuned-baselines record at {path}: run `{SEARCH_COMMAND}` to search the baselines' "
                         "settings on validation maps")
    key = (str(path.resolve()), path.stat().st_mtime_ns)
    if key not in _CACHE:
        from gan_transfer.benchmark.tuned_record import check_tuned_record

        rec = check_tuned_record(read_json(path, "tuned-baselines record", max_bytes=16 << 20), str(path))
        _CACHE.clear()
        _CACHE[key] = rec
    return _CACHE[key]


def find_search(record: Mapping[str, Any], size: int, budget: int) -> dict[str, Any] | None:
    """The record's search of one (size, budget), or ``None``."""
    for s in record["searches"]:
        if int(s.get("size", -1)) == int(size) and int(s.get("budget", -1)) == int(budget):
            return s
    return None


def tuned_settings(family: str, size: int, budget: int, record: str | os.PathLike | None = None) -> dict[str, Any]:
    """The Q-learning settings chosen for one baseline kind at one map size and budget.

    :param family: the baseline kind, one of :data:`BASELINE_KINDS` (the argument keeps its former name).
    :param size: the map side.
    :param budget: the timesteps of every run.
    :param record: the record (default :data:`RECORD`, the shipped one).
    :return: a fresh dict: ``learning_rate``, ``gamma``, ``exploration_initial_eps``,
        ``exploration_final_eps``, ``exploration_fraction``, ``failure_penalty``, and the kind's own
        (``q_init_value``, ``ucb_bonus``).
    :raises ValueError: an unknown kind, or a (size, budget) the record holds no search of.
    """
    if family not in BASELINE_KINDS:
        raise ValueError(f"unknown baseline kind {family!r}; expected one of {BASELINE_KINDS}")
    rec = read_tuned_record(record)
    search = find_search(rec, size, budget)
    if search is None:
        tuned = sorted((int(s["size"]), int(s["budget"])) for s in rec["searches"])
        raise ValueError(f"the {family} baseline is not tuned for {size}x{size} maps at {budget:,} timesteps; the "
                         f"record {record or RECORD} holds (size, budget) {tuned}. Run `{SEARCH_COMMAND} --sizes "
                         f"{size} --budget {budget}` to search it on validation maps")
    chosen = (search.get(RECORD_KINDS_KEY) or {}).get(family, {}).get("chosen")
    if not isinstance(chosen, dict):
        raise ValueError(f"the record's search of {size}x{size} at {budget:,} timesteps did not tune the {family} "
                         "baseline")
    return dict(chosen["settings"])
