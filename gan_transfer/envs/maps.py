"""FrozenLake maps: validation, random generation, exact enumeration and train/test splits.

A map is a tuple of row strings over the letters ``S`` (start), ``F`` (frozen), ``H`` (hole) and
``G`` (goal), e.g. ``("SFFF", "FHFH", "FFFH", "HFFG")``. Its id is the rows joined
(``"SFFFFHFHFFFHHFFG"``); datasets, splits and benchmark rows all key on that id.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence

import numpy as np

Map = tuple[str, ...]

LETTERS = frozenset("SFHG")
#: Largest size :func:`all_valid_maps` enumerates (5x5 has 2**23 boards; 6x6 would have 2**34).
MAX_ENUMERATION_SIZE = 5


def as_map(desc: Sequence[str] | Sequence[Sequence[str]] | str | np.ndarray) -> Map:
    """Normalise a map given as rows (strings, lists of letters, bytes) or as a square id string.

    :param desc: the map, as a sequence of rows or as a row-major id whose length is a square.
    :return: the map as a tuple of row strings; its letters are checked, its paths are not.
    """
    if isinstance(desc, np.ndarray):
        desc = ["".join(c.decode() if isinstance(c, bytes) else str(c) for c in row) for row in desc]
    if isinstance(desc, str):
        side = int(round(len(desc) ** 0.5))
        if side * side != len(desc) or side == 0:
            raise ValueError(f"map id {desc!r} has length {len(desc)}, which is not a square")
        desc = [desc[i * side : (i + 1) * side] for i in range(side)]
    rows = []
    for row in desc:
        if isinstance(row, bytes):
            row = row.decode()
        elif not isinstance(row, str):
            row = "".join(c.decode() if isinstance(c, bytes) else str(c) for c in row)
        rows.append(row)
    if not rows:
        raise ValueError("map has no rows")
    width = len(rows[0])
    for i, row in enumerate(rows):
        if len(row) != width:
            raise ValueError(f"map row {i} has length {len(row)}, expected {width}")
        bad = set(row) - LETTERS
        if bad:
            raise ValueError(f"map row {i} has unknown letters {sorted(bad)}; allowed: S, F, H, G")
    return tuple(rows)


def map_id(desc: Sequence[str] | str) -> str:
    """The id of a map: its rows joined into one string."""
    return "".join(as_map(desc))


def _has_path(rows: Map) -> bool:
    """Iterative 4-connected search from S to G through non-hole tiles (no recursion limit)."""
    nrow, ncol = len(rows), len(rows[0])
    start = next((r, c) for r in range(nrow) for c in range(ncol) if rows[r][c] == "S")
    seen = {start}
    stack = [start]
    while stack:
        r, c = stack.pop()
        if rows[r][c] == "G":
            return True
        for dr, dc in ((1, 0), (0, 1), (-1, 0), (0, -1)):
            nr, nc = r + dr, c + dc
            if 0 <= nr < nrow and 0 <= nc < ncol and (nr, nc) not in seen and rows[nr][nc] != "H":
                seen.add((nr, nc))
                stack.append((nr, nc))
    return False


def validate_map(desc: Sequence[str] | str) -> Map:
    """Check a map completely and return it normalised.

    :param desc: the map (rows or id).
    :return: the map as a tuple of row strings.
    :raises ValueError: naming the problem: ragged or unknown letters, not square, size below 2,
        not exactly one S and one G, or no path of non-hole tiles from S to G.
    """
    rows = as_map(desc)
    if len(rows) != len(rows[0]):
        raise ValueError(f"map is {len(rows)}x{len(rows[0])}; only square maps are supported")
    if len(rows) < 2:
        raise ValueError(f"map size is {len(rows)}; the smallest supported size is 2")
    text = "".join(rows)
    for letter, name in (("S", "start"), ("G", "goal")):
        count = text.count(letter)
        if count != 1:
            raise ValueError(f"map has {count} {letter} ({name}) tiles, expected exactly 1")
    if not _has_path(rows):
        raise ValueError(f"map {text!r} has no path of non-hole tiles from S to G")
    return rows


def is_valid_map(desc: Sequence[str] | str) -> bool:
    """Whether a map is well formed, square, has one S and one G, and a 4-connected path S -> G."""
    try:
        validate_map(desc)
    except ValueError:
        return False
    return True


def _check_size(size: int) -> None:
    if not isinstance(size, (int, np.integer)) or isinstance(size, bool):
        raise ValueError(f"map size must be an integer, got {size!r}")
    if size < 2:
        raise ValueError(f"map size is {size}; the smallest supported size is 2")


#: draws before ``generate_map(schedule="fixed")`` gives up: at a low ``p`` on a large map a path from S to G
#: is so unlikely that the loop would never end ("thesis" raises p after each failure, so it always ends)
MAX_FIXED_DRAWS = 100_000
_UNBOUNDED = 10**18


def generate_map(
    size: int = 4,
    p: float = 0.8,
    rng: np.random.Generator | int | None = None,
    schedule: str = "thesis",
) -> Map:
    """Draw a random valid map: S top-left, G bottom-right, each other tile F with probability p.

    :param size: the side of the square map (>= 2).
    :param p: probability that a tile is frozen, in (0, 1].
    :param rng: a numpy Generator (or a seed) that every draw comes from.
    :param schedule: ``"thesis"`` multiplies p by 1.05 after each failed draw (capped at 1), as the
        thesis does; ``"fixed"`` keeps p, as gymnasium's ``generate_random_map`` does, and gives up with a
        ``ValueError`` after :data:`MAX_FIXED_DRAWS` draws without a valid map.
    :return: the map as a tuple of row strings.
    """
    _check_size(size)
    if not (0.0 < float(p) <= 1.0):
        raise ValueError(f"p is {p}; the probability of a frozen tile must be in (0, 1]")
    if schedule not in ("thesis", "fixed"):
        raise ValueError(f"unknown schedule {schedule!r}; expected 'thesis' or 'fixed'")
    rng = np.random.default_rng(rng)
    prob = float(p)
    for _ in range(MAX_FIXED_DRAWS if schedule == "fixed" else _UNBOUNDED):
        frozen = rng.random((size, size)) < prob
        board = np.where(frozen, "F", "H")
        board[0, 0] = "S"
        board[-1, -1] = "G"
        rows = tuple("".join(r) for r in board)
        if _has_path(rows):
            return rows
        if schedule == "thesis":
            prob = min(1.0, prob * 1.05)
    raise ValueError(f"no valid {size}x{size} map in {MAX_FIXED_DRAWS:,} draws with p={p} and schedule 'fixed' "
                     "(a path from S to G is too unlikely); raise p or use schedule 'thesis'")


def _reachable_goal_mask(free: np.ndarray, size: int) -> np.ndarray:
    """Bit-parallel flood fill over many boards at once.

    ``free`` holds one integer bitmask per board (bit ``r*size+c`` set where the tile is not a hole).
    Returns a boolean array: whether the goal bit is reachable from bit 0.
    """
    n_cells = size * size
    not_left_col = np.uint64(sum(1 << (r * size) for r in range(size)) ^ ((1 << n_cells) - 1))
    not_right_col = np.uint64(sum(1 << (r * size + size - 1) for r in range(size)) ^ ((1 << n_cells) - 1))
    full = np.uint64((1 << n_cells) - 1)
    one, width = np.uint64(1), np.uint64(size)
    reach = np.ones_like(free)
    active = np.arange(free.size)
    while active.size:
        r, f = reach[active], free[active]
        grown = r | ((r << one) & not_left_col) | ((r >> one) & not_right_col)
        grown |= ((r << width) & full) | (r >> width)
        grown &= f
        changed = grown != r
        reach[active] = grown
        active = active[changed]
    return (reach >> np.uint64(n_cells - 1)) & one == one


def all_valid_maps(size: int) -> list[Map]:
    """Every valid map of a size, in a fixed order (by the bitmask of holes over the inner tiles).

    :param size: 2 to 5 (5x5 has 2**23 boards and takes seconds; larger sizes are refused).
    :return: the list of maps; 51 for 3x3, 3,828 for 4x4.
    """
    _check_size(size)
    if size > MAX_ENUMERATION_SIZE:
        raise ValueError(
            f"all_valid_maps enumerates sizes up to {MAX_ENUMERATION_SIZE} "
            f"(size {size} has 2**{size * size - 2} boards); sample maps with generate_map instead"
        )
    n_cells = size * size
    inner = n_cells - 2
    codes = np.arange(1 << inner, dtype=np.uint64)
    # hole bits of the inner tiles (cells 1 .. n_cells-2); S and G are always free
    free = ((~codes) & np.uint64((1 << inner) - 1)) << np.uint64(1)
    free |= np.uint64(1) | np.uint64(1 << (n_cells - 1))
    valid_codes = codes[_reachable_goal_mask(free, size)]
    maps = []
    for code in valid_codes.tolist():
        cells = ["S"] + ["H" if (code >> i) & 1 else "F" for i in range(inner)] + ["G"]
        maps.append(tuple("".join(cells[r * size : (r + 1) * size]) for r in range(size)))
    return maps


def split_maps(
    maps: Iterable[Sequence[str] | str], test_fraction: float = 0.2, seed: int = 0
) -> tuple[list[Map], list[Map]]:
    """Split distinct maps into train and test sets, deterministically.

    :param maps: the maps (duplicates are dropped; the order given does not matter).
    :param test_fraction: share of maps in the test set, in [0, 1); ``floor(test_fraction * n)``.
    :param seed: seed of the permutation.
    :return: ``(train_maps, test_maps)``, disjoint, each sorted by map id.
    """
    if not (0.0 <= float(test_fraction) < 1.0):
        raise ValueError(f"test_fraction is {test_fraction}; expected a value in [0, 1)")
    by_id = {map_id(m): as_map(m) for m in maps}
    ids = sorted(by_id)
    n_test = int(np.floor(test_fraction * len(ids)))
    order = np.random.default_rng(seed).permutation(len(ids))
    test_set = {ids[i] for i in order[:n_test]}
    train = [by_id[i] for i in ids if i not in test_set]
    test = [by_id[i] for i in ids if i in test_set]
    return train, test
