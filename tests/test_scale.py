"""Tests of the ``scale`` benchmark: one benchmark per map size, held-out maps checked by content against the
priors, resume per size, and a cross-size report that states every target."""

from __future__ import annotations

import json
from pathlib import Path
from types import SimpleNamespace

import pytest

from gan_transfer.benchmark.priors import load_slot
from gan_transfer.benchmark.runner import given_maps
from gan_transfer.benchmark.scale import (
    PRIOR_4X4,
    PRIOR_4X4_ROW,
    PRIOR_FREE,
    SCALE_PLAN,
    SCALE_ROWS,
    TRANSFER_ROW,
    check_scale_maps,
    read_size_record,
    run_scale,
    scale_maps,
    size_plan,
    size_rows,
)
from gan_transfer.benchmark.scale_report import TARGETS, assess_targets, target_lines
from gan_transfer.benchmark.specs import METHOD_SPECS
from gan_transfer.envs.map_sets import map_set
from gan_transfer.envs.maps import map_id

pytestmark = pytest.mark.usefixtures("one_torch_thread")

# the 4x4-only prior in both slots: the tests do not depend on the any-size checkpoint
TINY = dict(seeds=1, n_maps=2, timesteps=1000, eval_every=500, progress=False, any_size_prior=PRIOR_4X4)
ROWS_5 = ("vanilla_tuned", "model_based")


@pytest.fixture(scope="module")
def scale_run(tmp_path_factory) -> SimpleNamespace:
    """4x4 with the transfer row (and so the 4x4-only prior's row), then 5x5 with two prior-free rows, one folder."""
    out = tmp_path_factory.mktemp("scale")
    first = run_scale(out, sizes=(4,), methods=("vanilla_tuned", "model_based", TRANSFER_ROW), **TINY)
    second = run_scale(out, sizes=(5,), methods=ROWS_5, **TINY)
    return SimpleNamespace(out=out, first=first, second=second)


def test_each_size_runs_in_its_own_folder_with_its_record(scale_run) -> None:
    rec4, rec5 = (read_size_record(scale_run.out / f"size_{n}") for n in (4, 5))
    assert rec4["rows"] == ["vanilla_tuned", "model_based", TRANSFER_ROW, PRIOR_4X4_ROW]
    assert rec5["rows"] == list(ROWS_5)
    assert rec4["max_steps"] == 100 and rec5["max_steps"] == 125  # 25 n steps
    assert all(len(i) == 25 for i in rec5["map_ids"]) and len(rec5["map_ids"]) == 2
    # the 5x5 maps are the first draws of the generator's test seed range
    assert rec5["map_ids"] == [map_id(m) for m in map_set(5, "test", 2)]
    for n, rows in ((4, rec4["rows"]), (5, rec5["rows"])):
        assert sorted(p.name for p in (scale_run.out / f"size_{n}" / "runs").iterdir()) == sorted(
            f"{r}__seed0{ext}" for r in rows for ext in (".npz", ".provenance.json"))


def test_a_rerun_reuses_every_finished_run(scale_run) -> None:
    again = run_scale(scale_run.out, sizes=(5,), methods=ROWS_5, **TINY)
    assert again.sizes[5].computed == []
    assert sorted(again.sizes[5].reused) == sorted((r, 0) for r in ROWS_5)


def test_the_report_covers_every_finished_size_and_states_every_target(scale_run) -> None:
    summary = scale_run.second.summary
    assert sorted(summary["sizes"]) == [4, 5]  # the 4x4 folder of the first call is read too
    text = scale_run.second.report.read_text()
    for t in TARGETS:
        assert t.text in text
    lines = [ln for ln in text.splitlines() if ln.startswith("- **")]
    assert len(lines) >= len(TARGETS) and all(ln.split("**")[1] in ("MET", "MISSED", "NOT RUN") for ln in lines)
    # 4x4 ran both priors' cond_pull: its target has a figure; the 8x8 and 12x12 ones did not run
    verdicts = {t["key"]: t for t in summary["targets"]}
    assert verdicts["4x4_regret"]["status"] in ("met", "missed") and not verdicts["4x4_regret"]["full"]
    assert verdicts["8x8_regret"]["status"] == "not run" and verdicts["12x12_success50k"]["status"] == "not run"
    saved = json.loads((scale_run.out / "scale_targets.json").read_text())
    assert [t["key"] for t in saved["targets"]] == [t.key for t in TARGETS]
    assert {p.name for p in scale_run.second.plots} == {"regret_vs_size.png", "regret_ratio_vs_size.png",
                                                        "success_vs_size.png"}
    assert all(p.stat().st_size > 1000 for p in scale_run.second.plots)


def _summary_with(size: int, **figures: float) -> dict:
    row = {k: {"value": v, "low": v - 0.01, "high": v + 0.01} for k, v in figures.items()}
    plan = SCALE_PLAN[size]
    return {size: {"size": size, "plan": {"timesteps": plan.timesteps, "n_maps": plan.n_maps, "seeds": plan.seeds},
                   "best_prior_free": "vanilla_sized", "rows": {TRANSFER_ROW: row}}}


def test_targets_are_met_or_missed_on_the_point_estimate() -> None:
    met = {t["key"]: t for t in assess_targets(_summary_with(8, **{"regret_ratio/best_prior_free": 0.24,
                                                                      "success@20000": 0.8}))}
    assert met["8x8_regret"]["status"] == "met" and met["8x8_regret"]["full"]
    assert met["8x8_regret"]["reference_row"] == "vanilla_sized"
    assert met["8x8_success20k"]["status"] == "met"  # at the bound counts as met
    assert met["8x8_vs_model_based"]["status"] == "not run"
    missed = {t["key"]: t for t in assess_targets(_summary_with(8, **{"regret_ratio/best_prior_free": 0.26,
                                                                         "success@20000": 0.79}))}
    assert missed["8x8_regret"]["status"] == "missed" and missed["8x8_success20k"]["status"] == "missed"
    lines = target_lines(list(missed.values()))
    assert lines[0].startswith("- **MISSED** 8x8: regret") and "0.260 [0.250, 0.270]" in lines[0]


def test_a_held_out_map_a_prior_trained_on_is_refused() -> None:
    maps = map_set(6, "test", 3)
    stub = SimpleNamespace(train_map_ids=[map_id(maps[1])], val_map_ids=[])
    with pytest.raises(ValueError, match="1 of the 3 held-out 6x6 maps are among the 'conditional' prior's"):
        check_scale_maps(maps, {"conditional": stub})
    with pytest.raises(ValueError, match="records no training maps"):
        check_scale_maps(maps, {"conditional": SimpleNamespace(train_map_ids=[])})
    # drawing the maps skips them instead: the next test draw takes the place of the one the prior knows
    drawn, source = scale_maps(6, 3, stub)
    assert map_id(maps[1]) not in {map_id(m) for m in drawn} and drawn[0] == maps[0]
    assert source["excluded_ids"] == 1


def test_run_scale_refuses_a_4x4_map_the_any_size_prior_trained_on(tmp_path: Path) -> None:
    only_4x4 = load_slot(PRIOR_4X4, "conditional_4x4", "conditional")
    leaky = load_slot(PRIOR_4X4, "conditional", "conditional")
    held_out = scale_maps(4, 2, leaky, only_4x4)[0]
    leaky.train_map_ids = sorted([*leaky.train_map_ids, map_id(held_out[0])])
    with pytest.raises(ValueError, match="refusing to run"):
        run_scale(tmp_path / "out", sizes=(4,), methods=ROWS_5, **{**TINY, "any_size_prior": leaky},
                  conditional_prior=only_4x4)
    assert not (tmp_path / "out" / "size_4" / "runs").exists()  # refused before any work


def test_size_plans_and_rows() -> None:
    assert [(p.size, p.timesteps) for p in SCALE_PLAN.values()] == [(4, 50_000), (6, 50_000), (8, 100_000),
                                                                     (10, 150_000), (12, 200_000), (16, 100_000)]
    assert all(p.seeds >= 5 and p.n_maps >= 20 for p in SCALE_PLAN.values() if not p.smoke)
    assert SCALE_PLAN[4].n_maps == 100 and SCALE_PLAN[16].smoke
    for p in SCALE_PLAN.values():  # the report's fixed budgets lie on every grid
        assert all(t % p.eval_every == 0 for t in (10_000, 20_000, 50_000))
    with pytest.raises(ValueError, match="not on the evaluation grid"):
        size_plan(8, eval_every=3000, timesteps=30_000)
    with pytest.raises(ValueError, match="not in the scale plan"):
        size_plan(5)
    with pytest.raises(ValueError, match="sizes 4..32"):
        size_plan(3, timesteps=1000)
    assert size_rows(4)[-1] == PRIOR_4X4_ROW and PRIOR_4X4_ROW not in size_rows(8)


def test_given_maps_are_checked() -> None:
    six = map_set(6, "test", 2)
    with pytest.raises(ValueError, match="several sizes"):
        given_maps({}, [*six, *map_set(5, "test", 1)])
    with pytest.raises(ValueError, match="repeat a map"):
        given_maps({}, [six[0], six[0]])
    with pytest.raises(ValueError, match="for 4x4 maps"):
        given_maps({"conditional": load_slot(PRIOR_4X4, "conditional", "conditional")}, six)
    assert given_maps({}, [map_id(m) for m in six]) == six


def test_the_cli_runs_the_scale_preset_and_refuses_its_flags_elsewhere(tmp_path: Path, capsys) -> None:
    from gan_transfer.cli import main

    args = ["benchmark", "--preset", "scale", "--sizes", "5", "--methods", ",".join(ROWS_5), "--seeds", "1",
            "--n-maps", "2", "--timesteps", "1000", "--eval-every", "500", "--any-size-prior", PRIOR_4X4,
            "--out", str(tmp_path / "cli"), "--quiet"]
    assert main(args) == 0
    out = capsys.readouterr().out
    assert "NOT RUN 8x8: regret over 0-100k" in out and f"report   {tmp_path / 'cli' / 'report.md'}" in out
    assert read_size_record(tmp_path / "cli" / "size_5")["plan"]["timesteps"] == 1000
    assert main(["benchmark", "--preset", "quick", "--sizes", "4"]) == 2
    assert "--sizes and --prior-4x4 apply to --preset scale only" in capsys.readouterr().err
    assert main([*args[:4], "4,x"]) == 2
    assert "argument --sizes" in capsys.readouterr().err


needs_rows = pytest.mark.skipif(not all(r in METHOD_SPECS for r in SCALE_ROWS),
                                reason="the benchmark's *_sized and psrl rows are not defined yet")


@needs_rows
def test_the_tuned_rows_run_from_a_search_of_their_size_and_budget(tmp_path: Path, monkeypatch) -> None:
    from gan_transfer.benchmark import tuned
    from gan_transfer.benchmark.tune_q import run_tune_q

    record = tmp_path / "tuned.json"
    grid = {"vanilla": {"learning_rate": [0.1, 0.5]}, "optimistic": {"q_init_value": [1.0]},
            "ucb": {"ucb_bonus": [0.1]}}
    run_tune_q(sizes=(5,), budget=1000, eval_every=500, n_maps=2, seeds=1, grid=grid, work=tmp_path / "work",
               record=record)
    monkeypatch.setattr(tuned, "RECORD", record)
    rows = tuple(r for r in SCALE_ROWS if r != TRANSFER_ROW)
    res = run_scale(tmp_path / "out", sizes=(5,), methods=rows, **TINY)
    s = res.summary["sizes"][5]
    assert list(s["rows"]) == list(rows)
    assert s["best_prior_free"] == min(PRIOR_FREE, key=lambda r: s["rows"][r]["regret"]["value"])
    assert "vanilla: learning_rate" in res.report.read_text()  # the report names the tuned settings
    # another budget has no search: the tuned rows refuse it
    with pytest.raises(ValueError, match="not tuned for 5x5 maps at 1,500 timesteps"):
        run_scale(tmp_path / "other", sizes=(5,), methods=rows, **{**TINY, "timesteps": 1500})


def test_the_scale_outputs_print_no_nan_and_their_plots_are_readable(scale_run) -> None:
    import re

    from gan_transfer.benchmark.figures import legends_over_data, small_texts
    from gan_transfer.benchmark.scale_plots import scale_figures
    from gan_transfer.benchmark.tables import is_na

    out = scale_run.out
    for name in ("report.md", "scale_summary.csv", "scale_targets.json"):
        assert not re.search(r"\bnan\b", (out / name).read_text(), re.IGNORECASE), name
    text = (out / "report.md").read_text()
    assert "[n/a (2 runs)]" in text  # 2 maps x 1 seed: the interval says why it is missing
    table: list[list[str]] = []
    for line in [*text.splitlines(), ""]:
        if line.startswith("|"):
            if not set(line) <= set("|-"):  # the rule under the header is no row
                table.append([c.strip() for c in line.strip("|").split("|")])
        elif table:
            for j, title in enumerate(table[0]):
                assert any(not is_na(r[j]) for r in table[1:]), f"column {title!r} holds nothing"
            table = []
    for name, fig in scale_figures(scale_run.second.summary).items():
        assert small_texts(fig) == [] and legends_over_data(fig) == [], name
