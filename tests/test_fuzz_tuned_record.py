"""Tampered FrozenLake tuned-baselines records: a clear error naming the file and the field, never a traceback,
before any work.

Each case is one edit of a good record (the shipped record's 8x8 search at 100k timesteps). It is read three ways:
by the API (:func:`~gan_transfer.benchmark.tuned.read_tuned_record` and
:func:`~gan_transfer.benchmark.tuned.tuned_settings`), by ``benchmark --methods vanilla_sized --tuned-record R`` and
by ``tune-baselines --record R``, which must refuse it before its search runs (no work folder made, the record
untouched, within seconds).
"""

from __future__ import annotations

import copy
import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
from cli_checks import unclear_error

from gan_transfer.benchmark.tuned import RECORD, read_tuned_record, tuned_settings
from gan_transfer.cli import main

SIZE, BUDGET = 8, 100_000


def _good() -> dict[str, Any]:
    rec = json.loads(RECORD.read_text())
    return {**rec, "searches": [next(s for s in rec["searches"] if s["size"] == SIZE and s["budget"] == BUDGET)]}


def _search(rec: dict) -> dict:
    return rec["searches"][0]


def _chosen(kind: str) -> Callable[[dict], dict]:
    return lambda rec: _search(rec)["families"][kind]["chosen"]


def _setting(kind: str, key: str, value: Any) -> Callable[[dict], None]:
    return lambda rec: _chosen(kind)(rec)["settings"].__setitem__(key, value)


def _set(field: str, value: Any) -> Callable[[dict], None]:
    return lambda rec: _search(rec).__setitem__(field, value)


def _drop(field: str) -> Callable[[dict], None]:
    return lambda rec: _search(rec).pop(field)


def _kind(kind: str, field: str, value: Any) -> Callable[[dict], None]:
    return lambda rec: _search(rec)["families"][kind].__setitem__(field, value)


def _map(index: int, value: Any) -> Callable[[dict], None]:
    return lambda rec: _search(rec)["maps"]["map_ids"].__setitem__(index, value)


def _dup(rec: dict) -> None:
    rec["searches"].append(copy.deepcopy(_search(rec)))


#: (case, an edit of the parsed record or the file's whole text, what the error must say)
CASES: list[tuple[str, Callable[[dict], Any] | str | bytes, str]] = [
    ("chosen_missing", lambda r: _search(r)["families"]["vanilla"].pop("chosen"), "has no field 'chosen'"),
    ("chosen_missing_ucb", lambda r: _search(r)["families"]["ucb"].pop("chosen"), "kind 'ucb' has no field 'chosen'"),
    ("chosen_string", _kind("optimistic", "chosen", "x"), "field 'chosen' is str"),
    ("chosen_null", _kind("vanilla", "chosen", None), "field 'chosen' is NoneType"),
    ("chosen_extra_field", lambda r: _chosen("vanilla")(r).__setitem__("why", 1), "that the format does not have"),
    ("kind_string", lambda r: _search(r)["families"].__setitem__("vanilla", "x"), "'families.vanilla' is str"),
    ("kind_extra_field", _kind("ucb", "notes", []), "['notes'] that the format does not have"),
    ("settings_missing", lambda r: _chosen("vanilla")(r).pop("settings"), "has no field 'settings'"),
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
    ("eps_big", _setting("vanilla", "exploration_final_eps", 2), "exploration_final_eps is 2"),
    ("eps_object", _setting("ucb", "exploration_initial_eps", {"a": 1}), "expected a number"),
    ("penalty_huge", _setting("vanilla", "failure_penalty", 1e300), "failure_penalty is 1e+300"),
    ("q_init_huge", _setting("optimistic", "q_init_value", 1e7), "q_init_value is 10000000.0"),
    ("q_init_missing", lambda r: _chosen("optimistic")(r)["settings"].pop("q_init_value"), "lack ['q_init_value']"),
    ("ucb_bonus_missing", lambda r: _chosen("ucb")(r)["settings"].pop("ucb_bonus"), "lack ['ucb_bonus']"),
    ("ucb_bonus_negative", _setting("ucb", "ucb_bonus", -0.1), "ucb_bonus is -0.1"),
    ("chosen_name_missing", lambda r: _chosen("vanilla")(r).pop("name"), "has no field 'name'"),
    ("chosen_name_int", lambda r: _chosen("ucb")(r).__setitem__("name", 5), "'chosen.name' is 5"),
    ("candidates_string", _kind("vanilla", "candidates", "all"), "'candidates' is 'all'"),
    ("candidate_nameless", _kind("vanilla", "candidates", [{"settings": {}}]), "candidate 0 is"),
    ("failed_string", _kind("vanilla", "failed", "lr 0.5"), "'failed' is"),
    ("failed_errorless", _kind("vanilla", "failed", [{"name": "vanilla_lr0p5"}]), "failed candidate 0 is"),
    ("grid_list", _kind("ucb", "grid", [1, 2]), "'grid' is list"),
    ("kind_missing", lambda r: _search(r)["families"].pop("ucb"), "expected ['optimistic', 'ucb', 'vanilla']"),
    ("kind_extra", lambda r: _search(r)["families"].__setitem__("greedy", {}), "holds the kinds ['greedy'"),
    ("kinds_string", _set("families", "vanilla"), "'families' is str"),
    ("kinds_list", _set("families", []), "'families' is list"),
    ("kinds_missing", _drop("families"), "has no field 'families'"),
    ("search_string", lambda r: r.__setitem__("searches", ["a search"]), "search 0 is str"),
    ("search_null", lambda r: r.__setitem__("searches", [None]), "search 0 is NoneType"),
    ("search_list", lambda r: r.__setitem__("searches", [[]]), "search 0 is list"),
    ("searches_hold_a_string", lambda r: r["searches"].append("x"), "search 1 is str"),
    ("search_extra_field", _set("family", "FrozenLake"), "['family'] that the format does not have"),
    ("size_null", _set("size", None), "'size' is None"),
    ("size_string", _set("size", "8"), "'size' is '8'"),
    ("size_float", _set("size", 8.0), "'size' is 8.0"),
    ("size_one", _set("size", 1), "'size' is 1"),
    ("size_bool", _set("size", True), "'size' is True"),
    ("size_huge", _set("size", 10**30), "'size' is 1000000000000000000000000000000"),
    ("size_missing", _drop("size"), "has no field 'size'"),
    ("budget_null", _set("budget", None), "'budget' is None"),
    ("budget_string", _set("budget", "100000"), "'budget' is '100000'"),
    ("budget_zero", _set("budget", 0), "'budget' is 0"),
    ("budget_missing", _drop("budget"), "has no field 'budget'"),
    ("eval_every_over_budget", _set("eval_every", 10**6), "'eval_every' is 1000000"),
    ("max_steps_negative", _set("max_steps", -1), "'max_steps' is -1"),
    ("seeds_string", _set("seeds", "0,1"), "'seeds' is '0,1'"),
    ("seed_negative", _set("seeds", [0, -1]), "'seeds[1]' is -1"),
    ("maps_list", _set("maps", ["SFFF"]), "'maps' is list"),
    ("map_ids_missing", lambda r: _search(r)["maps"].pop("map_ids"), "has no field 'map_ids'"),
    ("map_id_short", _map(0, "SFFG"), "'maps.map_ids[0]' is 'SFFG'"),
    ("map_id_letters", _map(1, "S" + "X" * 62 + "G"), "'maps.map_ids[1]'"),
    ("map_id_int", _map(0, 7), "'maps.map_ids[0]' is 7"),
    ("optimum_over_one", _set("optimum_mean", 1.5), "'optimum_mean' is 1.5"),
    ("optimum_string", _set("optimum_mean", "0.5"), "'optimum_mean' is '0.5'"),
    ("seconds_negative", _set("seconds", -3), "'seconds' is -3"),
    ("command_list", _set("command", ["gan-transfer"]), "'command' is ['gan-transfer']"),
    ("duplicate_search", _dup, "searches 0 and 1 are both of 8x8 maps at 100,000 timesteps"),
    ("searches_string", lambda r: r.__setitem__("searches", "all"), "'searches' is 'all'"),
    ("searches_object", lambda r: r.__setitem__("searches", {}), "'searches' is {}"),
    ("searches_missing", lambda r: r.pop("searches"), "has no field 'searches'"),
    ("top_extra_field", lambda r: r.__setitem__("code", "x.py:Y"), "['code'] that the format does not have"),
    ("rule_number", lambda r: r.__setitem__("rule", 3), "'rule' is 3"),
    ("fixed_list", lambda r: r.__setitem__("fixed", []), "'fixed' is list"),
    ("format_other", lambda r: r.__setitem__("format", "gan_transfer.tuned_family_baselines"), "expected "
     "'gan_transfer.tuned_baselines' version 1"),
    ("format_version", lambda r: r.__setitem__("format_version", 2), "version 2"),
    ("top_level_list", '[{"format": "gan_transfer.tuned_baselines"}]', "must hold a JSON dict"),
    ("truncated", "{\"format\": ", "not valid JSON"),
    ("nan", '{"format": "gan_transfer.tuned_baselines", "format_version": 1, "searches": [NaN]}', "NaN"),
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
    assert tuned_settings("ucb", SIZE, BUDGET, record=path) == tuned_settings("ucb", SIZE, BUDGET)


@pytest.mark.parametrize(("name", "edit", "pattern"), CASES, ids=[c[0] for c in CASES])
def test_the_api_refuses_a_tampered_record_naming_it(name: str, edit: Any, pattern: str, tmp_path: Path) -> None:
    path = _write(tmp_path / f"{name}.json", edit)
    with pytest.raises(ValueError, match=str(path)) as err:
        read_tuned_record(path)
    assert pattern in str(err.value)
    with pytest.raises(ValueError, match=str(path)):
        tuned_settings("vanilla", SIZE, BUDGET, record=path)


def test_the_commands_refuse_a_tampered_record_before_any_work(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    failures = []
    for name, edit, pattern in CASES:
        path = _write(tmp_path / f"{name}.json", edit)
        before = path.read_bytes()
        bench = ["benchmark", "--methods", "vanilla_sized", "--n-maps", "1", "--seeds", "1",
                 "--timesteps", "1000", "--tuned-record", str(path), "--out", str(tmp_path / "bench")]
        tune = ["tune-baselines", "--sizes", str(SIZE), "--budget", "10000", "--n-maps", "1", "--seeds", "1",
                "--record", str(path), "--work", str(tmp_path / "work"), "--quiet"]
        for argv in (bench, tune):
            bad = unclear_error(main, argv, pattern, capsys)
            if bad is not None:
                failures.append((name, argv[0], *bad))
        assert path.read_bytes() == before
    assert not failures, failures
    assert not (tmp_path / "bench").exists() and not (tmp_path / "work").exists()
