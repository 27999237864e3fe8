"""The planner rows' order of preference among tied actions (:func:`gan_transfer.ties.prefer_ties` on each plan).

Every planner's Q* goes through the tie rule (:mod:`gan_transfer.ties`), after which ``np.argmax`` takes the first
of the tied actions: on MiniGrid (0 turn left, 1 turn right, 2 forward) a plan whose ways are equally short turns
before it moves. That is one arbitrary order among several, and the yardstick's measure depends on it (a turn
that another order would not take costs a step). The orders (:data:`TIE_ORDERS`):

- ``"first"``: the lowest action index first (the package's order before this setting, and its default: a row
  with it is the row it always was, its configuration hash unchanged);
- ``"forward"``: the family's forward action first (:func:`forward_action`, MiniGrid's 2), then the others in index
  order;
- ``"random"``: one random order per run and state, fixed for the run, drawn from the run's stream key
  (:func:`gan_transfer.engine.streams.run_key`, i.e. its seed and layout), so a run's order does not depend on
  which runs share its batch.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from gan_transfer.engine.state import RunState
from gan_transfer.ties import prefer_ties

#: the orders a planner row may take among tied actions (module docs)
TIE_ORDERS = ("first", "forward", "random")
#: the package's order before the setting existed (the default, which leaves every row's hash as it was)
DEFAULT_TIE_ORDER = "first"
#: names the random order's stream (a run's stream key salted with it)
RANDOM_SALT = 0x7E5


def check_tie_order(order: Any, what: str = "ties") -> str:
    """``order`` if it is one of :data:`TIE_ORDERS`; else a ValueError naming it."""
    if not isinstance(order, str) or order not in TIE_ORDERS:
        raise ValueError(f"{what} is {order!r}; expected one of {list(TIE_ORDERS)}")
    return order


def forward_action(family: Any) -> int:
    """The action that moves forward on a family: MiniGrid's (2), or the ``forward_action`` a family class names.

    :raises ValueError: a family without one (FrozenLake's actions, left, down, right and up, move; none is forward).
    """
    from gan_transfer.families.minigrid import FORWARD, MiniGridFamily

    if isinstance(family, MiniGridFamily):
        return int(FORWARD)
    action = getattr(family, "forward_action", None)
    if isinstance(action, (int, np.integer)) and not isinstance(action, bool) \
            and 0 <= int(action) < int(getattr(family, "n_actions", 0)):
        return int(action)
    name = getattr(family, "name", type(family).__name__)
    raise ValueError(f"ties 'forward' needs a family with a forward action (MiniGrid's, or a forward_action the "
                     f"family class names); task family {name!r} has none")


class TieOrder:
    """One planner's order among tied actions, applied to every table it plans (module docs).

    :param order: one of :data:`TIE_ORDERS`.
    """

    def __init__(self, order: str = DEFAULT_TIE_ORDER) -> None:
        self.order = check_tie_order(order)
        self._rank: np.ndarray | None = None

    def start(self, run: RunState) -> None:
        """Make the ranks of a new batch (the random order's from each run's stream key)."""
        n_actions = run.n_actions
        if self.order == "first":
            self._rank = None
        elif self.order == "forward":
            if run.family is None:
                raise ValueError("ties 'forward' needs a task family with a forward action; FrozenLake maps have none")
            forward = forward_action(run.family)
            rank = np.arange(n_actions) + 1
            rank[forward] = 0
            self._rank = rank
        else:
            rank = np.empty((run.n_runs, run.n_states, n_actions), dtype=np.int64)
            for i, key in enumerate(np.asarray(run.keys).tolist()):
                draws = np.random.default_rng([int(key), RANDOM_SALT]).random((run.n_states, n_actions))
                rank[i] = draws.argsort(axis=1).argsort(axis=1)
            self._rank = rank

    def apply(self, runs: np.ndarray, tables: np.ndarray) -> np.ndarray:
        """``tables [len(runs), n_states, n_actions]`` (the runs' new plans) with the order's choice among ties."""
        if self._rank is None:
            return tables
        rank = self._rank if self._rank.ndim == 1 else self._rank[np.asarray(runs)]
        return prefer_ties(tables, rank)
