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
    # eval_freq=0: the agent's own exact evaluation is off, so every eval/* point is the callback's
    model = GANQLearning(env, prior=tiny_prior, tensorboard_log=str(tmp_path), prior_warmup_episodes=5, seed=0,
                         eval_freq=0)
    callbacks = [RewardCurveCallback(), ExactValueCallback(eval_freq=1000), PriorScoreCallback(freq=500),
                 QTableImageCallback(freq=1500)]
    model.learn(3000, callback=callbacks, tb_log_name="gan_pair", log_interval=10)
    acc = read_events(tmp_path / "gan_pair_1")
    scalars = set(acc.Tags()["scalars"])
    for tag in ("rollout/ep_rew_mean", "rollout/success_rate", "curve/reward_rolling", "curve/success_rolling",
                "eval/exact_success", "eval/exact_success_fraction", "eval/exact_return", "prior/score"):
        assert tag in scalars, tag
    assert acc.Tags()["images"] == ["qtable/heatmap"]
    assert [e.step for e in acc.Images("qtable/heatmap")] == [1500, 3000]
    steps = [e.step for e in acc.Scalars("rollout/ep_rew_mean")]
    assert steps == sorted(steps) and steps[-1] == model.num_timesteps  # x axis: timesteps
    # each callback's points at the steps it computed them, with the values it computed
    exact = acc.Scalars("eval/exact_success")
    assert [e.step for e in exact] == callbacks[1].timesteps == [1000, 2000, 3000]
    np.testing.assert_allclose([e.value for e in exact], callbacks[1].success, rtol=1e-6)
    score = acc.Scalars("prior/score")
    assert [e.step for e in score] == callbacks[2].timesteps == list(range(500, 3001, 500))
    np.testing.assert_allclose([e.value for e in score], callbacks[2].scores, rtol=1e-6)
    rolling = acc.Scalars("curve/ep_reward")
    assert [e.step for e in rolling] == callbacks[0].timesteps  # one point per episode, at its last step
    hparams = acc.PluginTagToContent("hparams")
    assert "_hparams_/experiment" in hparams
    assert b"prior_update" in hparams["_hparams_/session_start_info"]


def test_exact_value_callback_keeps_every_point_between_two_dumps(tmp_path):
    env = gym.make("FrozenLake-v1")
    cb = ExactValueCallback(eval_freq=300)
    # log_interval=None: the agent dumps its logs only at the end; recorded values would collapse to one point
    QLearning(env, seed=0, tensorboard_log=str(tmp_path), eval_freq=0).learn(1500, callback=cb, log_interval=None)
    exact = read_events(tmp_path / "QLearning_1").Scalars("eval/exact_success_fraction")
    assert [e.step for e in exact] == [300, 600, 900, 1200, 1500]
    np.testing.assert_allclose([e.value for e in exact], cb.success_fraction, rtol=1e-6)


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
