"""The prior-free baselines' rows (tuned per size and budget, optimistic, UCB) and PSRL's, and hash continuity."""

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from gan_transfer import QLearning
from gan_transfer.benchmark import run_benchmark, tuned
from gan_transfer.benchmark.crosscheck import agent_settings
from gan_transfer.benchmark.methods import JobConfig, engine_settings, run_method
from gan_transfer.benchmark.runner import config_hash, resolve_rows
from gan_transfer.benchmark.specs import (
    GROUPS,
    METHOD_SPECS,
    PRIOR_FREE_METHODS,
    SCALE_METHODS,
    MethodSpec,
    Preset,
    q_settings,
    spec_settings,
)
from gan_transfer.engine import KnowledgeTracking, PosteriorSampling, UCBExploration, run_lockstep
from gan_transfer.envs.model import build_model
from gan_transfer.presets import MODEL_BASED, TUNED_Q

RESULTS = Path(__file__).resolve().parents[1] / "benchmarks" / "results"
MAPS = [("SFFF", "FHFH", "FFFH", "HFFG"), ("SFFF", "FFFF", "FHFF", "FFFG")]
CFG = JobConfig(2000, 1000, (1,), 1, 1, 1, 1, max_steps=100)


def _fake_tuned(family, size, budget):
    """Settings that depend on the family, size and budget, as the record's do."""
    out = {**TUNED_Q, "learning_rate": 0.2 + 0.01 * size, "exploration_fraction": 0.25 if budget < 10_000 else 0.5}
    if family == "optimistic":
        out.update(q_init_value=1.0, exploration_initial_eps=0.05, exploration_final_eps=0.05)
    if family == "ucb":
        out.update(ucb_bonus=0.05, q_init_value=1.0)
    return out


@pytest.fixture
def tuned_record(monkeypatch):
    monkeypatch.setattr(tuned, "tuned_settings", _fake_tuned)


SCALE_FOLDERS = sorted(f"scale/{p.name}" for p in (RESULTS / "scale").glob("size_*") if (p / "config.json").is_file())


@pytest.mark.parametrize("folder", ["conditional", "standard", *SCALE_FOLDERS])
def test_published_rows_keep_their_config_hashes(folder):
    """New spec fields (and the any-size prior's own slot) stay out of the hash: the published result files stay
    reusable, in the scale results too."""
    config = json.loads((RESULTS / folder / "config.json").read_text())
    cfg = JobConfig(**{k: tuple(v) if isinstance(v, list) else v for k, v in config["job"].items()})
    extra = {slot: None for slot in config["priors"] if slot not in ("gan", "mixture", "conditional", "any_size")}
    specs = {s.name: s for s in resolve_rows(list(config["rows"]), extra, require_reference=False)}
    for name, row in config["rows"].items():
        with np.load(RESULTS / folder / "runs" / f"{name}__seed0.npz", allow_pickle=False) as z:
            ids = [str(i) for i in z["map_ids"]]
        assert config_hash(specs[name], cfg, ids, row["prior_id"]) == row["config_hash"], name


def test_the_scale_results_are_covered():
    assert len(SCALE_FOLDERS) >= 5 and "scale/size_8" in SCALE_FOLDERS


def test_cond_any_has_the_any_size_slot_and_cond_pull_the_4x4_one():
    assert METHOD_SPECS["cond_any"].prior == "any_size"
    assert all(METHOD_SPECS[n].prior == "conditional" for n in ("cond_pull", "cond_grad", "cond_proposal"))
    assert spec_settings(METHOD_SPECS["cond_any"], presentation=False)["prior"] == "conditional"  # the hashed name


def test_the_rows_groups_and_scale_list():
    assert PRIOR_FREE_METHODS == ("vanilla_sized", "optimistic_sized", "ucb_sized", "psrl")
    assert SCALE_METHODS == (*PRIOR_FREE_METHODS, "model_based", "cond_any")
    assert all(METHOD_SPECS[n].group == "prior_free" for n in PRIOR_FREE_METHODS) and "prior_free" in GROUPS
    assert METHOD_SPECS["psrl"].yardstick and METHOD_SPECS["psrl"].planner == "posterior"
    assert METHOD_SPECS["ucb_sized"].exploration == "ucb"
    assert [s.name for s in resolve_rows(SCALE_METHODS)] == list(SCALE_METHODS)  # vanilla_sized is a reference


def test_sized_settings_resolve_per_size_and_budget_and_key_the_hash(tuned_record):
    spec = METHOD_SPECS["vanilla_sized"]
    assert q_settings(spec, 4, 50_000)["learning_rate"] == pytest.approx(0.24)
    assert q_settings(spec, 8, 50_000)["learning_rate"] == pytest.approx(0.28)
    ids4, ids8 = ["".join(MAPS[0])], ["SFFFFFFF" + "F" * 55 + "G"]
    assert config_hash(spec, CFG, ids4, None) != config_hash(spec, CFG, ids8, None)
    assert config_hash(spec, CFG, ids4, None) != config_hash(spec, replace(CFG, timesteps=20_000), ids4, None)
    settings = spec_settings(spec, size=4, timesteps=2000)
    assert settings["q_settings"]["exploration_fraction"] == 0.25 and settings["tuned_family"] == "vanilla"
    assert spec_settings(spec)["q_settings"]["tuned_family"] == "vanilla"  # unresolved: says what it will be
    with pytest.raises(ValueError, match="give both"):
        q_settings(spec)


def test_a_missing_record_names_the_search_to_run(monkeypatch, tmp_path):
    monkeypatch.setattr(tuned, "RECORD", tmp_path / "none.json")
    with pytest.raises(ValueError, match="tune-baselines"):
        q_settings(METHOD_SPECS["ucb_sized"], 4, 50_000)


def test_overrides_merge_over_the_q_table_and_change_the_hash():
    spec = MethodSpec("tuned_fast", "tuned, faster", q="tuned", q_overrides=(("learning_rate", 0.5),
                                                                            ("q_init_value", 1.0)))
    settings = q_settings(spec)
    assert settings["learning_rate"] == 0.5 and settings["gamma"] == TUNED_Q["gamma"]
    assert engine_settings(spec)["q_init"] == 1.0
    base = replace(METHOD_SPECS["vanilla_tuned"], name="tuned_fast")
    assert config_hash(spec, CFG, ["".join(MAPS[0])], None) != config_hash(base, CFG, ["".join(MAPS[0])], None)


@pytest.mark.parametrize("kwargs, message", [
    (dict(q="sized"), "tuned_family"),
    (dict(tuned_family="ucb"), "tuned_family"),
    (dict(q_overrides=(("epsilon", 0.1),)), "q_overrides keys"),
    (dict(q_overrides=(("gamma", 0.9), ("gamma", 0.8))), "distinct"),
    (dict(exploration="ucb", td=False, prior="conditional", proposal=True), "UCB exploration"),
    (dict(planner="posterior"), "planner"),
    (dict(exploration="greedy"), "exploration"),
])
def test_bad_rows_are_refused(kwargs, message):
    with pytest.raises(ValueError, match=message):
        MethodSpec("x", "x", **kwargs)


def test_the_rows_run_on_the_engine_with_the_rules_they_name(tuned_record):
    model = build_model(MAPS)
    run = dict(run_maps=[0, 1], seeds=[0, 0], timesteps=CFG.timesteps, eval_every=CFG.eval_every, max_steps=100)
    got = {n: run_method(METHOD_SPECS[n], MAPS, [0], CFG, None)[0]["success"] for n in PRIOR_FREE_METHODS}
    s = _fake_tuned("ucb", 4, CFG.timesteps)
    ucb = run_lockstep(model, **run, gamma=s["gamma"], epsilon=0.0, exploration=UCBExploration(0.05, 1.0))
    np.testing.assert_array_equal(got["ucb_sized"], ucb.success)
    s = _fake_tuned("optimistic", 4, CFG.timesteps)
    opt = run_lockstep(model, **run, learning_rate=s["learning_rate"], gamma=s["gamma"], epsilon=0.05, q_init=1.0)
    np.testing.assert_array_equal(got["optimistic_sized"], opt.success)
    psrl = run_lockstep(model, **run, gamma=MODEL_BASED["gamma"], epsilon=MODEL_BASED["exploration_initial_eps"],
                        td=False, components=[KnowledgeTracking(), PosteriorSampling(0.8, MODEL_BASED["gamma"])])
    np.testing.assert_array_equal(got["psrl"], psrl.success)
    assert got["psrl"][:, -1].mean() > 0.5 and not np.array_equal(got["vanilla_sized"], got["optimistic_sized"])


def test_the_sb3_agent_of_a_sized_row_gets_every_setting(tuned_record):
    import inspect

    plumbing = {"self", "env", "policy", "stats_window_size", "tensorboard_log", "eval_freq", "verbose", "seed",
                "device", "_init_setup_model"}
    names = set(inspect.signature(QLearning.__init__).parameters) - plumbing
    for row, exploration, q_init in (("vanilla_sized", "epsilon", "zeros"), ("optimistic_sized", "epsilon", 1.0),
                                     ("ucb_sized", "ucb", 1.0)):
        cls, kwargs = agent_settings(METHOD_SPECS[row], None, CFG, size=4)
        assert cls == "QLearning" and set(kwargs) == names
        assert (kwargs["exploration"], kwargs["q_init"]) == (exploration, q_init)
        assert kwargs["learning_rate"] == pytest.approx(0.24)
    assert agent_settings(METHOD_SPECS["ucb_sized"], None, CFG, size=4)[1]["ucb_bonus"] == 0.05


def test_config_json_records_the_resolved_settings(tuned_record, tmp_path):
    preset = Preset("rows", n_maps=None, seeds=1, timesteps=1000, eval_every=500,
                    methods=("vanilla_sized", "ucb_sized", "psrl"), n_boot=20)
    res = run_benchmark(preset, out=tmp_path, maps=MAPS, progress=False, report=False)
    config = json.loads((res.out / "config.json").read_text())
    rows = config["rows"]
    assert rows["ucb_sized"]["settings"]["q_settings"]["ucb_bonus"] == 0.05
    assert rows["vanilla_sized"]["settings"]["q_settings"]["exploration_fraction"] == 0.25
    assert "vanilla_sized" in config["tuned"] and config["job"]["max_steps"] == 100
    again = run_benchmark(preset, out=tmp_path, maps=MAPS, progress=False, report=False)
    assert again.computed == []  # the same resolved settings: the results are reused
