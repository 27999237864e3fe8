"""A family agent's knowledge is of one layout: load/set_env/learn on another are refused; envs reproducible by seed;
a raw MiniGrid env refused naming the call that makes it tabular."""

from __future__ import annotations

import json
import pathlib
import zipfile

import gymnasium as gym
import minigrid  # noqa: F401  (registers MiniGrid's ids)
import numpy as np
import pytest

from gan_transfer import GANQLearning, QLearning
from gan_transfer.families.minigrid_env import MiniGridTask
from gan_transfer.families.registration import register_envs

FAMILY = "SimpleCrossingS9N3"


def make_env(layout_seed: int | None, name: str = FAMILY) -> gym.Env:
    register_envs()
    kwargs = {} if layout_seed is None else {"layout_seed": layout_seed}
    return gym.make(f"gan_transfer/{name}-v0", **kwargs)


@pytest.fixture(scope="module")
def saved(tmp_path_factory) -> pathlib.Path:
    """A family agent trained a little on layout 1 of the family, saved."""
    path = tmp_path_factory.mktemp("agent") / "agent.zip"
    GANQLearning(make_env(1), seed=0).learn(200).save(path)
    return path


def test_the_agent_records_its_family_prior_and_layout(saved) -> None:
    env = make_env(1)
    model = GANQLearning(env, seed=0)
    record = model._task_record
    assert record.family == FAMILY and record.layout == env.get_wrapper_attr("layout_id")
    assert record.prior_id == model.hyperparameters()["prior_id"]
    loaded = GANQLearning.load(saved, env=make_env(1))  # the same layout loads and learns on
    loaded.learn(50, reset_num_timesteps=False)


def test_load_and_set_env_on_another_layout_are_refused(saved) -> None:
    with pytest.raises(ValueError, match="knowledge is of one layout of task family 'SimpleCrossingS9N3'.*new "
                                         r"GANQLearning\(env\)"):
        GANQLearning.load(saved, env=make_env(2))
    model = GANQLearning.load(saved)
    with pytest.raises(ValueError, match="set_env: this agent's knowledge is of one layout"):
        model.set_env(make_env(2))
    model.set_env(make_env(1))  # its own layout is accepted


def test_a_layout_known_only_at_the_first_reset_is_checked_at_learn(saved) -> None:
    model = GANQLearning.load(saved)
    model.set_env(make_env(None))  # the layout is drawn at the first reset: the seed 0 SB3 gives it is not 1's
    model.set_random_seed(0)
    with pytest.raises(ValueError, match="learn: this agent's knowledge is of one layout"):
        model.learn(10)


def test_set_env_of_another_family_and_a_raw_minigrid_env_are_refused(saved) -> None:
    model = GANQLearning.load(saved)
    with pytest.raises(ValueError, match="task family 'SimpleCrossingS9N3'; the env is of task family "
                                         "'SimpleCrossingS9N2'"):
        model.set_env(make_env(1, "SimpleCrossingS9N2"))
    with pytest.raises(ValueError, match=r"MiniGridTask\(env, layout_seed=0\)"):
        model.set_env(gym.make("MiniGrid-SimpleCrossingS9N3-v0"))


def test_a_zip_whose_priors_family_name_was_edited_is_refused(saved, tmp_path) -> None:
    with zipfile.ZipFile(saved) as zf:
        content = {name: zf.read(name) for name in zf.namelist()}
    document = json.loads(content["agent.json"])
    for edit in ("metadata", "both"):
        doc = json.loads(json.dumps(document))
        doc["attributes"]["_prior_metadata"]["family"] = "SimpleCrossingS9N2"
        if edit == "both":
            doc["attributes"]["_task_record"]["family"] = "SimpleCrossingS9N2"
        path = tmp_path / f"{edit}.zip"
        with zipfile.ZipFile(path, "w") as zf:
            for name, data in {**content, "agent.json": json.dumps(doc).encode()}.items():
                zf.writestr(name, data)
        with pytest.raises(ValueError, match="not the one it was saved with.*edited"):
            GANQLearning.load(path)


def test_family_envs_follow_the_first_reset_seed_then_stay_pinned() -> None:
    first, second = make_env(None), make_env(None)
    first.reset(seed=5)
    second.reset(seed=5)
    layout = first.get_wrapper_attr("layout_id")
    assert layout == second.get_wrapper_attr("layout_id") == make_env(5).get_wrapper_attr("layout_id")
    assert first.get_wrapper_attr("layout_seed") == 5
    first.reset(seed=6)  # pinned: a later seed does not change it
    assert first.get_wrapper_attr("layout_id") == second.get_wrapper_attr("layout_id")
    # an agent's seed reaches the first reset through SB3: the same seed, the same layout and table
    a, b = (QLearning(make_env(None), seed=3).learn(300) for _ in range(2))
    assert a.env.get_attr("layout_id") == b.env.get_attr("layout_id")
    np.testing.assert_array_equal(a.q_table, b.q_table)


@pytest.mark.parametrize("agent", [QLearning, GANQLearning])
def test_a_raw_minigrid_env_is_refused_naming_the_call_and_that_call_works(agent) -> None:
    with pytest.raises(ValueError, match=r"MiniGridTask\(env, layout_seed=0\)"):
        agent(gym.make("MiniGrid-Empty-8x8-v0"))
    with pytest.raises(ValueError, match="MiniGridTask"):
        agent("MiniGrid-Empty-8x8-v0")
    if agent is QLearning:  # any MiniGrid env, made tabular by the one call, learns
        env = MiniGridTask(gym.make("MiniGrid-Empty-8x8-v0"), layout_seed=0)
        assert env.layout_id is not None
        QLearning(env, seed=0).learn(200)
        with pytest.raises(ValueError, match="MiniGridTask"):
            QLearning(env).set_env(gym.make("MiniGrid-Empty-8x8-v0"))
