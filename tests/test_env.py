"""RandomisedFrozenLake-v0: registration, checkers, seeding, rewards, map switching, rendering."""

import subprocess
import sys
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import gan_transfer  # noqa: F401  (registers the env)
from gan_transfer.envs import RandomisedFrozenLakeEnv

CLASSIC = ["SFFF", "FHFH", "FFFH", "HFFG"]


@pytest.mark.parametrize(
    "kwargs", [dict(), dict(resample="reset"), dict(reward="sparse", size=8, p=0.7), dict(desc=CLASSIC)]
)
def test_checkers_pass_without_warnings(kwargs):
    env = gym.make("RandomisedFrozenLake-v0", **kwargs)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env.unwrapped, skip_render_check=True)
        sb3_check_env(env.unwrapped, warn=True)


def test_make_by_module_string_in_a_fresh_process():
    code = (
        "import gymnasium as gym, sys\n"
        "assert 'gan_transfer' not in sys.modules\n"
        "env = gym.make('gan_transfer:RandomisedFrozenLake-v0', desc=['SFFF','FHFH','FFFH','HFFG'])\n"
        "obs, info = env.reset(seed=0)\n"
        "print(info['map_id'], env.spec.max_episode_steps)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["SFFFFHFHFFFHHFFG", "100"]


def test_max_episode_steps_override_for_larger_maps():
    env = gym.make("RandomisedFrozenLake-v0", size=8, max_episode_steps=200)
    assert env.spec.max_episode_steps == 200


def test_map_seed_fixes_the_map():
    a = gym.make("RandomisedFrozenLake-v0", map_seed=3).unwrapped.map_id
    b = gym.make("RandomisedFrozenLake-v0", map_seed=3).unwrapped.map_id
    others = {gym.make("RandomisedFrozenLake-v0", map_seed=s).unwrapped.map_id for s in range(10)}
    assert a == b
    assert len(others) > 5


def test_resample_on_reset_is_reproducible():
    def ids(seed):
        env = gym.make("RandomisedFrozenLake-v0", resample="reset")
        out = [env.reset(seed=seed)[1]["map_id"]]
        out += [env.reset()[1]["map_id"] for _ in range(5)]
        return out

    assert ids(7) == ids(7)
    assert ids(7) != ids(8)
    assert len(set(ids(7))) > 2


def test_reset_option_switches_map_and_rebuilds_transitions():
    env = gym.make("RandomisedFrozenLake-v0", desc=CLASSIC)
    other = ["SFFF", "FFFF", "FFFF", "FFFG"]
    _, info = env.reset(seed=0, options={"desc": other})
    assert info["map_id"] == "".join(other)
    assert env.unwrapped.P[5][0] == gym.make("FrozenLake-v1", desc=other).unwrapped.P[5][0]
    with pytest.raises(ValueError, match="this env is 4x4"):
        env.reset(options={"desc": ["SF", "FG"]})


def _walk(env, actions):
    env.reset(seed=0)
    for a in actions:
        obs, reward, terminated, truncated, info = env.step(a)
    return obs, reward, terminated, info


def test_shaped_reward_is_six_over_t_on_a_known_path():
    env = gym.make("RandomisedFrozenLake-v0", desc=CLASSIC, is_slippery=False, reward="inverse_steps")
    # DOWN, DOWN, RIGHT, DOWN, RIGHT, RIGHT: the 6-step path around the holes
    obs, reward, terminated, info = _walk(env, [1, 1, 2, 1, 2, 2])
    assert obs == 15 and terminated and info["is_success"]
    assert reward == pytest.approx(6 / 6)
    # a detour of two extra steps (LEFT into the wall twice) first: t = 8
    obs, reward, terminated, info = _walk(env, [0, 0, 1, 1, 2, 1, 2, 2])
    assert reward == pytest.approx(6 / 8)


def test_hole_gives_zero_and_sparse_gives_one():
    env = gym.make("RandomisedFrozenLake-v0", desc=CLASSIC, is_slippery=False, reward="inverse_steps")
    obs, reward, terminated, info = _walk(env, [1, 2])  # into the hole at (1, 1)
    assert obs == 5 and terminated and reward == 0.0 and not info["is_success"]
    sparse = gym.make("RandomisedFrozenLake-v0", desc=CLASSIC, is_slippery=False, reward="sparse")
    _, reward, _, info = _walk(sparse, [1, 1, 2, 1, 2, 2])
    assert reward == 1.0 and info["map_id"] == "SFFFFHFHFFFHHFFG"


def test_time_limit_truncates_at_100():
    env = gym.make("RandomisedFrozenLake-v0", desc=CLASSIC, is_slippery=False)
    env.reset(seed=0)
    steps = 0
    truncated = terminated = False
    while not (terminated or truncated):
        _, _, terminated, truncated, _ = env.step(0)  # LEFT into the wall forever
        steps += 1
    assert truncated and not terminated and steps == 100


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        (dict(desc=["SFF", "FH", "FFG"]), "map row 1 has length 2, expected 3"),
        (dict(desc=["SFQ", "FHF", "FFG"]), "unknown letters"),
        (dict(desc=["SFF", "FHF", "FFF"]), "0 G"),
        (dict(desc=["SHF", "HFF", "FFG"]), "no path"),
        (dict(size=1), "smallest supported size"),
        (dict(p=0.0), r"\(0, 1\]"),
        (dict(reward="dense"), "unknown reward"),
        (dict(resample="always"), "unknown resample"),
    ],
)
def test_bad_arguments_are_named(kwargs, message):
    with pytest.raises(ValueError, match=message):
        RandomisedFrozenLakeEnv(**kwargs)


def test_rendering_keeps_working():
    env = gym.make("RandomisedFrozenLake-v0", desc=CLASSIC, render_mode="ansi")
    env.reset(seed=0)
    assert "FHFH" in env.render()
    rgb = gym.make("RandomisedFrozenLake-v0", desc=CLASSIC, render_mode="rgb_array")
    rgb.reset(seed=0)
    frame = rgb.render()
    assert isinstance(frame, np.ndarray) and frame.shape == (256, 256, 3)
