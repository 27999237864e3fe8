"""The families cross-check: the SB3 agent on a family's real env against the engine, paired, at mid-learning."""

from __future__ import annotations

import json

import numpy as np
import pytest

from gan_transfer.benchmark import families_crosscheck as fcc
from gan_transfer.benchmark.families import EXAMPLE_FAMILY, held_out_layouts, resolve_family, resolved_rows
from gan_transfer.benchmark.methods import engine_settings
from gan_transfer.benchmark.tune_family import tuned_row
from gan_transfer.families import exact

#: the tiny case: the example family at 4x4 (FrozenLake's fast env), 5 layouts x 2 seeds
SIZE, LAYOUTS, SEEDS = 4, 5, 2


@pytest.fixture(scope="module")
def lake():
    family = resolve_family(EXAMPLE_FAMILY)
    layouts = held_out_layouts(family, SIZE, LAYOUTS)
    return family, layouts, exact.optimal_value(family.exact_model(layouts), "success")


def test_agent_gets_every_setting_of_the_row_tuned_ones_included(lake):
    family = lake[0]
    rows = resolved_rows(family, SIZE, 1000, ["vanilla", "ucb", "prior"])
    name, kwargs = fcc.agent_for_row(family, SIZE, rows["vanilla"], 500)
    engine = engine_settings(rows["vanilla"].spec)
    assert name == "QLearning" and kwargs["learning_rate"] == engine["learning_rate"]
    assert kwargs["gamma"] == engine["gamma"] and kwargs["exploration"] == "epsilon"
    tuned = tuned_row(rows["vanilla"], {"learning_rate": 0.37, "exploration_fraction": 0.25})
    assert fcc.agent_for_row(family, SIZE, tuned, 500)[1]["learning_rate"] == 0.37
    assert fcc.agent_for_row(family, SIZE, tuned, 500)[1]["exploration_fraction"] == 0.25
    assert fcc.agent_for_row(family, SIZE, rows["ucb"], 500)[1]["exploration"] == "ucb"
    name, kwargs = fcc.agent_for_row(family, SIZE, rows["prior"], 50)  # the example's prior: by its path
    assert name == "GANQLearning" and kwargs["prior"].endswith("family_ClusteredLake")
    assert kwargs["exploration_initial_eps"] == kwargs["exploration_final_eps"] == 0.05
    minigrid = resolve_family("LavaCrossingS9N2")
    shipped = resolved_rows(minigrid, 9, 1000, ["prior"])["prior"]
    assert fcc.agent_for_row(minigrid, 9, shipped, 50)[1]["prior"] == "conditional"
    with pytest.raises(ValueError, match="no SB3 agent counterpart"):
        fcc.agent_for_row(family, SIZE, resolved_rows(family, SIZE, 1000, ["psrl"])["psrl"], 50)


def test_pairing_layout_by_layout_and_seed_by_seed(lake):
    family, layouts, _ = lake
    row = resolved_rows(family, SIZE, 1000, ["optimistic"])["optimistic"]
    engine = fcc.engine_final_success(family, row, layouts[:2], [0, 3], 200)
    assert engine[1, 1] == fcc.engine_final_success(family, row, [layouts[1]], [3], 200)[0, 0]
    agent = fcc.agent_final_success(family, SIZE, row, layouts[:2], [0, 3], 100)
    assert agent.shape == (2, 2)
    assert agent[1, 0] == fcc.agent_final_success(family, SIZE, row, [layouts[1]], [0], 100)[0, 0]
    assert agent[0, 1] == fcc.agent_final_success(family, SIZE, row, [layouts[0]], [3], 100)[0, 0]


def test_budget_is_mid_learning_and_chosen_on_other_seeds(lake, monkeypatch):
    family, layouts, optimum = lake
    row = resolved_rows(family, SIZE, 1000, ["optimistic"])["optimistic"]
    seen = []
    real = fcc.engine_final_success
    monkeypatch.setattr(fcc, "engine_final_success", lambda f, r, lay, seeds, b: seen.append(list(seeds)) or
                        real(f, r, lay, seeds, b))
    budget, found = fcc.mid_learning_budget(family, row, layouts, SEEDS, (200, 2000, 100_000), optimum)
    assert budget == 200 and fcc.MID_LEARNING[0] <= found[budget] <= fcc.MID_LEARNING[1]
    assert all(s >= fcc.LADDER_SEED_OFFSET for seeds in seen for s in seeds)
    assert found[2000] > fcc.MID_LEARNING[1] and 100_000 not in found  # stops once past the window
    none, found = fcc.mid_learning_budget(family, row, layouts, SEEDS, (1,), optimum)
    assert none is None and found[1] < fcc.MID_LEARNING[0]


def _wrong_agent(monkeypatch):
    """The agent built with a setting the row does not have: greedy from zeros (it never leaves the start)."""
    real = fcc.agent_for_row

    def wrong(*args, **kwargs):
        name, settings = real(*args, **kwargs)
        return name, {**settings, "exploration_initial_eps": 0.0, "exploration_final_eps": 0.0, "q_init": "zeros"}
    monkeypatch.setattr(fcc, "agent_for_row", wrong)


def test_agreement_and_a_mismatched_setting_detected(lake, monkeypatch):
    family = lake[0]
    rows = resolved_rows(family, SIZE, 1000, ["optimistic"])
    ladder = {"optimistic": (200, 500)}
    (good,) = fcc.cross_check_family(family, SIZE, rows, LAYOUTS, SEEDS, ladders=ladder, n_boot=500)
    assert good.check.n_runs == 10 and good.check.decided and good.passed and good.verdict == "agree"
    assert 0.2 <= good.check.engine.mean() and good.budget in (200, 500)
    _wrong_agent(monkeypatch)
    (bad,) = fcc.cross_check_family(family, SIZE, rows, LAYOUTS, SEEDS, ladders=ladder, n_boot=500)
    assert bad.budget == good.budget and np.array_equal(bad.check.engine, good.check.engine)
    assert not bad.passed and bad.verdict.startswith("DISAGREE")


@pytest.mark.slow
def test_cli_writes_the_table_and_raw_runs_and_fails_on_a_disagreement(tmp_path, monkeypatch, capsys):
    from gan_transfer.cli import main

    args = ["benchmark", "--preset", "families", "--cross-check", "5", "--seeds", "2", "--family", EXAMPLE_FAMILY,
            "--sizes", "4", "--methods", "optimistic", "--quiet", "--out", str(tmp_path)]
    assert main(args) == 0
    out = capsys.readouterr().out
    assert "ClusteredLake 4x4 | optimistic" in out and "agree" in out
    folder = tmp_path / "crosscheck"
    summary = json.loads((folder / "crosscheck.json").read_text())
    (check,) = summary["checks"]
    assert check["budget"] in check["ladder"] or str(check["budget"]) in check["ladder"]
    assert check["paired_runs"] == 10 and check["passed"] and check["settings"]["learn"]
    lines = (folder / "runs.csv").read_text().splitlines()
    assert lines[0].startswith("family,size,row,budget,layout_id,seed") and len(lines) == 11
    assert "| ClusteredLake 4x4 | optimistic |" in (folder / "crosscheck.md").read_text()
    _wrong_agent(monkeypatch)
    assert main(args) == 1
    assert "FAILED for ClusteredLake 4x4 optimistic" in capsys.readouterr().out


def test_bad_input_refused_before_any_work(tmp_path):
    from gan_transfer.cli import main

    with pytest.raises(ValueError, match=r"no SB3 agent counterpart"):
        fcc.run_families_crosscheck(out=tmp_path, families=[EXAMPLE_FAMILY], sizes=[4], rows=("psrl",))
    with pytest.raises(ValueError, match="at least 10 paired runs"):
        fcc.run_families_crosscheck(out=tmp_path, families=[EXAMPLE_FAMILY], sizes=[4], rows=("ucb",), n_layouts=3,
                                    seeds=2)
    with pytest.raises(ValueError, match="row 'prior' needs a layout prior of task family 'FrozenLake'"):
        fcc.run_families_crosscheck(out=tmp_path, families=["FrozenLake"], sizes=[4], rows=("prior",))
    assert not (tmp_path / "crosscheck").exists()
    assert main(["benchmark", "--preset", "families", "--cross-check", "5", "--n-maps", "3",
                 "--out", str(tmp_path)]) != 0


def test_one_run_serves_the_ladder_only_where_the_budget_changes_nothing(lake):
    family, layouts, _ = lake
    rows = resolved_rows(family, SIZE, 1000, ["ucb", "optimistic", "prior"])
    assert fcc.budget_free(rows["ucb"]) and fcc.budget_free(rows["prior"]) and not fcc.budget_free(rows["optimistic"])
    from gan_transfer.benchmark.families import run_row

    long = run_row(family, rows["ucb"], layouts[:2], [5], np.array([100, 300]))[5]["success"][:, 0]
    np.testing.assert_array_equal(long, fcc.engine_final_success(family, rows["ucb"], layouts[:2], [5], 100)[:, 0])
