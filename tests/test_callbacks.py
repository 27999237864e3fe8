"""TensorBoard callbacks: values checked against direct computation, event files read back."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

import gan_transfer  # noqa: F401
from gan_transfer import GANQLearning, QLearning
from gan_transfer.callbacks import (
    ExactValueCallback,
    PriorScoreCallback,
    QTableImageCallback,
    RewardCurveCallback,
)
from gan_transfer.envs import all_valid_maps
from gan_transfer.envs.model import evaluate_greedy, optimal_q_tables, optimal_value
from gan_transfer.envs.task import frozen_lake_task
from gan_transfer.prior import PolicyGAN

CLASSIC = ("SFFF", "FHFH", "FFFH", "HFFG")


@pytest.fixture(scope="module")
def tiny_prior() -> PolicyGAN:
    tables = optimal_q_tables(all_valid_maps(4)[:40], gamma=0.95)
    return PolicyGAN(size=4, generator_hidden=(32,), discriminator_hidden=(32, 16), z_dim=8).fit(
        tables, epochs=5, batch_size=16, seed=0
    )


def read_events(folder) -> EventAccumulator:
    files = sorted(folder.rglob("events.out.tfevents.*"))
    assert len(files) == 1, files
    acc = EventAccumulator(str(files[0]), size_guidance={"scalars": 0, "images": 0, "tensors": 0})
    acc.Reload()
    return acc


def test_tensorboard_scalars_images_and_hparams_read_back(tmp_path, tiny_prior):
    env = gym.make("RandomisedFrozenLake-v0", map_seed=3, reward="inverse_steps")
    model = GANQLearning(env, prior=tiny_prior, tensorboard_log=str(tmp_path), prior_warmup_episodes=5, seed=0)
    callbacks = [RewardCurveCallback(), ExactValueCallback(eval_freq=1000), PriorScoreCallback(freq=500),
                 QTableImageCallback(freq=1500)]
    model.learn(3000, callback=callbacks, tb_log_name="gan_pair", log_interval=10)
    acc = read_events(tmp_path / "gan_pair_1")
    scalars = set(acc.Tags()["scalars"])
    for tag in ("rollout/ep_rew_mean", "rollout/success_rate", "curve/reward_rolling", "curve/success_rolling",
                "eval/exact_success", "eval/exact_success_fraction", "eval/exact_return", "prior/score"):
        assert tag in scalars, tag
    assert acc.Tags()["images"] == ["qtable/heatmap"]
    steps = [e.step for e in acc.Scalars("rollout/ep_rew_mean")]
    assert steps == sorted(steps) and steps[-1] == model.num_timesteps  # x axis: timesteps
    last_exact = acc.Scalars("eval/exact_success")[-1].value
    assert last_exact == pytest.approx(callbacks[1].success[-1], rel=1e-6)
    assert acc.Scalars("prior/score")[-1].value == pytest.approx(callbacks[2].scores[-1], rel=1e-6)
    hparams = acc.PluginTagToContent("hparams")
    assert "_hparams_/experiment" in hparams
    assert b"prior_update" in hparams["_hparams_/session_start_info"]


def test_exact_value_callback_on_gymnasium_frozenlake():
    env = gym.make("FrozenLake-v1")  # gymnasium's own env: desc read from env.unwrapped
    assert frozen_lake_task(env).map == CLASSIC
    cb = ExactValueCallback(eval_freq=700)
    model = QLearning(env, seed=0).learn(1400, callback=cb)
    assert cb.timesteps == [700, 1400]
    direct = evaluate_greedy([CLASSIC], model.q_table[None])[0]
    assert cb.success[-1] == pytest.approx(direct)
    assert cb.success_fraction[-1] == pytest.approx(direct / optimal_value([CLASSIC])[0])
    with pytest.raises(ValueError, match="FrozenLake"):
        frozen_lake_task(gym.make("CliffWalking-v1"))


def test_reward_curve_callback_rolling_window():
    env = gym.make("RandomisedFrozenLake-v0", map_seed=3, reward="sparse")
    cb = RewardCurveCallback()
    model = QLearning(env, seed=0).learn(3000, callback=cb)
    assert cb.window == 20 and len(cb.rewards) == model._episode_num > 20
    assert cb.timesteps == sorted(cb.timesteps) and cb.timesteps[-1] <= model.num_timesteps
    rolling = cb.rolling(cb.successes)
    assert rolling[-1] == pytest.approx(np.mean(cb.successes[-20:]))
    assert rolling[4] == pytest.approx(np.mean(cb.successes[:5]))
    np.testing.assert_array_equal(cb.successes, np.asarray(cb.rewards) > 0)  # sparse reward: success = reward


def test_callback_errors():
    with pytest.raises(ValueError, match="eval_freq"):
        ExactValueCallback(eval_freq=0)
    model = QLearning(gym.make("FrozenLake-v1"), seed=0)
    with pytest.raises(ValueError, match="needs a prior"):
        model.learn(10, callback=PriorScoreCallback())
