"""The benchmark runner: every file, reproducible CSVs, resumability, refusals, and agreement with SB3."""

import csv
import json
from dataclasses import replace

import numpy as np
import pytest

from gan_transfer.benchmark import run_benchmark
from gan_transfer.benchmark.methods import JobConfig, run_method
from gan_transfer.benchmark.priors import held_out_maps
from gan_transfer.benchmark.search import best_first, greedy_rollout_scores
from gan_transfer.benchmark.specs import (
    CONDITIONAL_METHODS,
    GROUPS,
    METHOD_SPECS,
    MIXTURE_METHODS,
    PRESETS,
    PRIOR_FREE_METHODS,
    MethodSpec,
    Preset,
    with_prior,
)
from gan_transfer.envs import all_valid_maps, map_id, split_maps
from gan_transfer.envs.model import build_model, evaluate_greedy

# the thesis's rows and their controls (the mixture's: test_mixture_prior; the conditional ones: below and in
# test_conditional_benchmark; the prior-free ones: test_baseline_rows)
TINY = Preset("tiny", n_maps=3, seeds=2, timesteps=1000, eval_every=500,
              methods=tuple(m for m in METHOD_SPECS if m not in MIXTURE_METHODS + CONDITIONAL_METHODS
                            + PRIOR_FREE_METHODS),
              search_ns=(1, 10, 40), search_episodes=3, search_exact_max=40, hybrid_n=5, hybrid_exact_n=20, n_boot=50)


@pytest.fixture(scope="module")
def prior():
    from gan_transfer.prior import PolicyGAN

    train, test = split_maps(all_valid_maps(4), 0.2, 0)
    p = PolicyGAN(size=4, seed=0)  # untrained weights: the runner's plumbing, not the GAN, is under test
    p.train_map_ids = [map_id(m) for m in train]
    p.test_map_ids = [map_id(m) for m in test]
    p.mean_table = np.full((16, 4), 0.1)
    return p


@pytest.mark.slow
def test_tiny_benchmark_writes_every_file_and_is_reproducible(prior, tmp_path):
    a = run_benchmark(TINY, out=tmp_path / "a", prior=prior, progress=False)
    for f in ("report.md", "curves.csv", "summary.csv", "search.csv", "config.json", "curves_success.png",
              "curves_fraction_of_optimum.png", "curves_shaped_return.png", "curves_online_reward.png",
              "search_by_n.png"):
        assert (a.out / f).is_file() and (a.out / f).stat().st_size > 0, f
    assert len(list((a.out / "runs").glob("*.npz"))) == len(TINY.methods) * 2
    text = a.report.read_text()
    for heading in ("Which methods beat vanilla", "Thesis claims", "Table 7.1", "Table 7.2", "Table 7.3",
                    "Table 7.4", "**Settings** (no test map was used to choose anything)"):
        assert heading in text
    b = run_benchmark(TINY, out=tmp_path / "b", prior=prior, progress=False)
    assert a.csv.read_bytes() == b.csv.read_bytes()

    def without_seconds(path):
        return [row[:3] + row[4:] for row in csv.reader(path.read_text().splitlines())]

    assert without_seconds(a.out / "summary.csv") == without_seconds(b.out / "summary.csv")
    # a rerun skips every (method, seed) already saved
    c = run_benchmark(TINY, out=tmp_path / "a", prior=prior, progress=False, report=False)
    assert c.computed == []
    # one more seed: only that seed is computed
    d = run_benchmark(replace(TINY, methods=("vanilla",), seeds=3), out=tmp_path / "a", prior=prior,
                      progress=False, report=False)
    assert d.computed == [("vanilla", 2)]
    with pytest.raises(ValueError, match="another configuration"):
        run_benchmark(replace(TINY, methods=("vanilla",), timesteps=500), out=tmp_path / "a", prior=prior,
                      progress=False)


def test_refuses_prior_trained_on_test_maps(prior, tmp_path):
    leaky = type(prior).untrained_like(prior)
    leaky.train_map_ids = list(prior.train_map_ids) + list(prior.test_map_ids[:1])
    with pytest.raises(ValueError, match="training set"):
        run_benchmark(TINY, out=tmp_path, prior=leaky, progress=False)
    with pytest.raises(ValueError, match="unknown preset"):
        run_benchmark("huge", out=tmp_path, prior=prior)
    with pytest.raises(ValueError, match="vanilla"):
        run_benchmark(replace(TINY, methods=("l2_pair",)), out=tmp_path, prior=prior)
    with pytest.raises(ValueError, match="unconditional prior"):  # a conditional prior is not the GAN's slot
        run_benchmark(replace(TINY, methods=("vanilla", "disc_pair")), out=tmp_path, prior="conditional")
    maps = held_out_maps(prior, 5)
    assert len(maps) == 5 and not {map_id(m) for m in maps} & set(prior.train_map_ids)


def test_gradient_methods_and_hybrid_run(prior):
    maps = held_out_maps(prior, 2)
    cfg = JobConfig(1000, 500, (1, 8), 2, 8, 8, 8)
    spec = replace(METHOD_SPECS["disc_pair"], warmup=0)
    res = run_method(spec, maps, [0, 1], cfg, prior)
    plain = run_method(METHOD_SPECS["vanilla"], maps, [0, 1], cfg, prior)
    assert res[0]["success"].shape == (2, 3) and float(res[0]["prior_step_max"]) > 0
    assert not np.array_equal(res[0]["success"], plain[0]["success"]) or float(res[0]["prior_step_max"]) > 0
    hyb = run_method(METHOD_SPECS["hybrid"], maps, [0], cfg, prior)
    # rollouts are counted: the hybrid's first evaluation is before any table was chosen
    assert np.all(hyb[0]["search_steps"] > 0)
    exact = run_method(replace(METHOD_SPECS["hybrid_exact"], warmup=10**6), maps, [0], cfg, prior)
    tables = prior.sample(8, seed=0)
    best = evaluate_greedy(maps, tables, cross=True).max(axis=1)
    np.testing.assert_allclose(exact[0]["success"][:, 0], best)


def test_search_running_best_and_rollouts():
    np.testing.assert_array_equal(best_first(np.array([0.1, 0.5, 0.5, 0.7, 0.2])), [0, 1, 1, 3, 3])
    maps = [("SFFF", "FFFF", "FFFF", "FFFG")]
    model = build_model(maps)
    good = np.argmax(np.tile([0.0, 1.0, 1.0, 0.0], (16, 1)), axis=-1)  # DOWN everywhere: reaches G often
    left = np.zeros(16, dtype=np.int64)  # LEFT everywhere from S: never leaves the top-left area
    scores, steps = greedy_rollout_scores(model, 0, np.stack([good, left]), seed=0, episodes=200)
    exact = evaluate_greedy(maps, np.stack([np.eye(4)[np.r_[[good]]][0], np.eye(4)[np.r_[[left]]][0]]), cross=True)[0]
    assert abs(scores[0] - exact[0]) < 0.1 and scores[1] == exact[1] == 0.0
    assert steps[1] == 200 * 100  # every episode of the wall-hugging policy runs to the limit


def test_cli_benchmark(prior, tmp_path, capsys):
    from gan_transfer.cli import main

    prior.save(tmp_path / "prior")
    code = main(["benchmark", "--prior", str(tmp_path / "prior"), "--methods", "vanilla,vanilla_tuned", "--n-maps",
                 "2", "--seeds", "2", "--timesteps", "1000", "--out", str(tmp_path / "out"), "--quiet"])
    assert code == 0
    text = capsys.readouterr().out
    assert "vanilla_tuned" in text and "report.md" in text
    assert main(["benchmark", "--prior", str(tmp_path / "prior"), "--methods", "nope", "--out", str(tmp_path)]) == 2


@pytest.mark.slow
def test_ray_executor_gives_the_same_curves(prior, tmp_path):
    ray = pytest.importorskip("ray")
    # cond_pull too: a seed's proposals do not depend on the other seeds in its batch (one Ray task per seed)
    small = replace(TINY, methods=("vanilla", "search_gan", "cond_pull"), n_maps=2)
    local = run_benchmark(small, out=tmp_path / "local", prior=prior, progress=False)
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        remote = run_benchmark(small, out=tmp_path / "ray", prior=prior, executor="ray", progress=False)
    finally:
        ray.shutdown()
    assert sorted(remote.computed) == sorted(local.computed)
    assert local.csv.read_bytes() == remote.csv.read_bytes()


# ----------------------------------------------------------------------------- one spec type, any mix of priors


def test_the_registry_and_presets_are_consistent():
    names = set(METHOD_SPECS)
    for spec in METHOD_SPECS.values():
        assert spec.group in GROUPS
        assert spec.versus is None or spec.versus in names, spec.name
        assert all(other in names for other, _ in spec.beats), spec.name
    for preset in PRESETS.values():
        assert set(preset.methods) <= names and not set(preset.methods) & set(MIXTURE_METHODS)
    cond = PRESETS["conditional"]
    assert (cond.n_maps, cond.seeds, cond.timesteps, cond.eval_every, cond.success_at) == (100, 5, 50_000, 1000,
                                                                                            10_000)
    assert set(CONDITIONAL_METHODS) <= set(cond.methods) and {"vanilla", "vanilla_tuned"} <= set(cond.methods)
    with pytest.raises(ValueError, match="prior slot"):
        MethodSpec("x", "x", term="grad")  # a term needs a prior
    with pytest.raises(ValueError, match="group"):
        MethodSpec("x", "x", group="nowhere")
    with pytest.raises(ValueError, match="name"):
        MethodSpec("a/b", "x")
    extra = with_prior(METHOD_SPECS["cond_pull"], "qlearning")
    assert (extra.name, extra.prior, extra.versus) == ("cond_pull_qlearning", "qlearning", "cond_pull")
    with pytest.raises(ValueError, match="uses no prior"):
        with_prior(METHOD_SPECS["vanilla"], "x")


def test_config_hash_covers_settings_and_prior_not_presentation():
    from gan_transfer.benchmark.runner import config_hash

    cfg = JobConfig(1000, 500, (1,), 1, 1, 1, 1)
    spec = METHOD_SPECS["disc_pair"]
    base = config_hash(spec, cfg, ["a"], "p1")
    assert config_hash(replace(spec, label="renamed", group="controls"), cfg, ["a"], "p1") == base
    assert config_hash(replace(spec, beta=0.25), cfg, ["a"], "p1") != base
    assert config_hash(spec, cfg, ["a"], "p2") != base
    assert config_hash(spec, replace(cfg, timesteps=2000), ["a"], "p1") != base


@pytest.mark.slow
def test_one_run_mixes_rows_of_several_priors_and_resumes(prior, tmp_path):
    import json

    from gan_transfer.benchmark.priors import load_slot, prior_id
    from gan_transfer.benchmark.results import read_result

    methods = ("vanilla_tuned", "disc_pair", "cond_pull", "model_based")
    kw = dict(prior=prior, methods=methods, n_maps=2, seeds=1, timesteps=1000, progress=False)
    first = run_benchmark("quick", out=tmp_path, **kw)
    assert sorted(first.computed) == sorted((m, 0) for m in methods)
    gan, cond = prior_id(prior), prior_id(load_slot("conditional_4x4", "conditional"))
    assert gan != cond and first.prior_ids == {"gan": gan, "conditional": cond}
    stored = {m: read_result(tmp_path / "runs" / f"{m}__seed0.npz") for m in methods}
    assert [str(stored[m]["prior_id"]) for m in methods] == ["", gan, cond, ""]
    assert stored["cond_pull"]["known"].shape == (2, 2) and np.all(stored["cond_pull"]["requeries"] >= 1)
    assert list(stored["model_based"]["map_ids"]) == list(stored["disc_pair"]["map_ids"])
    rows = json.loads((tmp_path / "config.json").read_text())["rows"]
    assert rows["cond_pull"]["prior_id"] == cond and rows["vanilla_tuned"]["prior_id"] is None
    report = first.report.read_text()
    assert "`model_based`: MODEL-BASED yardstick" in report and "(yardstick, not a competitor)" in report
    assert f"prior `conditional` ({cond})" in report
    again = run_benchmark("quick", out=tmp_path, **kw)
    assert again.computed == [] and sorted(again.reused) == sorted(first.computed)
    assert again.csv.read_bytes() == first.csv.read_bytes()


@pytest.mark.slow
def test_demo_runs_its_rows_through_the_one_runner(tmp_path, monkeypatch, capsys):
    import gan_transfer.benchmark as benchmark
    from gan_transfer.cli import main

    calls = []

    def small(preset, **kwargs):  # the demo's own call, on 2 maps x 1 seed x 1,000 steps
        calls.append((preset, kwargs["methods"]))
        return run_benchmark(preset, **{**kwargs, "n_maps": 2, "seeds": 1, "timesteps": 1000})

    monkeypatch.setattr(benchmark, "run_benchmark", small)
    assert main(["demo", "--out", str(tmp_path), "--tb-timesteps", "200", "--quiet"]) == 0
    out = capsys.readouterr().out
    assert calls == [("quick", (*PRESETS["quick"].methods, "cond_any", "model_based"))]
    # what the docs say it prints: two tables (the thesis's methods; what the README recommends), then where
    # the report, plots and the TensorBoard run of GANQLearning(env, prior="conditional") went
    assert "The thesis's methods and their controls:" in out and "What the README recommends" in out
    recommended = out.split("What the README recommends", 1)[1].split("report   ", 1)[0]
    assert all(row in recommended for row in ("vanilla_tuned", "disc_pair", "cond_any", "model_based"))
    assert "tensorboard --logdir" in out and "prior=\"conditional\"" in out and "nan" not in out
    assert (tmp_path / "runs" / "cond_any__seed0.npz").is_file() and (tmp_path / "report.md").is_file()
    assert any((tmp_path / "tensorboard").rglob("events.out.tfevents.*"))
    config = json.loads((tmp_path / "config.json").read_text())
    assert config["rows"]["cond_any"]["prior"] == "any_size"
    assert config["priors"]["any_size"]["given"] == "conditional"
