"""The format of a FrozenLake tuned-baselines record, checked in full before anything in it is used.

A record (``tune-baselines``'s output, the shipped ``gan_transfer/benchmark/tuned_baselines.json``, a user's
``benchmark --tuned-record``) is JSON that anyone may have edited. :func:`check_tuned_record` checks it as strictly
as :mod:`gan_transfer.benchmark.family_record` checks a families record: the top level's keys and types, and every
search, not only the one a run reads, so a damaged record fails with a ``ValueError`` naming the file, the search
and the field before any work (before a benchmark row runs, and before ``tune-baselines --record R`` searches).
What is checked is every field the package writes: a search's size (a map side the package accepts), budget,
evaluation interval, step limit, seeds, validation maps (map ids of its size: ``S``, ``F``, ``H``, ``G``), the
optimum's mean (a success probability), its timing and command, and each baseline kind's chosen settings (known
Q-learning settings within the ranges the agents accept,
:func:`gan_transfer.benchmark.family_record.check_settings`), its candidates, grid and inherited settings; one search
per (size, budget); no field the format does not have. This module needs nothing but the standard library and the
package's numpy-only validators.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

from gan_transfer.argtypes import MAX_MAP_SIZE
from gan_transfer.benchmark.family_record import MAX_BUDGET, check_settings
from gan_transfer.benchmark.tuned import BASELINE_KINDS, RECORD_KINDS_KEY, TUNED_FORMAT, TUNED_FORMAT_VERSION

#: the most searches, seeds and validation maps a record may hold (the shipped one has 6 searches of 2 seeds and 10
#: maps; these bound what a reader iterates over, far beyond any search's)
MAX_SEARCHES, MAX_SEEDS, MAX_MAPS = 10_000, 100_000, 100_000
#: the longest step limit of an episode (the env's own for 64x64 maps is 25 x 64 = 1,600)
MAX_STEPS = 10**9
#: the top level's fields: required, and those ``tune-baselines`` also writes
TOP_REQUIRED, TOP_OPTIONAL = ("format", "format_version", "searches"), ("package_version", "rule", "fixed", "inherited")
#: a search's fields: required (what a reader uses), and those ``tune-baselines`` also writes
SEARCH_REQUIRED = ("size", "budget", RECORD_KINDS_KEY)
SEARCH_OPTIONAL = ("eval_every", "max_steps", "seeds", "maps", "optimum_mean", "command", "seconds")
#: a baseline kind's entry: required, and the search's own account of it
KIND_REQUIRED, KIND_OPTIONAL = ("chosen",), ("candidates", "grid", "inherited", "failed")
_MAP_LETTERS = frozenset("SFHG")


def _integer(value: Any, where: str, field: str, low: int, high: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or not low <= value <= high:
        raise ValueError(f"{where}: field {field!r} is {_short(value)}; expected an integer in [{low:,}, {high:,}]")
    return value


def _number(value: Any, where: str, field: str, low: float, high: float) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) \
            or not low <= value <= high:
        raise ValueError(f"{where}: field {field!r} is {_short(value)}; expected a finite number in [{low}, {high}]")
    return float(value)


def _string(value: Any, where: str, field: str, longest: int = 100_000) -> str:
    if not isinstance(value, str) or len(value) > longest:
        raise ValueError(f"{where}: field {field!r} is {_short(value)}; expected a string of at most {longest:,} "
                         "characters")
    return value


def _object(value: Any, where: str, field: str) -> dict[str, Any]:
    if not isinstance(value, dict):
        raise ValueError(f"{where}: field {field!r} is {type(value).__name__}; expected an object")
    return value


def _list(value: Any, where: str, field: str, most: int) -> list[Any]:
    if not isinstance(value, list) or len(value) > most:
        raise ValueError(f"{where}: field {field!r} is {_short(value)}; expected a list of at most {most:,} items")
    return value


def _keys(value: Mapping[str, Any], where: str, required: tuple[str, ...], optional: tuple[str, ...]) -> None:
    missing = [k for k in required if k not in value]
    if missing:
        raise ValueError(f"{where} has no field {missing[0]!r}")
    unknown = sorted(str(k) for k in value if k not in required + optional)
    if unknown:
        raise ValueError(f"{where} has fields {unknown[:5]} that the format does not have; expected among "
                         f"{list(required + optional)}")


def _short(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def _kind(entry: Any, where: str, kind: str) -> None:
    """One baseline kind's entry of a search."""
    here = f"{where}: kind {kind!r}"
    _keys(_object(entry, where, f"{RECORD_KINDS_KEY}.{kind}"), here, KIND_REQUIRED, KIND_OPTIONAL)
    chosen = _object(entry["chosen"], here, "chosen")
    _keys(chosen, f"{here}: 'chosen'", ("name", "settings"), ())
    _string(chosen["name"], here, "chosen.name", 256)
    check_settings(chosen["settings"], where, kind)
    for i, cand in enumerate(_list(entry.get("candidates", []), here, "candidates", MAX_SEARCHES)):
        if not isinstance(cand, dict) or not isinstance(cand.get("name"), str) \
                or not isinstance(cand.get("settings"), dict):
            raise ValueError(f"{here}: candidate {i} is {_short(cand)}; expected an object with a 'name' and its "
                             "'settings'")
    for i, bad in enumerate(_list(entry.get("failed", []), here, "failed", MAX_SEARCHES)):
        if not isinstance(bad, dict) or not isinstance(bad.get("name"), str) or not isinstance(bad.get("error"), str):
            raise ValueError(f"{here}: failed candidate {i} is {_short(bad)}; expected an object with a 'name' and "
                             "its 'error' (a candidate that diverged)")
    for field in ("grid", "inherited"):
        if field in entry:
            _object(entry[field], here, field)


def check_search(search: Any, where: str) -> dict[str, Any]:
    """One search of a record, every field checked (module docs).

    :param search: the parsed search.
    :param where: how errors name it (``"R.json: search 2"``).
    :return: the search.
    :raises ValueError: naming ``where`` and the field.
    """
    if not isinstance(search, dict):
        raise ValueError(f"{where} is {type(search).__name__}; expected an object")
    _keys(search, where, SEARCH_REQUIRED, SEARCH_OPTIONAL)
    size = _integer(search["size"], where, "size", 2, MAX_MAP_SIZE)
    budget = _integer(search["budget"], where, "budget", 1, MAX_BUDGET)
    if "eval_every" in search:
        _integer(search["eval_every"], where, "eval_every", 1, budget)
    if "max_steps" in search:
        _integer(search["max_steps"], where, "max_steps", 1, MAX_STEPS)
    for i, seed in enumerate(_list(search.get("seeds", []), where, "seeds", MAX_SEEDS)):
        _integer(seed, where, f"seeds[{i}]", 0, 2**63 - 1)
    if "maps" in search:
        maps = _object(search["maps"], where, "maps")
        _keys(maps, f"{where}: 'maps'", ("map_ids",), ("source",))
        if "source" in maps:
            _string(maps["source"], where, "maps.source")
        for i, m in enumerate(_list(maps["map_ids"], where, "maps.map_ids", MAX_MAPS)):
            if not isinstance(m, str) or len(m) != size * size or not set(m) <= _MAP_LETTERS:
                raise ValueError(f"{where}: field 'maps.map_ids[{i}]' is {_short(m)}; expected the id of a "
                                 f"{size}x{size} map ({size * size} letters of S, F, H, G)")
    if "optimum_mean" in search:
        _number(search["optimum_mean"], where, "optimum_mean", 0.0, 1.0)
    if "seconds" in search:
        _number(search["seconds"], where, "seconds", 0.0, math.inf)
    if "command" in search:
        _string(search["command"], where, "command")
    kinds = _object(search[RECORD_KINDS_KEY], where, RECORD_KINDS_KEY)
    if sorted(map(str, kinds)) != sorted(BASELINE_KINDS):
        raise ValueError(f"{where}: field {RECORD_KINDS_KEY!r} holds the kinds {sorted(map(str, kinds))}; expected "
                         f"{sorted(BASELINE_KINDS)} (tune-baselines searches every kind)")
    for kind in BASELINE_KINDS:
        _kind(kinds[kind], where, kind)
    return search


def check_tuned_record(rec: Any, source: str) -> dict[str, Any]:
    """A parsed FrozenLake tuned-baselines record, every search checked (:func:`check_search`).

    :param rec: the parsed JSON.
    :param source: the file, named in every error.
    :return: the record.
    :raises ValueError: another format or version, a missing, mistyped or unknown field (its search's index and
        the field named), or two searches of one (size, budget).
    """
    if not isinstance(rec, dict):
        raise ValueError(f"{source}: a tuned-baselines record is a JSON object, not {type(rec).__name__}")
    if rec.get("format") != TUNED_FORMAT or rec.get("format_version") != TUNED_FORMAT_VERSION:
        raise ValueError(f"{source}: format {_short(rec.get('format'))} version {_short(rec.get('format_version'))}; "
                         f"expected {TUNED_FORMAT!r} version {TUNED_FORMAT_VERSION}")
    _keys(rec, source, TOP_REQUIRED, TOP_OPTIONAL)
    if "package_version" in rec:
        _string(rec["package_version"], source, "package_version", 64)
    if "rule" in rec:
        _string(rec["rule"], source, "rule")
    for field in ("fixed", "inherited"):
        if field in rec:
            _object(rec[field], source, field)
    seen: dict[tuple[int, int], int] = {}
    for i, search in enumerate(_list(rec["searches"], source, "searches", MAX_SEARCHES)):
        check_search(search, f"{source}: search {i}")
        key = (search["size"], search["budget"])
        if key in seen:
            raise ValueError(f"{source}: searches {seen[key]} and {i} are both of {key[0]}x{key[0]} maps at "
                             f"{key[1]:,} timesteps")
        seen[key] = i
    return rec
