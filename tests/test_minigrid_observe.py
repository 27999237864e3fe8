"""The compiled MiniGrid knowledge step learns exactly what the tracker's numpy rules learn."""

from __future__ import annotations

import numpy as np
import pytest

from gan_transfer.families.minigrid_knowledge import FLOOR, GOAL, LAVA, WALL, CellKnowledge

_DIRECTIONS = np.array([(1, 0), (0, 1), (-1, 0), (0, -1)])


def _numpy_observe(codes, size, rows, s, nxt, r, term):
    """The tracker's rules as numpy expressions (the implementation the compiled step replaced)."""
    n_cells = size * size
    cell, direction, cell2 = s // 4, s % 4, nxt // 4
    forward = direction == nxt % 4
    blocked = forward & (cell == cell2)
    front = (cell // size + _DIRECTIONS[direction, 1]) * size + cell % size + _DIRECTIONS[direction, 0]
    target = np.where(blocked, front, cell2)
    code = np.where(blocked, WALL, np.where(term, np.where(r > 0.0, GOAL, LAVA), FLOOR)).astype(np.int8)
    before_here = codes[rows, cell].copy()
    before_target = codes[rows, np.clip(target, 0, n_cells - 1)].copy()
    codes[rows, cell] = FLOOR
    ahead = forward & (target >= 0) & (target < n_cells)
    codes[rows[ahead], target[ahead]] = code[ahead]
    return (before_here != FLOOR) | (ahead & (before_target != code))


@pytest.mark.parametrize("frame", [True, False])
def test_compiled_step_matches_the_numpy_rules_on_random_transitions(frame):
    rng = np.random.default_rng(3)
    size, n_runs = 5, 7
    knowledge = CellKnowledge(size, n_runs, assume_frame=frame)
    reference = knowledge.codes.copy()
    for step in range(300):
        n = int(rng.integers(1, 2 * n_runs))
        runs = None if step % 3 == 0 else rng.integers(-n_runs, n_runs, n)  # duplicates and negative indices too
        n = n_runs if runs is None else n
        s = rng.integers(0, size * size * 4, n)
        # a forward move, a blocked one, a turn or anything: every rule is reached
        kind = rng.integers(0, 4, n)
        nxt = np.where(kind == 0, s, np.where(kind == 1, s + 4 * rng.choice([-1, 1, -size, size], n),
                                              np.where(kind == 2, s - s % 4 + (s + 1) % 4,
                                                       rng.integers(0, size * size * 4, n))))
        nxt = np.clip(nxt, 0, size * size * 4 - 1)
        r = rng.choice([0.0, 0.5], n)
        term = rng.random(n) < 0.3
        rows = np.arange(n_runs) if runs is None else np.asarray(runs) % n_runs
        expected = _numpy_observe(reference, size, rows, s, nxt, r, term)
        got = knowledge.observe(s, nxt, r, term, runs)
        assert got.dtype == bool and np.array_equal(got, expected)
        assert np.array_equal(knowledge.codes, reference)


def test_bad_states_or_runs_write_nothing():
    knowledge = CellKnowledge(5, 2)
    before = knowledge.codes.copy()
    with pytest.raises(ValueError, match="states must lie in 0..99"):
        knowledge.observe([24, 100], [24, 28], [0.0, 0.0], [False, False])
    with pytest.raises(ValueError, match="runs must index the 2 runs"):
        knowledge.observe([24], [28], [0.0], [False], runs=[2])
    assert np.array_equal(knowledge.codes, before)
