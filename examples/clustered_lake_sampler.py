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
set, then raises a ``ValueError``: it never returns a map that contradicts the knowledge.
"""

from __future__ import annotations

import numpy as np

from gan_transfer.envs.knowledge import FROZEN, GOAL, HOLE, UNKNOWN
from gan_transfer.envs.maps import is_valid_map

STEPS = ((1, 0), (-1, 0), (0, 1), (0, -1))
#: lakes a particle may start; one still short of its target then is dropped (the generator needs a handful)
MAX_ROUNDS = 1000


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
    :param retries: particle sets tried before a draw fails.
    """

    #: :meth:`marginals` is a particle estimate, not exact
    marginals_exact = False

    def __init__(self, family, size: int, hole_share: float, max_lake: int, n_particles: int = 128,
                 retries: int = 5) -> None:
        self.name, self.size, self.max_lake = family.name, int(size), int(max_lake)
        self.share = hole_share * size * size
        self.n_particles, self.retries = int(n_particles), int(retries)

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
        raise ValueError(f"family {self.name!r}: no particle of {self.retries} sets of {n_particles} agreed with "
                         f"the knowledge of run {run}")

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
        """Where each of the four steps leads (a step out of the map or onto S or G stays put)."""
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
