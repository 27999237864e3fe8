"""MiniGrid's families: layouts from MiniGrid's generator, the exact model against MiniGrid's env, the wrapper."""

from __future__ import annotations

import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest
from minigrid.minigrid_env import MiniGridEnv

import gan_transfer  # noqa: F401  (registers the ids)
from gan_transfer.families import exact
from gan_transfer.families.crosscheck import check_family, run_episode
from gan_transfer.families.minigrid import MINIGRID_IDS, N_LAYOUTS, MiniGridFamily
from gan_transfer.families.minigrid_knowledge import FLOOR, GOAL, LAVA, UNKNOWN, WALL
from gan_transfer.families.registry import get_family

TILE_CODE = {"S": FLOOR, "F": FLOOR, "W": WALL, "L": LAVA, "G": GOAL}


def fifty_layouts(family: MiniGridFamily) -> list[tuple[str, ...]]:
    size = family.sizes[0]
    return family.all_layouts(size)[:50] if not family.is_split(size) else family.layout_set(size, "test", 50)


@pytest.mark.parametrize("name", sorted(MINIGRID_IDS))
def test_model_equals_minigrids_env_on_50_layouts_with_every_ending(name):
    family = get_family(name)
    layouts = fifty_layouts(family)
    endings = check_family(family, layouts, seed=1, policies=("towards_goal",))
    endings += check_family(family, layouts[:10], seed=2, policies=("random",))
    endings += check_family(family, layouts[:2], seed=3, policies=("wander",))
    assert endings["success"] > 0 and endings["truncation"] > 0
    assert (endings["failure"] > 0) == name.startswith("Lava")


@pytest.mark.parametrize("name", sorted(N_LAYOUTS))
def test_small_families_have_the_counted_layouts_and_are_unsplit(name):
    family = get_family(name)
    size = family.sizes[0]
    every = family.all_layouts(size)
    assert len(every) == N_LAYOUTS[name] == len(set(every))
    assert {family.generate(size, seed) for seed in range(10_000, 10_400)} <= set(every)
    assert not family.is_split(size)
    with pytest.raises(ValueError, match="unsplit"):
        family.layout_set(size, "train", 10)


def test_layouts_are_minigrids_draws_and_sets_are_disjoint_by_seed():
    family = get_family("LavaCrossingS9N2")
    env = gym.make("MiniGrid-LavaCrossingS9N2-v0").unwrapped
    env.reset(seed=1_000_007)
    layout = family.generate(9, 1_000_007)
    for y, row in enumerate(layout):
        for x, tile in enumerate(row):
            cell = env.grid.get(x, y)
            assert (cell.type if cell is not None else "floor") == {
                "S": "floor", "F": "floor", "W": "wall", "L": "lava", "G": "goal"}[tile]
    assert family.is_split(9)
    train = family.layout_set(9, "train", 100)
    test = family.layout_set(9, "test", 40, exclude=train)
    assert not set(train) & set(test) and len(set(test)) == 40
    assert family.symmetries(layout) == (layout,)


def test_wrapper_is_minigrids_env_with_a_pinned_layout():
    env = gym.make("gan_transfer/LavaCrossingS9N3-v0", layout_seed=11)
    assert isinstance(env.unwrapped, MiniGridEnv)
    assert env.observation_space == gym.spaces.Discrete(324) and env.action_space == gym.spaces.Discrete(3)
    assert env.spec.max_episode_steps is None and env.unwrapped.max_steps == 324
    first = env.reset(seed=0)[1]["layout_id"]
    for seed in (1, None, 2):
        assert env.reset(seed=seed)[1]["layout_id"] == first
    family = get_family("LavaCrossingS9N3")
    assert "".join(family.generate(9, 11)) == first
    with pytest.raises(ValueError, match="action"):
        env.step(3)
    env.close()


def test_family_env_of_a_drawn_layout_and_its_errors():
    family = get_family("LavaGapS7")
    layout = family.all_layouts(7)[4]
    env = family.make_env(layout)
    assert env.reset()[1]["layout_id"] == "".join(layout)
    env.close()
    with pytest.raises(ValueError, match="not drawn by this family"):
        get_family("LavaGapS7").make_env(layout)
    with pytest.raises(ValueError, match="another layout"):
        family.make_env(layout, seed=family.seed_of(family.all_layouts(7)[0]))
    with pytest.raises(ValueError, match="supports sizes \\[7\\]"):
        family.generate(9, 0)
    with pytest.raises(ValueError, match="unknown MiniGrid family"):
        MiniGridFamily("LavaCrossingS9N9")
    with pytest.raises(ValueError, match="unknown tile"):
        family.exact_model([layout[:-1] + ("WWWWWWX",)])
    blocked = list(layout)
    blocked[1] = "WSWFFFW"
    blocked[2] = "WWFFFFW"
    with pytest.raises(ValueError, match="no success state can be reached"):
        family.exact_model([tuple(blocked)])


def test_exact_values_of_the_optimum_and_its_greedy_table():
    family = get_family("LavaGapS5")
    layouts = family.all_layouts(5)
    model = family.exact_model(layouts)
    best = exact.optimal_value(model)
    # the best path to the goal: reward 1 - 0.9 t / 100 for the fewest steps t
    steps = np.round((1 - best) / 0.9 * 100).astype(int)
    assert set(steps) <= set(range(4, 9)) and np.allclose(best, 1 - 0.9 * steps / 100)
    assert np.allclose(exact.optimal_value(model, "success"), 1.0)
    q = np.zeros((len(layouts), model.n_states, 3))
    q[:, :, 2] = 1.0  # always forward: east along row 1, into the wall or the lava
    values = exact.evaluate_greedy(model, q)
    assert np.all(values.success == 0.0) and np.all(values.returns == 0.0)
    # the discounted Q* (reward unscaled) goes by a shortest path: its greedy policy attains the optimum
    q_star = exact.optimal_q_tables(model, gamma=0.95, stationary_reward=True)
    np.testing.assert_allclose(exact.evaluate_greedy(model, q_star).returns, best, atol=1e-12)


def test_knowledge_learns_only_true_cells_from_transitions():
    family = get_family("LavaCrossingS9N2")
    layouts = family.layout_set(9, "validation", 5)
    rng = np.random.default_rng(0)
    lava_learnt = 0
    for layout in layouts:
        tracker = family.knowledge(9)
        truth = np.array([TILE_CODE[c] for c in "".join(layout)])
        known_at_start = tracker.codes[0] != UNKNOWN
        assert np.all(tracker.codes[0][known_at_start] == truth[known_at_start])
        env = family.make_env(layout)
        for _ in range(10):  # random actions: on these layouts they soon meet walls and lava
            state, _ = env.reset()
            done = False
            while not done:
                nxt, reward, terminated, truncated, _ = env.step(int(rng.integers(3)))
                tracker.observe(state, nxt, reward, terminated)
                state, done = nxt, terminated or truncated
        env.close()
        known = tracker.codes[0] != UNKNOWN
        assert np.all(tracker.codes[0][known] == truth[known])
        assert known.sum() > known_at_start.sum()
        lava_learnt += int(np.any(tracker.codes[0] == LAVA))
    assert lava_learnt >= 3
    with pytest.raises(ValueError, match="one entry per run"):
        tracker.observe([0, 1], [0], [0.0], [False])


def test_knowledge_rules_one_transition_at_a_time():
    tracker = get_family("SimpleCrossingS9N1").knowledge(9, n_runs=3)
    start = (1 * 9 + 1) * 4  # x=1, y=1 facing east
    east = (1 * 9 + 2) * 4
    # run 0 turns (nothing new), run 1 is blocked facing north (a wall: the frame, known), run 2 moves east
    learnt = tracker.observe([start, start + 3, start], [start + 1, start + 3, east], [0.0, 0.0, 0.0],
                             [False, False, False])
    assert learnt.tolist() == [False, False, True] and tracker.codes[2, 11] == FLOOR
    blocked = tracker.observe([east], [east], [0.0], [False], runs=np.array([0]))  # blocked facing east at x=2
    assert blocked.tolist() == [True] and tracker.codes[0, 9 + 3] == WALL
    tracker.observe([east], [(1 * 9 + 3) * 4], [0.0], [True], runs=np.array([1]))
    assert tracker.codes[1, 12] == LAVA
    tracker.reset(np.array([1]))
    assert tracker.codes[1, 12] == UNKNOWN and tracker.one_hot().shape == (3, 81, 5)


def test_crosscheck_refuses_a_wrong_model():
    family = get_family("LavaGapS6")
    layouts = family.all_layouts(6)[:1]
    model = family.exact_model(layouts)
    wrong = type(model)(**{**model.__dict__, "step_scale": model.step_scale * 0.5})
    env = family.make_env(layouts[0])
    with pytest.raises(ValueError, match="reward"):
        for _ in range(5):
            run_episode(family, wrong, 0, env, np.random.default_rng(0), "towards_goal")
    env.close()


def test_frozen_lake_env_passes_the_same_crosscheck():
    endings = check_family(get_family("FrozenLake"), get_family("FrozenLake").layout_set(4, "test", 10), seed=0)
    assert sum(endings.values()) == 30 and endings["success"] > 0 and endings["failure"] > 0


def test_importing_the_package_imports_no_minigrid():
    code = "import sys, gan_transfer; print(sorted(m for m in ('minigrid', 'numba', 'torch') if m in sys.modules))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"
