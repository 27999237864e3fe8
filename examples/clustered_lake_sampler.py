"""The conditional sampler of ``clustered_lake.py``'s family (``ClusteredLake.conditional_sampler`` runs this file).

Posterior sampling needs maps drawn from the family's generator *given* what an agent knows (known frozen tiles,
known holes). Rejection from the generator fails once much is known, and the probability of a map under the
lake walks is a sum over every walk that draws it, so there is no formula to condition. This sampler is
sequential importance resampling (a particle filter) over the generator's own choices, lake by lake:

- each particle replays the generator (the hole target, then lakes: a start tile, a size, a random walk), with
  two choices steered: a lake starts, half the time, on a known hole it has not covered yet, else on a tile not
  known frozen; a walk never steps onto a known frozen tile (which the next step would make a hole) nor makes
  a hole the known ones leave no room for, and steps onto an uncovered known hole 4 times as often as the
  generator would. The particle's weight multiplies by prior / proposal for each steered choice, so the
  weighted particles stay a draw of the generator's own distribution;
- a particle dies (weight 0) when it can no longer agree with the knowledge: it has no step left but onto a known
  frozen tile, or fewer holes left to place than known holes it has not covered. At the end it must cover every
  known hole and connect S and G (the generator redraws a map that does not);
- when the weights grow uneven (effective sample size below half), the particles are resampled; the draw is one
  final particle, picked by weight.

What it approximates: with ``n_particles`` particles this is the standard particle estimate of the posterior
(generator restricted to the maps consistent with the knowledge), consistent as ``n_particles`` grows, with a
bias of order ``1 / n_particles`` for a finite count. If no particle survives, it retries with a new particle
set (5 in all).

Where every particle set fails (knowledge that only a few unlikely lake walks explain), :class:`TraceChain` draws
instead: Metropolis-Hastings over the generator's own choices (the hole target's coin; per lake a start, a size,
its steps), restricted to the choices whose map agrees with the knowledge, so its states are draws of the exact
conditional once it has mixed; its first agreeing state is found by annealing from a fresh generator draw. The
particle path runs first and reads the same random numbers as before, so every draw it gives is unchanged bit for
bit; the chain reads the generator only after it failed. If the chain's searches find no agreeing state either, it
raises a ``ValueError``: it never returns a map that contradicts the knowledge.
"""

from __future__ import annotations

import math
import random

import numpy as np

from gan_transfer.envs.knowledge import FROZEN, GOAL, HOLE, UNKNOWN
from gan_transfer.envs.maps import is_valid_map

STEPS = ((1, 0), (-1, 0), (0, 1), (0, -1))
#: lakes a particle may start; one still short of its target then is dropped (the generator needs a handful)
MAX_ROUNDS = 1000
#: confined walks whose staying chance a sampler keeps (the same ones recur; computing one is a matrix power)
STAY_CACHE = 100_000


class _Uniforms:
    """Uniforms in [0, 1) from a generator, drawn in blocks (one numpy call per 4,096)."""

    def __init__(self, rng: np.random.Generator) -> None:
        self.rng, self.block, self.at = rng, rng.random(4096), 0

    def next(self) -> float:
        if self.at == len(self.block):
            self.block, self.at = self.rng.random(4096), 0
        self.at += 1
        return float(self.block[self.at - 1])

    def index(self, n: int) -> int:
        """Uniform in ``0 .. n - 1``."""
        return min(int(self.next() * n), n - 1)


class LakeSampler:
    """Sequential importance resampling over lakes: ``(codes [n, size * size], rng) -> n maps``.

    :param family: the family (its name names errors).
    :param size: the map's side.
    :param hole_share: the generator's hole share at that size.
    :param max_lake: the generator's largest lake at that size.
    :param n_particles: particles per draw.
    :param retries: particle sets tried before the chain takes over (:class:`TraceChain`; 0: the chain alone).
    :param chain_burn_in: the chain's moves after its first agreeing state before the first kept one.
    :param chain_thin: the chain's moves between kept states.
    """

    #: :meth:`marginals` is a particle estimate, not exact
    marginals_exact = False

    def __init__(self, family, size: int, hole_share: float, max_lake: int, n_particles: int = 128,
                 retries: int = 5, chain_burn_in: int = 2000, chain_thin: int = 10) -> None:
        self.name, self.size, self.max_lake = family.name, int(size), int(max_lake)
        self.share = hole_share * size * size
        self.n_particles, self.retries = int(n_particles), int(retries)
        self.chain_burn_in, self.chain_thin = int(chain_burn_in), int(chain_thin)

    def __call__(self, codes: np.ndarray, rng: np.random.Generator) -> list[tuple[str, ...]]:
        out = []
        for run, row in enumerate(np.asarray(codes)):
            w, maps = self._weighted(row, run, rng, self.n_particles)
            out.append(maps[int(rng.choice(len(maps), p=w))])
        return out

    def marginals(self, codes: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """``[n, n_cells, 3]`` the particle estimate of P(frozen), P(hole), P(goal) per cell (``4 n_particles``).

        One weighted particle set per run, not independent draws: the same approximation as the draws.
        """
        n_cells = self.size * self.size
        codes = np.asarray(codes)
        out = np.zeros((len(codes), n_cells, 3))
        for run, row in enumerate(codes):
            w, maps = self._weighted(row, run, rng, 4 * self.n_particles)
            hole = np.array([[ch == "H" for ch in "".join(m)] for m in maps], dtype=float)
            out[run, :, HOLE] = w @ hole
        out[:, :, FROZEN] = 1.0 - out[:, :, HOLE]
        out[:, -1] = np.eye(3)[GOAL]
        return out

    def _weighted(self, row: np.ndarray, run: int, rng: np.random.Generator, n_particles: int) -> tuple:
        """The final particles of one run's knowledge: ``(normalised weights, maps)``; raises if none survives."""
        n = self.size * self.size
        if row[0] not in (FROZEN, UNKNOWN) or row[-1] not in (GOAL, UNKNOWN) or np.any(row[1:-1] == GOAL):
            raise ValueError(f"family {self.name!r}: run {run} knows S or G elsewhere than the generator puts them")
        for _ in range(self.retries):
            log_w, maps = self._particles(set(np.flatnonzero(row[1:n - 1] == FROZEN) + 1),
                                          set(np.flatnonzero(row == HOLE)), rng, n_particles)
            if np.isfinite(log_w.max()):
                w = np.exp(log_w - log_w.max())
                return w / w.sum(), maps
        # the particles' path failed (and left no draw to keep bit for bit): the chain over the generator's choices
        maps = TraceChain(self, row, self.chain_burn_in, self.chain_thin).run(rng, n_particles)
        if maps is None:
            raise ValueError(f"family {self.name!r}: no particle of {self.retries} sets of {n_particles} agreed with "
                             f"the knowledge of run {run}, nor any of {CHAIN_STARTS} annealed searches of the "
                             "generator's choices")
        return np.full(len(maps), 1.0 / len(maps)), maps

    def _particles(self, frozen: set, holes: set, rng: np.random.Generator, n_particles: int) -> tuple:
        """One particle set run to the end: ``(log weights, maps)`` (weight 0 where it disagrees)."""
        inner = list(range(1, self.size * self.size - 1))
        uniforms = _Uniforms(rng)
        particles = []
        for _ in range(n_particles):  # the hole target: the share's expected value, rounded at random
            target = int(self.share) + int(rng.random() < self.share - int(self.share))
            particles.append({"holes": set(), "target": target, "log_w": 0.0})
        for _ in range(MAX_ROUNDS):
            active = [p for p in particles if p["log_w"] > -np.inf and len(p["holes"]) < p["target"]]
            if not active:
                break
            for p in active:
                self._lake(p, frozen, holes, inner, uniforms)
            particles = self._resample(particles, rng)
        log_w, maps = [], []
        for p in particles:
            rows = self._rows(p["holes"])
            done = len(p["holes"]) == p["target"] and holes <= p["holes"]
            log_w.append(p["log_w"] if p["log_w"] > -np.inf and done and is_valid_map(rows) else -np.inf)
            maps.append(rows)
        return np.array(log_w), maps

    def _lake(self, p: dict, frozen: set, holes: set, inner: list, u: _Uniforms) -> None:
        """One lake of the generator, steered away from contradictions, its importance weight updated."""
        size = self.size
        board = p["holes"]
        uncovered = sorted(holes - board)
        tight = p["target"] - len(board) <= len(uncovered)  # a new hole off the known ones would be one too many
        allowed = [c for c in inner if c not in frozen and (not tight or c in holes or c in board)]
        if not allowed:
            p["log_w"] = -np.inf
            return
        beta = 0.5 if uncovered else 0.0
        cell = uncovered[u.index(len(uncovered))] if u.next() < beta else allowed[u.index(len(allowed))]
        q = beta * (cell in holes and cell not in board) / max(len(uncovered), 1) + (1 - beta) / len(allowed)
        p["log_w"] += np.log(1.0 / len(inner)) - np.log(q)
        r, c = divmod(cell, size)
        lake = 2 + u.index(self.max_lake - 1)
        grown = 0
        limit = 50 * lake
        for it in range(limit):
            here = r * size + c
            if here not in board:
                board.add(here)
                grown += 1
            if grown == lake or len(board) == p["target"]:
                break
            left = p["target"] - len(board) - len(holes - board)  # holes it may still place off the known ones
            if left == 0 and it < limit - 1:
                stay = self._confined(here, board, holes - board, limit - 1 - it)
                if stay is not None:  # it can only wander among its holes: the rest of the lake changes nothing
                    p["log_w"] += np.log(stay) if stay > 0 else -np.inf
                    break
            moves, prefs = [], []
            for to in self._neighbours(here):
                fresh = to not in board and to not in holes  # stepping there makes a hole off the known ones
                if it == limit - 1 or (to not in frozen and (left > 0 or not fresh)):
                    moves.append(divmod(to, size))
                    prefs.append(4.0 if to in holes and to not in board else 1.0)  # towards an uncovered hole
            if not moves:
                p["log_w"] = -np.inf
                return
            pick, x = 0, u.next() * sum(prefs)
            while pick < len(prefs) - 1 and x >= prefs[pick]:
                x -= prefs[pick]
                pick += 1
            p["log_w"] += np.log(sum(prefs) / (4 * prefs[pick]))
            r, c = moves[pick]
        room = len(inner) - len(frozen) - len(board)  # tiles that can still become holes
        if p["target"] - len(board) < len(holes - board) or p["target"] - len(board) > room:
            p["log_w"] = -np.inf

    def _neighbours(self, cell: int) -> list[int]:
        """Where each of the four steps leads (a step out of the map or onto S or G stays put); a shared list."""
        if not hasattr(self, "_leads"):  # one table per sampler: the particle sets ask millions of times
            self._leads = [self._steps_from(c) for c in range(self.size * self.size)]
        return self._leads[cell]

    def _steps_from(self, cell: int) -> list[int]:
        size, n = self.size, self.size * self.size
        r, c = divmod(cell, size)
        out = []
        for dr, dc in STEPS:
            rr, cc = r + dr, c + dc
            inside = 0 <= rr < size and 0 <= cc < size and (rr * size + cc) not in (0, n - 1)
            out.append(rr * size + cc if inside else cell)
        return out

    def _confined(self, here: int, board: set, uncovered: set, steps: int) -> float | None:
        """With no hole left to place off the known ones: if no uncovered known hole can be reached through the
        walk's holes, the probability that ``steps`` generator steps all stay on them (else ``None``)."""
        component, todo = {here}, [here]
        while todo:
            for to in self._neighbours(todo.pop()):
                if to in uncovered:
                    return None
                if to in board and to not in component:
                    component.add(to)
                    todo.append(to)
        key = (frozenset(component), here, steps)  # the same walk's holes recur across rounds and particles
        stays = self.__dict__.setdefault("_stays", {})
        if key not in stays:
            if len(stays) >= STAY_CACHE:
                stays.clear()
            stays[key] = self._stay(component, here, steps)
        return stays[key]

    def _stay(self, component: set, here: int, steps: int) -> float:
        """The probability that ``steps`` generator steps from ``here`` all stay on ``component``."""
        cells = sorted(component)
        at = {cell: i for i, cell in enumerate(cells)}
        move = np.zeros((len(cells), len(cells)))
        for cell in cells:
            for to in self._neighbours(cell):
                if to in at:
                    move[at[cell], at[to]] += 0.25
        return float(np.linalg.matrix_power(move, steps).sum(axis=1)[at[here]])

    def _resample(self, particles: list, rng: np.random.Generator) -> list:
        """Multinomial resampling when the effective sample size falls below half (equal weights after)."""
        log_w = np.array([p["log_w"] for p in particles])
        if not np.isfinite(log_w.max()):
            return particles
        w = np.exp(log_w - log_w.max())
        w /= w.sum()
        if 1.0 / np.sum(w**2) >= len(particles) / 2:
            return particles
        picks = rng.choice(len(particles), size=len(particles), p=w)
        return [{"holes": set(particles[i]["holes"]), "target": particles[i]["target"], "log_w": 0.0}
                for i in picks]

    def _rows(self, holes: set) -> tuple[str, ...]:
        n = self.size * self.size
        cells = ["S"] + ["H" if c in holes else "F" for c in range(1, n - 1)] + ["G"]
        return tuple("".join(cells[i * self.size:(i + 1) * self.size]) for i in range(self.size))


#: the chain's fallback: annealed searches for a first agreeing state before a draw fails, and moves per search
CHAIN_STARTS, ANNEAL_MOVES = 20, 5000
#: the search's inverse temperature, rising linearly over its moves (a mismatched tile costs 1, a cut S-G path 2)
BETA_FIRST, BETA_LAST = 0.5, 8.0
#: the chain's move kinds and their chances: the hole target's coin, one lake's start, its size, a stretch of its
#: steps, all of it, two lakes in turn swapped, and any slot redrawn (the one move whose pick ignores the state)
MOVES = ("coin", "start", "size", "steps", "lake", "swap", "slot")
MOVE_P = (0.05, 0.15, 0.15, 0.35, 0.1, 0.1, 0.1)


class _State:
    """The generator's choices (hole-target coin; per lake slot: start, size, steps) and what they replay to."""

    __slots__ = ("coin", "starts", "sizes", "dirs", "hole", "used", "consumed", "energy")


class TraceChain:
    """Metropolis-Hastings over the generator's own choices, restricted to those whose map agrees with knowledge.

    The state is every choice the generator makes, in fixed slots: the coin that rounds the hole target, and per
    lake slot a start tile, a size and ``50 * max_lake`` step directions (a lake reads as many as its walk takes).
    Replaying the slots in turn until the target is reached gives the map; under the generator the choices are
    independent, so the target distribution is that product restricted to the choices whose map agrees with the
    knowledge and connects S and G (the generator's redraw). Each move redraws some choices from their own
    distribution and is accepted only if the map still agrees, times ``q(back) / q(forth)`` where the move's pick
    depends on the state (the lakes used, the steps a lake read): each move is reversible with respect to the
    target, so the chain's states are draws of the exact conditional once it has mixed. Slots past
    ``4 (target + 1) + 8`` lakes are cut (a map that needs more has a chance far below 1e-12).

    The first agreeing state is found by annealing: the same moves accepted by Metropolis on the number of
    mismatched tiles (plus 2 for a cut S-G path) at an inverse temperature rising from 0.5 to 8, restarted from a
    fresh draw of the generator up to :data:`CHAIN_STARTS` times. Then ``burn_in`` moves before the first kept
    state and ``thin`` between kept states.

    :param sampler: the :class:`LakeSampler` (size, share, largest lake).
    :param row: one run's knowledge codes ``[size * size]``.
    :param burn_in: moves after the first agreeing state before the first kept one.
    :param thin: moves between kept states.
    """

    def __init__(self, sampler: LakeSampler, row: np.ndarray, burn_in: int = 2000, thin: int = 10) -> None:
        size = self.size = sampler.size
        n = self.n = size * size
        self.sampler, self.max_lake, self.burn_in, self.thin = sampler, sampler.max_lake, int(burn_in), int(thin)
        self.base, self.frac = int(sampler.share), sampler.share - int(sampler.share)
        self.slots, self.steps = 4 * (self.base + 1) + 8, 50 * self.max_lake
        self.nbr = [sampler._neighbours(c) for c in range(n)]
        self.adj = [[r2 * size + c2 for r2, c2 in ((c // size + dr, c % size + dc) for dr, dc in STEPS)
                     if 0 <= r2 < size and 0 <= c2 < size] for c in range(n)]
        row = np.asarray(row)
        self.frozen = [int(c) for c in np.flatnonzero(row[1:n - 1] == FROZEN) + 1]
        self.known_holes = [int(c) for c in np.flatnonzero(row == HOLE)]
        self.kinds = np.cumsum(MOVE_P) / np.sum(MOVE_P)

    def run(self, rng: np.random.Generator, n_keep: int) -> list[tuple[str, ...]] | None:
        """``n_keep`` thinned states' maps of one chain, or ``None`` if no search found an agreeing state.

        :param rng: the generator of the draw (one integer read from it seeds the chain).
        :param n_keep: the states to keep.
        :return: the kept states' maps.
        """
        r = random.Random(int(rng.integers(2**63)))
        for _ in range(CHAIN_STARTS):
            state = self._search(r)
            if state is not None:
                break
        else:
            return None
        kept = []
        for i in range(self.burn_in + n_keep * self.thin):
            state = self._move(state, r, None)
            if i >= self.burn_in and (i - self.burn_in) % self.thin == self.thin - 1:
                kept.append(self.sampler._rows({c for c in range(self.n) if state.hole[c]}))
        return kept

    def _search(self, r: random.Random) -> _State | None:
        """Anneal from a fresh draw of the generator's choices until the map agrees (``None`` if it never does)."""
        state = _State()
        while True:  # the generator's own draw (one that needs more lakes than the slots is redrawn)
            state.coin = r.random() < self.frac
            state.starts = [self._start(r) for _ in range(self.slots)]
            state.sizes = [self._size(r) for _ in range(self.slots)]
            state.dirs = [self._dirs(r) for _ in range(self.slots)]
            if self._replay(state):
                break
        for i in range(ANNEAL_MOVES):
            if state.energy == 0:
                return state
            state = self._move(state, r, BETA_FIRST + (BETA_LAST - BETA_FIRST) * i / ANNEAL_MOVES)
        return state if state.energy == 0 else None

    def _start(self, r: random.Random) -> int:
        return 1 + int(r.random() * (self.n - 2))

    def _size(self, r: random.Random) -> int:
        return 2 + int(r.random() * (self.max_lake - 1))

    def _dirs(self, r: random.Random) -> list[int]:
        return [int(r.random() * 4) for _ in range(self.steps)]

    def _move(self, state: _State, r: random.Random, beta: float | None) -> _State:
        """One move: constrained (``beta`` None: accepted only onto agreeing maps) or annealed at ``beta``."""
        kind = MOVES[int(np.searchsorted(self.kinds, r.random(), side="right"))]
        new = _State()
        new.coin, new.starts, new.sizes, new.dirs = state.coin, state.starts, state.sizes, state.dirs
        used = state.used
        if kind == "coin":
            new.coin = r.random() < self.frac
        elif kind == "slot":
            k = int(r.random() * self.slots)
            new.starts, new.sizes, new.dirs = list(state.starts), list(state.sizes), list(state.dirs)
            new.starts[k], new.sizes[k], new.dirs[k] = self._start(r), self._size(r), self._dirs(r)
            if k >= used:  # an unused slot: the map is the same
                for name in ("hole", "used", "consumed", "energy"):
                    setattr(new, name, getattr(state, name))
                return new
        elif kind == "swap":
            if used < 2:
                return state
            k = int(r.random() * (used - 1))
            new.starts, new.sizes, new.dirs = list(state.starts), list(state.sizes), list(state.dirs)
            for part in (new.starts, new.sizes, new.dirs):
                part[k], part[k + 1] = part[k + 1], part[k]
        else:
            k = int(r.random() * used)
            if kind in ("start", "lake"):
                new.starts = list(state.starts)
                new.starts[k] = self._start(r)
            if kind in ("size", "lake"):
                new.sizes = list(state.sizes)
                new.sizes[k] = self._size(r)
            if kind == "lake":
                new.dirs = list(state.dirs)
                new.dirs[k] = self._dirs(r)
            if kind == "steps":
                read = state.consumed[k]
                if read == 0:
                    return state
                j = int(r.random() * read)
                length = (1, 2, 4)[int(r.random() * 3)]
                new.dirs = list(state.dirs)
                new.dirs[k] = list(state.dirs[k])
                for at in range(j, min(j + length, self.steps)):
                    new.dirs[k][at] = int(r.random() * 4)
        if not self._replay(new):
            return state
        # q(back) / q(forth): the pick of a lake among the used ones, of a step among the ones it read
        if kind == "swap":
            ratio = (used - 1) / (new.used - 1) if new.used >= 2 and k + 1 < new.used else 0.0
        elif kind in ("start", "size", "lake", "steps"):
            ratio = used / new.used if k < new.used else 0.0
            if kind == "steps":
                ratio = ratio * state.consumed[k] / new.consumed[k] if ratio and j < new.consumed[k] else 0.0
        else:
            ratio = 1.0
        if beta is None:
            accept = new.energy == 0 and r.random() < ratio
        else:
            accept = r.random() < ratio * math.exp(-beta * (new.energy - state.energy))
        return new if accept else state

    def _replay(self, state: _State) -> bool:
        """Replay the slots into the map (``state.hole``), its lakes used and steps read, its mismatch energy.

        :return: whether the map was reached within the slots.
        """
        target = self.base + int(state.coin)
        hole, count, consumed, nbr = bytearray(self.n), 0, [], self.nbr
        for k in range(self.slots):
            if count >= target:
                break
            here, lake, d = state.starts[k], state.sizes[k], state.dirs[k]
            grown, it, limit = 0, 0, 50 * lake
            while True:
                if not hole[here]:
                    hole[here] = 1
                    count += 1
                    grown += 1
                if grown == lake or count == target or it == limit - 1:
                    break
                here = nbr[here][d[it]]
                it += 1
            consumed.append(it)
        if count < target:
            return False
        state.hole, state.used, state.consumed = hole, len(consumed), consumed
        mismatch = sum(hole[c] for c in self.frozen) + sum(1 - hole[c] for c in self.known_holes)
        state.energy = mismatch + (0 if self._connected(hole) else 2)
        return True

    def _connected(self, hole: bytearray) -> bool:
        """Whether S reaches G over tiles that are not holes."""
        seen, todo, goal = bytearray(self.n), [0], self.n - 1
        seen[0] = 1
        while todo:
            for to in self.adj[todo.pop()]:
                if not seen[to] and not hole[to]:
                    if to == goal:
                        return True
                    seen[to] = 1
                    todo.append(to)
        return False
