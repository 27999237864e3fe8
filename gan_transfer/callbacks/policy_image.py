"""The greedy policy drawn on the map: one RGB image, for TensorBoard and notebooks.

Each tile is coloured by what it is (start green, frozen ice blue, hole dark blue, goal amber) and every
tile the agent acts on (start and frozen) carries an arrow for the table's greedy action (``np.argmax``,
the first among ties; a dot where all four actions tie, e.g. a row never updated). For an agent that
tracks what it knows of its map (``GANQLearning`` with a conditional prior: ``model.knowledge``), the
tiles it has not learnt yet are greyed and hatched. Pure numpy, so drawing costs well under a
millisecond per map.

- :func:`policy_image`: the image of a map, a table and (optionally) knowledge codes.
- :func:`agent_policy_image`: the image of an agent's current table on its env's current map.
- :func:`show_policy`: the same in a matplotlib axes with a legend (a notebook's ``render``).
- :class:`PolicyImageCallback`: the image in TensorBoard every ``freq`` steps (``policy/map``).
  The agents log it themselves with their exact evaluation (``eval_freq``).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback

from gan_transfer.callbacks.writer import write_png
from gan_transfer.envs.knowledge import N_CODES, UNKNOWN
from gan_transfer.envs.maps import as_map

#: the image's TensorBoard tag
POLICY_IMAGE_TAG = "policy/map"
#: tile colours (RGB) by map letter
TILE_COLOURS = {
    "S": (76, 175, 80),
    "F": (197, 228, 247),
    "H": (30, 47, 92),
    "G": (255, 190, 20),
}
UNKNOWN_GREY = (150, 150, 150)
#: the hatch of a tile not known yet: dark on a light tile, light on a dark one (a hole)
HATCH = (105, 105, 105)
HATCH_ON_DARK = (200, 200, 200)
GRID = (55, 55, 55)
ARROW = (15, 15, 15)
#: what each colour means, for a legend (``show_policy`` draws it)
LEGEND = {"start": TILE_COLOURS["S"], "frozen": TILE_COLOURS["F"], "hole": TILE_COLOURS["H"],
          "goal": TILE_COLOURS["G"], "not known yet (hatched)": UNKNOWN_GREY}
#: rotations (``np.rot90``'s k) of the right-pointing arrow for LEFT, DOWN, RIGHT, UP
_ROTATIONS = (2, 3, 0, 1)


def tile_pixels(size: int) -> int:
    """Pixels per tile for a ``size x size`` map: about 320 pixels a side, 12 to 40 per tile."""
    return int(np.clip(320 // int(size), 12, 40))


def _arrow_masks(tile: int) -> list[np.ndarray]:
    """Boolean ``[tile, tile]`` masks of an arrow for each action (LEFT, DOWN, RIGHT, UP), and a dot."""
    y, x = np.mgrid[0:tile, 0:tile] + 0.5
    c = tile / 2.0
    shaft = (np.abs(y - c) <= max(1.0, 0.07 * tile)) & (x >= 0.18 * tile) & (x <= 0.6 * tile)
    tip = 0.84 * tile
    head = (x >= 0.5 * tile) & (x <= tip) & (np.abs(y - c) <= (tip - x) * 0.75)
    right = shaft | head
    masks = [np.rot90(right, k) for k in _ROTATIONS]
    masks.append((y - c) ** 2 + (x - c) ** 2 <= (0.1 * tile + 0.5) ** 2)
    return masks


def _check_table(q_table: Any, n_states: int) -> np.ndarray:
    q = np.asarray(q_table, dtype=np.float64)
    if q.ndim != 2 or q.shape[0] != n_states or q.shape[1] != 4:
        raise ValueError(f"q_table has shape {q.shape}; expected ({n_states}, 4) for this map")
    return q


def _check_codes(knowledge: Any, n_states: int) -> np.ndarray:
    codes = np.asarray(knowledge)
    if codes.shape != (n_states,) or not np.issubdtype(codes.dtype, np.integer):
        raise ValueError(f"knowledge must be integer tile codes of shape ({n_states},); got {codes.dtype} "
                         f"{codes.shape}")
    if codes.size and (codes.min() < 0 or codes.max() >= N_CODES):
        raise ValueError(f"knowledge codes must lie in 0..{N_CODES - 1}")
    return codes


def _palette() -> np.ndarray:
    """The image's colours, by index: the four tiles, the same greyed (not known yet), the hatches, grid, arrow."""
    tiles = np.array([TILE_COLOURS[c] for c in "SFHG"], dtype=np.float64)
    greyed = 0.45 * tiles + 0.55 * np.array(UNKNOWN_GREY)
    return np.vstack([tiles, greyed, [HATCH, HATCH_ON_DARK, GRID, ARROW]]).round().astype(np.uint8)


#: ``[12, 3]`` RGB of each palette index (:func:`policy_indices`)
PALETTE = _palette()
_GREYED, _HATCH, _HATCH_ON_DARK, _GRID, _ARROW = 4, 8, 9, 10, 11


def policy_indices(
    desc: Any, q_table: np.ndarray, knowledge: np.ndarray | None = None, tile: int | None = None
) -> np.ndarray:
    """The policy image as indices into :data:`PALETTE` (what :func:`policy_image` colours; an indexed PNG).

    :param desc: the map (rows, as the env's ``desc``).
    :param q_table: ``[n_states, 4]``.
    :param knowledge: optional tile codes ``[n_states]``.
    :param tile: pixels per tile (default :func:`tile_pixels` of the map's size).
    :return: ``uint8 [H, W]``, ``H = W = size * tile + 1``.
    """
    rows = as_map(desc)
    size = len(rows)
    n_states = size * size
    q = _check_table(q_table, n_states)
    unknown = np.zeros(n_states, dtype=bool) if knowledge is None else _check_codes(knowledge, n_states) == UNKNOWN
    tile = tile_pixels(size) if tile is None else int(tile)
    if tile < 6:
        raise ValueError(f"tile is {tile} pixels; expected at least 6")
    letters = np.array([list(r) for r in rows]).ravel()
    kind = np.searchsorted(np.array(list("FGHS")), letters)  # F G H S -> 0 1 2 3
    colour = np.array([1, 3, 2, 0], dtype=np.uint8)[kind] + _GREYED * unknown.astype(np.uint8)
    # the image, tile by tile: [size, tile, size, tile] -> [size * tile, size * tile]
    image = np.broadcast_to(colour.reshape(size, 1, size, 1), (size, tile, size, tile)).copy()
    y, x = np.mgrid[0:tile, 0:tile]
    hatch = np.broadcast_to(((x + y) % 6) < 2, (size, size, tile, tile)).transpose(0, 2, 1, 3)
    dark = PALETTE[colour].mean(axis=1) < 128
    for which_tiles, index in ((unknown & ~dark, _HATCH), (unknown & dark, _HATCH_ON_DARK)):
        image[hatch & which_tiles.reshape(size, 1, size, 1)] = index
    # one glyph per tile: the greedy action's arrow, a dot where all actions tie, nothing on H and G
    glyphs = np.stack([*_arrow_masks(tile), np.zeros((tile, tile), dtype=bool)])
    which = np.where(np.all(q == q[:, :1], axis=1), 4, np.argmax(q, axis=1))
    which[(letters == "H") | (letters == "G")] = 5
    image[glyphs[which].reshape(size, size, tile, tile).transpose(0, 2, 1, 3)] = _ARROW
    out = np.empty((size * tile + 1, size * tile + 1), dtype=np.uint8)
    out[:-1, :-1] = image.reshape(size * tile, size * tile)
    out[::tile, :] = _GRID
    out[:, ::tile] = _GRID
    return out


def policy_image(
    desc: Any, q_table: np.ndarray, knowledge: np.ndarray | None = None, tile: int | None = None
) -> np.ndarray:
    """Draw the greedy policy of ``q_table`` on the map ``desc``.

    :param desc: the map (rows, as the env's ``desc``).
    :param q_table: ``[n_states, 4]`` (state ``row * size + col``; actions LEFT, DOWN, RIGHT, UP).
    :param knowledge: optional tile codes ``[n_states]`` (frozen 0, hole 1, goal 2, unknown 3); unknown
        tiles are greyed and hatched.
    :param tile: pixels per tile (default :func:`tile_pixels` of the map's size).
    :return: ``uint8 [H, W, 3]``, ``H = W = size * tile + 1``.
    """
    return PALETTE[policy_indices(desc, q_table, knowledge, tile)]


def policy_png(indices: np.ndarray) -> bytes:
    """An indexed PNG of :func:`policy_indices`' output (a few kB; about a tenth of an RGB encoding's time).

    :param indices: ``uint8 [H, W]`` indices into :data:`PALETTE`.
    :return: the PNG file's bytes.
    """
    import io

    from PIL import Image

    picture = Image.fromarray(np.ascontiguousarray(indices, dtype=np.uint8), mode="P")
    picture.putpalette(PALETTE.ravel().tolist())
    buffer = io.BytesIO()
    picture.save(buffer, format="PNG", compress_level=1)
    return buffer.getvalue()


def _map_of(env: Any) -> Any:
    from gan_transfer.envs.task import frozen_lake_task

    return frozen_lake_task(env).map


def agent_policy_image(model: Any, env: Any = None, tile: int | None = None) -> np.ndarray:
    """The image of ``model``'s current greedy policy on its env's current map (:func:`policy_image`).

    :param model: ``QLearning`` or ``GANQLearning`` (a conditional agent's ``knowledge`` is drawn).
    :param env: the env whose map to draw (default: the model's own env): a FrozenLake env, or a task family's
        (a MiniGrid crossing, a FrozenLake-based family; drawn by
        :func:`~gan_transfer.callbacks.family_image.family_policy_image`).
    :param tile: pixels per tile.
    :return: ``uint8 [H, W, 3]``.
    :raises ValueError: the env is neither (its map is not known), or the model has no table.
    """
    env = model.get_env() if env is None else env
    if env is None:
        raise ValueError("the model has no env: pass the env whose map or layout to draw")
    family = _family_layout(env)
    if family is not None:  # a task family's layout (a MiniGrid crossing, a FrozenLake-based family)
        from gan_transfer.callbacks.family_image import family_policy_image

        return family_policy_image(family[0], family[1], _table_of(model), getattr(model, "knowledge", None),
                                   24 if tile is None else tile)
    return policy_image(_map_of(env), _table_of(model), getattr(model, "knowledge", None), tile)


def _family_layout(env: Any) -> tuple[Any, str] | None:
    """The task family and current layout of an env that is not FrozenLake's own, or ``None`` for a FrozenLake env.

    :raises ValueError: an env that is neither (its map is not known), or a family env not reset yet.
    """
    from gan_transfer.agents import family_conditional as fc

    try:
        _map_of(env)
        return None
    except ValueError as err:
        frozen_lake_error = err
    family = fc.env_family(env)
    if family is None:
        raise ValueError(f"{frozen_lake_error}; nor is it a task family's env (gan_transfer/<family>-v0, or a "
                         "'family' attribute): its map is not known")
    layout = fc.env_layout(family, env)
    if not layout:
        raise ValueError("the env's layout is drawn at its first reset: reset it (or make it with layout_seed=) "
                         "before drawing")
    return family, layout


def _table_of(model: Any) -> np.ndarray:
    q = getattr(getattr(model, "policy", None), "q_table", None)
    if q is None:
        raise ValueError(f"{type(model).__name__} has no Q-table (model.policy.q_table)")
    return q


#: the legend panel's width in pixels, the swatches' side and the rows' height
LEGEND_WIDTH, _SWATCH, _ROW = 170, 14, 20
_PANEL = (255, 255, 255)
_TEXT = (20, 20, 20)


def legend_panel(legend: dict[str, tuple[int, int, int]], height: int) -> np.ndarray:
    """A white ``uint8 [height, LEGEND_WIDTH, 3]`` panel naming each colour of ``legend`` beside its swatch (the
    unknown cells' entry hatched, as on the map), and what the arrows mean; drawn with PIL's built-in font."""
    from PIL import Image, ImageDraw

    rows = len(legend) + 1
    panel = Image.new("RGB", (LEGEND_WIDTH, max(int(height), rows * _ROW + 8)), _PANEL)
    draw = ImageDraw.Draw(panel)
    for k, (label, colour) in enumerate(legend.items()):
        y = 6 + k * _ROW
        draw.rectangle([6, y, 6 + _SWATCH, y + _SWATCH], fill=tuple(colour), outline=GRID)
        if "hatched" in label:  # the same hatch as the map's unknown cells
            for d in range(-_SWATCH, _SWATCH, 6):
                start = (6 + max(d, 0), y + max(-d, 0))
                draw.line([start, (6 + min(_SWATCH, _SWATCH + d), y + min(_SWATCH, _SWATCH - d))], fill=HATCH, width=2)
        draw.text((12 + _SWATCH, y + 2), label, fill=_TEXT)
    draw.text((6, 6 + len(legend) * _ROW + 2), "arrow: greedy move; dot: tie", fill=_TEXT)
    return np.asarray(panel, dtype=np.uint8)


def with_legend(image: np.ndarray, legend: dict[str, tuple[int, int, int]]) -> np.ndarray:
    """``image`` (``uint8 [H, W, 3]``) with :func:`legend_panel` to its right (``[max(H, panel), W + LEGEND_WIDTH,
    3]``; the map at the top left, unchanged): what TensorBoard's ``policy/map`` shows."""
    panel = legend_panel(legend, image.shape[0])
    out = np.full((max(image.shape[0], panel.shape[0]), image.shape[1] + LEGEND_WIDTH, 3), _PANEL, dtype=np.uint8)
    out[: image.shape[0], : image.shape[1]] = image
    out[: panel.shape[0], image.shape[1]:] = panel
    return out


def log_policy_image(logger: Any, tag: str, desc: Any, q_table: np.ndarray, knowledge: np.ndarray | None,
                     step: int) -> None:
    """Write the policy image of ``q_table`` on ``desc`` with its legend (:func:`with_legend`) to the logger's
    TensorBoard at ``step``.

    :param logger: an SB3 ``Logger``.
    :param tag: the image's tag (the agents use :data:`POLICY_IMAGE_TAG`).
    :param desc: the map.
    :param q_table: ``[n_states, 4]``.
    :param knowledge: tile codes ``[n_states]`` or ``None``.
    :param step: the timestep it shows.
    """
    from gan_transfer.callbacks.family_image import rgb_png

    image = with_legend(PALETTE[policy_indices(desc, q_table, knowledge)], LEGEND)
    write_png(logger, tag, rgb_png(image), image.shape[0], image.shape[1], step)


def show_policy(model: Any, env: Any = None, ax: Any = None, legend: bool = True) -> Any:
    """Show ``model``'s greedy policy on its map in a matplotlib axes (for a notebook), with a legend.

    :param model: ``QLearning`` or ``GANQLearning``.
    :param env: the env whose map or layout to draw (default: the model's own env; a task family's env too).
    :param ax: the axes to draw in (default: a new figure's).
    :param legend: draw the colour legend beside the map.
    :return: the axes.
    """
    import matplotlib.pyplot as plt
    from matplotlib.patches import Patch

    image = agent_policy_image(model, env)
    shown = model.get_env() if env is None else env
    family = _family_layout(shown)
    legend_of = LEGEND
    if family is not None:
        from gan_transfer.callbacks.family_image import family_legend

        legend_of = family_legend(family[0])
    if ax is None:
        _, ax = plt.subplots(figsize=(5.5, 4.0))
    ax.imshow(image, interpolation="nearest")
    ax.set_axis_off()
    ax.set_title(f"greedy policy at t={int(getattr(model, 'num_timesteps', 0)):,}", fontsize=10)
    if legend:
        handles = [Patch(facecolor=np.array(c) / 255.0, edgecolor="0.2", label=label)
                   for label, c in legend_of.items()]
        ax.legend(handles=handles, loc="upper left", bbox_to_anchor=(1.02, 1.0), fontsize=9, frameon=False)
    return ax


class PolicyImageCallback(BaseCallback):
    """
    The greedy policy on the map (:func:`agent_policy_image`) in TensorBoard every ``freq`` steps, at its step.

    The agents draw it themselves at each exact evaluation when they log to TensorBoard; this callback is
    for another interval or another env.

    :param freq: draw every this many calls (env steps of the VecEnv).
    :param env: the FrozenLake env whose map to draw (default: the training env).
    :param tag: the image's tag.
    :param verbose: verbosity.
    """

    def __init__(self, freq: int = 10_000, env: Any = None, tag: str = POLICY_IMAGE_TAG, verbose: int = 0) -> None:
        super().__init__(verbose)
        if isinstance(freq, bool) or not isinstance(freq, (int, np.integer)) or freq < 1:
            raise ValueError(f"freq is {freq!r}; expected a positive integer")
        self.freq = int(freq)
        self.image_env = env
        self.tag = tag
        self.timesteps: list[int] = []

    def _init_callback(self) -> None:
        _map_of(self.image_env if self.image_env is not None else self.training_env)  # fail early

    def _on_step(self) -> bool:
        if self.n_calls % self.freq == 0:
            env = self.image_env if self.image_env is not None else self.training_env
            log_policy_image(self.logger, self.tag, _map_of(env), _table_of(self.model),
                             getattr(self.model, "knowledge", None), self.num_timesteps)
            self.timesteps.append(int(self.num_timesteps))
        return True
