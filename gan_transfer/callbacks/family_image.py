"""The greedy policy drawn on a task family's layout (MiniGrid crossings, FrozenLake-based families): one RGB image.

Each cell is coloured by its tile (the family's ``tiles``: floor, wall, lava, goal, start; FrozenLake's frozen and
hole), cells the agent does not know yet (a family agent's ``knowledge``) hatched, and each cell the agent can
stand on carries an arrow:

- on a FrozenLake-based family (one state per cell, actions LEFT, DOWN, RIGHT, UP): the greedy action, as
  :func:`~gan_transfer.callbacks.policy_image.policy_image` draws it;
- on a MiniGrid family (one state per cell and direction, actions left, right, forward): the direction the agent
  heads from the cell, the direction whose state has the cell's highest value (a dot where all tie, e.g. a cell
  never reached).

Pure numpy; :data:`FAMILY_LEGEND` names the colours (``show_policy`` draws it beside the map).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from gan_transfer.callbacks.policy_image import GRID, HATCH, HATCH_ON_DARK, TILE_COLOURS, UNKNOWN_GREY, _arrow_masks

#: cell colours (RGB) by layout letter: FrozenLake's, and MiniGrid's floor, wall and lava
FAMILY_COLOURS = {**TILE_COLOURS, "W": (90, 90, 90), "L": (230, 90, 30)}
#: a letter with no colour of its own
OTHER = (200, 160, 220)
ARROW = (15, 15, 15)
#: MiniGrid's directions (east, south, west, north) as the arrow masks' order (LEFT, DOWN, RIGHT, UP)
_DIRECTION_ARROW = (2, 1, 0, 3)


def family_legend(family: Any) -> dict[str, tuple[int, int, int]]:
    """What each colour means on ``family``'s layouts (its ``tiles``' names), and the hatch of unknown cells."""
    tiles = dict(getattr(family, "tiles", {}) or {})
    legend = {str(name): FAMILY_COLOURS.get(letter, OTHER) for letter, name in tiles.items()}
    legend["not known yet (hatched)"] = UNKNOWN_GREY
    return legend


def _headings(q: np.ndarray, size: int) -> np.ndarray:
    """Per cell, the arrow to draw (0-3 of the arrow masks; 4: a dot where every value ties)."""
    n_cells = size * size
    if q.shape[0] == n_cells:  # one state per cell: the greedy action (FrozenLake's order)
        tied = np.all(q == q[:, :1], axis=1)
        return np.where(tied, 4, np.argmax(q, axis=1))
    if q.shape[0] == n_cells * 4:  # one state per cell and direction: the direction of the best state
        value = q.max(axis=1).reshape(n_cells, 4)
        tied = np.all(value == value[:, :1], axis=1)
        return np.where(tied, 4, np.asarray(_DIRECTION_ARROW)[np.argmax(value, axis=1)])
    raise ValueError(f"the table has {q.shape[0]} states; a {size}x{size} layout has {n_cells} cells "
                     f"(one state each) or {n_cells * 4} (one per cell and direction)")


def family_policy_image(family: Any, layout: Any, q_table: np.ndarray, knowledge: np.ndarray | None = None,
                        tile: int = 24) -> np.ndarray:
    """Draw the greedy policy of ``q_table`` on a family's layout.

    :param family: the :class:`~gan_transfer.families.base.TaskFamily` (its ``check_layout``, ``knowledge_codes``).
    :param layout: the layout (rows, or its id).
    :param q_table: ``[n_states, n_actions]`` of a task on that layout.
    :param knowledge: optional knowledge codes ``[size * size]`` (the family's; the last code is unknown): unknown
        cells are greyed and hatched.
    :param tile: pixels per cell (at least 6).
    :return: ``uint8 [H, W, 3]``, ``H = W = size * tile + 1``.
    :raises ValueError: a table or knowledge that does not fit the layout.
    """
    rows = family.check_layout(layout)
    size = len(rows)
    if int(tile) < 6:
        raise ValueError(f"tile is {tile} pixels; expected at least 6")
    tile = int(tile)
    q = np.asarray(q_table, dtype=np.float64)
    if q.ndim != 2:
        raise ValueError(f"q_table has shape {q.shape}; expected [n_states, n_actions]")
    letters = np.array([list(r) for r in rows]).ravel()
    colour = np.array([FAMILY_COLOURS.get(c, OTHER) for c in letters], dtype=np.float64)
    unknown = np.zeros(size * size, dtype=bool)
    if knowledge is not None:
        codes = np.asarray(knowledge).ravel()
        if codes.shape != (size * size,):
            raise ValueError(f"knowledge has {codes.size} codes; the layout has {size * size} cells")
        unknown = codes == len(family.knowledge_codes) - 1
    colour[unknown] = 0.45 * colour[unknown] + 0.55 * np.array(UNKNOWN_GREY)
    image = np.repeat(np.repeat(colour.reshape(size, size, 3), tile, axis=0), tile, axis=1)
    y, x = np.mgrid[0:size * tile, 0:size * tile]
    hatch = ((x + y) % 6 < 2) & np.repeat(np.repeat(unknown.reshape(size, size), tile, 0), tile, 1)
    dark = np.repeat(np.repeat((colour.mean(axis=1) < 128).reshape(size, size), tile, 0), tile, 1)
    image[hatch & ~dark] = HATCH
    image[hatch & dark] = HATCH_ON_DARK
    glyphs = np.stack([*_arrow_masks(tile), np.zeros((tile, tile), dtype=bool)])
    which = _headings(q, size)
    which[np.isin(letters, ["W", "L", "G", "H"])] = 5  # no arrow where the agent never acts
    arrows = glyphs[which].reshape(size, size, tile, tile).transpose(0, 2, 1, 3).reshape(size * tile, size * tile)
    image[arrows] = ARROW
    out = np.empty((size * tile + 1, size * tile + 1, 3), dtype=np.uint8)
    out[:-1, :-1] = image.round().astype(np.uint8)
    out[::tile, :] = GRID
    out[:, ::tile] = GRID
    return out


def rgb_png(image: np.ndarray) -> bytes:
    """An RGB image as PNG bytes (for TensorBoard)."""
    import io

    from PIL import Image

    buffer = io.BytesIO()
    Image.fromarray(np.ascontiguousarray(image, dtype=np.uint8), mode="RGB").save(buffer, format="PNG",
                                                                               compress_level=1)
    return buffer.getvalue()


def log_family_policy_image(logger: Any, tag: str, family: Any, layout: Any, q_table: np.ndarray,
                            knowledge: np.ndarray | None, step: int) -> None:
    """Write :func:`family_policy_image` with the family's legend (:func:`family_legend`, drawn by
    :func:`~gan_transfer.callbacks.policy_image.with_legend`) to the logger's TensorBoard at ``step``.

    :param logger: an SB3 ``Logger``.
    :param tag: the image's tag (``policy/map``).
    :param family: the layout's family.
    :param layout: the layout (rows, or its id).
    :param q_table: the agent's table.
    :param knowledge: the agent's knowledge codes (the family's) or ``None``.
    :param step: the timestep it shows.
    """
    from gan_transfer.callbacks.policy_image import with_legend
    from gan_transfer.callbacks.writer import write_png

    image = with_legend(family_policy_image(family, layout, q_table, knowledge), family_legend(family))
    write_png(logger, tag, rgb_png(image), image.shape[0], image.shape[1], step)
