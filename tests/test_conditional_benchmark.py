"""The conditional prior's rows and the model-based yardstick: rows of the one benchmark, on the one engine."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
import torch

from gan_transfer.benchmark.methods import JobConfig, run_method
from gan_transfer.benchmark.specs import METHOD_SPECS
from gan_transfer.envs.maps import all_valid_maps, as_map, map_id
from gan_transfer.envs.model import optimal_q_tables, optimal_value
from gan_transfer.prior.conditional_gan import ConditionalPolicyGAN

MAPS = [("SFFF", "FHFH", "FFFH", "HFFG"), ("SFFH", "FFFF", "HFHF", "FFFG"), ("SFHF", "FFFF", "FHFF", "HFFG")]
KEYS = {"success", "shaped", "online", "episodes", "search_steps", "prior_step_max", "seconds", "known"}


def _cfg(timesteps: int, eval_every: int) -> JobConfig:
    return JobConfig(timesteps, eval_every, (1,), 1, 1, 1, 1)


class _Data:
    def __init__(self) -> None:
        held_out = {map_id(m) for m in MAPS}
        self.maps = [m for m in all_valid_maps(4)[::20] if map_id(m) not in held_out][:120]
        self.map_ids = [map_id(m) for m in self.maps]
        self.q_tables = optimal_q_tables(self.maps, gamma=0.95)
        self.train_idx = np.arange(100)
        self.test_idx = np.arange(100, 120)
        self.config = {"solver": "value-iteration"}


@pytest.fixture(scope="module")
def prior() -> ConditionalPolicyGAN:
    previous = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        return ConditionalPolicyGAN(generator_hidden=(32,), discriminator_hidden=(32,), z_dim=4).fit(
            _Data(), epochs=3, batch_size=32, masks_per_map=2, max_explore_timesteps=200)
    finally:
        torch.set_num_threads(previous)


def test_model_based_yardstick_reaches_the_optimum() -> None:
    res = run_method(METHOD_SPECS["model_based"], MAPS, [0, 1], _cfg(2000, 500), None)
    assert set(res) == {0, 1}
    for s in (0, 1):
        assert KEYS <= set(res[s]) and res[s]["success"].shape == (3, 5)
        assert np.all(np.diff(res[s]["known"], axis=1) >= 0)  # knowledge only grows
    opt = optimal_value(MAPS)
    final = np.stack([res[s]["success"][:, -1] for s in (0, 1)], axis=1)
    assert (final / opt[:, None]).mean() > 0.95
    again = run_method(METHOD_SPECS["model_based"], MAPS, [0, 1], _cfg(2000, 500), None)
    assert np.array_equal(again[0]["success"], res[0]["success"])


def test_conditional_rows_structure(prior: ConditionalPolicyGAN) -> None:
    pair_pull = replace(METHOD_SPECS["cond_pull"], name="pull_pair", proposal_beta=0.5, proposal_mode="pair",
                        requery_every=2)
    specs = [METHOD_SPECS[n] for n in ("cond_proposal", "cond_pull", "cond_grad")] + [pair_pull]
    res = {spec.name: run_method(spec, MAPS, [0, 1], _cfg(1000, 500), prior) for spec in specs}
    for per in res.values():
        assert KEYS | {"requeries"} <= set(per[0]) and per[0]["success"].shape == (3, 3)
        assert np.all(per[0]["requeries"] >= 1)
    assert res["cond_grad"][0]["prior_step_max"] <= 0.1 + 1e-12  # the bounded gradient step
    assert np.all(res["pull_pair"][0]["requeries"] >= res["cond_pull"][0]["requeries"])  # every 2 episodes, not 10
    # without TD the table is the latest proposal: its first evaluation is the first proposal's
    np.testing.assert_array_equal(res["cond_proposal"][0]["success"][:, 0], res["cond_pull"][0]["success"][:, 0])
    # a seed's proposals do not depend on the other seeds of the batch
    alone = run_method(METHOD_SPECS["cond_pull"], MAPS, [1], _cfg(1000, 500), prior)
    np.testing.assert_allclose(alone[1]["success"], res["cond_pull"][1]["success"], atol=1e-9)


def test_bad_input(prior: ConditionalPolicyGAN, tmp_path) -> None:
    from gan_transfer.benchmark import run_benchmark

    with pytest.raises(ValueError, match="conditional prior"):
        run_benchmark("quick", out=tmp_path, methods=["vanilla_tuned", "cond_pull"], conditional_prior="default",
                      n_maps=2, seeds=1, timesteps=1000, progress=False)
    with pytest.raises(ValueError, match="need a conditional prior"):
        run_benchmark("quick", out=tmp_path, methods=["vanilla_tuned", "cond_pull"], conditional_prior=None,
                      n_maps=2, seeds=1, timesteps=1000, progress=False)
    with pytest.raises(ValueError, match="multiple"):
        run_method(METHOD_SPECS["model_based"], MAPS, [0], _cfg(1000, 300), None)
    from gan_transfer.benchmark.specs import MethodSpec

    with pytest.raises(ValueError, match="proposal_mode"):
        MethodSpec("x", "x", prior="conditional", proposal=True, proposal_mode="diagonal")
    from gan_transfer.benchmark.runner import pick_maps
    from gan_transfer.benchmark.specs import PRESETS

    leaky = ConditionalPolicyGAN(generator_hidden=(8,), discriminator_hidden=(8,), z_dim=2)
    leaky.train_map_ids, leaky.test_map_ids = list(prior.test_map_ids[:1]), list(prior.test_map_ids)
    with pytest.raises(ValueError, match="training set"):
        pick_maps({"conditional": prior, "other": leaky}, replace(PRESETS["quick"], n_maps=None))


@pytest.mark.slow
def test_the_shipped_conditional_prior_transfers_to_held_out_maps() -> None:
    """The agreement with the SB3 agent is tests/test_crosscheck.py's; this is the row's own figure."""
    from gan_transfer.prior.conditional_gan import load_conditional_prior

    prior = load_conditional_prior("conditional")
    maps = [as_map(i) for i in prior.test_map_ids[::150][:4]]
    res = run_method(METHOD_SPECS["cond_pull"], maps, [0, 1], _cfg(3000, 1000), prior)
    lock = np.stack([res[s]["success"][:, -1] for s in (0, 1)], axis=1)
    assert lock.mean() / optimal_value(maps).mean() > 0.7


@pytest.mark.slow
def test_cli_end_to_end(prior: ConditionalPolicyGAN, tmp_path, capsys: pytest.CaptureFixture) -> None:
    import json

    from gan_transfer.benchmark.priors import prior_id
    from gan_transfer.benchmark.results import read_result
    from gan_transfer.cli import main

    prior.save(tmp_path / "cond")
    other = ConditionalPolicyGAN(generator_hidden=(16,), discriminator_hidden=(16,), z_dim=4, seed=3)
    other.train_map_ids, other.test_map_ids = prior.train_map_ids, prior.test_map_ids
    other.save(tmp_path / "other")
    out = tmp_path / "bench"
    args = ["benchmark", "--preset", "conditional", "--conditional-prior", str(tmp_path / "cond"), "--out", str(out),
            "--n-maps", "2", "--seeds", "2", "--timesteps", "10000", "--eval-every", "5000", "--methods",
            "vanilla_tuned,vanilla,model_based,cond_pull", "--extra-prior", f"other={tmp_path / 'other'}", "--quiet"]
    assert main(args) == 0
    assert "model_based" in capsys.readouterr().out
    rows = ("vanilla_tuned", "vanilla", "model_based", "cond_pull", "cond_pull_other")
    files = sorted(p.name for p in (out / "runs").iterdir())
    assert files == sorted(f"{m}__seed{s}{ext}" for m in rows for s in (0, 1) for ext in (".npz", ".provenance.json"))
    f = read_result(out / "runs" / "cond_pull_other__seed1.npz")
    assert f["success"].shape == (2, 3) and list(f["grid"]) == [0, 5000, 10000]
    assert str(f["prior_id"]) == prior_id(other) != prior_id(prior)
    config = json.loads((out / "config.json").read_text())
    assert config["rows"]["cond_pull_other"]["prior"] == "other" and config["preset"]["success_at"] == 10_000
    report = (out / "report.md").read_text()
    assert "## Regret and success against each map's optimum" in report and "success@10k / optimum" in report
    assert "| cond_pull_other |" in report and (out / "curves_fraction_of_optimum.png").stat().st_size > 1000
    assert main(args) == 0 and "reused 10 finished results" in capsys.readouterr().out
    assert main([*args[:-3], "--methods", "nope", "--quiet"]) == 2
    assert "unknown methods ['nope']" in capsys.readouterr().err
