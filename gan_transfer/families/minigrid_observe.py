"""The compiled step of :meth:`gan_transfer.families.minigrid_knowledge.CellKnowledge.observe` (numba).

One pass over the runs does what the tracker's numpy expressions do, in the same order: every state is checked
first (nothing is written when one is out of range), every run's two cells are read before any write, the acting
cells are written floor, then the learnt cells ahead in run order (a run index given twice: the last write wins,
as numpy's fancy assignment). Kept apart so that importing the tracker imports no numba.
"""

from __future__ import annotations

import numba
import numpy as np

FLOOR, WALL, LAVA, GOAL = 0, 1, 2, 3
#: (dx, dy) of MiniGrid's directions 0-3: right, down, left, up
_DX = np.array([1, 0, -1, 0], dtype=np.int64)
_DY = np.array([0, 1, 0, -1], dtype=np.int64)


@numba.njit(cache=True)
def _observe_kernel(codes, rows, states, next_states, rewards, terminated, size, learnt):  # pragma: no cover
    """Learn one transition of each run in place; ``False`` (nothing written) when a state is out of range."""
    n = rows.shape[0]
    n_cells = size * size
    n_states = n_cells * 4
    for i in range(n):
        if states[i] < 0 or states[i] >= n_states or next_states[i] < 0 or next_states[i] >= n_states:
            return False
    targets = np.empty(n, dtype=np.int64)
    learnt_codes = np.empty(n, dtype=np.int8)
    ahead = np.empty(n, dtype=np.bool_)
    for i in range(n):
        s, s2 = states[i], next_states[i]
        cell, direction, cell2 = s // 4, s % 4, s2 // 4
        forward = direction == s2 % 4
        blocked = forward and cell == cell2
        if blocked:
            target = (cell // size + _DY[direction]) * size + cell % size + _DX[direction]
            code = WALL
        else:
            target = cell2
            code = (GOAL if rewards[i] > 0.0 else LAVA) if terminated[i] else FLOOR
        clipped = min(max(target, 0), n_cells - 1)
        r = rows[i]
        ahead[i] = forward and 0 <= target < n_cells
        learnt[i] = codes[r, cell] != FLOOR or (ahead[i] and codes[r, clipped] != code)
        targets[i], learnt_codes[i] = target, code
    for i in range(n):
        codes[rows[i], states[i] // 4] = FLOOR
    for i in range(n):
        if ahead[i]:
            codes[rows[i], targets[i]] = learnt_codes[i]
    return True
