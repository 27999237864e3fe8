"""Exact conditional samplers of MiniGrid's crossing and gap families, from an enumeration of their generators.

Re-derived from ``minigrid==3.3.0``'s generators (``minigrid/envs/crossing.py``, ``minigrid/envs/lavagap.py``),
every layout is a *skeleton* (the generator's discrete structure) plus one *opening* per river, each opening
uniform over its river's candidate cells given the skeleton:

- **Crossing** (LavaCrossing, SimpleCrossing; side ``S``, ``N`` rivers): the candidate rivers are the vertical
  lines ``x = 2, 4, .., S - 3`` and the horizontal lines ``y = 2, 4, .., S - 3`` (the border frame, the start
  ``(1, 1)`` and the goal ``(S - 2, S - 2)`` fixed); the generator shuffles them and keeps the first ``N``, a
  uniform ``N``-subset. Each river is a full line of the obstacle (lava or wall) from border to border. The path
  to the goal is a shuffle of one "cross the next vertical river" move per vertical river and one "cross the next
  horizontal river" move per horizontal one: each distinct order equally likely. Crossing a river from the
  current room opens one cell of that river uniformly among the current room's cells along it (never where two
  rivers cross). The skeleton is ``(subset, order)``, of probability ``1 / C(R, N)`` times ``1 / (number of
  distinct orders)``, ``R`` the candidate rivers.
- **LavaGap** (side ``S``): one vertical lava line at ``x`` uniform in ``2 .. S - 3`` over ``y = 1 .. S - 2``
  (the skeleton), with one gap at ``y`` uniform in ``1 .. S - 2``.

Since the likelihood of an agent's transitions is "every known cell has its code" (module
:mod:`gan_transfer.families.sampling`), the posterior given the knowledge factorises exactly: a skeleton's
weight is its prior times, per river, the share of its candidate cells where an opening agrees with the
knowledge (one known floor on the river: that cell only; none: every candidate not known to be the obstacle;
two known floors, or a known tile the river cannot hold: none), and zero if a cell outside the candidates is known
as other than the skeleton's tile. A draw picks a skeleton by weight, then each opening uniformly among its
agreeing cells; the marginals sum the same terms. Nothing is approximated. The enumeration is checked against
MiniGrid's own draws (``tests/test_family_samplers.py``).

Cells are ``y * size + x`` (rows are MiniGrid's ``y``), as in :mod:`gan_transfer.families.minigrid`.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Iterator

import numpy as np

from gan_transfer.families.base import Layout
from gan_transfer.families.minigrid_knowledge import FLOOR, GOAL, LAVA, UNKNOWN, WALL

#: family name -> ("crossing", obstacle letter, rivers) or ("gap", "L", 1)
SAMPLED_FAMILIES = {
    **{f"LavaCrossing{v}": ("crossing", "L", int(v[v.index("N") + 1:])) for v in ("S9N1", "S9N2", "S9N3", "S11N5")},
    **{f"SimpleCrossing{v}": ("crossing", "W", int(v[v.index("N") + 1:]))
       for v in ("S9N1", "S9N2", "S9N3", "S11N5")},
    **{f"LavaGapS{s}": ("gap", "L", 1) for s in (5, 6, 7)},
}
_CODE_OF = {"F": FLOOR, "S": FLOOR, "W": WALL, "L": LAVA, "G": GOAL}
N_KNOWN = 4  # floor, wall, lava, goal


def _distinct_orders(n_h: int, n_v: int) -> Iterator[tuple[str, ...]]:
    """Every distinct order of ``n_h`` 'h' moves and ``n_v`` 'v' moves."""
    for at in itertools.combinations(range(n_h + n_v), n_h):
        order = ["v"] * (n_h + n_v)
        for i in at:
            order[i] = "h"
        yield tuple(order)


def _frame(size: int) -> np.ndarray:
    grid = np.full((size, size), "F")
    grid[[0, -1], :] = grid[:, [0, -1]] = "W"
    grid[1, 1], grid[size - 2, size - 2] = "S", "G"
    return grid


def crossing_skeletons(size: int, n_rivers: int, obstacle: str) -> list[tuple[float, np.ndarray, list[list[int]]]]:
    """The crossing generator's skeletons: ``(probability, closed grid [size, size], candidate cells per river)``.

    The closed grid has every river whole (no opening); river ``k``'s opening is uniform over its candidates.
    """
    positions = range(2, size - 2, 2)
    rivers = [("v", i) for i in positions] + [("h", j) for j in positions]
    if not 1 <= n_rivers <= len(rivers):
        raise ValueError(f"{n_rivers} rivers on a side of {size}: expected 1..{len(rivers)}")
    p_subset = 1.0 / math.comb(len(rivers), n_rivers)
    out = []
    for subset in itertools.combinations(rivers, n_rivers):
        rivers_v = sorted(p for d, p in subset if d == "v")
        rivers_h = sorted(p for d, p in subset if d == "h")
        grid = _frame(size)
        for y in rivers_h:
            grid[y, 1:size - 1] = obstacle
        for x in rivers_v:
            grid[1:size - 1, x] = obstacle
        # the generator's path: one 'h' move per vertical river (crossing it), one 'v' move per horizontal one
        orders = list(_distinct_orders(len(rivers_v), len(rivers_h)))
        limits_v, limits_h = [0, *rivers_v, size - 1], [0, *rivers_h, size - 1]
        for order in orders:
            room_i = room_j = 0
            groups = []
            for move in order:
                if move == "h":
                    x = limits_v[room_i + 1]
                    groups.append([y * size + x for y in range(limits_h[room_j] + 1, limits_h[room_j + 1])])
                    room_i += 1
                else:
                    y = limits_h[room_j + 1]
                    groups.append([y * size + x for x in range(limits_v[room_i] + 1, limits_v[room_i + 1])])
                    room_j += 1
            out.append((p_subset / len(orders), grid, groups))
    return out


def gap_skeletons(size: int) -> list[tuple[float, np.ndarray, list[list[int]]]]:
    """The lava-gap generator's skeletons: one per lava column, its gap uniform over ``y = 1 .. size - 2``."""
    xs = range(2, size - 2)
    out = []
    for x in xs:
        grid = _frame(size)
        grid[1:size - 1, x] = "L"
        out.append((1.0 / len(xs), grid, [[y * size + x for y in range(1, size - 1)]]))
    return out


class EnumeratedSampler:
    """Exact conditional draws and marginals of a family whose layouts are skeletons plus uniform openings.

    :param name: the family's name (a key of :data:`SAMPLED_FAMILIES`).
    :param size: the grid's side.
    :param obstacle: the rivers' letter.
    :param skeletons: ``(probability, closed grid, candidate cells per river)`` (:func:`crossing_skeletons`).
    :ivar n_skeletons: the skeletons enumerated.
    """

    #: :meth:`marginals` sums the enumeration: exact
    marginals_exact = True

    def __init__(self, name: str, size: int, obstacle: str,
                 skeletons: list[tuple[float, np.ndarray, list[list[int]]]]) -> None:
        self.name, self.size, self.obstacle = name, int(size), obstacle
        n_cells = self.size * self.size
        total = sum(p for p, _, _ in skeletons)
        if abs(total - 1.0) > 1e-9:
            raise ValueError(f"{name}: skeleton probabilities sum to {total}, not 1")
        self.n_skeletons = len(skeletons)
        self.log_prior = np.log([p for p, _, _ in skeletons])
        self.letters = np.array([g.reshape(-1) for _, g, _ in skeletons])  # [K, n_cells], closed
        self.fixed = np.vectorize(_CODE_OF.get)(self.letters).astype(np.int8)  # [K, n_cells]
        group_masks, group_of = [], []
        for k, (_, _, groups) in enumerate(skeletons):
            for cells in groups:
                mask = np.zeros(n_cells, dtype=bool)
                mask[cells] = True
                if mask.sum() != len(cells) or np.any(self.letters[k, cells] != obstacle):
                    raise ValueError(f"{name}: skeleton {k} has a river candidate off its river")
                group_masks.append(mask)
                group_of.append(k)
        self.group_mask = np.array(group_masks)  # [G, n_cells]
        self.group_of = np.array(group_of)  # [G]
        self.group_size = self.group_mask.sum(axis=1)
        self.incidence = np.zeros((len(group_of), self.n_skeletons))
        self.incidence[np.arange(len(group_of)), self.group_of] = 1.0
        candidate = (self.incidence.T @ self.group_mask) > 0  # [K, n_cells]
        # outside the candidates a cell must be known as the skeleton's tile: bad[k, cell, code]
        self._bad_fixed = (~candidate[:, :, None] & (self.fixed[:, :, None] != np.arange(N_KNOWN))).reshape(
            self.n_skeletons, -1).astype(np.float64)
        self._obstacle_code = _CODE_OF[obstacle]

    # --- the posterior ------------------------------------------------------------------------------------
    def _posterior(self, codes: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(weights [n, K], one_floor [n, G], allowed [n, G])``: skeleton posteriors, river evidence."""
        codes = np.asarray(codes, dtype=np.int64)
        n, n_cells = codes.shape
        if n_cells != self.size * self.size:
            raise ValueError(f"{self.name}: knowledge codes must have {self.size * self.size} cells; got {n_cells}")
        one_hot = (codes[:, :, None] == np.arange(N_KNOWN)).astype(np.float64)  # unknown: all zero
        mismatch = one_hot.reshape(n, -1) @ self._bad_fixed.T  # [n, K]
        masks = self.group_mask.T.astype(np.float64)
        n_floor = one_hot[:, :, FLOOR] @ masks  # [n, G]
        n_obstacle = one_hot[:, :, self._obstacle_code] @ masks
        n_unknown = (codes == UNKNOWN).astype(np.float64) @ masks
        n_other = self.group_size[None] - n_floor - n_obstacle - n_unknown
        allowed = np.where((n_other > 0) | (n_floor > 1), 0.0, np.where(n_floor == 1, 1.0, n_unknown))
        impossible = (allowed == 0).astype(np.float64) @ self.incidence  # [n, K]
        with np.errstate(divide="ignore"):
            log_share = np.where(allowed > 0, np.log(np.maximum(allowed, 1)) - np.log(self.group_size), 0.0)
        log_w = self.log_prior[None] + log_share @ self.incidence
        log_w[(mismatch > 0) | (impossible > 0)] = -np.inf
        best = log_w.max(axis=1)
        if np.any(best == -np.inf):
            run = int(np.argmax(best == -np.inf))
            raise ValueError(f"task family {self.name!r}: the knowledge of run {run} is consistent with no layout "
                             "of its generator")
        w = np.exp(log_w - best[:, None])
        return w / w.sum(axis=1, keepdims=True), n_floor == 1, allowed

    def _opening_cells(self, codes: np.ndarray, one_floor: np.ndarray) -> np.ndarray:
        """``[n, G, n_cells]`` where each river's opening may be: its known floor, else its unknown candidates."""
        want = np.where(one_floor[:, :, None], FLOOR, UNKNOWN)
        return self.group_mask[None] & (codes[:, None, :] == want)

    def __call__(self, codes: np.ndarray, rng: np.random.Generator) -> list[Layout]:
        """One exact posterior draw per run: ``(codes [n, n_cells], rng) -> n layouts``."""
        codes = np.asarray(codes, dtype=np.int64)
        w, one_floor, _ = self._posterior(codes)
        chosen = (rng.random((len(codes), 1)) > np.cumsum(w, axis=1)).sum(axis=1).clip(max=self.n_skeletons - 1)
        out = []
        for run, k in enumerate(chosen):
            letters = self.letters[k].copy()
            for g in np.flatnonzero(self.group_of == k):
                want = FLOOR if one_floor[run, g] else UNKNOWN
                cells = np.flatnonzero(self.group_mask[g] & (codes[run] == want))
                letters[cells[rng.integers(len(cells))]] = "F"
            text = "".join(letters)
            out.append(tuple(text[i * self.size:(i + 1) * self.size] for i in range(self.size)))
        return out

    def marginals(self, codes: np.ndarray, rng: np.random.Generator | None = None) -> np.ndarray:
        """``[n, n_cells, 4]`` the exact posterior probability of floor, wall, lava, goal at each cell (no ``rng``
        needed: accepted for the samplers' common signature)."""
        codes = np.asarray(codes, dtype=np.int64)
        w, one_floor, allowed = self._posterior(codes)
        n, n_cells = codes.shape
        fixed_one_hot = (self.fixed[:, :, None] == np.arange(N_KNOWN)).reshape(self.n_skeletons, -1)
        out = (w @ fixed_one_hot).reshape(n, n_cells, N_KNOWN)  # as if every river were closed
        gw = w[:, self.group_of]  # [n, G] the posterior of each river's skeleton
        p_open = np.zeros((n, n_cells))
        for start in range(0, n, 16):  # a chunk of runs at a time: [chunk, G, n_cells] fits
            rows = slice(start, start + 16)
            cells = self._opening_cells(codes[rows], one_floor[rows])
            share = np.where(allowed[rows] > 0, gw[rows] / np.maximum(allowed[rows], 1), 0.0)
            p_open[rows] = np.einsum("ng,ngc->nc", share, cells)
        out[:, :, self._obstacle_code] -= p_open
        out[:, :, FLOOR] += p_open
        return np.clip(out, 0.0, 1.0)

    def layout_probabilities(self, codes: np.ndarray | None = None, limit: int = 200_000) -> dict[str, float]:
        """Layout id -> its exact probability given one run's knowledge ``codes [n_cells]`` (default: none).

        Lists every layout with a positive probability, so only for small families (at most ``limit``).
        """
        row = np.full(self.size * self.size, UNKNOWN) if codes is None else np.asarray(codes, dtype=np.int64)
        w, one_floor, allowed = self._posterior(row[None])
        out: dict[str, float] = {}
        for k in np.flatnonzero(w[0] > 0):
            groups = np.flatnonzero(self.group_of == k)
            options = [np.flatnonzero(self._opening_cells(row[None], one_floor)[0, g]) for g in groups]
            p = w[0, k] / math.prod(len(o) for o in options)
            for cells in itertools.product(*options):
                letters = self.letters[k].copy()
                letters[list(cells)] = "F"
                key = "".join(letters)
                out[key] = out.get(key, 0.0) + p
                if len(out) > limit:
                    raise ValueError(f"{self.name}: more than {limit} layouts; use marginals instead")
        return out


def minigrid_sampler(name: str, size: int) -> EnumeratedSampler:
    """The exact conditional sampler of a MiniGrid family (:data:`SAMPLED_FAMILIES`) at its size."""
    if name not in SAMPLED_FAMILIES:
        raise ValueError(f"no exact sampler for MiniGrid family {name!r}; expected one of {sorted(SAMPLED_FAMILIES)}")
    kind, obstacle, n_rivers = SAMPLED_FAMILIES[name]
    skeletons = crossing_skeletons(size, n_rivers, obstacle) if kind == "crossing" else gap_skeletons(size)
    return EnumeratedSampler(name, size, obstacle, skeletons)
