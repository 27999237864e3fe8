"""The format of a families tuned-baselines record, checked before anything in it is used.

A record (``tune-baselines --family``'s output, the shipped
``gan_transfer/benchmark/tuned_family_baselines.json``, a user's ``--tuned-record``) is JSON that anyone may have
edited. :func:`check_family_record` checks every search in it, not only the one a run reads, so a damaged record
fails with a ``ValueError`` naming the file, the search and the field before any work: before a benchmark row or a
search runs, and before ``tune-baselines --family --record R`` merges its search into ``R`` (it used to fail only
when writing, after the whole search). What is checked is what a reader uses: each search's family (a
:meth:`~gan_transfer.families.base.TaskFamily.describe` object), size, budget and every baseline kind's chosen
settings, each a known Q-learning setting within the range the agents accept
(:mod:`gan_transfer.hyperparameters`); one search per (family, size, budget). This module needs nothing but the
standard library and the package's numpy-only validators.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Mapping
from types import MappingProxyType
from typing import Any

from gan_transfer import hyperparameters as hp
from gan_transfer.benchmark.specs import Q_OVERRIDE_KEYS
from gan_transfer.benchmark.tuned import BASELINE_KINDS

FAMILY_TUNED_FORMAT = "gan_transfer.tuned_family_baselines"
FAMILY_TUNED_FORMAT_VERSION = 1
#: the largest size and budget a search may name (the families' sides are at most a few dozen cells; the budget is
#: the engine's own bound)
MAX_SIZE = 1024
MAX_BUDGET = hp.MAX_TIMESTEPS
#: each chosen setting's check: the one the agents and engines apply to it
SETTING_CHECKS: Mapping[str, Callable[[Any, str], Any]] = MappingProxyType({
    "learning_rate": hp.check_learning_rate, "gamma": hp.check_gamma,
    "exploration_initial_eps": hp.check_epsilon, "exploration_final_eps": hp.check_epsilon,
    "exploration_fraction": hp.check_fraction, "failure_penalty": hp.check_failure_penalty,
    "q_init_value": hp.check_q_value, "ucb_bonus": hp.check_ucb_bonus})
#: the settings a kind's chosen entry must hold: a tuned row's label names them
REQUIRED_SETTINGS: Mapping[str, tuple[str, ...]] = MappingProxyType(
    {"vanilla": (), "optimistic": ("q_init_value",), "ucb": ("ucb_bonus",)})

assert set(SETTING_CHECKS) == set(Q_OVERRIDE_KEYS), "every settable key has its check"


def search_key(search: Mapping[str, Any]) -> tuple[str, int, int]:
    """A checked search's key: its family (as canonical JSON), size and budget."""
    return json.dumps(search["family"], sort_keys=True, default=str), search["size"], search["budget"]


def _count(value: Any, where: str, field: str, maximum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or not 1 <= value <= maximum:
        raise ValueError(f"{where}: {field!r} is {value!r}; expected an integer in [1, {maximum:,}]")
    return value


def check_settings(value: Any, where: str, kind: str) -> None:
    """A baseline kind's chosen settings: known Q-learning settings, each in the range the agents accept, the kind's
    own present (:data:`REQUIRED_SETTINGS`); a ``ValueError`` naming ``where`` and the setting."""
    if not isinstance(value, dict):
        raise ValueError(f"{where}: the {kind} kind's chosen 'settings' is {type(value).__name__}; expected an "
                         "object of Q-learning settings")
    unknown = sorted(str(k) for k in value if k not in SETTING_CHECKS)
    if unknown:
        raise ValueError(f"{where}: the {kind} kind's chosen settings {unknown} are not Q-learning settings; "
                         f"expected among {list(Q_OVERRIDE_KEYS)}")
    missing = [k for k in REQUIRED_SETTINGS[kind] if k not in value]
    if missing:
        raise ValueError(f"{where}: the {kind} kind's chosen settings lack {missing}")
    for key, v in value.items():
        if callable(v):  # never from JSON; kept out of check_learning_rate's schedule branch all the same
            raise ValueError(f"{where}: {kind} setting {key} is not a number")
        try:
            SETTING_CHECKS[key](v, f"{kind} setting {key}")
        except ValueError as err:
            raise ValueError(f"{where}: {err}") from None


def check_search(search: Any, where: str) -> dict[str, Any]:
    """One search of a record, checked where a reader uses it.

    :param search: the parsed search.
    :param where: how errors name it (``"R.json: search 2"``).
    :return: the search.
    :raises ValueError: naming the field.
    """
    if not isinstance(search, dict):
        raise ValueError(f"{where} is {type(search).__name__}; expected an object")
    for field in ("family", "size", "budget", "baseline_kinds"):
        if field not in search:
            raise ValueError(f"{where} has no {field!r}")
    family = search["family"]
    if not isinstance(family, dict) or not isinstance(family.get("family"), str):
        raise ValueError(f"{where}: 'family' is {type(family).__name__}; expected the family's describe() object "
                         "(with its name under 'family')")
    if "family_name" in search and not isinstance(search["family_name"], str):
        raise ValueError(f"{where}: 'family_name' is {search['family_name']!r}; expected a string")
    _count(search["size"], where, "size", MAX_SIZE)
    _count(search["budget"], where, "budget", MAX_BUDGET)
    kinds = search["baseline_kinds"]
    if not isinstance(kinds, dict):
        raise ValueError(f"{where}: 'baseline_kinds' is {type(kinds).__name__}; expected an object keyed by kind")
    if sorted(kinds) != sorted(BASELINE_KINDS):
        raise ValueError(f"{where}: 'baseline_kinds' holds {sorted(map(str, kinds))}; expected "
                         f"{sorted(BASELINE_KINDS)} (tune-baselines --family searches every kind)")
    for kind in BASELINE_KINDS:
        entry = kinds[kind]
        chosen = entry.get("chosen") if isinstance(entry, dict) else None
        if not isinstance(chosen, dict):
            raise ValueError(f"{where}: the {kind} kind has no 'chosen' object")
        if not isinstance(chosen.get("name"), str):
            raise ValueError(f"{where}: the {kind} kind's chosen 'name' is {chosen.get('name')!r}; expected a string")
        check_settings(chosen.get("settings"), where, kind)
    return search


def check_family_record(rec: Any, source: str) -> dict[str, Any]:
    """A parsed families tuned-baselines record, every search checked (:func:`check_search`).

    :param rec: the parsed JSON.
    :param source: the file, named in every error.
    :return: the record.
    :raises ValueError: another format or version, ``searches`` not a list, a damaged search (its index and field
        named) or two searches of one family, size and budget.
    """
    if not isinstance(rec, dict) or rec.get("format") != FAMILY_TUNED_FORMAT \
            or rec.get("format_version") != FAMILY_TUNED_FORMAT_VERSION or not isinstance(rec.get("searches"), list):
        raise ValueError(f"{source}: not a families tuned-baselines record ({FAMILY_TUNED_FORMAT!r} version "
                         f"{FAMILY_TUNED_FORMAT_VERSION} with a list 'searches')")
    seen: dict[tuple[str, int, int], int] = {}
    for i, search in enumerate(rec["searches"]):
        key = search_key(check_search(search, f"{source}: search {i}"))
        if key in seen:
            raise ValueError(f"{source}: searches {seen[key]} and {i} are both of task family "
                             f"{search['family']['family']!r} at {key[1]}x{key[1]} and {key[2]:,} timesteps")
        seen[key] = i
    return rec
