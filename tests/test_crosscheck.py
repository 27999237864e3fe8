"""The core contract: the SB3 agent and the engine, configured from the same row, agree; a broken engine does not."""

from __future__ import annotations

import inspect

import numpy as np
import pytest

from gan_transfer.benchmark.crosscheck import MIN_PAIRED_RUNS, TOLERANCE, CrossCheck, agent_settings
from gan_transfer.benchmark.methods import JobConfig
from gan_transfer.benchmark.metrics import Interval
from gan_transfer.benchmark.specs import METHOD_SPECS, Q_SETTINGS
from gan_transfer.cli import main

CFG = JobConfig(2000, 2000, (1, 10), 3, 10, 5, 10)
# SB3 plumbing, not a setting of the method
PLUMBING = {"self", "env", "policy", "stats_window_size", "tensorboard_log", "eval_freq", "verbose", "seed", "device",
            "_init_setup_model", "kwargs"}
NO_AGENT = ("search_gan", "search_uniform", "model_based", "cond_proposal", "disc_pair_k10", "hybrid_uniform",
            "hybrid_exact_uniform", "search_mixture", "psrl")


def _parameters(cls) -> set[str]:
    names = set()
    for klass in cls.__mro__:
        if klass.__module__.startswith("gan_transfer") and "__init__" in vars(klass):
            names |= set(inspect.signature(klass.__init__).parameters)
    return names - PLUMBING


@pytest.fixture(scope="module")
def priors():
    from gan_transfer.benchmark.priors import load_slot

    return {"gan": load_slot("default", "gan"), "conditional": load_slot("conditional", "conditional")}


def test_every_agent_setting_comes_from_the_spec(priors):
    from gan_transfer.agents import GANQLearning, QLearning

    for name, spec in METHOD_SPECS.items():
        if name in NO_AGENT or spec.prior == "mixture" or spec.q == "sized":  # sized: tests/test_baseline_rows.py
            continue
        cls, kwargs = agent_settings(spec, priors.get(spec.prior), CFG)
        agent_cls = {"QLearning": QLearning, "GANQLearning": GANQLearning}[cls]
        # every setting passed explicitly: a default the agents change later cannot change the check
        assert set(kwargs) == _parameters(agent_cls), (name, set(kwargs) ^ _parameters(agent_cls))
        q = Q_SETTINGS[spec.q]
        assert kwargs["learning_rate"] == q["learning_rate"] and kwargs["gamma"] == q["gamma"]
        assert kwargs["failure_penalty"] == q["failure_penalty"]
        if cls == "GANQLearning":
            assert kwargs["prior_warmup_episodes"] == spec.warmup and kwargs["prior_max_step"] == spec.max_step
            assert kwargs["prior_update"] == (spec.mode if spec.term == "grad" else None)
            assert kwargs["proposal_beta"] == spec.proposal_beta and kwargs["requery_every"] == spec.requery_every
    for name in NO_AGENT:
        with pytest.raises(ValueError, match="no SB3 agent counterpart"):
            agent_settings(METHOD_SPECS[name], priors.get(METHOD_SPECS[name].prior), CFG)


def test_a_row_fails_only_when_the_interval_excludes_zero_and_the_difference_is_large():
    def check(value, low, high):  # 5 maps x 2 seeds: enough paired runs for a verdict
        return CrossCheck("m", np.zeros((5, 2)), np.zeros((5, 2)), Interval(value, low, high)).passed

    assert check(0.01, 0.005, 0.02)  # excludes 0, but small
    assert check(0.2, -0.1, 0.5)  # large, but 0 is inside
    assert not check(TOLERANCE + 0.01, TOLERANCE, 0.1) and not check(-0.2, -0.3, -0.1)


def test_below_the_minimum_of_paired_runs_there_is_no_verdict(capsys):
    few = CrossCheck("m", np.zeros((2, 1)), np.zeros((2, 1)), Interval(0.2, 0.1, 0.3))  # would "disagree"
    assert MIN_PAIRED_RUNS >= 10 and not few.decided and few.passed and few.verdict.startswith("no verdict (2 paired")
    rc = main(["benchmark", "--cross-check", "2", "--methods", "vanilla_tuned", "--seeds", "1", "--timesteps", "1000"])
    out = capsys.readouterr().out
    assert rc == 0 and "no verdict (2 paired runs" in out and "DISAGREE" not in out and "nan" not in out


@pytest.mark.slow
def test_sb3_agents_and_engine_agree_for_disc_pair_and_cond_pull(capsys):
    rc = main(["benchmark", "--cross-check", "2", "--methods", "disc_pair,cond_pull", "--seeds", "5", "--timesteps",
               "2000"])
    out = capsys.readouterr().out
    assert rc == 0, out
    lines = {line.split()[0]: line for line in out.splitlines() if line.startswith(("disc_pair", "cond_pull"))}
    assert set(lines) == {"disc_pair", "cond_pull"} and all(line.endswith("agree") for line in lines.values())


@pytest.mark.slow
def test_a_broken_engine_fails_the_cross_check(monkeypatch, capsys):
    from gan_transfer.engine import components
    from gan_transfer.updates import apply_prior_step

    def sign_flipped(q, grad, states, actions, beta, mode, max_step=None):
        return apply_prior_step(q, grad, states, actions, -np.asarray(beta), mode, max_step)

    # the engine's prior terms (the pull toward the proposal among them) step the wrong way; the agent's do not
    monkeypatch.setattr(components, "apply_prior_step", sign_flipped)
    rc = main(["benchmark", "--cross-check", "2", "--methods", "cond_pull", "--seeds", "5", "--timesteps", "2000"])
    out = capsys.readouterr().out
    assert rc == 1 and "DISAGREE" in out and "FAILED for cond_pull" in out


def test_rows_without_an_agent_are_refused_before_any_work(capsys):
    rc = main(["benchmark", "--cross-check", "2", "--methods", "vanilla,search_gan", "--timesteps", "1000"])
    err = capsys.readouterr().err
    assert rc == 2 and "'search_gan' has no SB3 agent counterpart" in err
