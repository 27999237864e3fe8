"""Tampered families tuned-baselines records: a clear error naming the file, never a traceback, before any work.

Each case is one edit of a good record (the shipped record's first search, SimpleCrossingS9N2 9x9 at 100k). It is
read three ways: by the API (:func:`~gan_transfer.benchmark.tune_family.read_family_record` and the families
benchmark's rows), by ``benchmark --preset families --tuned-record R`` and by ``tune-baselines --family --record R``,
which must refuse it before its search runs (no work folder made, the record untouched, within seconds).
"""

from __future__ import annotations

import copy
import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
from cli_checks import unclear_error

from gan_transfer.benchmark.families import SHIPPED_FAMILY_RECORD, resolve_family, resolved_rows
from gan_transfer.benchmark.tune_family import family_tuned_settings, read_family_record
from gan_transfer.cli import main

FAMILY, SIZE, BUDGET = "SimpleCrossingS9N2", 9, 100_000


def _good() -> dict[str, Any]:
    rec = json.loads(SHIPPED_FAMILY_RECORD.read_text())
    search = next(s for s in rec["searches"] if s["family_name"] == FAMILY and s["size"] == SIZE
                  and s["budget"] == BUDGET)
    return {**rec, "searches": [search]}


def _search(rec: dict) -> dict:
    return rec["searches"][0]


def _chosen(kind: str) -> Callable[[dict], dict]:
    return lambda rec: _search(rec)["baseline_kinds"][kind]["chosen"]


def _setting(kind: str, key: str, value: Any) -> Callable[[dict], None]:
    return lambda rec: _chosen(kind)(rec)["settings"].__setitem__(key, value)


def _set(field: str, value: Any) -> Callable[[dict], None]:
    return lambda rec: _search(rec).__setitem__(field, value)


def _drop(field: str) -> Callable[[dict], None]:
    return lambda rec: _search(rec).pop(field)


def _kinds(value: Any) -> Callable[[dict], None]:
    return _set("baseline_kinds", value)


def _dup(rec: dict) -> None:
    rec["searches"].append(copy.deepcopy(_search(rec)))


#: (case, an edit of the parsed record or the file's whole text, what the error must say)
CASES: list[tuple[str, Callable[[dict], Any] | str | bytes, str]] = [
    ("chosen_missing", lambda r: _search(r)["baseline_kinds"]["vanilla"].pop("chosen"), "has no 'chosen'"),
    ("chosen_missing_ucb", lambda r: _search(r)["baseline_kinds"]["ucb"].pop("chosen"), "ucb kind has no 'chosen'"),
    ("chosen_string", lambda r: _search(r)["baseline_kinds"]["optimistic"].__setitem__("chosen", "x"),
     "has no 'chosen'"),
    ("chosen_null", lambda r: _search(r)["baseline_kinds"]["vanilla"].__setitem__("chosen", None), "'chosen'"),
    ("kind_string", lambda r: _search(r)["baseline_kinds"].__setitem__("vanilla", "x"), "'chosen'"),
    ("settings_missing", lambda r: _chosen("vanilla")(r).pop("settings"), "'settings' is NoneType"),
    ("settings_list", lambda r: _chosen("vanilla")(r).__setitem__("settings", [0.1]), "'settings' is list"),
    ("settings_string", lambda r: _chosen("ucb")(r).__setitem__("settings", "lr=1"), "'settings' is str"),
    ("settings_unknown_key", _setting("vanilla", "__class__", 1), "are not Q-learning settings"),
    ("lr_string", _setting("vanilla", "learning_rate", "0.1"), "expected a number"),
    ("lr_null", _setting("vanilla", "learning_rate", None), "learning_rate is None"),
    ("lr_zero", _setting("vanilla", "learning_rate", 0), "learning_rate is 0"),
    ("lr_two", _setting("optimistic", "learning_rate", 2.0), "learning_rate is 2.0"),
    ("lr_list", _setting("vanilla", "learning_rate", [0.1]), "expected a number"),
    ("gamma_big", _setting("vanilla", "gamma", 1.5), "gamma is 1.5"),
    ("gamma_bool", _setting("vanilla", "gamma", True), "expected a number"),
    ("fraction_negative", _setting("vanilla", "exploration_fraction", -1), "exploration_fraction is -1"),
    ("fraction_zero", _setting("vanilla", "exploration_fraction", 0), "exploration_fraction is 0"),
    ("eps_big", _setting("vanilla", "exploration_final_eps", 2), "exploration_final_eps is 2"),
    ("eps_object", _setting("ucb", "exploration_initial_eps", {"a": 1}), "expected a number"),
    ("penalty_huge", _setting("vanilla", "failure_penalty", 1e300), "failure_penalty is 1e+300"),
    ("q_init_huge", _setting("optimistic", "q_init_value", 1e7), "q_init_value is 10000000.0"),
    ("q_init_missing", lambda r: _chosen("optimistic")(r)["settings"].pop("q_init_value"), "lack ['q_init_value']"),
    ("ucb_bonus_missing", lambda r: _chosen("ucb")(r)["settings"].pop("ucb_bonus"), "lack ['ucb_bonus']"),
    ("ucb_bonus_huge", _setting("ucb", "ucb_bonus", 1e3), "ucb_bonus is 1000.0"),
    ("ucb_bonus_string", _setting("ucb", "ucb_bonus", "0.1"), "expected a number"),
    ("ucb_bonus_negative", _setting("ucb", "ucb_bonus", -0.1), "ucb_bonus is -0.1"),
    ("chosen_name_missing", lambda r: _chosen("vanilla")(r).pop("name"), "chosen 'name' is None"),
    ("chosen_name_int", lambda r: _chosen("ucb")(r).__setitem__("name", 5), "chosen 'name' is 5"),
    ("kind_missing", lambda r: _search(r)["baseline_kinds"].pop("ucb"), "expected ['optimistic', 'ucb', 'vanilla']"),
    ("kind_extra", lambda r: _search(r)["baseline_kinds"].__setitem__("greedy", {}), "holds ['greedy'"),
    ("kinds_string", _kinds("vanilla"), "'baseline_kinds' is str"),
    ("kinds_list", _kinds([]), "'baseline_kinds' is list"),
    ("kinds_missing", _drop("baseline_kinds"), "has no 'baseline_kinds'"),
    ("search_string", lambda r: r.__setitem__("searches", ["a search"]), "search 0 is str"),
    ("search_null", lambda r: r.__setitem__("searches", [None]), "search 0 is NoneType"),
    ("search_number", lambda r: r.__setitem__("searches", [7]), "search 0 is int"),
    ("search_list", lambda r: r.__setitem__("searches", [[]]), "search 0 is list"),
    ("searches_hold_a_string", lambda r: r["searches"].append("x"), "search 1 is str"),
    ("size_null", _set("size", None), "'size' is None"),
    ("size_string", _set("size", "9"), "'size' is '9'"),
    ("size_float", _set("size", 9.0), "'size' is 9.0"),
    ("size_zero", _set("size", 0), "'size' is 0"),
    ("size_negative", _set("size", -9), "'size' is -9"),
    ("size_bool", _set("size", True), "'size' is True"),
    ("size_huge", _set("size", 10**30), "'size' is 1000000000000000000000000000000"),
    ("size_missing", _drop("size"), "has no 'size'"),
    ("budget_null", _set("budget", None), "'budget' is None"),
    ("budget_string", _set("budget", "100000"), "'budget' is '100000'"),
    ("budget_zero", _set("budget", 0), "'budget' is 0"),
    ("budget_missing", _drop("budget"), "has no 'budget'"),
    ("family_missing", _drop("family"), "has no 'family'"),
    ("family_string", _set("family", FAMILY), "'family' is str"),
    ("family_nameless", lambda r: _search(r)["family"].pop("family"), "'family' is dict"),
    ("family_name_int", _set("family_name", 3), "'family_name' is 3"),
    ("duplicate_search", _dup, "searches 0 and 1 are both"),
    ("searches_string", lambda r: r.__setitem__("searches", "all"), "with a list 'searches'"),
    ("searches_object", lambda r: r.__setitem__("searches", {}), "with a list 'searches'"),
    ("searches_missing", lambda r: r.pop("searches"), "with a list 'searches'"),
    ("format_other", lambda r: r.__setitem__("format", "gan_transfer.tuned_baselines"), "not a families tuned"),
    ("format_version", lambda r: r.__setitem__("format_version", 2), "not a families tuned"),
    ("top_level_list", '[{"format": "gan_transfer.tuned_family_baselines"}]', "must hold a JSON dict"),
    ("truncated", "{\"format\": ", "not valid JSON"),
    ("nan", '{"format": "gan_transfer.tuned_family_baselines", "format_version": 1, "searches": [NaN]}',
     "NaN"),
    ("empty", "", "not valid JSON"),
    ("binary", b"\xff\xfe\x00garbage", "not UTF-8"),
]


def _write(path: Path, edit: Callable[[dict], Any] | str | bytes) -> Path:
    if isinstance(edit, bytes):
        path.write_bytes(edit)
    elif isinstance(edit, str):
        path.write_text(edit)
    else:
        rec = _good()
        edit(rec)  # in place (what it returns, a popped value, is not the record)
        path.write_text(json.dumps(rec))
    return path


def test_the_suite_holds_at_least_40_cases() -> None:
    assert len(CASES) >= 40 and len({name for name, _, _ in CASES}) == len(CASES)


def test_the_good_record_reads(tmp_path: Path) -> None:
    path = _write(tmp_path / "good.json", lambda rec: None)
    family = resolve_family(FAMILY)
    assert family_tuned_settings(path, family, "ucb", SIZE, BUDGET) == \
        family_tuned_settings(SHIPPED_FAMILY_RECORD, family, "ucb", SIZE, BUDGET)


@pytest.mark.parametrize(("name", "edit", "pattern"), CASES, ids=[c[0] for c in CASES])
def test_the_api_refuses_a_tampered_record_naming_it(name: str, edit: Any, pattern: str, tmp_path: Path) -> None:
    path = _write(tmp_path / f"{name}.json", edit)
    with pytest.raises(ValueError, match=str(path)) as err:
        read_family_record(path)
    assert pattern in str(err.value)
    with pytest.raises(ValueError, match=str(path)):
        resolved_rows(resolve_family(FAMILY), SIZE, BUDGET, ["vanilla"], tuned_record=path)


def test_the_commands_refuse_a_tampered_record_before_any_work(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    failures = []
    for name, edit, pattern in CASES:
        path = _write(tmp_path / f"{name}.json", edit)
        before = path.read_bytes()
        bench = ["benchmark", "--preset", "families", "--family", FAMILY, "--methods", "vanilla", "--n-maps", "1",
                 "--seeds", "1", "--timesteps", "20", "--tuned-record", str(path), "--out", str(tmp_path / "bench")]
        tune = ["tune-baselines", "--family", FAMILY, "--sizes", str(SIZE), "--budget", "20", "--n-maps", "1",
                "--seeds", "1", "--record", str(path), "--work", str(tmp_path / "work"), "--quiet"]
        for argv in (bench, tune):
            bad = unclear_error(main, argv, pattern, capsys)
            if bad is not None:
                failures.append((name, argv[0], *bad))
        assert path.read_bytes() == before
    assert not failures, failures
    assert not (tmp_path / "bench").exists() and not (tmp_path / "work").exists()
