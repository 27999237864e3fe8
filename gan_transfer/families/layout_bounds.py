"""How many distinct layouts a family can give at a size, known before any is drawn, and the checks of a drawn one.

:func:`max_layouts` is the family's own count (:meth:`~gan_transfer.families.base.TaskFamily.n_layouts`) where it
has one, else, for MiniGrid's crossing and gap families, the count of their generator's choices enumerated by
their exact sampler (:mod:`gan_transfer.families.minigrid_sampler`: skeletons x river openings; LavaCrossingS9N2
456, S9N3 1,576, S11N5 37,128), else ``None`` (not known). Asking a set for more layouts than that is a
``ValueError`` at once, where drawing all of a set's 1,000,000 seeds would take minutes before failing.

:func:`check_drawn` checks what a family's ``generate`` returned: a sequence of row strings, of the size asked,
valid for the family; on a FrozenLake family (or a user's subclass), its start at the top-left cell and its goal
at the bottom-right one, where the knowledge tracker assumes them.
"""

from __future__ import annotations

import functools
import math
import re
from collections.abc import Sequence
from typing import Any

from gan_transfer.families.base import Layout, TaskFamily


@functools.lru_cache(maxsize=64)
def _enumerated(name: str, size: int) -> int:
    from gan_transfer.families.minigrid_sampler import minigrid_sampler

    sampler = minigrid_sampler(name, size)
    return sum(math.prod(int(g) for g in sampler.group_size[sampler.group_of == k])
               for k in range(sampler.n_skeletons))


def max_layouts(family: TaskFamily, size: int) -> int | None:
    """An upper bound on the family's distinct layouts at a size, or ``None`` when it is not known."""
    count = family.n_layouts(size)
    if count is not None:
        return int(count)
    if type(family).__module__ == "gan_transfer.families.minigrid":
        from gan_transfer.families.minigrid_sampler import SAMPLED_FAMILIES

        found = re.search(r"S(\d+)", family.name)
        if family.name in SAMPLED_FAMILIES and found and int(found.group(1)) == int(size):
            return _enumerated(family.name, int(size))
    return None


def check_wanted(family: TaskFamily, size: int, name: str, n: int) -> None:
    """``n`` layouts of set ``name`` are not more than the family has (:func:`max_layouts`), before any draw.

    :raises ValueError: saying ``holds at most K distinct layouts``.
    """
    bound = max_layouts(family, size)
    if bound is not None and n > bound:
        raise ValueError(f"task family {family.name!r}: set {name!r} at size {size} holds at most {bound:,} distinct "
                         f"layouts (asked {n:,}): the family has no more")


def check_drawn(family: TaskFamily, layout: Any, size: int, seed: Any) -> Layout:
    """A layout as ``family.generate(size, seed)`` returned it, checked.

    :raises ValueError: naming the family, the seed and the broken rule.
    """
    where = f"task family {family.name!r}: generate(size={size}, seed={seed!r})"
    if isinstance(layout, (str, bytes)) or not isinstance(layout, Sequence) or \
            not all(isinstance(row, str) for row in layout):
        raise ValueError(f"{where} returned a {type(layout).__name__}; expected a sequence of row strings")
    if len(layout) != size or any(len(row) != size for row in layout):
        raise ValueError(f"{where} returned a layout of {len(layout)} rows of lengths "
                         f"{sorted({len(row) for row in layout})}; expected {size} x {size}")
    rows = family.check_layout(layout)
    from gan_transfer.families.frozen_lake import FrozenLakeFamily

    if isinstance(family, FrozenLakeFamily) and (rows[0][0] != "S" or rows[-1][-1] != "G"):
        raise ValueError(f"{where} returned a layout whose start is at {_find(rows, 'S')} and goal at "
                         f"{_find(rows, 'G')}; a FrozenLake family starts at (0, 0) and ends at ({size - 1}, "
                         f"{size - 1}) (its knowledge assumes them)")
    return rows


def _find(rows: Sequence[str], letter: str) -> tuple[int, int] | None:
    for r, row in enumerate(rows):
        if letter in row:
            return r, row.index(letter)
    return None
