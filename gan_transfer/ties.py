"""The one tie rule for greedy choices, so that a decision never rests on the last bit of a float.

Every greedy choice in the package is ``np.argmax``: the first index among equal values. That is exact where
the values are made by elementwise IEEE arithmetic in a fixed order (TD steps, count means), which gives the
same bits on every CPU. Values that come out of linear solves, matrix products or reductions do not: LAPACK,
the BLAS kernel that OpenBLAS or MKL picks for the CPU (AVX2, AVX-512, ...) and the SIMD width of a sum change
their last bits, and values that are equal in exact arithmetic (FrozenLake's slip is symmetric, so two actions
often tie) come out a few ulps apart in an order that depends on the machine. So every such value is *settled*
where it is made, before anything chooses among it:

- **The rule.** Among values within ``TIE_RTOL`` times the scale of their maximum, the first index wins.
  For a Q-table the scale is the table's largest ``|Q|`` and the values are one state's actions
  (:func:`settle_ties` sets every action within the tolerance to the state's best, so that ``np.argmax``
  downstream, in the engine, exact evaluation and an agent's ``predict``, picks the first of them); for a
  vector of scores it is the largest ``|score|`` (:func:`first_best`).
- **The tolerance.** ``1e-9``: the solves' rounding is ~1e-15 relative, and the smallest real gap between two
  actions' values on the package's tasks (a slip of 1/3 over at most a few hundred steps at discount 0.99,
  or one step's reward of MiniGrid's ``1 - 0.9 * steps / max_steps``) is many orders of magnitude larger.
- **Where it applies.** Every planner's Q* (policy iteration, value iteration on a map, a family's layout,
  the mean model of posterior draws, a belief), and every choice of the best candidate by exact score. TD
  tables are left as they are: their bits are the same on every CPU, and settling them would change the
  choices of published learning runs for no gain in reproducibility.
"""

from __future__ import annotations

import numpy as np

#: values within this fraction of their scale (module docs) of the best are tied with it
TIE_RTOL = 1e-9


def settle_ties(q_tables: np.ndarray, rtol: float = TIE_RTOL) -> np.ndarray:
    """Q-tables with every action within the tie tolerance of its state's best set to that best.

    :param q_tables: ``[..., n_states, n_actions]`` one table or a batch of them.
    :param rtol: the tolerance, relative to each table's largest ``|Q|``.
    :return: a new float64 array of the same shape; ``np.argmax`` on it gives the first of the tied actions.
    """
    q = np.array(q_tables, dtype=np.float64)
    if q.ndim < 2 or q.size == 0:
        return q
    scale = np.abs(q).max(axis=(-2, -1), keepdims=True)
    best = q.max(axis=-1, keepdims=True)
    return np.where(best - q <= rtol * scale, best, q)


def first_best(scores: np.ndarray, rtol: float = TIE_RTOL) -> np.ndarray:
    """The first index of the best score along the last axis, scores within the tie tolerance counted as equal.

    :param scores: ``[..., n]`` finite scores (e.g. exact success probabilities of candidate tables).
    :param rtol: the tolerance, relative to the largest ``|score|`` of each vector.
    :return: ``[...]`` int64 indices (a 0-d array for one vector: wrap it in ``int``).
    """
    s = np.asarray(scores, dtype=np.float64)
    best = s.max(axis=-1, keepdims=True)
    scale = np.abs(s).max(axis=-1, keepdims=True)
    return np.argmax(best - s <= rtol * scale, axis=-1).astype(np.int64)


def prefer_ties(q_tables: np.ndarray, rank: np.ndarray, rtol: float = TIE_RTOL) -> np.ndarray:
    """Q-tables whose tied actions are ordered by a preference, so that ``np.argmax`` picks the preferred one.

    Among each state's actions within the tie tolerance of its best (:func:`settle_ties`' rule), the one of lowest
    ``rank`` keeps the best value and every other is lowered by ``2 * (1 + rank) * rtol`` times the table's scale:
    below the best by more than the tolerance, so a later :func:`settle_ties` keeps the choice, and by far less than
    any real gap between two actions (module docs), so nothing else about the plan changes. The state's best value
    (the warm start of the planners' next solve) is unchanged.

    :param q_tables: ``[..., n_states, n_actions]`` one table or a batch (settled or not).
    :param rank: integer ranks broadcastable to ``q_tables``, 0 the most preferred (e.g. ``[n_actions]`` for one
        order everywhere, ``[n, n_states, n_actions]`` for one per run and state); equal ranks keep the first index.
    :param rtol: the tolerance, relative to each table's largest ``|Q|`` (1 for an all-zero table).
    :return: a new float64 array of the same shape.
    """
    q = np.array(q_tables, dtype=np.float64)
    if q.ndim < 2 or q.size == 0:
        return q
    rank = np.broadcast_to(np.asarray(rank, dtype=np.float64), q.shape)
    scale = np.abs(q).max(axis=(-2, -1), keepdims=True)
    scale = np.where(scale > 0, scale, 1.0)
    best = q.max(axis=-1, keepdims=True)
    tied = best - q <= rtol * scale
    # the preferred tied action: the lowest rank among the tied, the first index among equal ranks
    chosen = np.argmin(np.where(tied, rank, np.inf), axis=-1)[..., None]
    keep = np.arange(q.shape[-1]) == chosen
    lowered = best - 2.0 * (1.0 + rank) * rtol * scale
    return np.where(tied & ~keep, lowered, np.where(tied, best, q))
