"""The planner rows on the Bayes-optimal objective (gan_transfer.benchmark.bayes_optimal_rows)."""

from __future__ import annotations

import numpy as np
import pytest

from gan_transfer.benchmark.bayes_optimal_rows import expected_steps, first_goal_steps, is_deterministic
from gan_transfer.families.bayes_optimal import belief_model, solve_bayes_optimal
from gan_transfer.families.minigrid import MiniGridFamily


@pytest.fixture(scope="module")
def lava_gap_s5():
    family = MiniGridFamily("LavaGapS5")
    probs = family.conditional_sampler(5).layout_probabilities()
    ids = sorted(probs)
    return family, ids, np.array([probs[i] for i in ids])


def test_deterministic_rows_are_exact_and_never_beat_the_limit(lava_gap_s5):
    family, ids, prior = lava_gap_s5
    optimum = solve_bayes_optimal(belief_model(family, ids, prior))
    for row in ("model_based", "exact_posterior_planner"):
        assert is_deterministic(row, 0.0) and not is_deterministic(row, 0.05)
        steps = first_goal_steps(family, ids, row, [0, 1], 200)
        assert np.all(steps == steps[:1])  # at epsilon 0 the seed changes nothing
        mean, lo, hi = expected_steps(steps, prior)
        assert lo == mean == hi >= optimum.value - 1e-9
        for j, x in enumerate(ids):  # no run is shorter than its layout's own shortest path
            known = solve_bayes_optimal(belief_model(family, [x], [1.0])).value
            assert steps[0, j] >= known


def test_a_known_layout_is_walked_in_its_shortest_path(lava_gap_s5):
    family, ids, _ = lava_gap_s5
    # the yardstick plans the floor it assumes; on a layout whose gap lies on the way it goes straight there
    steps = first_goal_steps(family, ids, "model_based", [0], 200)[0]
    shortest = [solve_bayes_optimal(belief_model(family, [x], [1.0])).value for x in ids]
    assert np.any(steps == np.array(shortest))


def test_expected_steps_interval_and_refusals():
    prior = np.array([0.25, 0.75])
    steps = np.array([[4, 10], [6, 10], [5, 12], [5, 8]])
    mean, lo, hi = expected_steps(steps, prior)
    assert mean == pytest.approx(0.25 * 5 + 0.75 * 10)
    assert lo < mean < hi
    with pytest.raises(ValueError, match="never reached"):
        expected_steps(np.array([[4, -1]]), prior)
    with pytest.raises(ValueError, match="n_seeds, 2"):
        expected_steps(np.array([4, 5]), prior)
    family = MiniGridFamily("LavaGapS5")
    with pytest.raises(ValueError, match="not a planner row"):
        first_goal_steps(family, ["x"], "vanilla", [0], 10)
