"""The batched Q-learning engine: determinism, exact special cases, the env's dynamics, the author's data."""

from __future__ import annotations

import json
from pathlib import Path

import gymnasium as gym
import numba
import numpy as np
import pytest

import gan_transfer  # noqa: F401  (registers the env)
from gan_transfer.dataset.engine import run_seed, train_q_learning
from gan_transfer.envs.maps import all_valid_maps
from gan_transfer.envs.model import build_model, optimal_q_tables
from gan_transfer.updates import THESIS_FAILURE_PENALTY, td_target, td_update

DATA = Path(__file__).parent / "data"
CLASSIC = ("SFFF", "FHFH", "FFFH", "HFFG")
OPEN_HOLE = ("SFFF", "FFHF", "FFFF", "HFFG")
MAPS_3X3 = all_valid_maps(3)


def test_seed_is_stable_hash() -> None:
    # a stable hash of (seed, restart, map id): the same in every process and on every run
    assert run_seed(0, 0, "SFFG") == run_seed(0, 0, "SFFG")
    assert len({run_seed(0, r, "SFFG") for r in range(50)} | {run_seed(1, 0, "SFFG")}) == 51
    assert 0 <= run_seed(123, 4, "SFFFFHFHFFFHHFFG") < 2**64


def test_results_independent_of_threads_and_batching() -> None:
    kwargs = dict(episodes=300, restarts=3, seed=5)
    one = train_q_learning(MAPS_3X3, n_threads=1, **kwargs)
    two = train_q_learning(MAPS_3X3, n_threads=min(2, numba.config.NUMBA_NUM_THREADS), **kwargs)
    np.testing.assert_array_equal(one.q_tables, two.q_tables)
    np.testing.assert_array_equal(one.all_scores, two.all_scores)
    np.testing.assert_array_equal(one.timesteps, two.timesteps)
    # a map's result does not depend on the other maps of the batch or on its position
    alone = train_q_learning(MAPS_3X3[7:9][::-1], n_threads=1, **kwargs)
    np.testing.assert_array_equal(alone.q_tables, one.q_tables[[8, 7]])
    other_seed = train_q_learning(MAPS_3X3, episodes=300, restarts=3, seed=6)
    assert not np.array_equal(other_seed.q_tables, one.q_tables)


def test_best_restart_is_kept() -> None:
    res = train_q_learning(MAPS_3X3, episodes=200, restarts=4, seed=1)
    np.testing.assert_array_equal(res.train_scores, res.all_scores.max(axis=1))
    np.testing.assert_array_equal(res.restart, np.argmax(res.all_scores, axis=1))
    # run r's stream depends on r alone, so restart 0 of four runs is the single run
    single = train_q_learning(MAPS_3X3, episodes=200, restarts=1, seed=1)
    np.testing.assert_array_equal(single.all_scores[:, 0], res.all_scores[:, 0])
    assert np.all(res.train_scores >= single.train_scores)
    assert np.any(res.restart > 0)


def test_deterministic_dynamics_converge_to_exact_q_star() -> None:
    # without slips, learning rate 1 and full exploration, Q-learning is value iteration on visited pairs
    maps = [CLASSIC, OPEN_HOLE]
    model = build_model(maps, is_slippery=False)
    res = train_q_learning(
        model, episodes=3000, learning_rate=1.0, epsilon=1.0, gamma=0.9, failure_penalty=False, restarts=1
    )
    expected = optimal_q_tables(build_model(maps, is_slippery=False), gamma=0.9)
    np.testing.assert_allclose(res.q_tables, expected, atol=1e-12)


def test_episode_rewards_score_and_rewards() -> None:
    res = train_q_learning([CLASSIC], episodes=2000, restarts=2, reward="inverse_steps", return_episode_rewards=True)
    rewards = res.episode_rewards
    assert rewards.shape == (1, 2, 2000)
    np.testing.assert_allclose(res.all_scores, rewards.mean(axis=-1))
    won = rewards[rewards > 0]
    steps = 6.0 / won  # the reward on reaching G at step t is 2(size-1)/t = 6/t
    np.testing.assert_allclose(steps, np.round(steps), atol=1e-9)
    assert won.size > 0 and steps.min() >= 6 and steps.max() <= 100
    sparse = train_q_learning([CLASSIC], episodes=2000, restarts=1, return_episode_rewards=True)
    assert set(np.unique(sparse.episode_rewards)) <= {0.0, 1.0}


def test_failure_penalty_and_timestep_budget() -> None:
    on = train_q_learning(MAPS_3X3, episodes=500, restarts=1)
    off = train_q_learning(MAPS_3X3, episodes=500, restarts=1, failure_penalty=False)
    assert on.q_tables.min() < 0  # only the penalty makes values negative under a 0/1 reward
    assert off.q_tables.min() >= 0
    budget = train_q_learning(MAPS_3X3, timesteps=4321, restarts=2)
    np.testing.assert_array_equal(budget.timesteps, 4321)
    assert np.all(budget.episodes >= 4321 // 100) and np.all(budget.episodes <= 4321)


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"reward": "dense"}, "unknown reward"),
        ({"episodes": 0}, "episodes"),
        ({"timesteps": -5}, "timesteps"),
        ({"learning_rate": 0.0}, "learning_rate"),
        ({"epsilon": 1.5}, "epsilon"),
        ({"gamma": 1.2}, "gamma"),
        ({"restarts": 0}, "restarts"),
        ({"max_steps": 0}, "max_steps"),
        ({"failure_penalty": -1.0}, "failure_penalty"),
        ({"n_threads": 0}, "n_threads"),
    ],
)
def test_bad_settings_raise(kwargs: dict, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        train_q_learning([CLASSIC], **kwargs)


def test_matches_thesis_author_scores() -> None:
    """External check: the author's settings and one restart reproduce his per-map training scores."""
    records = json.loads((DATA / "thesis_qtables_sample.json").read_text())
    assert len(records) == 85
    maps = [r["map"] for r in records]
    theirs = np.array([r["score"] for r in records])
    ours = train_q_learning(maps, episodes=10_000, restarts=1, seed=0).train_scores
    corr = np.corrcoef(theirs, ours)[0, 1]
    mad = np.abs(theirs - ours).mean()
    assert corr >= 0.98, corr
    assert mad <= 0.01, mad


def _gym_learning_curve(desc: tuple[str, ...], episodes: int, seed: int) -> np.ndarray:
    """Plain Q-learning on the registered gymnasium env, one transition at a time."""
    env = gym.make("RandomisedFrozenLake-v0", desc=list(desc), reward="sparse")
    rng = np.random.default_rng(seed)
    q = np.zeros((env.observation_space.n, 4))
    env.reset(seed=seed)
    curve = np.zeros(episodes)
    for episode in range(episodes):
        s, _ = env.reset()
        while True:
            a = int(rng.integers(4)) if rng.random() < 0.1 else int(np.argmax(q[s]))
            s_next, r, terminated, truncated, _ = env.step(a)
            target = td_target(r, q[s_next].max(), 0.95, 0.0 if terminated else 1.0)
            q[s, a] = td_update(q[s, a], target, 0.8)
            if (terminated or truncated) and r <= 0:
                q[s, a] -= THESIS_FAILURE_PENALTY
            curve[episode] += r
            s = s_next
            if terminated or truncated:
                break
    return curve


def _binned(curves: np.ndarray, width: int) -> tuple[np.ndarray, np.ndarray]:
    """Mean and standard error over runs of each bin of ``width`` episodes."""
    per_run = curves.reshape(len(curves), -1, width).mean(axis=-1)
    return per_run.mean(axis=0), per_run.std(axis=0, ddof=1) / np.sqrt(len(curves))


@pytest.mark.slow
def test_same_learning_curves_as_gymnasium_loop() -> None:
    episodes, width, gym_seeds, engine_runs = 200, 25, 30, 3000
    maps = [CLASSIC, OPEN_HOLE]
    engine = train_q_learning(maps, episodes=episodes, restarts=engine_runs, return_episode_rewards=True)
    wrong = train_q_learning(
        build_model(maps, is_slippery=False), episodes=episodes, restarts=300, return_episode_rewards=True
    )
    for i, desc in enumerate(maps):
        gym_mean, gym_se = _binned(np.array([_gym_learning_curve(desc, episodes, s) for s in range(gym_seeds)]), width)
        eng_mean, eng_se = _binned(engine.episode_rewards[i], width)
        z = (eng_mean - gym_mean) / np.sqrt(gym_se**2 + eng_se**2)
        assert np.all(np.abs(z) < 4), (desc, np.round(z, 2))
        assert np.sum(z**2) < 27.9, (desc, np.round(z, 2))  # chi-square, 8 bins: the 0.9995 quantile
        assert eng_mean[-1] > 2 * eng_mean[0]  # the curves do show learning
        # the comparison has teeth: the same engine with other dynamics is far outside the errors
        wrong_mean, wrong_se = _binned(wrong.episode_rewards[i], width)
        assert np.max(np.abs(wrong_mean - gym_mean) / np.sqrt(gym_se**2 + wrong_se**2)) > 10
