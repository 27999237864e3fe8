"""TensorBoard's ``policy/map`` carries its legend (issue 28, item 1): on FrozenLake, a MiniGrid family and the
example family, the logged image is the map with a legend panel to its right naming every colour."""

from __future__ import annotations

import io

import gymnasium as gym
import numpy as np
import pytest
from PIL import Image

import gan_transfer  # noqa: F401 - registers the envs
from gan_transfer.agents import QLearning
from gan_transfer.callbacks.family_image import family_legend
from gan_transfer.callbacks.policy_image import LEGEND, LEGEND_WIDTH, agent_policy_image, legend_panel, with_legend


def logged_images(folder) -> list[np.ndarray]:
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    images = []
    for path in folder.rglob("events*"):
        acc = EventAccumulator(str(path))
        acc.Reload()
        if "policy/map" in acc.Tags()["images"]:
            images += [np.asarray(Image.open(io.BytesIO(e.encoded_image_string)).convert("RGB"))
                       for e in acc.Images("policy/map")]
    return images


def _has_colour(region: np.ndarray, colour) -> bool:
    return bool(np.all(region == np.array(colour, dtype=np.uint8), axis=-1).any())


def test_the_panel_names_each_colour_beside_its_swatch():
    panel = legend_panel(LEGEND, 40)
    assert panel.shape[1] == LEGEND_WIDTH and panel.shape[0] >= 6 * 20  # grows to hold every entry
    for colour in LEGEND.values():
        assert _has_colour(panel, colour)
    image = np.zeros((200, 200, 3), dtype=np.uint8)
    out = with_legend(image, LEGEND)
    assert out.shape == (200, 200 + LEGEND_WIDTH, 3) and np.array_equal(out[:, :200], image)


def _env(kind: str):
    if kind == "frozenlake":
        return gym.make(gan_transfer.ENV_ID, size=4, map_seed=0), LEGEND
    if kind == "minigrid":
        from gan_transfer.families.registry import get_family

        return gym.make("gan_transfer/LavaCrossingS9N2-v0", layout_seed=2_000_000), \
            family_legend(get_family("LavaCrossingS9N2"))
    from gan_transfer.benchmark.families import EXAMPLE_FAMILY, held_out_layouts, resolve_family

    family = resolve_family(EXAMPLE_FAMILY)
    return family.make_env(held_out_layouts(family, 4, 1)[0]), family_legend(family)


@pytest.mark.parametrize("kind", ["frozenlake", "minigrid", "example"])
def test_the_logged_policy_map_has_the_legend_to_the_right_of_the_map(kind, tmp_path):
    env, legend = _env(kind)
    model = QLearning(env, tensorboard_log=str(tmp_path), seed=0, eval_freq=100).learn(200)
    images = logged_images(tmp_path)
    assert images, "no policy/map image was logged"
    bare = agent_policy_image(model)  # the map alone
    for image in images:
        assert image.shape[1] == bare.shape[1] + LEGEND_WIDTH and image.shape[0] >= bare.shape[0]
        panel = image[:, bare.shape[1]:]
        for colour in legend.values():  # every swatch in the legend region
            assert _has_colour(panel, colour)
    np.testing.assert_array_equal(images[-1][: bare.shape[0], : bare.shape[1]], bare)
