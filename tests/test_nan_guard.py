"""A table that turns NaN or infinite stops training with an error naming the settings; it is never saved or chosen."""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import gan_transfer  # noqa: F401  (registers the env)
from gan_transfer import QLearning
from gan_transfer.benchmark import runner, tune_q
from gan_transfer.benchmark.tuned import read_tuned_record
from gan_transfer.engine import run_lockstep
from gan_transfer.engine.components import Component
from gan_transfer.hyperparameters import DivergedError

CLASSIC = ("SFFF", "FHFH", "FFFH", "HFFG")


def make_env() -> gym.Env:
    return gym.make("RandomisedFrozenLake-v0", desc=CLASSIC)


class _Poison(Component):
    """Writes NaN into run 1's table at timestep ``at`` (what an unbounded prior step can do)."""

    beta = 0.5

    def __init__(self, at: int) -> None:
        self.at = at

    def step(self, run) -> None:  # noqa: ANN001
        if run.t == self.at:
            run.q[1, 0, 0] = np.nan


def test_a_nan_table_stops_learn_naming_the_settings(tmp_path: Path) -> None:
    model = QLearning(make_env(), l2_target=np.zeros((16, 4)), l2_beta=0.5, failure_penalty=0.01, seed=0)
    model.q_table[5, 2] = np.inf
    with pytest.raises(DivergedError, match=r"NaN or infinite.*learning_rate=0\.1.*failure_penalty=0\.01.*l2_beta"):
        model.learn(500)
    # the diverged agent is never saved: save refuses it and writes nothing
    with pytest.raises(ValueError, match="NaN or infinite"):
        model.save(tmp_path / "agent.zip")
    assert list(tmp_path.iterdir()) == []


def test_a_nan_that_arises_mid_episode_is_caught_by_the_end_of_learn() -> None:
    model = QLearning(make_env(), seed=0)

    def poison(local_vars: dict, _globals: dict) -> bool:
        if local_vars["self"].num_timesteps == 3:
            local_vars["self"].q_table[0, 0] = np.nan
        return True

    with pytest.raises(DivergedError, match="after [0-9]+ timesteps of QLearning.learn"):
        model.learn(3, callback=poison)


def test_the_guard_lets_a_finite_run_through() -> None:
    model = QLearning(make_env(), seed=0).learn(2000)
    assert np.isfinite(model.q_table).all()


def test_the_lockstep_engine_stops_on_a_nan_table_naming_runs_and_settings() -> None:
    with pytest.raises(DivergedError) as err:
        run_lockstep([CLASSIC], [0, 0], [0, 1], 200, 100, failure_penalty=0.01, components=[_Poison(at=50)])
    text = str(err.value)
    assert "1 of 2 runs" in text and "timestep 100" in text and "seed 1" in text
    assert "learning_rate=0.8" in text and "failure_penalty=0.01" in text and "_Poison[0].beta=0.5" in text


def test_a_search_marks_a_diverged_candidate_failed_and_never_chooses_it(tmp_path: Path,
                                                                         monkeypatch: pytest.MonkeyPatch) -> None:
    real = runner.cached_runs  # tune_q imports it where a search runs (the runner imports torch)

    def diverge_at_lr_05(spec, *args, **kwargs):  # noqa: ANN001, ANN002, ANN003
        if spec.name == "vanilla_lr0p5":
            raise DivergedError("the Q-table holds NaN or infinite values (settings in play: learning_rate=0.5)")
        return real(spec, *args, **kwargs)

    monkeypatch.setattr(runner, "cached_runs", diverge_at_lr_05)
    grid = {"vanilla": {"learning_rate": [0.5, 0.1]}, "optimistic": {"q_init_value": [1.0]},
            "ucb": {"ucb_bonus": [0.1]}}
    record = tmp_path / "tuned.json"
    tune_q.run_tune_q(sizes=(4,), budget=1000, eval_every=500, n_maps=2, seeds=1, grid=grid, work=tmp_path / "w",
                      record=record)
    vanilla = read_tuned_record(record)["searches"][0]["families"]["vanilla"]
    assert [c["name"] for c in vanilla["candidates"]] == ["vanilla_lr0p1"]
    assert vanilla["chosen"]["name"] == "vanilla_lr0p1"
    assert [f["name"] for f in vanilla["failed"]] == ["vanilla_lr0p5"] and "NaN" in vanilla["failed"][0]["error"]


def test_a_search_whose_every_candidate_diverges_has_no_winner(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    def diverge(*args, **kwargs):  # noqa: ANN002, ANN003
        raise DivergedError("the Q-table holds NaN or infinite values")

    monkeypatch.setattr(runner, "cached_runs", diverge)
    record = tmp_path / "tuned.json"
    with pytest.raises(DivergedError, match="every vanilla candidate diverged"):
        tune_q.run_tune_q(sizes=(4,), budget=1000, eval_every=500, n_maps=2, seeds=1,
                          grid={"vanilla": {"learning_rate": [0.1]}}, work=tmp_path / "w", record=record)
    assert not record.exists()


def test_tune_refuses_an_unbounded_pull_before_any_work() -> None:
    from gan_transfer.benchmark.tune import parse_grid

    with pytest.raises(ValueError, match=r"the grid's 'proposal_beta' is 50.0; expected a finite value in \[0, 1\]"):
        parse_grid('{"proposal_beta": [50]}')
    with pytest.raises(ValueError, match=r"the grid's ucb.ucb_bonus is 1000.0; expected a finite value in \[0, 100\]"):
        tune_q.parse_grid('{"ucb": {"ucb_bonus": [1000]}}', 4)


@pytest.mark.slow
def test_tune_marks_a_diverged_setting_failed_and_never_its_winner(tmp_path: Path,
                                                                   monkeypatch: pytest.MonkeyPatch) -> None:
    import json

    from gan_transfer.benchmark import tune
    from gan_transfer.dataset import build_dataset

    build_dataset(tmp_path / "ds3", size=3, solver="value-iteration", gamma=0.95, progress=False, workers=1)
    real = tune._runs

    def diverge_at_01(setting, *args, **kwargs):  # noqa: ANN001, ANN002, ANN003
        if setting.proposal_beta == 0.1:  # this setting "diverges"
            raise DivergedError("the Q-table holds NaN or infinite values (settings in play: proposal_beta=0.1)")
        return real(setting, *args, **kwargs)

    monkeypatch.setattr(tune, "_runs", diverge_at_01)
    training = tune.PriorTraining(epochs=2, batch_size=16, val_fraction=0.2, masks_per_map=2, generator_hidden=(16,),
                                  discriminator_hidden=(16,), z_dim=4)
    result = tune.run_tune(tmp_path / "ds3", grid='{"l1_weight": [10], "proposal_beta": [0.0, 0.1]}',
                           training=training, timesteps=400, eval_every=100, seeds=1, work=tmp_path / "w",
                           record=tmp_path / "r.json")
    record = json.loads((tmp_path / "r.json").read_text())
    assert [s["proposal_beta"] for s in record["settings"]] == [0.0]
    assert record["winner"]["proposal_beta"] == 0.0 and result.winner.proposal_beta == 0.0
    assert [f["proposal_beta"] for f in record["failed"]] == [0.1] and "NaN" in record["failed"][0]["error"]
