"""Layouts drawn from a task family's generator conditioned on what an agent knows, and their marginals.

An agent's knowledge of its layout is one code per cell (the family's :attr:`~TaskFamily.knowledge_codes`,
``"unknown"`` last). Since the probability of an agent's transitions given a layout depends on the layout
only through "every known cell has the code seen", the posterior over layouts is the family's generator
restricted to the layouts *consistent* with the knowledge (each known cell's tile gives its code,
:attr:`~TaskFamily.tile_knowledge`), renormalised. This module gives:

- :func:`conditional_sampler`: the family's own sampler (:meth:`TaskFamily.conditional_sampler`) when it has
  one, else the generic :class:`RejectionSampler`; either way wrapped so that *every* draw is checked
  (:func:`check_consistent`): a sampler that returns a layout inconsistent with the knowledge is an error,
  never silently used;
- :func:`posterior_marginals`: the conditional probability of each known code at each cell: the sampler's own
  ``marginals(codes, rng)`` where it has one (exact where its ``marginals_exact`` is true, as for the
  enumerations of :mod:`gan_transfer.families.minigrid_sampler`; the example family's is a particle estimate),
  else the mean of its checked draws (Monte Carlo).

The generic fallback, :class:`RejectionSampler`, is exact while rejection succeeds: it draws layouts from the
generator with fresh seeds and gives each run a draw consistent with its knowledge (a draw from the
posterior). A run whose knowledge no draw of the budget matches gets an *approximation*: its known cells kept,
each unknown cell drawn independently from the generator's per-cell tile frequencies (estimated once from
:data:`MARGINAL_DRAWS` draws), redrawn until the layout passes the family's contract (tiles, a reachable goal).
That is the product of the prior's per-cell marginals, not the posterior: it ignores every correlation between
cells (a lake's shape, a river's single gap). The sampler counts how many draws were approximate
(:attr:`RejectionSampler.n_approximate`) and marks them in :attr:`RejectionSampler.last_exact`.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from gan_transfer.families.base import ConditionalSampler, Layout, TaskFamily, layout_id

#: generator draws per call of the rejection sampler, shared by the runs of the call
REJECTION_BUDGET = 2_000
#: generator draws behind the per-cell tile frequencies of the independent-tile approximation
MARGINAL_DRAWS = 2_000
#: independent-tile draws per run before the approximation gives up
APPROXIMATION_TRIES = 1_000
#: Monte Carlo draws per run of :func:`posterior_marginals` for a sampler without exact marginals
MONTE_CARLO_DRAWS = 200


def tile_codes(family: TaskFamily) -> dict[str, int]:
    """Tile letter -> the knowledge code (an index of ``family.knowledge_codes``) of a cell known to hold it.

    :raises ValueError: if the family does not state :attr:`~TaskFamily.tile_knowledge` for every tile, or
        names a code it does not have.
    """
    mapping = dict(family.tile_knowledge)
    missing = sorted(set(family.tiles) - set(mapping))
    if missing:
        raise ValueError(f"task family {family.name!r} does not say which knowledge code tiles {missing} give "
                         "(its tile_knowledge); conditional sampling needs it")
    known = family.knowledge_codes[:-1]
    bad = sorted(code for code in mapping.values() if code not in known)
    if bad:
        raise ValueError(f"task family {family.name!r}: tile_knowledge names codes {bad} outside its known codes "
                         f"{list(known)}")
    return {tile: known.index(code) for tile, code in mapping.items()}


def layout_knowledge(family: TaskFamily, layouts: Sequence[Sequence[str] | str]) -> np.ndarray:
    """``[n, n_cells]`` int8: the codes of an agent that knew every cell of each layout."""
    codes = tile_codes(family)
    lookup = np.full(128, -1, dtype=np.int8)
    for tile, code in codes.items():
        lookup[ord(tile)] = code
    ids = [layout_id(family.check_layout(x)) for x in layouts]
    if len({len(i) for i in ids}) > 1:
        raise ValueError(f"task family {family.name!r}: layouts of several sizes")
    return lookup[np.array([np.frombuffer(i.encode("ascii"), dtype=np.uint8) for i in ids])]


def check_codes(family: TaskFamily, size: int, codes: np.ndarray) -> np.ndarray:
    """Knowledge codes checked: ``[n, size * size]`` integers in ``0 .. len(knowledge_codes) - 1``; as int8."""
    size = family.check_size(size)
    array = np.asarray(codes)
    n_cells = size * size
    if array.ndim != 2 or array.shape[1] != n_cells or array.shape[0] < 1:
        raise ValueError(f"task family {family.name!r}: knowledge codes must have shape [n_runs, {n_cells}]; "
                         f"got {array.shape}")
    if not np.issubdtype(array.dtype, np.integer):
        raise ValueError(f"task family {family.name!r}: knowledge codes must be integers; got {array.dtype}")
    n_codes = len(family.knowledge_codes)
    if array.min() < 0 or array.max() >= n_codes:
        raise ValueError(f"task family {family.name!r}: knowledge codes must lie in 0..{n_codes - 1} "
                         f"({', '.join(family.knowledge_codes)})")
    return array.astype(np.int8)


def consistent(family: TaskFamily, codes: np.ndarray, layouts: Sequence[Sequence[str] | str]) -> np.ndarray:
    """``[n]`` whether layout ``i`` gives every cell that run ``i`` knows the code it knows."""
    unknown = len(family.knowledge_codes) - 1
    full = layout_knowledge(family, layouts)
    return ((codes == unknown) | (codes == full)).all(axis=1)


def check_consistent(family: TaskFamily, codes: np.ndarray, layouts: Sequence[Sequence[str] | str],
                     source: str = "conditional sampler") -> list[Layout]:
    """The layouts, checked: one per run, valid for the family, each consistent with its run's knowledge.

    :raises ValueError: naming the sampler, the run, the cell, the known code and the drawn tile.
    """
    if len(layouts) != len(codes):
        raise ValueError(f"task family {family.name!r}: the {source} returned {len(layouts)} layouts for "
                         f"{len(codes)} runs")
    rows = [family.check_layout(x) for x in layouts]
    unknown = len(family.knowledge_codes) - 1
    full = layout_knowledge(family, rows)
    bad = (codes != unknown) & (codes != full)
    if bad.any():
        run, cell = (int(v) for v in np.argwhere(bad)[0])
        size = len(rows[run])
        raise ValueError(f"task family {family.name!r}: the {source} drew, for run {run}, a layout with tile "
                         f"{rows[run][cell // size][cell % size]!r} at cell {cell} (row {cell // size}, column "
                         f"{cell % size}), which the run knows as {family.knowledge_codes[codes[run, cell]]!r}")
    return rows


class RejectionSampler:
    """The generic conditional sampler: rejection from the generator, then an independent-tile approximation.

    Each call draws up to ``budget`` layouts from ``family.generate(size, seed)`` (seeds from the caller's
    generator), shared by its runs. The runs of equal knowledge get that knowledge's consistent draws in order:
    independent exact posterior draws (runs of different knowledge may share a draw; where a knowledge has fewer
    consistent draws than runs, the rest reuse one at random, each still an exact draw). A knowledge that no
    draw matches gets the independent-tile approximation of the module docs, counted in :attr:`n_approximate`.

    :param family: the family.
    :param size: the layouts' side.
    :param budget: generator draws per call, shared by its runs.
    :param marginal_draws: generator draws behind the per-cell tile frequencies.
    :param approximation_tries: independent-tile draws per run before giving up (a ``ValueError``).
    :ivar last_exact: ``[n]`` of the last call: whether the run's draw came from rejection (exact).
    :ivar n_exact: draws from rejection so far.
    :ivar n_approximate: draws from the independent-tile approximation so far.
    """

    def __init__(self, family: TaskFamily, size: int, budget: int = REJECTION_BUDGET,
                 marginal_draws: int = MARGINAL_DRAWS, approximation_tries: int = APPROXIMATION_TRIES) -> None:
        self.family, self.size = family, family.check_size(size)
        for label, value in (("budget", budget), ("marginal_draws", marginal_draws),
                             ("approximation_tries", approximation_tries)):
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or not 1 <= value <= 10**7:
                raise ValueError(f"{label} is {value!r}; expected an integer in 1..10000000")
        self.budget, self.marginal_draws = int(budget), int(marginal_draws)
        self.approximation_tries = int(approximation_tries)
        self._codes = tile_codes(family)
        self._frequencies: np.ndarray | None = None  # [n_cells, n_tiles]
        self._tiles = sorted(family.tiles)
        self.last_exact = np.zeros(0, dtype=bool)
        self.n_exact = self.n_approximate = 0

    def __call__(self, codes: np.ndarray, rng: np.random.Generator) -> list[Layout]:
        codes = check_codes(self.family, self.size, codes)
        unknown = len(self.family.knowledge_codes) - 1
        rows, group = np.unique(codes, axis=0, return_inverse=True)  # runs of equal knowledge: one group
        group = group.reshape(-1)
        wanted = np.bincount(group, minlength=len(rows))
        found: list[list[Layout]] = [[] for _ in rows]
        block = drawn = 0
        while drawn < self.budget and any(len(f) < w for f, w in zip(found, wanted)):
            block = min(max(16, 2 * block), self.budget - drawn)
            layouts = [self.family.generate(self.size, int(s)) for s in rng.integers(0, 2**31, size=block)]
            full = layout_knowledge(self.family, layouts)  # [block, n_cells]
            ok = ((rows[:, None] == unknown) | (rows[:, None] == full[None])).all(axis=2)  # [groups, block]
            for g, at in zip(*np.nonzero(ok)):
                if len(found[g]) < wanted[g]:
                    found[g].append(layouts[at])
            drawn += block
        out: list[Layout] = []
        exact = np.zeros(len(codes), dtype=bool)
        served = np.zeros(len(rows), dtype=np.int64)
        for run, g in enumerate(group):
            if served[g] < len(found[g]):  # the group's consistent draws in order: independent posterior draws
                out.append(found[g][served[g]])
                exact[run] = True
            elif found[g]:  # fewer than the group's runs: a reused one (exact for the run, shared with another)
                out.append(found[g][int(rng.integers(len(found[g])))])
                exact[run] = True
            else:
                out.append(self._approximate(codes[run], rng, run))
            served[g] += 1
        self.last_exact = exact
        self.n_exact += int(exact.sum())
        self.n_approximate += int((~exact).sum())
        return out

    def tile_frequencies(self) -> np.ndarray:
        """``[n_cells, n_tiles]`` each tile's share at each cell among :attr:`marginal_draws` generator draws.

        Tiles in sorted order of their letters; the draws are seeds ``0 .. marginal_draws - 1`` (fixed).
        """
        if self._frequencies is None:
            layouts = [layout_id(self.family.generate(self.size, i)) for i in range(self.marginal_draws)]
            letters = np.array([list(x) for x in layouts])
            self._frequencies = np.stack([(letters == t).mean(axis=0) for t in self._tiles], axis=1)
        return self._frequencies

    def _approximate(self, codes: np.ndarray, rng: np.random.Generator, run: int) -> Layout:
        freq = self.tile_frequencies()
        unknown = len(self.family.knowledge_codes) - 1
        tile_code = np.array([self._codes[t] for t in self._tiles])
        # a cell's tiles: those giving its known code (all when unknown), weighted by the generator's shares
        allowed = (codes[:, None] == unknown) | (tile_code[None, :] == codes[:, None])
        weights = freq * allowed
        empty = weights.sum(axis=1) == 0
        weights[empty] = allowed[empty]  # a known code the draws never showed there: its tiles, evenly
        cum = np.cumsum(weights / weights.sum(axis=1, keepdims=True), axis=1)
        letters = np.array(self._tiles)
        for _ in range(self.approximation_tries):
            pick = (rng.random((len(codes), 1)) > cum).sum(axis=1).clip(max=len(letters) - 1)
            cells = "".join(letters[pick])
            rows = tuple(cells[i * self.size:(i + 1) * self.size] for i in range(self.size))
            try:
                self.family.exact_model([rows])
            except ValueError:
                continue
            return rows
        raise ValueError(f"task family {self.family.name!r}: the generic conditional sampler found no layout for "
                         f"run {run}: {self.budget} generator draws matched none of its knowledge, and "
                         f"{self.approximation_tries} independent-tile draws broke the family's contract")


class CheckedSampler:
    """A conditional sampler whose every draw is checked against the knowledge (:func:`check_consistent`).

    :param family: the family.
    :param size: the layouts' side.
    :param sampler: the family's sampler, or a :class:`RejectionSampler`.
    :param source: how errors name it.
    """

    def __init__(self, family: TaskFamily, size: int, sampler: ConditionalSampler, source: str) -> None:
        self.family, self.size, self.sampler, self.source = family, family.check_size(size), sampler, source

    @property
    def has_marginals(self) -> bool:
        """Whether the wrapped sampler estimates marginals itself (a ``marginals(codes, rng)`` method)."""
        return callable(getattr(self.sampler, "marginals", None))

    @property
    def exact_marginals(self) -> bool:
        """Whether those marginals are exact (the sampler's ``marginals_exact``: an enumeration's sums)."""
        return self.has_marginals and getattr(self.sampler, "marginals_exact", False) is True

    def __call__(self, codes: np.ndarray, rng: np.random.Generator) -> list[Layout]:
        codes = check_codes(self.family, self.size, codes)
        return check_consistent(self.family, codes, self.sampler(codes, rng), self.source)

    def marginals(self, codes: np.ndarray, rng: np.random.Generator | None = None) -> np.ndarray:
        """The wrapped sampler's own marginals, checked (:func:`posterior_marginals`)."""
        codes = check_codes(self.family, self.size, codes)
        if rng is None and not self.exact_marginals:
            raise ValueError(f"the {self.source}'s marginals are an estimate: give rng")
        out = np.asarray(self.sampler.marginals(codes, rng), dtype=np.float64)
        return _check_marginals(self.family, codes, out, self.source)


def conditional_sampler(family: TaskFamily, size: int) -> CheckedSampler:
    """The family's conditional sampler at a size, every draw checked; the generic fallback if it has none.

    :param family: the family.
    :param size: the layouts' side.
    :return: a callable ``(codes [n, n_cells], rng) -> n layouts``.
    """
    size = family.check_size(size)
    tile_codes(family)
    own = family.conditional_sampler(size)
    if own is not None:
        return CheckedSampler(family, size, own, f"conditional sampler of {family.name!r}")
    return CheckedSampler(family, size, RejectionSampler(family, size),
                          f"generic rejection sampler of {family.name!r}")


def _check_marginals(family: TaskFamily, codes: np.ndarray, marginals: np.ndarray, source: str) -> np.ndarray:
    n_known = len(family.knowledge_codes) - 1
    if marginals.shape != (*codes.shape, n_known) or not np.all(np.isfinite(marginals)):
        raise ValueError(f"task family {family.name!r}: the {source}'s marginals have shape {marginals.shape}; "
                         f"expected finite [{codes.shape[0]}, {codes.shape[1]}, {n_known}]")
    if marginals.min() < -1e-9 or np.abs(marginals.sum(axis=2) - 1).max() > 1e-6:
        raise ValueError(f"task family {family.name!r}: the {source}'s marginals are not distributions per cell")
    known = codes != n_known
    run, cell = np.nonzero(known)
    if np.any(marginals[run, cell, codes[run, cell]] < 1 - 1e-9):
        raise ValueError(f"task family {family.name!r}: the {source}'s marginals doubt a known cell")
    return marginals


def posterior_marginals(family: TaskFamily, size: int, codes: np.ndarray, rng: np.random.Generator | None = None,
                        n_draws: int = MONTE_CARLO_DRAWS,
                        sampler: CheckedSampler | None = None) -> tuple[np.ndarray, bool]:
    """The true conditional probability of each known code at each cell, given each run's knowledge.

    The sampler's own ``marginals`` where it has one: exact for the MiniGrid families' enumerations, an estimate
    otherwise (the example family's particle weights). Else the mean of ``n_draws`` checked draws per run (Monte
    Carlo, standard error at most ``0.5 / sqrt(n_draws)`` per entry, plus whatever the sampler approximates).

    :param family: the family.
    :param size: the layouts' side.
    :param codes: ``[n, size * size]`` knowledge codes.
    :param rng: the generator of an estimate's draws (required unless the marginals are exact).
    :param n_draws: draws per run of the Monte Carlo estimate.
    :param sampler: the sampler to use (default :func:`conditional_sampler`'s).
    :return: ``(marginals [n, n_cells, len(knowledge_codes) - 1], exact)``; a known cell is one-hot on its code.
    """
    size = family.check_size(size)
    sampler = conditional_sampler(family, size) if sampler is None else sampler
    codes = check_codes(family, size, codes)
    if sampler.exact_marginals:
        return sampler.marginals(codes), True
    if rng is None:
        raise ValueError("posterior_marginals needs rng for a sampler without exact marginals (an estimate)")
    if sampler.has_marginals:
        return sampler.marginals(codes, rng), False
    if isinstance(n_draws, bool) or not isinstance(n_draws, (int, np.integer)) or not 1 <= n_draws <= 10**6:
        raise ValueError(f"n_draws is {n_draws!r}; expected an integer in 1..1000000")
    n_known = len(family.knowledge_codes) - 1
    total = np.zeros((*codes.shape, n_known))
    repeated = np.repeat(codes, int(n_draws), axis=0)
    full = layout_knowledge(family, sampler(repeated, rng)).reshape(len(codes), int(n_draws), -1)
    for code in range(n_known):
        total[:, :, code] = (full == code).mean(axis=1)
    return _check_marginals(family, codes, total, "Monte Carlo estimate"), False
