"""Tests of the lockstep conditional rows and the model-based yardstick."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from gan_transfer.benchmark.conditional import (
    CONDITIONAL_SPECS,
    ConditionalSpec,
    format_summary,
    run_conditional,
    run_conditional_lockstep,
    summarize,
    vanilla_rows,
)
from gan_transfer.envs.maps import all_valid_maps, as_map, map_id
from gan_transfer.envs.model import optimal_q_tables, optimal_value
from gan_transfer.prior.conditional_gan import ConditionalPolicyGAN

MAPS = [("SFFF", "FHFH", "FFFH", "HFFG"), ("SFFH", "FFFF", "HFHF", "FFFG"), ("SFHF", "FFFF", "FHFF", "HFFG")]
KEYS = {"success", "shaped", "online", "episodes", "search_steps", "prior_step_max", "seconds"}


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
    res = run_conditional_lockstep(CONDITIONAL_SPECS["model_based"], MAPS, [0, 1], 2000, 500)
    assert set(res) == {0, 1}
    for s in (0, 1):
        assert KEYS <= set(res[s]) and res[s]["success"].shape == (3, 5)
        assert np.all(np.diff(res[s]["known"], axis=1) >= 0)  # knowledge only grows
    opt = optimal_value(MAPS)
    final = np.stack([res[s]["success"][:, -1] for s in (0, 1)], axis=1)
    assert (final / opt[:, None]).mean() > 0.95
    again = run_conditional_lockstep(CONDITIONAL_SPECS["model_based"], MAPS, [0, 1], 2000, 500)
    assert np.array_equal(again[0]["success"], res[0]["success"])


def test_conditional_rows_structure_and_summary(prior: ConditionalPolicyGAN) -> None:
    methods = ["cond_proposal", "cond_pull", "cond_grad",
               ConditionalSpec("pull_pair", "pull, pair", pull_beta=0.5, pull_mode="pair", requery_every=2)]
    res = run_conditional(MAPS, [0, 1], 1000, 500, prior, methods=methods)
    assert set(res) == {"cond_proposal", "cond_pull", "cond_grad", "pull_pair"}
    for per in res.values():
        assert KEYS <= set(per[0]) and per[0]["success"].shape == (3, 3) and np.all(per[0]["requeries"] >= 1)
    assert res["cond_grad"][0]["prior_step_max"] <= 0.1 + 1e-12  # the bounded gradient step
    res.update(vanilla_rows(MAPS, [0, 1], 1000, 500, names=("vanilla_tuned",)))
    summary = summarize(res, MAPS, np.arange(3) * 500, baselines=("vanilla_tuned",), at=500, n_boot=200)
    row = summary["cond_pull"]
    assert row["regret"].low <= row["regret"].value <= row["regret"].high
    assert "regret_ratio_vanilla_tuned" in row and "regret_ratio_vanilla_tuned" not in summary["vanilla_tuned"]
    assert "cond_pull" in format_summary(summary, at=500)


def test_bad_input(prior: ConditionalPolicyGAN) -> None:
    with pytest.raises(ValueError, match="conditional prior"):
        run_conditional_lockstep(CONDITIONAL_SPECS["cond_pull"], MAPS, [0], 1000, 500, prior=None)
    with pytest.raises(ValueError, match="multiple"):
        run_conditional_lockstep(CONDITIONAL_SPECS["model_based"], MAPS, [0], 1000, 300)
    with pytest.raises(ValueError, match="pull_mode"):
        ConditionalSpec("x", "x", pull_mode="diagonal")
    trained_on = [as_map(prior.train_map_ids[0])]
    with pytest.raises(ValueError, match="training set"):
        run_conditional(trained_on, [0], 500, 500, prior, methods=["cond_pull"])
    with pytest.raises(ValueError, match="grid"):
        summarize({"m": {0: {"success": np.zeros((3, 3))}}}, MAPS, np.arange(3) * 500, at=700)


@pytest.mark.slow
def test_sb3_agent_matches_the_lockstep_row() -> None:
    """GANQLearning with the shipped conditional prior and the lockstep cond_pull row agree on held-out maps."""
    import gymnasium as gym

    from gan_transfer import GANQLearning
    from gan_transfer.envs.model import evaluate_greedy
    from gan_transfer.prior.conditional_gan import load_conditional_prior

    prior = load_conditional_prior("conditional")
    maps = [as_map(i) for i in prior.test_map_ids[::150][:4]]
    sb3 = np.zeros((len(maps), 2))
    for i, rows in enumerate(maps):
        for s in range(2):
            env = gym.make("RandomisedFrozenLake-v0", desc=list(rows), reward="sparse")
            agent = GANQLearning(env, prior=prior, prior_update=None, seed=s).learn(3000)
            sb3[i, s] = evaluate_greedy([rows], agent.q_table.copy())[0]
    res = run_conditional_lockstep(CONDITIONAL_SPECS["cond_pull"], maps, [0, 1], 3000, 1000, prior)
    lock = np.stack([res[s]["success"][:, -1] for s in (0, 1)], axis=1)
    assert abs(sb3.mean() - lock.mean()) < 0.05
    assert lock.mean() / optimal_value(maps).mean() > 0.7  # the shipped prior transfers to held-out maps


def test_cli_end_to_end(prior: ConditionalPolicyGAN, tmp_path, capsys: pytest.CaptureFixture) -> None:
    import json

    from gan_transfer.cli import main

    prior.save(tmp_path / "cond")
    out = tmp_path / "bench"
    rc = main(["benchmark-conditional", "--prior", str(tmp_path / "cond"), "--out", str(out), "--n-maps", "2",
               "--seeds", "2", "--timesteps", "10000", "--eval-every", "5000", "--methods", "model_based,cond_pull",
               "--quiet"])
    assert rc == 0
    assert "model_based" in capsys.readouterr().out
    files = sorted(p.name for p in (out / "runs").iterdir())
    assert files == sorted(f"{m}__seed{s}.npz" for m in ("vanilla", "vanilla_tuned", "model_based", "cond_pull")
                           for s in (0, 1))
    meta = json.loads((out / "summary.json").read_text())
    assert meta["n_maps"] == 2 and "regret_ratio_vanilla_tuned" in meta["summary"]["cond_pull"]
    assert (out / "curves.png").stat().st_size > 1000 and (out / "summary.txt").is_file()
    with np.load(out / "runs" / "cond_pull__seed1.npz") as f:
        assert f["success"].shape == (2, 3) and list(f["grid"]) == [0, 5000, 10000]
    assert main(["benchmark-conditional", "--prior", str(tmp_path / "cond"), "--out", str(out), "--methods", "nope",
                 "--quiet"]) == 2
    assert "unknown conditional method" in capsys.readouterr().err
