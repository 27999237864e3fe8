"""What a newcomer gets with no arguments: the env's reward, the agents' defaults, and the named presets."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

from gan_transfer import GANQLearning, QLearning
from gan_transfer.benchmark.specs import METHOD_SPECS
from gan_transfer.envs.model import evaluate_greedy
from gan_transfer.presets import THESIS_PRIOR_TERM


def test_env_default_reward_is_sparse() -> None:
    env = gym.make("RandomisedFrozenLake-v0", map_seed=3)
    assert env.unwrapped.reward_type == "sparse"
    total = 0.0
    env.reset(seed=0)
    for _ in range(2000):
        _, reward, terminated, truncated, _ = env.step(env.action_space.sample())
        assert reward in (0.0, 1.0)
        total += reward
        if terminated or truncated:
            env.reset()
    shaped = gym.make("RandomisedFrozenLake-v0", map_seed=3, reward="inverse_steps")
    assert shaped.unwrapped.reward_type == "inverse_steps"


@pytest.mark.parametrize(("prior", "row"), [("conditional", "cond_any"), ("conditional_4x4", "cond_pull")])
def test_conditional_one_liners_are_the_benchmarked_rows(prior: str, row: str) -> None:
    """``GANQLearning(env, prior="conditional")`` runs the ``scale`` benchmark's ``cond_any`` row (the any-size
    prior), ``prior="conditional_4x4"`` the ``conditional`` preset's ``cond_pull`` (the 4x4-only prior)."""
    from gan_transfer.benchmark.specs import q_settings

    env = gym.make("RandomisedFrozenLake-v0", map_seed=7)
    agent = GANQLearning(env, prior=prior)
    spec = METHOD_SPECS[row]
    assert agent.conditional
    assert spec.td and spec.term is None and agent.prior_update is None
    assert agent.proposal_beta == spec.proposal_beta and agent.proposal_mode == spec.proposal_mode
    assert agent.requery_every == spec.requery_every and agent.requery_samples == spec.requery_samples
    assert agent.proposal_init == spec.proposal_init and agent.requery_on_change == spec.requery_on_change
    settings = q_settings(spec, 4, 50_000)
    assert agent.learning_rate == settings["learning_rate"] and agent.gamma == settings["gamma"]
    eps = (agent.exploration_initial_eps, agent.exploration_final_eps, agent.exploration_fraction)
    assert eps == tuple(settings[k] for k in ("exploration_initial_eps", "exploration_final_eps",
                                               "exploration_fraction"))
    assert agent.failure_penalty == settings["failure_penalty"] == 0.0


def test_conditional_default_does_not_switch_on_the_gradient_later() -> None:
    """Past the thesis's 1,000-episode warm-up the default still only pulls toward the proposal."""
    env = gym.make("RandomisedFrozenLake-v0", map_seed=7)
    agent = GANQLearning(env, prior="conditional", seed=0).learn(30_000)
    assert agent._episodes_seen > 1000
    assert agent.prior_term_mean_abs_change == 0.0
    assert agent.requeries > 1


def test_the_default_prior_is_the_conditional_one_and_the_policy_gan_keeps_its_name() -> None:
    env = gym.make("RandomisedFrozenLake-v0", map_seed=7)
    default, named = GANQLearning(env, seed=0), GANQLearning(env, prior="conditional", seed=0)
    assert default.hyperparameters() == named.hyperparameters() and default.conditional
    np.testing.assert_array_equal(default.q_table, named.q_table)
    thesis = GANQLearning(env, prior="default")
    assert not thesis.conditional and thesis.hyperparameters()["prior"] == "default"


def test_unconditional_default_prior_update_is_explicit() -> None:
    env = gym.make("RandomisedFrozenLake-v0", map_seed=7)
    agent = GANQLearning(env, prior="default")
    assert agent.prior_update == "pair"
    assert GANQLearning(env, prior="default", prior_update=None).prior_update is None


def test_thesis_preset_is_the_raw_method() -> None:
    preset = GANQLearning.thesis_preset()
    assert preset == {**QLearning.thesis_preset(), **THESIS_PRIOR_TERM}
    assert preset["prior_max_step"] is None and preset["prior_anneal_fraction"] is None
    env = gym.make("RandomisedFrozenLake-v0", map_seed=7)
    agent = GANQLearning(env, prior="default", **preset)
    assert agent.learning_rate == 0.8 and agent.prior_beta == 0.5 and agent.prior_max_step is None
    preset["gamma"] = 0.5  # a fresh dict each call
    assert GANQLearning.thesis_preset()["gamma"] == 0.95


def test_prior_anneal_fades_the_term_out() -> None:
    from stable_baselines3.common.callbacks import BaseCallback

    class Record(BaseCallback):
        def __init__(self) -> None:
            super().__init__()
            self.changes: list[float] = []

        def _on_step(self) -> bool:
            self.changes.append(self.model._prior_abs_change)
            return True

    env = gym.make("RandomisedFrozenLake-v0", map_seed=3)
    agent = GANQLearning(env, prior="default", prior_warmup_episodes=0, prior_anneal_fraction=0.25, seed=0)
    record = Record()
    agent.learn(4000, callback=record)
    changes = np.array(record.changes)
    assert changes[999] > 0.0  # it acted in the first quarter of the budget
    assert np.all(changes[1001:] == changes[1000])  # and not after it
    with pytest.raises(ValueError, match="prior_anneal_fraction"):
        GANQLearning(env, prior="default", prior_anneal_fraction=0.0)


@pytest.mark.slow
def test_default_gan_agent_does_not_collapse_on_the_map_that_broke_it() -> None:
    """map_seed 3 (optimum 1.0) collapsed to success 0 with the former term default (step bound 0.1, constant)."""
    env = gym.make("RandomisedFrozenLake-v0", map_seed=3)
    rows = env.unwrapped.map
    agent = GANQLearning(env, prior="default", seed=0).learn(100_000)
    assert agent.prior_term_mean_abs_change > 0.0
    assert agent.q_table.max() <= 1.0 + 1e-6  # a 0/1 reward bounds every true Q-value by 1
    assert evaluate_greedy([rows], agent.q_table.copy())[0] >= 0.9
    assert np.isfinite(agent.q_table).all()
