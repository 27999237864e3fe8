"""What an agent in a MiniGrid family learns of its grid's cells, from its own transitions only.

A cell is known ``floor``, ``wall``, ``lava``, ``goal`` or ``unknown`` (codes 0-4). A state is
``cell * 4 + direction`` (:mod:`gan_transfer.families.minigrid`); a transition ``(s, s', r, terminated)``
teaches, without the action (a turn always changes the direction, forward never does):

- the cell the agent acted in is floor (an agent only acts in a non-terminal cell);
- same direction, same cell: the agent went forward and was blocked, so the cell in front is a wall;
- same direction, another cell: the agent moved onto it: the goal if the step terminated with a positive
  reward, lava if it terminated with 0, floor otherwise (a truncated step is not a terminated one);
- another direction: a turn, which teaches nothing more.

The families' frame is assumed, as FrozenLake's goal corner is (an assumption about the family, not a look at
the layout): the border cells are walls, the start cell ``(1, 1)`` is floor, the goal is at
``(size - 2, size - 2)``; ``assume_frame=False`` learns them like any other cell.
"""

from __future__ import annotations

import numpy as np

FLOOR, WALL, LAVA, GOAL, UNKNOWN = 0, 1, 2, 3, 4
KNOWLEDGE_CODES = ("floor", "wall", "lava", "goal", "unknown")


class CellKnowledge:
    """Cell knowledge of ``n_runs`` agents on ``size x size`` MiniGrid layouts.

    :param size: the grid's side.
    :param n_runs: agents tracked at once.
    :param assume_frame: border walls, the start floor and the goal corner known from the start.
    """

    def __init__(self, size: int, n_runs: int = 1, assume_frame: bool = True) -> None:
        if isinstance(size, bool) or not isinstance(size, (int, np.integer)) or size < 3:
            raise ValueError(f"size is {size!r}; expected an integer of at least 3")
        if isinstance(n_runs, bool) or not isinstance(n_runs, (int, np.integer)) or n_runs < 1:
            raise ValueError(f"n_runs is {n_runs!r}; expected at least 1")
        self.size, self.n_runs, self.assume_frame = int(size), int(n_runs), bool(assume_frame)
        self.n_cells = self.size * self.size
        self.codes = np.empty((self.n_runs, self.n_cells), dtype=np.int8)
        self._rows = np.arange(self.n_runs)
        self.reset()

    def reset(self, runs: np.ndarray | None = None) -> None:
        """Forget everything (of ``runs``, default all), keeping only the frame if assumed."""
        rows = slice(None) if runs is None else np.asarray(runs)
        self.codes[rows] = UNKNOWN
        if self.assume_frame:
            n = self.size
            frame = np.zeros((n, n), dtype=bool)
            frame[[0, -1], :] = frame[:, [0, -1]] = True
            self.codes[rows, np.flatnonzero(frame)] = WALL
            self.codes[rows, n + 1] = FLOOR
            self.codes[rows, (n - 2) * n + n - 2] = GOAL

    def observe(self, states: np.ndarray | int, next_states: np.ndarray | int, rewards: np.ndarray | float,
                terminated: np.ndarray | bool, runs: np.ndarray | None = None) -> np.ndarray:
        """Learn from one transition of each run (or of ``runs``).

        :param states: ``[n]`` states acted in.
        :param next_states: ``[n]`` states reached.
        :param rewards: ``[n]`` rewards received.
        :param terminated: ``[n]`` whether the step terminated the episode (truncation is not termination).
        :param runs: ``[n]`` run indices (default: every run, in order).
        :return: ``[n]`` bool, whether the run learnt a cell it did not know.
        """
        rows = self._rows if runs is None else np.asarray(runs, dtype=np.int64).reshape(-1)
        s = np.asarray(states, dtype=np.int64).reshape(-1)
        nxt = np.asarray(next_states, dtype=np.int64).reshape(-1)
        r = np.asarray(rewards, dtype=np.float64).reshape(-1)
        term = np.asarray(terminated, dtype=bool).reshape(-1)
        if not (len(s) == len(nxt) == len(r) == len(term) == len(rows)):
            raise ValueError("states, next_states, rewards, terminated and runs must have one entry per run")
        if runs is not None:
            if rows.size and (rows.min() < -self.n_runs or rows.max() >= self.n_runs):
                raise ValueError(f"runs must index the {self.n_runs} runs")
            rows = rows % self.n_runs  # numpy's negative indices
        from gan_transfer.families.minigrid_observe import _observe_kernel

        # compiled: a forward step learns the cell ahead (a wall when blocked, else what was entered), every step
        # the acting cell (floor); see the module's docs for the rules
        learnt = np.empty(len(rows), dtype=bool)
        if not _observe_kernel(self.codes, rows, s, nxt, r, term, self.size, learnt):
            raise ValueError(f"states must lie in 0..{self.n_cells * 4 - 1}")
        return learnt

    def one_hot(self) -> np.ndarray:
        """``[n_runs, n_cells, 5]`` float32 one-hot knowledge (floor, wall, lava, goal, unknown)."""
        return np.eye(len(KNOWLEDGE_CODES), dtype=np.float32)[self.codes.astype(np.int64)]

    def known_fraction(self) -> np.ndarray:
        """``[n_runs]`` fraction of cells not unknown."""
        return (self.codes != UNKNOWN).mean(axis=1)
