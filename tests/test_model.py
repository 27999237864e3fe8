"""The exact model: transitions equal the env's, evaluation equals Monte Carlo, the optimum bounds all."""

import gymnasium as gym
import numpy as np
import pytest

import gan_transfer  # noqa: F401
from gan_transfer.envs import all_valid_maps, generate_map
from gan_transfer.envs.model import build_model, evaluate_greedy, optimal_q_tables, optimal_value

CLASSIC = ("SFFF", "FHFH", "FFFH", "HFFG")


def _env_transition_matrix(env, n_states):
    p = np.zeros((n_states, 4, n_states))
    for s, by_action in env.unwrapped.P.items():
        for a, outcomes in by_action.items():
            for prob, s2, _, _ in outcomes:
                p[s, a, s2] += prob
    return p


@pytest.mark.parametrize("is_slippery", [True, False])
@pytest.mark.parametrize("size", [2, 3, 4, 5, 6, 7, 8])
def test_transitions_equal_the_env_table(size, is_slippery):
    rng = np.random.default_rng(size)
    for _ in range(3):
        rows = generate_map(size, 0.7, rng)
        env = gym.make("RandomisedFrozenLake-v0", desc=rows, is_slippery=is_slippery)
        model = build_model([rows], is_slippery=is_slippery)
        np.testing.assert_allclose(model.transitions[0], _env_transition_matrix(env, size * size), atol=1e-12)
        terminal = np.array([c in "HG" for c in "".join(rows)])
        np.testing.assert_array_equal(model.terminal[0], terminal)


def _monte_carlo(rows, q, episodes, seed):
    env = gym.make("RandomisedFrozenLake-v0", desc=rows, reward="inverse_steps")
    policy = np.argmax(q, axis=1)
    success = np.zeros(episodes)
    shaped = np.zeros(episodes)
    obs, _ = env.reset(seed=seed)
    for i in range(episodes):
        obs, _ = env.reset()
        done = False
        while not done:
            obs, reward, terminated, truncated, info = env.step(int(policy[obs]))
            done = terminated or truncated
        success[i] = info["is_success"]
        shaped[i] = reward
    return success, shaped


@pytest.mark.slow
def test_evaluation_matches_monte_carlo_within_four_standard_errors():
    rng = np.random.default_rng(0)
    maps = [CLASSIC, generate_map(4, 0.8, rng), ("SFFF", "FFFF", "FFFF", "FFFG")]
    q_star = optimal_q_tables(maps, gamma=0.99)
    tables = [q_star[0], rng.random((16, 4)), q_star[2]]
    for rows, q in zip(maps, tables):
        success, shaped = _monte_carlo(rows, q, 20_000, seed=1)
        for reward, samples in (("sparse", success), ("inverse_steps", shaped)):
            exact = evaluate_greedy([rows], q[None], reward=reward)[0]
            # floor the standard error: a near-certain map can give 20,000 identical samples
            se = max(samples.std(ddof=1), 0.01) / np.sqrt(len(samples))
            assert abs(samples.mean() - exact) <= 4 * se + 1e-12, (rows, reward, samples.mean(), exact)


def test_known_optima():
    np.testing.assert_allclose(optimal_value([CLASSIC], "sparse"), [0.7442], atol=5e-4)
    np.testing.assert_allclose(optimal_value([CLASSIC], "inverse_steps"), [0.1732], atol=5e-4)
    maps = all_valid_maps(4)
    assert optimal_value(maps, "sparse").mean() == pytest.approx(0.554, abs=1e-3)
    # deterministic dynamics: the shortest path (6 steps) is certain
    assert optimal_value([CLASSIC], "inverse_steps", is_slippery=False)[0] == pytest.approx(1.0)


def test_optimum_bounds_every_greedy_policy():
    maps = all_valid_maps(3)
    rng = np.random.default_rng(1)
    best = optimal_value(maps, "sparse")
    q_star = optimal_q_tables(maps, gamma=0.999)
    assert np.all(evaluate_greedy(maps, q_star) <= best + 1e-12)
    for _ in range(5):
        assert np.all(evaluate_greedy(maps, rng.random((len(maps), 9, 4))) <= best + 1e-12)
    # a short step limit lowers the optimum
    assert np.all(optimal_value(maps, "sparse", max_steps=5) <= best)


def test_cross_evaluation_agrees_with_zipped():
    maps = all_valid_maps(3)[:7]
    q = np.random.default_rng(2).random((5, 9, 4))
    cross = evaluate_greedy(maps, q, reward="inverse_steps", cross=True)
    assert cross.shape == (7, 5)
    for j in range(5):
        np.testing.assert_allclose(cross[:, j], evaluate_greedy(maps, np.repeat(q[j : j + 1], 7, 0), "inverse_steps"))


def test_argmax_ties_take_the_first_action():
    zeros = np.zeros((1, 16, 4))
    left = np.zeros((1, 16, 4))
    left[..., 0] = 1.0
    assert evaluate_greedy([CLASSIC], zeros)[0] == evaluate_greedy([CLASSIC], left)[0]


def test_model_can_be_built_once_and_passed():
    model = build_model([CLASSIC])
    assert build_model(model) is model
    assert evaluate_greedy(model, np.zeros((1, 16, 4)))[0] == evaluate_greedy([CLASSIC], np.zeros((16, 4)))[0]


@pytest.mark.parametrize(
    ("q", "message"),
    [
        (np.zeros((2, 16, 4)), "2 Q-tables for 1 maps"),
        (np.zeros((1, 9, 4)), r"expected \(n, 16, 4\)"),
        (np.zeros((1, 16, 3)), r"expected \(n, 16, 4\)"),
        (np.full((1, 16, 4), np.nan), "NaN"),
    ],
)
def test_bad_tables_are_named(q, message):
    with pytest.raises(ValueError, match=message):
        evaluate_greedy([CLASSIC], q)


def test_bad_reward_and_maps_are_named():
    with pytest.raises(ValueError, match="unknown reward"):
        evaluate_greedy([CLASSIC], np.zeros((1, 16, 4)), reward="dense")
    with pytest.raises(ValueError, match="several sizes"):
        optimal_value([CLASSIC, ("SF", "FG")])
    with pytest.raises(ValueError, match="single map in a list"):
        optimal_value("SFFFFHFHFFFHHFFG")
    with pytest.raises(ValueError, match="stationary reward"):
        optimal_q_tables([CLASSIC], reward="inverse_steps")
