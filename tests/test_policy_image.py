"""The greedy policy drawn on the map: tile colours, arrows, knowledge, errors, the notebook helper, the callback."""

from __future__ import annotations

import gymnasium as gym
import matplotlib
import numpy as np
import pytest
from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

import gan_transfer  # noqa: F401
from gan_transfer import QLearning
from gan_transfer.callbacks import PolicyImageCallback, agent_policy_image, policy_image, show_policy
from gan_transfer.callbacks.policy_image import ARROW, TILE_COLOURS, tile_pixels
from gan_transfer.envs.knowledge import FROZEN, UNKNOWN
from gan_transfer.envs.model import DOWN, LEFT, RIGHT, UP

matplotlib.use("Agg")
CLASSIC = ("SFFF", "FHFH", "FFFH", "HFFG")
TILE = 20


def tile_of(image: np.ndarray, state: int, size: int = 4) -> np.ndarray:
    r, c = divmod(state, size)
    return image[r * TILE + 1 : (r + 1) * TILE, c * TILE + 1 : (c + 1) * TILE]


def glyph(image: np.ndarray, state: int, size: int = 4) -> np.ndarray:
    """Where the arrow (or dot) is drawn in a tile, over the tile's whole square."""
    r, c = divmod(state, size)
    return np.all(image[r * TILE : (r + 1) * TILE, c * TILE : (c + 1) * TILE] == ARROW, axis=-1)


def table_of(actions: list[int]) -> np.ndarray:
    q = np.zeros((len(actions), 4))
    q[np.arange(len(actions)), actions] = 1.0
    return q


def test_tiles_are_coloured_by_kind_and_carry_the_greedy_arrow():
    q = table_of([RIGHT] * 16)
    image = policy_image(CLASSIC, q, tile=TILE)
    assert image.dtype == np.uint8 and image.shape == (4 * TILE + 1, 4 * TILE + 1, 3)
    letters = "".join(CLASSIC)
    for s, letter in enumerate(letters):
        tile = tile_of(image, s)
        corner = tuple(tile[1, 1])  # away from the arrow
        assert corner == TILE_COLOURS[letter], (s, letter)
        has_arrow = np.all(tile == ARROW, axis=-1).any()
        assert has_arrow == (letter in "SF"), (s, letter)  # holes and the goal end the episode: no arrow
    # the arrow's direction: each action's glyph is the right-pointing one turned
    glyphs = {a: glyph(policy_image(CLASSIC, table_of([a] * 16), tile=TILE), 1) for a in (LEFT, DOWN, RIGHT, UP)}
    np.testing.assert_array_equal(glyphs[LEFT], glyphs[RIGHT][:, ::-1])
    np.testing.assert_array_equal(glyphs[UP], glyphs[DOWN][::-1, :])
    assert glyphs[RIGHT][:, TILE // 2 + 2 :].sum() > glyphs[RIGHT][:, : TILE // 2 - 2].sum()  # head on the right
    assert not np.array_equal(glyphs[UP], glyphs[RIGHT])


def test_a_row_of_ties_gets_a_dot_and_the_argmax_rule_is_numpys():
    q = table_of([DOWN] * 16)
    q[0] = 0.0  # never updated
    q[1] = [0.5, 0.5, 0.5, 0.2]  # a tie between three: the first wins, as np.argmax
    image = policy_image(CLASSIC, q, tile=TILE)
    assert 0 < glyph(image, 0).sum() < glyph(image, 2).sum()
    np.testing.assert_array_equal(glyph(image, 1), glyph(policy_image(CLASSIC, table_of([LEFT] * 16), tile=TILE), 1))


def test_unknown_tiles_are_greyed_and_hatched():
    q = table_of([RIGHT] * 16)
    knowledge = np.full(16, FROZEN, dtype=np.int8)
    knowledge[[2, 5]] = UNKNOWN
    known = policy_image(CLASSIC, q, tile=TILE)
    image = policy_image(CLASSIC, q, knowledge, tile=TILE)
    for s in range(16):
        same = np.array_equal(tile_of(image, s), tile_of(known, s))
        assert same == (s not in (2, 5)), s
    colours = {tuple(p) for p in tile_of(image, 2).reshape(-1, 3)}
    assert len(colours) >= 3  # greyed colour, hatch and arrow


def test_default_tile_size_and_errors():
    assert tile_pixels(4) == 40 and tile_pixels(8) == 40 and tile_pixels(16) == 20 and tile_pixels(64) == 12
    assert policy_image(CLASSIC, np.zeros((16, 4))).shape == (161, 161, 3)
    with pytest.raises(ValueError, match="q_table has shape"):
        policy_image(CLASSIC, np.zeros((15, 4)))
    with pytest.raises(ValueError, match="knowledge must be integer"):
        policy_image(CLASSIC, np.zeros((16, 4)), np.zeros(16))
    with pytest.raises(ValueError, match="knowledge codes"):
        policy_image(CLASSIC, np.zeros((16, 4)), np.full(16, 7))
    with pytest.raises(ValueError, match="tile"):
        policy_image(CLASSIC, np.zeros((16, 4)), tile=3)
    with pytest.raises(ValueError, match="FrozenLake"):
        agent_policy_image(QLearning(gym.make("CliffWalking-v1")))
    with pytest.raises(ValueError, match="freq"):
        PolicyImageCallback(freq=0)


def test_agent_image_notebook_helper_and_callback(tmp_path):
    env = gym.make("FrozenLake-v1")
    model = QLearning(env, seed=0, tensorboard_log=str(tmp_path), eval_freq=0)
    cb = PolicyImageCallback(freq=400)
    model.learn(1200, callback=cb, log_interval=None, tb_log_name="img")
    np.testing.assert_array_equal(agent_policy_image(model), policy_image(CLASSIC, model.q_table))
    ax = show_policy(model)
    assert ax.get_images() and ax.get_legend() is not None
    matplotlib.pyplot.close(ax.figure)
    acc = EventAccumulator(str(tmp_path / "img_1"), size_guidance={"images": 0})
    acc.Reload()
    assert [e.step for e in acc.Images("policy/map")] == cb.timesteps == [400, 800, 1200]
