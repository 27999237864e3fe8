"""The task-family contract, its exact evaluator, and FrozenLake through it (numbers unchanged)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from gan_transfer.envs import model as fl_model
from gan_transfer.envs.knowledge import KnowledgeTracker
from gan_transfer.envs.map_sets import map_set
from gan_transfer.envs.maps import generate_map
from gan_transfer.families import exact
from gan_transfer.families.base import ALL, Knowledge, layout_id
from gan_transfer.families.frozen_lake import FrozenLakeFamily, transpose
from gan_transfer.families.sparse_model import SparseModel, stack_models


@pytest.fixture(scope="module")
def maps6() -> list[tuple[str, ...]]:
    return [generate_map(6, rng=np.random.default_rng(i)) for i in range(12)]


@pytest.mark.parametrize("reward", ["sparse", "inverse_steps"])
@pytest.mark.parametrize("slippery", [True, False])
def test_frozen_lake_exact_values_equal_the_envs_model(maps6, reward, slippery):
    family = FrozenLakeFamily(reward=reward, is_slippery=slippery)
    model = family.exact_model(maps6)
    q = np.random.default_rng(0).normal(size=(len(maps6), 36, 4))
    q[:6] = fl_model.optimal_q_tables(maps6[:6], gamma=0.95, is_slippery=slippery)  # tables that succeed
    got = exact.evaluate_greedy(model, q)
    want = fl_model.evaluate_greedy(maps6, q, reward=reward, is_slippery=slippery)
    np.testing.assert_allclose(got.returns, want, rtol=0, atol=1e-12)
    np.testing.assert_allclose(got.success, fl_model.evaluate_greedy(maps6, q, is_slippery=slippery), atol=1e-12)
    assert got.success.max() > 0.3 and want.max() > 0.02
    np.testing.assert_allclose(exact.optimal_value(model), fl_model.optimal_value(maps6, reward, is_slippery=slippery),
                               atol=1e-12)
    np.testing.assert_allclose(exact.optimal_value(model, "success"),
                               fl_model.optimal_value(maps6, "sparse", is_slippery=slippery), atol=1e-12)
    cross = exact.evaluate_greedy(model, q[:3], cross=True)
    np.testing.assert_allclose(cross.returns, fl_model.evaluate_greedy(maps6, q[:3], reward, cross=True,
                                                                       is_slippery=slippery), atol=1e-12)


def test_frozen_lake_sets_are_the_map_sets_and_symmetric_sets_are_new():
    family = FrozenLakeFamily()
    assert family.layout_set(6, "test", 30) == map_set(6, "test", 30)
    train = map_set(4, "train", 200)
    assert family.layout_set(4, "validation", 50, exclude=train[:20]) == map_set(
        4, "validation", 50, exclude=[layout_id(m) for m in train[:20]])
    sym = family.layout_set(4, "train_sym", 200)
    keys = [min(layout_id(m), layout_id(transpose(m))) for m in sym]
    assert len(set(keys)) == 200
    plain_keys = [min(layout_id(m), layout_id(transpose(m))) for m in train]
    assert len(set(plain_keys)) < 200  # the plain set holds transposes of its own maps
    held = family.layout_set(4, "test_sym", 40, exclude=sym)
    assert not {family.canonical_id(m) for m in held} & set(keys)


def test_frozen_lake_counts_and_unsplit_sizes():
    family = FrozenLakeFamily()
    assert [family.n_layouts(s) for s in (2, 3, 4)] == [2, 27, 1925]
    assert not family.is_split(3) and family.is_split(4) and family.is_split(8)
    assert len(family.layout_set(3, ALL, 0)) == 27
    with pytest.raises(ValueError, match="unsplit"):
        family.layout_set(3, "train", 5)
    with pytest.raises(ValueError, match="supports sizes"):
        family.generate(1, 0)


def test_transposed_maps_have_equal_values():
    family = FrozenLakeFamily()
    maps = [generate_map(5, rng=np.random.default_rng(i)) for i in range(6)]
    both = family.exact_model(maps + [transpose(m) for m in maps])
    v = exact.optimal_value(both)
    np.testing.assert_allclose(v[:6], v[6:], atol=1e-12)


def test_frozen_lake_knowledge_env_and_sampler():
    family = FrozenLakeFamily()
    tracker = family.knowledge(4, n_runs=2)
    assert isinstance(tracker, KnowledgeTracker) and isinstance(tracker, Knowledge)
    env = family.make_env(("SFFF", "FHFH", "FFFH", "HFFG"))
    assert env.spec.max_episode_steps == 100 and env.unwrapped.map_id == "SFFFFHFHFFFHHFFG"
    env.close()
    sample = family.conditional_sampler(4)
    codes = np.full((3, 16), 3)
    codes[:, 5] = 1  # a known hole
    drawn = sample(codes, np.random.default_rng(0))
    assert len(drawn) == 3 and all(m[1][1] == "H" for m in drawn)
    assert all(family.check_layout(m) == m for m in drawn)
    description = family.describe()
    assert description["family"] == "FrozenLake" and description["version"] == 1
    assert len(description["layouts_sha256"]) == 64 and "source_sha256" not in description


def test_bad_layouts_name_the_family_and_rule():
    family = FrozenLakeFamily()
    with pytest.raises(ValueError, match="FrozenLake.*square"):
        family.check_layout(("SFF", "FG"))
    with pytest.raises(ValueError, match="unknown tile"):
        family.check_layout(("SX", "FG"))
    with pytest.raises(ValueError, match="no path"):
        family.exact_model([("SH", "HG")])
    with pytest.raises(ValueError, match="several sizes"):
        family.exact_model([("SF", "FG"), ("SFF", "FFF", "FFG")])


def _model() -> SparseModel:
    return FrozenLakeFamily().exact_model([generate_map(4, rng=np.random.default_rng(1))])


def test_broken_models_are_refused_by_rule():
    good = _model()
    probs = good.probs.copy()
    probs[0, 3, 1, 0] = 0.5
    with pytest.raises(ValueError, match="'FrozenLake'.*state 3, action 1 sums to"):
        dataclasses.replace(good, probs=probs).check()
    nxt = good.next_states.copy()
    nxt[0, 0, 0, 0] = 99
    with pytest.raises(ValueError, match="outside"):
        dataclasses.replace(good, next_states=nxt).check()
    terminal = good.terminal.copy()
    terminal[0, 0] = True
    with pytest.raises(ValueError, match="start of layout 0 is terminal"):
        dataclasses.replace(good, terminal=terminal).check()
    success = np.zeros_like(good.success)
    with pytest.raises(ValueError, match="no success state can be reached"):
        dataclasses.replace(good, success=success).check()


def test_stacking_pads_outcomes_and_keeps_values():
    a = _model()
    b = FrozenLakeFamily(is_slippery=False).exact_model([generate_map(4, rng=np.random.default_rng(2))])
    b = dataclasses.replace(b, next_states=b.next_states[..., :1], probs=np.ones_like(b.probs[..., :1]),
                            rewards=b.rewards[..., :1]).check()
    both = stack_models([a, b])
    assert both.next_states.shape == (2, 16, 4, 3)
    np.testing.assert_allclose(exact.optimal_value(both), np.r_[exact.optimal_value(a), exact.optimal_value(b)])


def test_step_scale_is_read_and_q_tables_are_checked():
    model = FrozenLakeFamily(is_slippery=False).exact_model([("SF", "FG")])
    # two steps to the goal at best: the reward of step 2 counts, unless waiting a step (a wall bump) pays more
    assert exact.optimal_value(dataclasses.replace(model, step_scale=np.array([5.0, 7.0, 11.0])))[0] == 11.0
    scaled = dataclasses.replace(model, step_scale=np.array([5.0, 7.0, 3.0]))
    assert exact.optimal_value(scaled)[0] == pytest.approx(7.0)
    q = np.zeros((1, 4, 4))
    q[0, :, 2] = 1.0  # RIGHT then stuck at the wall
    q[0, 1, 1] = 2.0  # DOWN from the top-right cell
    values = exact.evaluate_greedy(scaled, q)
    assert values.returns[0] == pytest.approx(7.0) and values.success[0] == 1.0
    with pytest.raises(ValueError, match="needs"):
        exact.evaluate_greedy(model, np.zeros((1, 5, 4)))
    with pytest.raises(ValueError, match="cross=True"):
        exact.evaluate_greedy(model, np.zeros((2, 4, 4)))
    with pytest.raises(ValueError, match="objective"):
        exact.optimal_value(model, "speed")


def test_registry_resolves_names_and_refuses_unknown_ones():
    from gan_transfer.families.registry import family_names, get_family

    assert "FrozenLake" in family_names()
    family = get_family("FrozenLake", reward="inverse_steps")
    assert isinstance(family, FrozenLakeFamily) and family.reward == "inverse_steps"
    assert get_family(family) is family
    with pytest.raises(ValueError, match="unknown task family 'Lake'"):
        get_family("Lake")


@pytest.mark.parametrize("slippery", [True, False])
def test_discounted_q_star_equals_the_envs_model(maps6, slippery):
    model = FrozenLakeFamily(is_slippery=slippery).exact_model(maps6)
    np.testing.assert_allclose(exact.optimal_q_tables(model, gamma=0.95),
                               fl_model.optimal_q_tables(maps6, gamma=0.95, is_slippery=slippery), atol=1e-8)
    steps = FrozenLakeFamily(reward="inverse_steps").exact_model(maps6[:2])
    with pytest.raises(ValueError, match="depends on the step count"):
        exact.optimal_q_tables(steps)
    assert exact.optimal_q_tables(steps, stationary_reward=True).shape == (2, 36, 4)
    with pytest.raises(ValueError, match="discount"):
        exact.optimal_q_tables(model, gamma=1.0)
