"""Tests of the per-size search of the prior-free baselines (``gan-transfer tune-baselines``): the grid, the
validation maps, the rule, the record's round trip and the refusal of an untuned (size, budget)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from gan_transfer.benchmark.priors import load_slot
from gan_transfer.benchmark.scale import PRIOR_4X4, SCALE_PLAN
from gan_transfer.benchmark.specs import METHOD_SPECS
from gan_transfer.benchmark.tune_q import (
    FAMILY_ROWS,
    candidates,
    choose,
    default_grid,
    parse_grid,
    run_tune_q,
    validation_maps,
)
from gan_transfer.benchmark.tuned import FAMILIES, TUNED_FORMAT, read_tuned_record, tuned_settings
from gan_transfer.envs.map_sets import map_set
from gan_transfer.envs.maps import map_id

pytestmark = pytest.mark.usefixtures("one_torch_thread")

needs_rows = pytest.mark.skipif(not all(r in METHOD_SPECS for r in FAMILY_ROWS.values()),
                                reason="the benchmark's *_sized rows are not defined yet")
#: a tiny search: 2 + 1 + 1 candidates on 2 maps x 1 seed x 1k timesteps, sizes 4 and 5
TINY_GRID = {"vanilla": {"learning_rate": [0.1, 0.5]}, "optimistic": {"q_init_value": [1.0]},
             "ucb": {"ucb_bonus": [0.1]}}


def test_the_default_grids_and_their_order() -> None:
    small, large = default_grid(10), default_grid(12)
    assert small["vanilla"] == {"learning_rate": (0.1, 0.3, 0.5), "exploration_fraction": (0.5, 0.2, 0.8)}
    assert large["vanilla"]["gamma"] == (0.99, 0.995) and "gamma" not in small["vanilla"]
    vanilla = candidates("vanilla", small["vanilla"])
    # the grid's order, QLearning's defaults first: the order that breaks ties within noise
    assert [c.name for c in vanilla[:4]] == ["vanilla_lr0p1_frac0p5", "vanilla_lr0p1_frac0p2", "vanilla_lr0p1_frac0p8",
                                            "vanilla_lr0p3_frac0p5"]
    first = dict(vanilla[0].settings)
    assert first["exploration_initial_eps"] == 1.0 and first["exploration_final_eps"] == 0.05
    assert first["gamma"] == 0.99 and first["learning_rate"] == 0.1
    optimistic = candidates("optimistic", small["optimistic"], {"learning_rate": 0.3, "gamma": 0.995})
    assert [dict(c.settings)["q_init_value"] for c in optimistic] == [1.0, 0.5, 0.1, 0.03]
    assert {dict(c.settings)["learning_rate"] for c in optimistic} == {0.3}


def test_a_bad_grid_is_refused() -> None:
    assert parse_grid('{"ucb": {"ucb_bonus": [0.2]}}', 8)["ucb"] == {"ucb_bonus": (0.2,)}
    assert parse_grid(None, 8) == default_grid(8)
    for bad, match in (('{"sarsa": {"x": [1]}}', "unknown families"), ('{"ucb": {"ucb_bonus": []}}', "distinct"),
                       ('{"ucb": {"ucb_bonus": [0.1, 0.1]}}', "distinct"), ('{"ucb": {"ucb_bonus": [-1]}}', "finite"),
                       ('{"ucb": {}}', "non-empty")):
        with pytest.raises(ValueError, match=match):
            parse_grid(bad, 8)


def test_the_rule_takes_the_first_candidate_within_noise_of_the_lowest() -> None:
    rng = np.random.default_rng(0)
    base = rng.uniform(5, 10, size=(10, 2))
    noise = [n - n.mean() for n in rng.normal(0, 1.0, size=(2, *base.shape))]
    # candidate 1 is lowest, candidate 0 is within noise of it (0.2 above), candidate 2 is clearly worse
    noisy = [base + 0.2 + noise[0], base + noise[1], base + 5.0]
    chosen, diffs = choose(noisy)
    assert int(np.argmin([r.mean() for r in noisy])) == 1 and chosen == 0
    assert diffs[2].low > 0
    # a clear winner is taken even when it comes last in the grid
    clear = [base + 3.0, base + 2.0, base]
    assert choose(clear)[0] == 2
    # never better on any run and worse on some: its interval starts at 0, which is not a tie
    worse = base.copy()
    worse[0] += 4.0
    assert choose([worse, base])[0] == 1


def test_validation_maps_are_never_test_maps() -> None:
    prior = load_slot(PRIOR_4X4, "conditional_4x4", "conditional")
    maps, source = validation_maps(4, 10, prior)
    ids = {map_id(m) for m in maps}
    assert len(ids) == 10 and ids <= set(prior.val_map_ids)
    assert not ids & set(prior.test_map_ids) and "validation maps" in source
    assert validation_maps(4, 10, prior)[0] == maps  # a fixed subset
    six, _ = validation_maps(6, 5)
    assert six == map_set(6, "validation", 5)
    assert not {map_id(m) for m in six} & {map_id(m) for m in map_set(6, "test", SCALE_PLAN[6].n_maps)}
    with pytest.raises(ValueError, match="validation maps"):
        validation_maps(4, 10_000, prior)


def _record(path: Path, size: int, budget: int) -> None:
    settings = {"learning_rate": 0.3, "gamma": 0.99, "exploration_initial_eps": 1.0, "exploration_final_eps": 0.05,
                "exploration_fraction": 0.2, "failure_penalty": 0.0}
    own = {"vanilla": {}, "optimistic": {"q_init_value": 0.5}, "ucb": {"ucb_bonus": 0.01}}
    fams = {f: {"chosen": {"name": f, "settings": {**settings, **own[f]}}, "candidates": []} for f in FAMILIES}
    path.write_text(json.dumps({"format": TUNED_FORMAT, "format_version": 1,
                                "searches": [{"size": size, "budget": budget, "families": fams}]}))


def test_tuned_settings_are_read_for_their_size_and_budget_only(tmp_path: Path) -> None:
    path = tmp_path / "tuned.json"
    _record(path, 8, 100_000)
    got = tuned_settings("ucb", 8, 100_000, record=path)
    assert got["ucb_bonus"] == 0.01 and "q_init_value" not in got and got["learning_rate"] == 0.3
    got["learning_rate"] = 9.0  # a fresh dict each call
    assert tuned_settings("ucb", 8, 100_000, record=path)["learning_rate"] == 0.3
    with pytest.raises(ValueError, match=r"not tuned for 8x8 maps at 50,000 timesteps.*tune-baselines --sizes 8"):
        tuned_settings("vanilla", 8, 50_000, record=path)
    with pytest.raises(ValueError, match="not tuned for 6x6"):
        tuned_settings("vanilla", 6, 100_000, record=path)
    with pytest.raises(ValueError, match="unknown baseline kind"):
        tuned_settings("sarsa", 8, 100_000, record=path)
    with pytest.raises(ValueError, match="no tuned-baselines record"):
        tuned_settings("vanilla", 8, 100_000, record=tmp_path / "missing.json")
    path.write_text(json.dumps({"format": "something else"}))
    with pytest.raises(ValueError, match="expected 'gan_transfer.tuned_baselines'"):
        read_tuned_record(path)


@needs_rows
def test_a_tiny_search_round_trips_through_the_record_and_resumes(tmp_path: Path) -> None:
    record = tmp_path / "tuned.json"
    args = dict(sizes=(4, 5), budget=1000, eval_every=500, n_maps=2, seeds=1, grid=TINY_GRID, work=tmp_path / "work",
                record=record)
    first = run_tune_q(**args)
    assert len(first.computed) == 2 * 4 and not first.reused
    rec = read_tuned_record(record)
    assert [(s["size"], s["budget"]) for s in rec["searches"]] == [(4, 1000), (5, 1000)]
    search = rec["searches"][1]
    assert len(search["maps"]["map_ids"]) == 2 and search["max_steps"] == 125
    vanilla = search["families"]["vanilla"]
    assert [c["name"] for c in vanilla["candidates"]] == ["vanilla_lr0p1", "vanilla_lr0p5"]
    chosen = tuned_settings("vanilla", 5, 1000, record=record)
    assert chosen == vanilla["chosen"]["settings"]
    assert {c["name"] for c in vanilla["candidates"]} >= {vanilla["chosen"]["name"]}
    # optimistic takes the chosen Q-learning's learning rate
    assert tuned_settings("optimistic", 5, 1000, record=record)["learning_rate"] == chosen["learning_rate"]
    text = record.read_text()
    again = run_tune_q(**args)  # every run reused, the same record
    assert not again.computed and len(again.reused) == 8 and record.read_text() == text
    run_tune_q(**{**args, "sizes": (5,), "budget": 500})  # another budget is added, the others kept
    assert [(s["size"], s["budget"]) for s in read_tuned_record(record)["searches"]] == [(4, 1000), (5, 500),
                                                                                       (5, 1000)]
