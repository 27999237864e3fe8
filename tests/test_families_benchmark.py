"""The families benchmark: rows on a task family, posterior planning, resumable folders, the report."""

from __future__ import annotations

import numpy as np
import pytest

from gan_transfer.benchmark import families as fb
from gan_transfer.benchmark.families_report import paired_ratio, run_regret
from gan_transfer.engine import KnowledgeTracking, run_lockstep
from gan_transfer.engine.family_posterior import FamilyPosteriorSampling, PosteriorMeanPlanner
from gan_transfer.families.registry import get_family

FAMILY = "LavaCrossingS9N2"


def test_grid_fine_then_log():
    grid = fb.evaluation_grid(10_000)
    assert grid[0] == 0 and grid[-1] == 10_000
    assert np.all(np.diff(grid[:201]) == 10) and grid[200] == 2000
    assert np.all(np.diff(grid) > 0) and len(grid) < 250
    with pytest.raises(ValueError, match="timesteps"):
        fb.evaluation_grid(5)


def test_tiny_run_resumes_and_reports(tmp_path):
    runs = fb.run_families(out=tmp_path, families=[FAMILY], n_layouts=2, seeds=1, timesteps=300,
                           rows=("vanilla", "model_based", "psrl", "posterior_planner"))
    (run,) = runs
    assert sorted(run.computed) == sorted((r, 0) for r in ("vanilla", "model_based", "psrl", "posterior_planner"))
    res = fb.read_row_result(fb.result_path(run.folder, "model_based", 0))
    assert res["success"].shape == (2, len(run.grid)) and res["success"].max() <= 1
    again = fb.run_family(FAMILY, 9, 300, tmp_path, n_layouts=2, seeds=1, rows=("vanilla", "model_based"))
    assert again.computed == [] and len(again.reused) == 2
    import json

    config = json.loads((run.folder / "config.json").read_text())  # the earlier call's rows are kept
    assert set(config["rows"]) == {"vanilla", "model_based", "psrl", "posterior_planner"}
    report = (tmp_path / "report.md").read_text()
    assert "LavaCrossingS9N2 9x9" in report and "yardstick" in report
    assert (tmp_path / "families_ratios.png").stat().st_size > 0


def test_hash_covers_family_version(monkeypatch):
    family = get_family(FAMILY)
    grid = fb.evaluation_grid(100)
    row = fb.FAMILY_ROWS["model_based"]
    before = fb.config_hash(family, row, 100, grid, ["x"])
    monkeypatch.setattr(type(family), "version", 2)
    assert fb.config_hash(family, row, 100, grid, ["x"]) != before


def test_other_configuration_refused(tmp_path):
    fb.run_family(FAMILY, 9, 200, tmp_path, n_layouts=1, seeds=1, rows=("vanilla",))
    path = fb.result_path(fb.family_folder(tmp_path, get_family(FAMILY), 9), "vanilla", 0)
    with pytest.raises(ValueError, match="another configuration"):
        fb.read_row_result(path, "0" * 16)


def test_bad_rows_named_before_work(tmp_path):
    with pytest.raises(ValueError, match="unknown families rows"):
        fb.run_family(FAMILY, 9, 200, tmp_path, rows=("nope",))
    family = get_family(FAMILY)
    monkey = type("NoKnowledge", (type(family),), {"tile_knowledge": {}})(name=FAMILY)
    with pytest.raises(ValueError, match="row 'psrl' needs a conditional sampler"):
        fb.run_family(monkey, 9, 200, tmp_path, rows=("vanilla", "psrl"))
    assert not (tmp_path / f"{FAMILY}_9").exists()


def test_inconsistent_sampler_is_an_error():
    family = get_family(FAMILY)
    layouts = family.layout_set(9, "test", 2)

    class Wrong(type(family)):
        def conditional_sampler(self, size):
            return lambda codes, rng: [layouts[1]] * len(codes)  # ignores the knowledge

    wrong = Wrong(name=FAMILY)
    with pytest.raises(ValueError, match="which the run knows as"):
        run_lockstep(layouts[:1], [0], [0], 400, 400, epsilon=0.05, td=False, family=wrong,
                     components=[KnowledgeTracking(), FamilyPosteriorSampling()])


def test_posterior_rows_deterministic_and_consistent():
    family = get_family(FAMILY)
    layouts = family.layout_set(9, "test", 2)
    out = []
    for _ in range(2):
        psrl = FamilyPosteriorSampling()
        res = run_lockstep(layouts, [0, 1], [0, 0], 300, 300, epsilon=0.05, td=False, family=family,
                           components=[KnowledgeTracking(), psrl, PosteriorMeanPlanner(n_draws=4)])
        out.append(res.q_tables)
        assert psrl.samples.min() >= 1
    np.testing.assert_array_equal(out[0], out[1])


def test_regret_and_ratio():
    grid = np.array([0, 10, 20])
    assert run_regret(grid, np.array([[1.0, 1.0, 1.0]]), np.array([1.0]))[0] == 0
    assert run_regret(grid, np.array([[0.0, 0.0, 0.0]]), np.array([1.0]))[0] == pytest.approx(1.0)
    a = np.full((4, 2), 0.5)
    r, lo, hi = paired_ratio(a, 2 * a, 100)
    assert r == pytest.approx(0.5) and lo == pytest.approx(0.5) and hi == pytest.approx(0.5)


def test_cli_preset_families(tmp_path, capsys):
    from gan_transfer.cli import main

    assert main(["benchmark", "--preset", "families", "--family", FAMILY, "--n-maps", "1", "--seeds", "1",
                 "--timesteps", "200", "--methods", "vanilla,model_based", "--quiet", "--out", str(tmp_path)]) == 0
    assert "LavaCrossingS9N2 9x9" in capsys.readouterr().out
    assert (tmp_path / f"{FAMILY}_9" / "runs" / "model_based__seed0.npz").exists()
    assert main(["benchmark", "--preset", "families", "--eval-every", "10", "--out", str(tmp_path)]) != 0


def test_tune_family_record_and_rows(tmp_path):
    from gan_transfer.benchmark.tune_family import family_tuned_settings, read_family_record, run_tune_family

    record = tmp_path / "rec.json"
    grid = {"vanilla": {"learning_rate": [0.1, 0.5]}, "optimistic": {"q_init_value": [1.0]},
            "ucb": {"ucb_bonus": [0.01]}}
    search = run_tune_family(FAMILY, 9, 300, record, n_layouts=2, seeds=1, grid=grid)
    assert search["split"] and set(search["baseline_kinds"]) == {"vanilla", "optimistic", "ucb"}
    assert len(search["baseline_kinds"]["vanilla"]["candidates"]) == 2
    kinds = read_family_record(record)["searches"][0]["baseline_kinds"]  # the edge flags are in the record
    chosen_lr = kinds["vanilla"]["chosen"]["settings"]["learning_rate"]
    assert ("learning_rate" in kinds["vanilla"]["at_grid_edge"]) == (chosen_lr in (0.1, 0.5))
    assert kinds["optimistic"]["at_grid_edge"].get("q_init_value") is None  # a grid of one value: no edge
    assert kinds["ucb"]["at_grid_edge"]["q_init_value"] == "fixed at 1.0, never searched"
    family = get_family(FAMILY)
    assert family_tuned_settings(record, family, "ucb", 9, 300)["ucb_bonus"] == 0.01
    with pytest.raises(ValueError, match="holds no search"):
        family_tuned_settings(record, family, "ucb", 9, 400)
    run_tune_family(FAMILY, 9, 300, record, n_layouts=2, seeds=1, grid=grid)  # same key: replaced, not repeated
    assert len(read_family_record(record)["searches"]) == 1
    run = fb.run_family(FAMILY, 9, 300, tmp_path / "bench", n_layouts=1, seeds=1, rows=("vanilla",),
                        tuned_record=record)
    plain = fb.run_family(FAMILY, 9, 300, tmp_path / "plain", n_layouts=1, seeds=1, rows=("vanilla",))
    assert "tuned on validation layouts" in run.labels["vanilla"] and run.hashes != plain.hashes
    with pytest.raises(ValueError, match="holds no search"):
        fb.run_family(FAMILY, 9, 400, tmp_path / "bench2", n_layouts=1, seeds=1, rows=("vanilla",),
                      tuned_record=record)
    assert not (tmp_path / "bench2").exists()


def test_first_reach():
    from gan_transfer.benchmark.families_report import first_reach

    grid = np.array([0, 10, 20, 30])
    assert first_reach(grid, np.array([0.0, 0.5, 0.95, 1.0])) == 20
    assert first_reach(grid, np.array([0.0, 0.5, 0.6, 0.7])) is None


def test_family_outside_preset_needs_sizes(tmp_path):
    with pytest.raises(ValueError, match="pass the sizes"):
        fb.run_families(out=tmp_path, families=["FrozenLake"], n_layouts=1, seeds=1, timesteps=100)
    (run,) = fb.run_families(out=tmp_path, families=["FrozenLake"], sizes=[4], n_layouts=1, seeds=1, timesteps=100,
                             rows=("model_based",), report=False)
    assert run.size == 4 and run.family.name == "FrozenLake"


def test_layout_cache_overflow_keeps_the_call():
    from gan_transfer.engine.family_posterior import _LayoutCache

    family = get_family(FAMILY)
    layouts = family.layout_set(9, "test", 3)
    cache = _LayoutCache(family, limit=2)
    cache.model(layouts[:2])
    model = cache.model([layouts[0], layouts[2]])  # over the limit: the call's cached layout is kept
    np.testing.assert_array_equal(model.next_states, family.exact_model([layouts[0], layouts[2]]).next_states)


def test_prior_row_runs_and_reports_its_targets(tmp_path):
    rows = ("model_based", "psrl", "posterior_planner", "prior")
    (run,) = fb.run_families(out=tmp_path, families=[FAMILY], n_layouts=2, seeds=1, timesteps=300, rows=rows)
    assert ("prior", 0) in run.computed
    res = fb.read_row_result(fb.result_path(run.folder, "prior", 0), run.hashes["prior"])
    assert res["success"].shape == (2, len(run.grid)) and res["success"][:, -1].min() > 0
    import json

    config = json.loads((run.folder / "config.json").read_text())
    assert config["rows"]["prior"]["settings"]["prior_tensors_sha256"] and config["rows"]["prior"]["prior_checkpoint"]
    report = (tmp_path / "report.md").read_text()
    assert "The layout prior's regret is" in report and "x the 32-draw posterior planner's" in report
    assert "Targets" in report
    header, *lines = (tmp_path / "summary.csv").read_text().splitlines()
    assert header.endswith("ratio_posterior_planner,ratio_posterior_planner_low,ratio_posterior_planner_high,"
                           "ratio_psrl,ratio_psrl_low,ratio_psrl_high")
    prior_line = next(line for line in lines if ",prior," in line).split(",")
    assert len(prior_line) == len(header.split(",")) and float(prior_line[-6]) > 0


def test_prior_row_hash_covers_the_prior_content():
    from dataclasses import replace

    family = get_family(FAMILY)
    grid = fb.evaluation_grid(100)
    with pytest.raises(ValueError, match="no layout prior yet"):
        fb.config_hash(family, fb.FAMILY_ROWS["prior"], 100, grid, ["x"])
    row = fb.resolved_rows(family, 9, 100, ["prior"])["prior"]
    assert row.prior_sha256 and len(row.prior_sha256) == 64
    retrained = replace(row, prior_sha256="0" * 64)
    assert fb.config_hash(family, row, 100, grid, ["x"]) != fb.config_hash(family, retrained, 100, grid, ["x"])
    with pytest.raises(ValueError, match="changed since the row was resolved"):
        fb.run_row(family, retrained, family.layout_set(9, "test", 1), [0], grid)


def test_example_family_prior_found_beside_its_file():
    family = fb.resolve_family(fb.EXAMPLE_FAMILY)
    stem, prior = fb.family_layout_prior(family, 6)
    assert stem.name == "family_ClusteredLake" and stem.parent.name == "examples" and 6 in prior.sizes


def test_family_without_a_prior_is_named_before_work(tmp_path):
    with pytest.raises(ValueError, match="row 'prior' needs a layout prior of task family 'FrozenLake'"):
        fb.run_families(out=tmp_path / "fl", families=["FrozenLake"], sizes=[4], n_layouts=1, seeds=1,
                        timesteps=100, rows=("model_based", "prior"))
    assert not (tmp_path / "fl" / "FrozenLake_4").exists()
    with pytest.raises(ValueError, match=r"row 'prior': .* serves sizes \[9\]; size 11"):  # a size it lacks
        fb.family_layout_prior(get_family(FAMILY), 11)


def test_preset_runs_the_prior_row_after_the_exact_posterior_planner():
    rows = list(fb.FAMILIES_PRESET.rows)
    assert rows.index("prior") == rows.index("posterior_planner") + 1


def test_the_shipped_record_flags_its_choices_at_grid_edges():
    from gan_transfer.benchmark.tune_family import grid_edge_flags, read_family_record

    for search in read_family_record(fb.SHIPPED_FAMILY_RECORD)["searches"]:
        kinds = search["baseline_kinds"]
        flags = {k: grid_edge_flags(k, kinds[k], kinds["vanilla"]) for k in kinds}
        assert flags["vanilla"]["learning_rate"].startswith("the smallest")  # lr 0.1 on every entry
        assert "fixed at 1.0" in flags["ucb"]["q_init_value"]
        if search["family_name"] != "ClusteredLake":  # q_init 0.03 on every MiniGrid id
            assert flags["optimistic"]["q_init_value"].startswith("the smallest")
        assert ("ucb_bonus" in flags["ucb"]) == (search["family_name"] == "ClusteredLake" and search["size"] == 8)


def test_families_curves_are_a_grid_of_readable_panels(tmp_path):
    import struct

    from gan_transfer.benchmark.families_report import CURVE_COLUMNS, _plots

    grid = np.array([0, 10, 100, 1000])
    curves = {f"F{i} 9x9": (grid, {"model_based": np.linspace(0, 1, 4), **({"psrl": np.ones(4)} if i else {})})
              for i in range(8)}
    _plots(tmp_path, [("F0 9x9", "psrl", (1.0, 0.5, 1.5))], curves)
    width, height = struct.unpack(">II", (tmp_path / "families_curves.png").read_bytes()[16:24])
    assert CURVE_COLUMNS == 4 and width / height < 3  # two rows of four, not one strip of eight (2,816 x 308)
    assert width / CURVE_COLUMNS >= 400  # each panel at least 400 pixels wide


def test_the_example_is_named_by_its_short_name_at_a_size_of_the_preset(tmp_path):
    # "--family ClusteredLake --sizes 6" is the preset's example entry: its file from the repository, not the cwd
    runs = fb.run_families(out=tmp_path, families=["ClusteredLake"], sizes=(6,), n_layouts=1, seeds=1, timesteps=100,
                           rows=("vanilla",), report=False)
    assert [(r.family.name, r.size) for r in runs] == [("ClusteredLake", 6)]
