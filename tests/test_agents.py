"""QLearning and GANQLearning: update rules, the SB3 contract, saving with the prior inside, errors."""

from __future__ import annotations

import json
import zipfile

import gymnasium as gym
import numpy as np
import pytest
from stable_baselines3.common.callbacks import (
    CallbackList,
    CheckpointCallback,
    EvalCallback,
    StopTrainingOnMaxEpisodes,
    StopTrainingOnRewardThreshold,
)
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.logger import configure
from stable_baselines3.common.monitor import Monitor

import gan_transfer
from gan_transfer import GANQLearning, QLearning
from gan_transfer.agents import QTablePolicy
from gan_transfer.envs import all_valid_maps
from gan_transfer.envs.model import evaluate_greedy, optimal_q_tables
from gan_transfer.prior import PolicyGAN

CLASSIC = ("SFFF", "FHFH", "FFFH", "HFFG")
NO_EXPLORATION = dict(exploration_initial_eps=0.0, exploration_final_eps=0.0)


@pytest.fixture(scope="module")
def tiny_prior() -> PolicyGAN:
    """A small GAN fitted for a few epochs on exact Q-tables of 40 maps (about a second)."""
    maps = all_valid_maps(4)[:40]
    tables = optimal_q_tables(maps, gamma=0.95)
    return PolicyGAN(size=4, generator_hidden=(32,), discriminator_hidden=(32, 16), z_dim=8).fit(
        tables, epochs=5, batch_size=16, seed=0
    )


def make_env(**kwargs) -> gym.Env:
    kwargs.setdefault("map_seed", 3)
    kwargs.setdefault("reward", "sparse")
    return gym.make("RandomisedFrozenLake-v0", **kwargs)


# ---------------------------------------------------------------------------------- policy


def test_policy_predict_scalar_batch_and_ties():
    env = make_env()
    policy = QTablePolicy(env.observation_space, env.action_space, seed=0)
    policy.q_table[3] = [0.0, 1.0, 1.0, 0.5]  # tie between 1 and 2: the first index wins
    action, state = policy.predict(3, deterministic=True)
    assert action.shape == () and int(action) == 1 and state is None
    actions, _ = policy.predict(np.array([3, 0, 3]), deterministic=True)
    np.testing.assert_array_equal(actions, [1, 0, 1])
    policy.exploration_rate = 1.0
    random_actions = policy.predict(np.full(400, 3), deterministic=False)[0]
    assert set(random_actions.tolist()) == {0, 1, 2, 3}
    policy.exploration_rate = 0.0
    assert (policy.predict(np.full(50, 3), deterministic=False)[0] == 1).all()
    with pytest.raises(ValueError, match="out of range"):
        policy.predict(16)


def test_table_is_the_buffer_storage_and_stays_on_cpu():
    model = QLearning(make_env(), seed=0)
    buf = model.policy.q_table_tensor
    assert np.shares_memory(model.q_table, buf.numpy()) and buf.dtype.is_floating_point and buf.device.type == "cpu"
    model.policy.to("meta")  # any device move is refused: the numpy view must stay the buffer
    assert model.policy.q_table_tensor.device.type == "cpu"
    model.learn(300)
    np.testing.assert_array_equal(model.get_parameters()["policy"]["q_table_tensor"].numpy(), model.q_table)


# ----------------------------------------------------------------------------- update rules


@pytest.mark.parametrize("n_envs", [1, 3])
def test_truncation_bootstraps_and_termination_does_not(n_envs):
    gamma = 0.9
    q0 = np.zeros((4, 4))
    q0[0, 2] = 1.0  # greedy: RIGHT from S
    q0[1] = [0.5, 0.2, 0.1, 0.0]
    # "SF/FG", RIGHT moves to the F at 1, then the 1-step limit truncates: target = 0 + gamma * max Q[1]
    venv = make_vec_env("RandomisedFrozenLake-v0", n_envs=n_envs, seed=0,
                        env_kwargs=dict(desc=["SF", "FG"], is_slippery=False, max_episode_steps=1))
    model = QLearning(venv, learning_rate=1.0, gamma=gamma, q_init=q0, seed=0, **NO_EXPLORATION).learn(n_envs)
    assert model.num_timesteps == n_envs and model._episode_num == n_envs
    assert model.q_table[0, 2] == pytest.approx(gamma * 0.5)
    # "SH/FG": RIGHT falls in the hole: terminated, no bootstrap (even from a nonzero row)
    env = gym.make("RandomisedFrozenLake-v0", desc=["SH", "FG"], is_slippery=False, max_episode_steps=5)
    model = QLearning(env, learning_rate=1.0, gamma=gamma, q_init=q0, seed=0, **NO_EXPLORATION).learn(1)
    assert model.q_table[0, 2] == 0.0
    model = QLearning(env, learning_rate=1.0, gamma=gamma, q_init=q0, failure_penalty=0.01, seed=0,
                      **NO_EXPLORATION).learn(1)
    assert model.q_table[0, 2] == pytest.approx(-0.01)


@pytest.mark.parametrize("mode", ["whole", "pair", "row"])
def test_l2_pull_restricted_by_mode(mode):
    env = gym.make("RandomisedFrozenLake-v0", desc=["SF", "FG"], is_slippery=False, max_episode_steps=1)
    q0 = np.zeros((4, 4))
    q0[0, 2] = 1.0
    target = np.full((4, 4), 0.25)
    # beta = 1 moves the pulled entries exactly onto the target
    model = QLearning(env, learning_rate=1.0, q_init=q0, l2_target=target, l2_beta=1.0, l2_mode=mode, seed=0,
                      **NO_EXPLORATION).learn(1)
    pulled = {"whole": np.ones((4, 4), bool), "pair": np.zeros((4, 4), bool), "row": np.zeros((4, 4), bool)}[mode]
    pulled[0, 2] = True
    if mode == "row":
        pulled[0] = True
    np.testing.assert_allclose(model.q_table[pulled], 0.25)
    np.testing.assert_array_equal(model.q_table[~pulled], q0[~pulled])


def test_l2_target_defaults_to_the_priors_mean_table_and_is_saved(tiny_prior, tmp_path):
    model = QLearning(make_env(), l2_target=tiny_prior, seed=0)
    np.testing.assert_array_equal(model._l2_target, tiny_prior.mean_table)
    model.save(tmp_path / "l2.zip")
    loaded = QLearning.load(tmp_path / "l2.zip", env=make_env())
    assert loaded.l2_enabled and loaded.l2_mode == "pair"
    np.testing.assert_array_equal(loaded._l2_target, tiny_prior.mean_table)


def test_discriminator_pair_step_matches_the_prior_gradient(tiny_prior):
    env = make_env()
    q0 = np.random.default_rng(0).uniform(0, 0.5, (16, 4))
    common = dict(q_init=q0, seed=4, **NO_EXPLORATION)
    vanilla = QLearning(env, **common).learn(1)
    gan = GANQLearning(env, prior=tiny_prior, prior_warmup_episodes=0, prior_max_step=None, prior_beta=0.5,
                       **common).learn(1)
    diff = gan.q_table - vanilla.q_table
    s, a = 0, int(np.argmax(q0[0]))
    expected = -0.5 * tiny_prior.numpy_discriminator().grad(vanilla.q_table, "squared")[s, a]
    assert diff[s, a] == pytest.approx(expected)
    assert np.count_nonzero(diff) == (1 if expected != 0 else 0)
    bounded = GANQLearning(env, prior=tiny_prior, prior_warmup_episodes=0, prior_max_step=1e-9, prior_beta=0.5,
                           **common).learn(200)
    reference = QLearning(env, **common).learn(200)
    assert np.max(np.abs(bounded.q_table - reference.q_table)) < 1e-6
    warm = GANQLearning(env, prior=tiny_prior, prior_warmup_episodes=10**6, **common).learn(300)
    np.testing.assert_array_equal(warm.q_table, QLearning(env, **common).learn(300).q_table)


@pytest.mark.parametrize("mode", ["whole", "pair", "row"])
def test_every_prior_update_runs_on_a_vecenv_with_resampled_maps(tiny_prior, mode):
    venv = make_vec_env(make_env, n_envs=2, seed=0, env_kwargs=dict(map_seed=None, resample="reset"))
    common = dict(seed=0, prior_warmup_episodes=0)
    model = GANQLearning(venv, prior=tiny_prior, prior_update=mode, **common).learn(600)
    vanilla = GANQLearning(venv, prior=tiny_prior, prior_update=None, **common).learn(600)
    assert np.all(np.isfinite(model.q_table)) and not np.array_equal(model.q_table, vanilla.q_table)
    assert model.prior_beta == (0.3 if mode == "whole" else 0.5)


def test_global_search_counts_rollouts_and_exact_scoring_costs_nothing(tiny_prior):
    env = make_env()
    model = GANQLearning(env, prior=tiny_prior, init="global_search", prior_update=None, n_samples=6,
                         search_episodes=3, seed=0)
    model.learn(2000)
    assert model.search_timesteps > 0 and model.num_timesteps >= 2000
    exact = GANQLearning(env, prior=tiny_prior, init="global_search", search_scoring="exact", n_samples=8, seed=0)
    scores = exact.global_search(seed=11)
    samples = tiny_prior.sample(8, seed=11)
    np.testing.assert_allclose(scores, evaluate_greedy([exact_map(env)], samples, cross=True)[0])
    np.testing.assert_array_equal(exact.q_table, samples[int(np.argmax(scores))])
    assert exact.search_timesteps == 0 and exact.num_timesteps == 0
    by_hand = GANQLearning(env, prior=tiny_prior, n_samples=4, search_episodes=2, seed=0)
    by_hand.global_search()
    by_hand.learn(1000)
    assert by_hand.search_timesteps > 0 and by_hand.num_timesteps >= 1000


def exact_map(env: gym.Env) -> tuple[str, ...]:
    return env.unwrapped.map


# --------------------------------------------------------------------------- SB3 contract


def test_learn_signature_vecenv_and_continuation():
    venv = make_vec_env(make_env, n_envs=3, seed=0)
    model = QLearning(venv, seed=0)
    model.learn(total_timesteps=900, callback=None, log_interval=5, tb_log_name="q", reset_num_timesteps=True,
                progress_bar=False)
    assert model.num_timesteps == 900
    model.learn(300, reset_num_timesteps=False)
    assert model.num_timesteps == 1200
    model.learn(300, reset_num_timesteps=True)
    assert model.num_timesteps == 300


def test_predict_evaluate_policy_and_progress_bar():
    env = make_env()
    model = QLearning(env, seed=0).learn(2000, progress_bar=True)
    mean, std = evaluate_policy(model, Monitor(make_env()), n_eval_episodes=5, deterministic=True)
    assert 0.0 <= mean <= 1.0 and std >= 0.0
    action, _ = model.predict(0, deterministic=True)
    assert int(action) == int(np.argmax(model.q_table[0]))


def test_save_load_round_trip_carries_the_prior_as_tensors(tiny_prior, tmp_path):
    ckpt = tmp_path / "prior" / "tiny"
    tiny_prior.save(ckpt)
    env = make_env()
    model = GANQLearning(env, prior=str(ckpt), prior_warmup_episodes=0, seed=0).learn(1500)
    model.save(tmp_path / "agent.zip")
    for f in (tmp_path / "prior").iterdir():  # the original checkpoint is gone
        f.unlink()
    loaded = GANQLearning.load(tmp_path / "agent.zip", env=make_env())
    obs = np.arange(16)
    np.testing.assert_array_equal(loaded.predict(obs, deterministic=True)[0], model.predict(obs, deterministic=True)[0])
    np.testing.assert_array_equal(loaded.q_table, model.q_table)
    assert loaded.prior_update == "pair" and loaded.prior_beta == 0.5
    q = np.random.default_rng(1).uniform(0, 1, (16, 4))
    assert loaded.prior.numpy_discriminator().score(q) == pytest.approx(tiny_prior.numpy_discriminator().score(q))
    np.testing.assert_array_equal(loaded.prior.sample(4, seed=2), tiny_prior.sample(4, seed=2))
    loaded.learn(500)  # goes on learning with the prior from the zip
    with zipfile.ZipFile(tmp_path / "agent.zip") as zf:
        data = json.loads(zf.read("agent.json"))["attributes"]
    assert "prior" not in data and isinstance(data["_prior_metadata"], dict)  # plain JSON, not pickled
    assert data["_prior_metadata"]["format"] == "gan_transfer.policy_gan"


def test_get_and_set_parameters(tiny_prior):
    a = GANQLearning(make_env(), prior=tiny_prior, seed=0).learn(1000)
    other = PolicyGAN.untrained_like(tiny_prior, seed=5)
    b = GANQLearning(make_env(), prior=other, seed=1)
    b.set_parameters(a.get_parameters(), exact_match=True)
    np.testing.assert_array_equal(b.q_table, a.q_table)
    q = np.random.default_rng(2).uniform(0, 1, (16, 4))
    assert b.prior.numpy_discriminator().score(q) == pytest.approx(a.prior.numpy_discriminator().score(q))
    assert np.shares_memory(b.q_table, b.policy.q_table_tensor.numpy())


def test_eval_callback_stops_on_reward_threshold_and_checkpoints(tmp_path):
    model = QLearning(make_env(), seed=0)
    stop = StopTrainingOnRewardThreshold(reward_threshold=-1.0)  # any mean reward passes
    eval_cb = EvalCallback(Monitor(make_env()), callback_on_new_best=stop, eval_freq=500, n_eval_episodes=2,
                           best_model_save_path=str(tmp_path / "best"))
    ckpt = CheckpointCallback(save_freq=200, save_path=str(tmp_path / "ckpt"), name_prefix="q")
    model.learn(5000, callback=CallbackList([ckpt, eval_cb]))
    assert model.num_timesteps == 500  # stopped at the first evaluation
    saved = sorted((tmp_path / "ckpt").glob("q_*_steps.zip"))
    assert [p.name for p in saved] == ["q_200_steps.zip", "q_400_steps.zip"]
    assert QLearning.load(saved[-1]).q_table.shape == (16, 4)
    assert (tmp_path / "best" / "best_model.zip").is_file()


def test_stop_on_max_episodes_and_set_logger(tmp_path):
    model = QLearning(make_env(), seed=0)
    model.set_logger(configure(str(tmp_path), ["csv"]))
    model.learn(100_000, callback=[StopTrainingOnMaxEpisodes(max_episodes=7)], log_interval=2)
    assert model._episode_num == 7
    header = (tmp_path / "progress.csv").read_text().splitlines()[0]
    assert "rollout/ep_rew_mean" in header and "rollout/success_rate" in header


@pytest.mark.slow
def test_defaults_solve_the_classic_map():
    model = QLearning(gym.make("FrozenLake-v1"), seed=0).learn(100_000)
    assert evaluate_greedy([CLASSIC], model.q_table[None])[0] >= 0.7


def test_thesis_preset():
    preset = QLearning.thesis_preset()
    assert preset == dict(learning_rate=0.8, gamma=0.95, exploration_initial_eps=0.1, exploration_final_eps=0.1,
                          exploration_fraction=1.0, failure_penalty=0.01)
    model = QLearning(make_env(), seed=0, **preset).learn(500)
    assert model.policy.exploration_rate == 0.1


# --------------------------------------------------------------------------------- errors


def test_errors(tiny_prior):
    with pytest.raises(ValueError, match="Discrete"):
        QLearning(gym.make("CartPole-v1"))
    with pytest.raises(ValueError, match="Discrete"):
        QLearning(gym.make("Pendulum-v1"))
    with pytest.raises(ValueError, match="states"):
        GANQLearning(make_env(size=3, map_seed=0), prior=tiny_prior)
    with pytest.raises(ValueError, match="states"):
        QLearning(make_env(size=5, map_seed=0), l2_target=tiny_prior)
    bad = np.zeros((16, 4))
    bad[2, 1] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        QLearning(make_env(), q_init=bad)
    with pytest.raises(ValueError, match="NaN"):
        QLearning(make_env(), l2_target=bad)
    with pytest.raises(ValueError, match="NaN"):
        QLearning(make_env()).policy.set_q_table(bad)
    with pytest.raises(ValueError, match="unknown prior update"):
        GANQLearning(make_env(), prior=tiny_prior, prior_update="diagonal")
    with pytest.raises(ValueError, match="unknown prior update"):
        QLearning(make_env(), l2_mode="column")
    with pytest.raises(ValueError, match="prior must be"):
        GANQLearning(make_env(), prior=None)
    with pytest.raises(ValueError, match="shape"):
        QLearning(make_env(), q_init=np.zeros((9, 4)))


def test_package_import_stays_light():
    import subprocess
    import sys

    code = "import sys, gan_transfer; print('torch' in sys.modules, 'stable_baselines3' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.split()
    assert out == ["False", "False"]
    assert gan_transfer.QLearning is QLearning
