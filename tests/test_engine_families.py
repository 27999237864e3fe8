"""The lockstep engine on task families: MiniGrid's and the example's, and FrozenLake's family == its maps path."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from gan_transfer.engine import (
    EpsilonSchedule,
    KnowledgeTracking,
    ModelBasedPlanner,
    PosteriorSampling,
    UCBExploration,
    run_lockstep,
)
from gan_transfer.engine.dynamics import SparseDynamics
from gan_transfer.families.exact import evaluate_greedy, optimal_q_tables, optimal_value
from gan_transfer.families.frozen_lake import FrozenLakeFamily
from gan_transfer.families.loader import load_family_file
from gan_transfer.families.registry import get_family

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "clustered_lake.py"


@pytest.fixture(scope="module")
def gap():
    family = get_family("LavaGapS5")
    return family, family.all_layouts(5)


@pytest.fixture(scope="module")
def crossing():
    family = get_family("LavaCrossingS9N1")
    return family, family.all_layouts(9)[:8]


@pytest.fixture(scope="module")
def lakes():
    family = load_family_file(f"{EXAMPLE}:ClusteredLake")
    return family, family.layout_set(4, "train", 4)


def _batch(n_layouts: int, seeds=(0, 1)):
    return np.tile(np.arange(n_layouts), len(seeds)), np.repeat(np.asarray(seeds), n_layouts)


def test_frozen_lake_family_through_the_engine_is_the_maps_path():
    family = FrozenLakeFamily()
    maps = family.layout_set(4, "train", 3)
    run_maps, seeds = _batch(3)
    for kw in (dict(epsilon=0.2, learning_rate=0.5, failure_penalty=0.01),
               dict(epsilon=0.0, exploration=UCBExploration(0.01))):
        old = run_lockstep(maps, run_maps, seeds, 3000, 500, gamma=0.95, max_steps=family.max_steps(4), **kw)
        new = run_lockstep(maps, run_maps, seeds, 3000, 500, gamma=0.95, family=family, **kw)
        np.testing.assert_array_equal(new.q_tables, old.q_tables)
        np.testing.assert_array_equal(new.episodes, old.episodes)
        np.testing.assert_array_equal(new.online, old.online)
        np.testing.assert_allclose(new.success, old.success, atol=1e-12)
        np.testing.assert_allclose(new.shaped, old.success, atol=1e-12)  # the family's reward is sparse


def test_frozen_lake_familys_yardstick_is_the_maps_paths():
    family = FrozenLakeFamily()
    maps = family.layout_set(8, "train", 3)
    run_maps, seeds = _batch(3)
    kw = dict(gamma=0.99, epsilon=0.0, td=False)
    old = run_lockstep(maps, run_maps, seeds, 1500, 500, max_steps=family.max_steps(8),
                       components=[KnowledgeTracking(), ModelBasedPlanner()], **kw)
    new = run_lockstep(maps, run_maps, seeds, 1500, 500, family=family,
                       components=[KnowledgeTracking(), ModelBasedPlanner()], **kw)
    np.testing.assert_array_equal(new.q_tables, old.q_tables)
    np.testing.assert_array_equal(new.extra["known"], old.extra["known"])
    np.testing.assert_allclose(new.success, old.success, atol=1e-12)


def test_sparse_draw_is_floor_3u_on_one_third_rows_at_every_boundary():
    model = FrozenLakeFamily().exact_model([("SF", "FG")])
    dyn = SparseDynamics(model)
    ulp = 2.0 ** -53  # the streams' uniforms are multiples of 2**-53
    u = np.concatenate([np.arange(-4, 5) * ulp + b for b in (1 / 3, 2 / 3)] + [np.array([0.0, 1 - ulp])])
    u = np.round(u / ulp) * ulp
    k = np.count_nonzero(u[:, None] >= dyn.cumulative[0, 0, 0][None, :], axis=1)
    np.testing.assert_array_equal(k, (u * 3.0).astype(np.int64))


def test_q_learning_improves_on_minigrid_and_the_example(gap, lakes):
    for family, layouts, steps in ((*gap, 6000), (*lakes, 6000)):
        run_maps, seeds = _batch(len(layouts))
        res = run_lockstep(layouts, run_maps, seeds, steps, steps // 3, gamma=0.99, learning_rate=0.5,
                           epsilon=EpsilonSchedule(1.0, 0.05, 0.5), family=family)
        assert res.q_tables.shape[2] == family.n_actions
        assert res.success[:, -1].mean() > res.success[:, 0].mean() + 0.3, family.name


def test_optimistic_and_ucb_run_on_a_family(gap):
    family, layouts = gap
    run_maps, seeds = _batch(len(layouts))
    for kw in (dict(epsilon=0.05, q_init=1.0, learning_rate=0.5),
               dict(epsilon=0.0, exploration=UCBExploration(0.01, value_max=1.0))):
        res = run_lockstep(layouts, run_maps, seeds, 6000, 3000, gamma=0.9, family=family, **kw)
        assert res.success[:, -1].mean() > 0.6, kw


def test_same_seed_same_numbers_on_a_family(crossing):
    family, layouts = crossing
    run_maps, seeds = _batch(len(layouts))
    kw = dict(gamma=0.99, learning_rate=0.5, epsilon=0.3, family=family)
    a = run_lockstep(layouts, run_maps, seeds, 2000, 500, **kw)
    b = run_lockstep(layouts, run_maps, seeds, 2000, 500, **kw)
    np.testing.assert_array_equal(a.q_tables, b.q_tables)
    np.testing.assert_array_equal(a.online, b.online)
    # a run's numbers do not depend on the batch it shares
    c = run_lockstep(layouts[:1], [0], [1], 2000, 500, **kw)
    np.testing.assert_array_equal(c.q_tables[0], a.q_tables[len(layouts)])


def test_engine_episodes_are_the_envs_on_minigrid(gap):
    """A fixed greedy policy: MiniGrid is deterministic, so the engine's episode return is the env's, exactly."""
    family, layouts = gap
    tables = optimal_q_tables(family.exact_model(layouts), 0.99, stationary_reward=True)
    res = run_lockstep(layouts, np.arange(len(layouts)), np.zeros(len(layouts), int), 200, 200, gamma=0.99,
                       epsilon=0.0, q_init=tables, td=False, window=1, family=family)
    for i, layout in enumerate(layouts):
        env = family.make_env(layout)
        s, _ = env.reset(seed=0)
        total, done = 0.0, False
        while not done:
            s, r, term, trunc, _ = env.step(int(np.argmax(tables[i, s])))
            total, done = total + r, term or trunc
        assert res.online[i, -1] == total > 0


def test_engine_sampled_dynamics_agree_with_the_env_on_a_slippery_family(lakes):
    """The example family slips: a fixed policy's mean return in the engine and in the env, vs the exact value."""
    family, layouts = lakes
    layout = layouts[0]
    table = np.random.default_rng(0).random((1, 16, 4))
    exact = evaluate_greedy(family.exact_model([layout]), table).returns[0]
    n_runs = 20
    res = run_lockstep([layout], np.zeros(n_runs, int), np.arange(n_runs), 2000, 2000, epsilon=0.0,
                       q_init=np.repeat(table, n_runs, axis=0), td=False, window=100_000, family=family)
    engine = (res.online[:, -1] * res.episodes).sum() / res.episodes.sum()
    env = family.make_env(layout)
    env.reset(seed=0)
    returns = []
    for _ in range(400):
        s, _ = env.reset()
        total, done = 0.0, False
        while not done:
            s, r, term, trunc, _ = env.step(int(np.argmax(table[0, s])))
            total, done = total + r, term or trunc
        returns.append(total)
    se = max(np.sqrt(exact * (1 - exact)), 0.05)
    assert abs(engine - exact) < 4 * se / np.sqrt(res.episodes.sum())
    assert abs(np.mean(returns) - exact) < 4 * se / np.sqrt(len(returns))


def test_the_yardstick_reaches_near_optimal_on_lava_crossing_in_few_steps(crossing):
    family, layouts = crossing
    n = len(layouts)
    res = run_lockstep(layouts, np.arange(n), np.zeros(n, int), 2000, 500, gamma=0.99, epsilon=0.0, td=False,
                       family=family, components=[KnowledgeTracking(), ModelBasedPlanner()])
    best = optimal_value(family.exact_model(layouts))
    assert np.all(res.success[:, -1] == 1.0)
    assert np.all(res.shaped[:, -1] >= 0.95 * best)
    assert np.all(res.extra["known"][:, -1] > res.extra["known"][:, 0])


def test_the_yardstick_plans_unknown_cells_free():
    fam = get_family("LavaCrossingS9N1")
    codes = fam.knowledge(9, 1).codes[0]
    layout = fam.assumed_layout(codes, 9)
    assert layout[1][1] == "S" and layout[7][7] == "G" and set(layout[4][1:-1]) == {"F"}
    lake = FrozenLakeFamily()
    assert lake.assumed_layout(lake.knowledge(4, 1).codes[0], 4) == ("SFFF", "FFFF", "FFFF", "FFFG")


def test_bad_family_arguments_are_refused(gap):
    family, layouts = gap
    with pytest.raises(ValueError, match="step limit is the family's"):
        run_lockstep(layouts, [0], [0], 10, 10, max_steps=7, family=family)
    with pytest.raises(ValueError, match="family's own"):
        run_lockstep(layouts, [0], [0], 10, 10, reward="inverse_steps", family=family)
    with pytest.raises(ValueError, match="TaskFamily"):
        run_lockstep(layouts, [0], [0], 10, 10, family="LavaGapS5")
    with pytest.raises(ValueError, match="does not run on task family"):
        run_lockstep(layouts, [0], [0], 10, 10, td=False, family=family,
                     components=[KnowledgeTracking(), PosteriorSampling()])
