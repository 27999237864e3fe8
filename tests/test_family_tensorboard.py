"""TensorBoard on every family as on FrozenLake: 10 points within any budget, exact evaluation for QLearning too,
``policy/map`` on the layout, ``agent_policy_image``/``show_policy`` on a family env."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

from gan_transfer import GANQLearning, QLearning
from gan_transfer.callbacks.family_image import family_legend, family_policy_image
from gan_transfer.callbacks.policy_image import agent_policy_image, show_policy
from gan_transfer.families.registration import register_envs


def make_env() -> gym.Env:
    register_envs()
    return gym.make("gan_transfer/SimpleCrossingS9N3-v0", layout_seed=12345)


def image_tags(folder) -> set[str]:
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    tags: set[str] = set()
    for path in folder.rglob("events*"):
        acc = EventAccumulator(str(path))
        acc.Reload()
        tags |= set(acc.Tags()["images"])
    return tags


@pytest.mark.parametrize("agent", [QLearning, GANQLearning])
def test_a_short_run_on_a_minigrid_family_logs_ten_points_and_the_policy_map(agent, tmp_path) -> None:
    model = agent(make_env(), tensorboard_log=str(tmp_path), seed=0).learn(2000)
    steps = [step for step, _ in model.exact_evaluations]
    assert steps == list(range(0, 2001, 200))  # 0 and 10 more within the budget
    assert all("eval/exact_success" in values for _, values in model.exact_evaluations)
    if agent is GANQLearning:
        assert model.exact_evaluations[-1][1]["eval/exact_success"] == 1.0
    assert "policy/map" in image_tags(tmp_path)
    image = agent_policy_image(model)
    assert image.shape == (9 * 24 + 1, 9 * 24 + 1, 3) and image.dtype == np.uint8


def test_show_policy_has_the_familys_legend_and_a_layout_drawn_before_reset_is_explained(tmp_path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    model = GANQLearning(make_env(), seed=0)
    labels = [t.get_text() for t in show_policy(model).get_legend().get_texts()]
    assert {"wall", "lava", "goal", "not known yet (hatched)"} <= set(labels)
    register_envs()
    with pytest.raises(ValueError, match="drawn at its first reset"):
        agent_policy_image(model, gym.make("gan_transfer/SimpleCrossingS9N3-v0"))


def test_the_example_family_is_drawn_and_evaluated(tmp_path) -> None:
    from gan_transfer.families.loader import load_family_file

    family = load_family_file("examples/clustered_lake.py:ClusteredLake")
    layout = family.layout_set(6, "test", 1)[0]
    model = QLearning(family.make_env(layout), tensorboard_log=str(tmp_path), seed=0).learn(1000)
    assert len(model.exact_evaluations) == 11
    image = family_policy_image(family, layout, model.q_table)
    assert image.shape == (6 * 24 + 1, 6 * 24 + 1, 3)
    assert "hole" in " ".join(family_legend(family))
