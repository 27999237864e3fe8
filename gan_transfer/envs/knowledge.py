"""What an agent knows about its map, learnt only from its own transitions.

Each tile is known ``frozen``, known ``hole``, known ``goal`` or ``unknown`` (codes 0-3, in this order,
also the column order of the one-hot code ``[n_states, 4]`` that the conditional prior reads). The
tracker never reads the map. Its rules, per transition ``(s, a, r, s', terminated)``:

- the state ``s`` the agent acted in is non-terminal: a frozen tile (the start tile is one too);
- a step that *terminates* (not one truncated by the time limit) with no reward ends in a hole;
- a step that terminates with a positive reward ends on the goal;
- a step that does not terminate ends on a frozen tile (truncation included: the state is non-terminal).

``assume_goal=True`` marks the bottom-right tile as the goal from the start: every generated map
(``envs.maps``) has G there, so this is an assumption about the task family, not a look at the map.
With ``assume_goal=False`` the goal is learnt like any other tile. The tracker works on ``R`` runs at
once (the lockstep benchmark) or on one (the SB3 agent, ``n_runs=1``).
"""

from __future__ import annotations

import numpy as np

FROZEN, HOLE, GOAL, UNKNOWN = 0, 1, 2, 3
TILE_CODES = ("frozen", "hole", "goal", "unknown")
N_CODES = len(TILE_CODES)


def one_hot(codes: np.ndarray) -> np.ndarray:
    """One-hot knowledge ``[..., n_states, 4]`` (float32) of integer codes ``[..., n_states]``."""
    codes = np.asarray(codes)
    if codes.size and (codes.min() < 0 or codes.max() >= N_CODES):
        raise ValueError(f"knowledge codes must lie in 0..{N_CODES - 1} ({', '.join(TILE_CODES)})")
    return np.eye(N_CODES, dtype=np.float32)[codes.astype(np.int64)]


def check_knowledge(knowledge: np.ndarray, n_states: int) -> np.ndarray:
    """Validate knowledge given as codes ``[..., n_states]`` or one-hot ``[..., n_states, 4]``; return one-hot.

    :param knowledge: integer codes or a one-hot array (each row a single 1).
    :param n_states: states of the map.
    :return: float32 one-hot ``[..., n_states, 4]``.
    """
    k = np.asarray(knowledge)
    if k.ndim >= 1 and k.shape[-1] == n_states and (k.ndim == 1 or k.shape[-2:] != (n_states, N_CODES)):
        if not np.issubdtype(k.dtype, np.integer):
            raise ValueError(f"knowledge codes must be integers, got {k.dtype}")
        return one_hot(k)
    if k.ndim >= 2 and k.shape[-2:] == (n_states, N_CODES):
        k = k.astype(np.float32)
        if not (np.all((k == 0) | (k == 1)) and np.all(k.sum(axis=-1) == 1)):
            raise ValueError("one-hot knowledge must hold exactly one 1 per tile")
        return k
    raise ValueError(f"knowledge has shape {k.shape}; expected codes (..., {n_states}) or one-hot (..., {n_states}, 4)")


def unknown_knowledge(n_states: int, n: int | None = None) -> np.ndarray:
    """Codes of an agent that knows nothing: ``[n_states]`` (or ``[n, n_states]``) all ``UNKNOWN``."""
    shape = (n_states,) if n is None else (int(n), n_states)
    return np.full(shape, UNKNOWN, dtype=np.int8)


class KnowledgeTracker:
    """Tile knowledge of ``n_runs`` agents, updated from their transitions only.

    :param n_states: states of the map (``size * size``).
    :param n_runs: agents tracked at once.
    :param assume_goal: mark the last state (bottom-right, where every generated map has G) as the goal.
    :param start: the start state, marked frozen (the agent stands on it); ``None``: learnt when left.
    """

    def __init__(self, n_states: int, n_runs: int = 1, assume_goal: bool = True, start: int | None = 0) -> None:
        if int(n_states) < 2:
            raise ValueError(f"n_states is {n_states}; expected at least 2")
        if int(n_runs) < 1:
            raise ValueError(f"n_runs is {n_runs}; expected at least 1")
        if start is not None and not 0 <= int(start) < int(n_states):
            raise ValueError(f"start is {start}; expected a state in 0..{int(n_states) - 1}")
        self.n_states, self.n_runs = int(n_states), int(n_runs)
        self.size = int(round(np.sqrt(self.n_states)))
        self.assume_goal = bool(assume_goal)
        self.start = None if start is None else int(start)
        self.codes = np.empty((self.n_runs, self.n_states), dtype=np.int8)
        self.reset()

    def reset(self, runs: np.ndarray | None = None) -> None:
        """Forget everything (of ``runs``, default all), keeping only the assumptions."""
        rows = slice(None) if runs is None else np.asarray(runs)
        self.codes[rows] = UNKNOWN
        if self.assume_goal:
            self.codes[rows, self.n_states - 1] = GOAL
        if self.start is not None:
            self.codes[rows, self.start] = FROZEN

    def observe(
        self,
        states: np.ndarray | int,
        next_states: np.ndarray | int,
        rewards: np.ndarray | float,
        terminated: np.ndarray | bool,
        runs: np.ndarray | None = None,
    ) -> np.ndarray:
        """Learn from one transition of each run (or of ``runs``).

        :param states: ``[n]`` states acted in.
        :param next_states: ``[n]`` states reached.
        :param rewards: ``[n]`` rewards received.
        :param terminated: ``[n]`` whether the step terminated the episode (truncation is not termination).
        :param runs: ``[n]`` run indices (default: every run, in order).
        :return: ``[n]`` bool, whether the run learnt a tile it did not know.
        """
        rows = np.arange(self.n_runs) if runs is None else np.asarray(runs, dtype=np.int64)
        s = np.asarray(states, dtype=np.int64).reshape(-1)
        nxt = np.asarray(next_states, dtype=np.int64).reshape(-1)
        r = np.asarray(rewards, dtype=np.float64).reshape(-1)
        term = np.asarray(terminated, dtype=bool).reshape(-1)
        if not (len(s) == len(nxt) == len(r) == len(term) == len(rows)):
            raise ValueError("states, next_states, rewards, terminated and runs must have one entry per run")
        new_next = np.where(term, np.where(r > 0.0, GOAL, HOLE), FROZEN).astype(np.int8)
        before_s, before_n = self.codes[rows, s], self.codes[rows, nxt]
        self.codes[rows, s] = FROZEN
        self.codes[rows, nxt] = new_next
        return (before_s != FROZEN) | (before_n != new_next)

    def visit(self, states: np.ndarray | int, runs: np.ndarray | None = None) -> None:
        """Mark the states the agents act in as frozen (an agent only ever acts in a non-terminal state).

        :param states: ``[n]`` states.
        :param runs: ``[n]`` run indices (default: every run, in order).
        """
        rows = np.arange(self.n_runs) if runs is None else np.asarray(runs, dtype=np.int64)
        self.codes[rows, np.asarray(states, dtype=np.int64).reshape(-1)] = FROZEN

    def end_episode(
        self, last_states: np.ndarray | int, last_rewards: np.ndarray | float, terminated: np.ndarray | bool,
        runs: np.ndarray | None = None,
    ) -> None:
        """Learn from the state an episode ended in: a hole or the goal if it terminated, frozen if truncated.

        :param last_states: ``[n]`` the states reached by the episodes' last steps.
        :param last_rewards: ``[n]`` the last steps' rewards.
        :param terminated: ``[n]`` whether the episodes terminated (``False``: truncated by the time limit).
        :param runs: ``[n]`` run indices (default: every run, in order).
        """
        rows = np.arange(self.n_runs) if runs is None else np.asarray(runs, dtype=np.int64)
        r = np.asarray(last_rewards, dtype=np.float64).reshape(-1)
        term = np.asarray(terminated, dtype=bool).reshape(-1)
        code = np.where(term, np.where(r > 0.0, GOAL, HOLE), FROZEN).astype(np.int8)
        self.codes[rows, np.asarray(last_states, dtype=np.int64).reshape(-1)] = code

    def one_hot(self) -> np.ndarray:
        """``[n_runs, n_states, 4]`` float32 one-hot knowledge (frozen, hole, goal, unknown)."""
        return one_hot(self.codes)

    def known_fraction(self) -> np.ndarray:
        """``[n_runs]`` fraction of tiles not unknown."""
        return (self.codes != UNKNOWN).mean(axis=1)

    def assumed_map(self, run: int = 0) -> tuple[str, ...]:
        """The map a planner assumes: known holes H, the known goal G, every other tile frozen, S at the start.

        :param run: which run's knowledge.
        :raises ValueError: when the goal is not known (nothing to plan toward).
        """
        codes = self.codes[int(run)]
        if not np.any(codes == GOAL):
            raise ValueError("the goal is not known yet; pass assume_goal=True or wait until it is reached")
        letters = np.where(codes == HOLE, "H", np.where(codes == GOAL, "G", "F"))
        letters[0 if self.start is None else self.start] = "S"
        return tuple("".join(letters[i * self.size : (i + 1) * self.size]) for i in range(self.size))
