"""Posterior sampling for RL (PSRL, Osband, Russo & Van Roy 2013) whose prior is the task family.

Each run holds one sampled map: every tile it knows (:mod:`gan_transfer.envs.knowledge`) keeps its
known code, every unknown tile is frozen with probability ``p`` independently, and the draw is
rejected and redrawn until S and G are 4-connected through non-hole tiles. Its table is the discounted
Q* of that sample under the known slip model, and the engine acts epsilon-greedily on it (``td=False``).

What the sampler draws from, precisely:

- *The likelihood is an indicator.* Given the map, the probability of a run's transitions is the
  slip probabilities times its own action choices, neither of which depends on the tiles; the map
  enters only through "every tile seen has the code seen". So the posterior is the prior restricted to
  the maps consistent with the known tiles, renormalised.
- *The prior.* ``generate_map(schedule="fixed")`` draws every inner tile frozen with probability
  ``p`` independently and redraws until S and G are connected: "independent tiles conditioned on
  connectivity". Restricting that to the known tiles is exactly "known tiles fixed, unknown tiles
  independent with ``p``, conditioned on connectivity", which is what the rejection loop samples:
  for that schedule the sample *is* a posterior draw.
- *The approximation.* The package's default ``schedule="thesis"`` multiplies ``p`` by 1.05 after
  each failed draw, so its maps are a mixture over ``p_k = min(1, p * 1.05**k)``, each conditioned on
  connectivity; that mixture is not a product over tiles, and the sampler ignores it (it uses one
  ``p``). The gap is small: the frozen share of inner tiles is 0.813 (thesis) against 0.807 (fixed)
  on 8x8 and 0.809 against 0.802 on 12x12 (2,000 and 800 draws, p = 0.8, standard errors 0.001).
- *The fallback.* After ``max_tries`` rejected draws the run plans on "unknown = frozen" (the
  model-based planner's assumed map, always connected when the true map is) and the run's
  ``psrl_fallbacks`` counts it.

When a run redraws (``resample``):

- ``"every_episode"``: at every episode end, textbook PSRL (one plan per run per episode).
- ``"on_new_knowledge"`` (default): at an episode end only if the run learnt a tile since its last
  draw. With unchanged knowledge the posterior is unchanged, and the run keeps its hypothesis until
  the data test it, as the lazy variants of PSRL do (Thompson sampling with dynamic episodes,
  Ouyang et al. 2017): the held sample is the posterior draw made under the same knowledge, though not
  a fresh one, so consecutive episodes are not independent draws. It costs at most one plan per tile
  learnt instead of one per episode.
- Mid-episode, a run redraws at once when a tile it just learnt contradicts its sample
  (``redraw_on_contradiction``): a hole ends the episode anyway, so in practice this is a tile the
  sample called a hole that the run stood on, where its table (zero in a terminal row) has no policy.
  Each tile can contradict a run's sample at most once, so this adds at most ``n_states`` plans per run.

Draws are deterministic and do not depend on the batch layout: draw ``d`` of a run (its
``psrl_samples`` counter) reads a SplitMix64 stream (:mod:`gan_transfer.rng`) keyed by the run's
stream key (:func:`~gan_transfer.engine.streams.run_key`), the salt and ``d``; rejection try ``j`` reads
that stream's uniforms ``j * n_states ..``, and the first connected try is kept whatever the block size.
Sampling is vectorised over the runs that redraw at a step, the connectivity test is one
``scipy.ndimage.label`` call over all their tries, and the plans of those runs are one batched
policy iteration (exact linear solves) warm-started from each run's previous policy: it gives the
Q* that :func:`~gan_transfer.envs.model.optimal_q_tables` approximates by value iteration, from the
same slip model (:func:`~gan_transfer.envs.model.build_model`), in 7 to 17 iterations from scratch on
4x4 to 12x12 maps and about 3 to 4 when warm-started (measured), where value iteration at gamma 0.99 and
tolerance 1e-8 takes 400 to 800. ``benchmarks/bench_psrl.py`` measures its cost.

Usage, as the model-based planner::

    run_lockstep(maps, run_maps, seeds, 20_000, 1_000, gamma=0.99, epsilon=0.05, max_steps=200, td=False,
                 components=[KnowledgeTracking(), PosteriorSampling(frozen_probability=0.8, gamma=0.99)])
"""

from __future__ import annotations

import hashlib
from typing import Any, ClassVar

import numpy as np

from gan_transfer.engine.components import Component
from gan_transfer.engine.state import RunState
from gan_transfer.engine.streams import stream_uniforms
from gan_transfer.envs.knowledge import FROZEN, GOAL, HOLE, UNKNOWN
from gan_transfer.envs.model import build_model
from gan_transfer.hyperparameters import check_choice, check_int, check_range
from gan_transfer.rng import GOLDEN, splitmix64_mix
from gan_transfer.ties import settle_ties

#: when a run redraws its map at an episode end
RESAMPLE_RULES = ("on_new_knowledge", "every_episode")
#: a policy iteration step changes an action only for a gain above this (exact ties would cycle)
_IMPROVEMENT = 1e-12
#: 4-connectivity inside each board of a stack, none across boards
_CROSS = np.zeros((3, 3, 3), dtype=bool)
_CROSS[1] = [[0, 1, 0], [1, 1, 1], [0, 1, 0]]


def slip_outcomes(size: int, is_slippery: bool = True) -> np.ndarray:
    """The three equally likely next states of every action from every tile, as if no tile were terminal.

    Read from :func:`~gan_transfer.envs.model.build_model` (the env's own rules) on two open maps:
    the goal's row of one map is a self-loop, so the last tile's row comes from a map with S there.

    :param size: the side of the map.
    :param is_slippery: the dynamics.
    :return: ``[n_states, 4, 3]`` next states.
    """
    n_states = check_int(size, "size", 2) ** 2
    open_map = "S" + "F" * (n_states - 2) + "G"
    flipped = "G" + "F" * (n_states - 2) + "S"
    model = build_model([open_map, flipped], is_slippery)
    out = model.outcomes[0].copy()
    out[-1] = model.outcomes[1, -1]
    return out


def connected(boards: np.ndarray, starts: np.ndarray) -> np.ndarray:
    """Whether a goal tile is 4-connected to the start through non-hole tiles, for every board.

    :param boards: ``[n, n_states]`` tile codes (``FROZEN``, ``HOLE``, ``GOAL``), row-major square maps.
    :param starts: ``[n]`` the start state of each board.
    :return: ``[n]`` bool.
    """
    from scipy import ndimage  # here, not at import: the engine's other users never need it

    n, n_states = boards.shape
    size = int(round(np.sqrt(n_states)))
    labels, _ = ndimage.label((boards != HOLE).reshape(n, size, size), structure=_CROSS)
    labels = labels.reshape(n, n_states)
    own = labels[np.arange(n), starts]
    return ((labels == own[:, None]) & (boards == GOAL)).any(axis=1) & (own > 0)


def sample_maps(codes: np.ndarray, starts: np.ndarray, keys: np.ndarray, frozen_probability: float = 0.8,
                max_tries: int = 1000) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One posterior draw of a map per run: known tiles kept, unknown ones frozen with ``p``, until connected.

    The start is frozen and an unknown last tile is the goal (where every generated map has them).

    :param codes: ``[n, n_states]`` knowledge codes (:mod:`gan_transfer.envs.knowledge`).
    :param starts: ``[n]`` each run's start state.
    :param keys: ``[n]`` uint64 keys of the draws' streams, well mixed (hashes: the stream of ``key + GOLDEN`` is
        that of ``key`` shifted by one draw).
    :param frozen_probability: the probability ``p`` that an unknown tile is frozen.
    :param max_tries: rejected draws before the fallback (unknown = frozen).
    :return: ``(boards [n, n_states] int8, tries [n], fallback [n] bool)``: the samples (codes
        ``FROZEN``, ``HOLE``, ``GOAL``), the draws each took, and whether it fell back.
    """
    p = check_range(frozen_probability, "frozen_probability", 0.0, 1.0, low_open=True)
    max_tries = check_int(max_tries, "max_tries", 1)
    codes = np.asarray(codes)
    n, n_states = codes.shape
    rows = np.arange(n)
    starts = np.asarray(starts, dtype=np.int64)
    known = codes.astype(np.int8)
    known[rows, starts] = FROZEN
    known[:, -1] = np.where(known[:, -1] == UNKNOWN, GOAL, known[:, -1])
    unknown = known == UNKNOWN
    boards = np.where(unknown, FROZEN, known).astype(np.int8)  # the fallback, overwritten by accepted draws
    tries = np.zeros(n, dtype=np.int64)
    pending = rows[unknown.any(axis=1)]  # nothing unknown: the known map is the only sample
    first, block = 0, 4
    while pending.size and first < max_tries:
        block = min(block, max_tries - first)
        u = stream_uniforms(np.asarray(keys, dtype=np.uint64)[pending], first * n_states, block * n_states)
        drawn = np.where(u.reshape(len(pending), block, n_states) < p, FROZEN, HOLE).astype(np.int8)
        cand = np.where(unknown[pending, None], drawn, known[pending, None])
        ok = connected(cand.reshape(-1, n_states), np.repeat(starts[pending], block)).reshape(len(pending), block)
        hit = ok.any(axis=1)
        at = ok.argmax(axis=1)  # the first connected try: the result does not depend on the block size
        boards[pending[hit]] = cand[hit, at[hit]]
        tries[pending] = first + np.where(hit, at + 1, block)
        pending = pending[~hit]
        first += block
        block *= 2
    fallback = np.zeros(n, dtype=bool)
    fallback[pending] = True
    return boards, tries, fallback


def plan_q_tables(boards: np.ndarray, outcomes: np.ndarray, gamma: float = 0.99, policy: np.ndarray | None = None,
                  max_iterations: int = 1000) -> tuple[np.ndarray, np.ndarray, int]:
    """The discounted Q* of each board by policy iteration (exact linear solves), batched over boards.

    The same Q* as :func:`~gan_transfer.envs.model.optimal_q_tables` (sparse reward, terminal rows
    zero), without its value iteration's tolerance.

    :param boards: ``[n, n_states]`` tile codes (``FROZEN``, ``HOLE``, ``GOAL``).
    :param outcomes: ``[n_states, 4, 3]`` the slip model (:func:`slip_outcomes`).
    :param gamma: the discount, in [0, 1).
    :param policy: ``[n, n_states]`` a policy to start from (e.g. the run's previous plan); default 0.
    :param max_iterations: bound on the iterations (policy iteration ends long before).
    :return: ``(q [n, n_states, 4], policy [n, n_states], iterations)``, ``q``'s ties settled
        (:mod:`gan_transfer.ties`; the policy is policy iteration's own, a warm start).
    """
    gamma = check_range(gamma, "gamma", 0.0, 1.0, high_open=True)
    n, n_states = boards.shape
    live = (boards == FROZEN).astype(np.float64)
    goal = (boards == GOAL).astype(np.float64)
    pi = np.zeros((n, n_states), dtype=np.int64) if policy is None else np.array(policy, dtype=np.int64)
    q = np.zeros((n, n_states, 4))
    states, third, eye = np.arange(n_states), 1.0 / 3.0, np.eye(n_states)
    active = np.arange(n)
    iterations = 0
    while active.size and iterations < max_iterations:
        iterations += 1
        m = len(active)
        lv, gl, p_a = live[active], goal[active], pi[active]
        dest = outcomes[states[None, :], p_a]  # [m, S, 3]
        trans = np.zeros((m, n_states, n_states))
        mi, si = np.arange(m)[:, None], states[None, :]
        for k in range(3):  # each (run, state) once per k, so += adds every outcome (walls repeat one)
            trans[mi, si, dest[:, :, k]] += third
        trans *= lv[:, :, None]  # terminal rows: value 0
        reward = lv * gl[mi[:, :, None], dest].mean(axis=2)
        value = np.linalg.solve(eye - gamma * trans, reward[:, :, None])[:, :, 0]
        q_a = (gl + gamma * value * lv)[:, outcomes].mean(axis=3) * lv[:, :, None]
        q[active] = q_a
        current = np.take_along_axis(q_a, p_a[:, :, None], axis=2)[:, :, 0]
        better = q_a.max(axis=2) > current + _IMPROVEMENT
        new_pi = np.where(better, q_a.argmax(axis=2), p_a)
        pi[active] = new_pi
        active = active[better.any(axis=1)]
    return settle_ties(q), pi, iterations


def _stream_keys(run_keys: np.ndarray, salt: str) -> np.ndarray:
    """Each run's PSRL key: a stable hash of the salt and the run's stream key."""
    out = np.empty(len(run_keys), dtype=np.uint64)
    for i, key in enumerate(np.asarray(run_keys, dtype=np.uint64).tolist()):
        digest = hashlib.blake2b(f"{salt}:{key}".encode(), digest_size=8).digest()
        out[i] = int.from_bytes(digest, "little")
    return out


class PosteriorSampling(Component):
    """PSRL with the task family as its prior: each run plans on a posterior draw of its map (module docs).

    Put it after a :class:`~gan_transfer.engine.components.KnowledgeTracking` and run the engine with
    ``td=False``. Like the model-based planner it is handed the slip model, which no learner is: with
    ``frozen_probability`` the generator's ``p`` it is the transfer that a near-perfect model of the
    task family gives, a yardstick.

    :param frozen_probability: the prior probability that an unknown tile is frozen (the generator's ``p``).
    :param gamma: discount of the plans, in [0, 1).
    :param resample: ``"on_new_knowledge"`` (redraw at an episode end only after a tile was learnt) or
        ``"every_episode"`` (textbook PSRL).
    :param redraw_on_contradiction: redraw at once, mid-episode, when a tile just learnt contradicts the sample.
    :param max_tries: rejected draws before the fallback (unknown = frozen).
    :param salt: names the draws' streams.
    :ivar board: ``[R, n_states]`` each run's current sample (codes ``FROZEN``, ``HOLE``, ``GOAL``).
    """

    needs_knowledge: ClassVar[bool] = True

    def __init__(self, frozen_probability: float = 0.8, gamma: float = 0.99, resample: str = "on_new_knowledge",
                 redraw_on_contradiction: bool = True, max_tries: int = 1000, salt: str = "psrl") -> None:
        self.frozen_probability = check_range(frozen_probability, "frozen_probability", 0.0, 1.0, low_open=True)
        self.gamma = check_range(gamma, "gamma", 0.0, 1.0, high_open=True)
        self.resample = check_choice(resample, "resample", RESAMPLE_RULES)
        if not isinstance(redraw_on_contradiction, (bool, np.bool_)):
            raise ValueError(f"redraw_on_contradiction is {redraw_on_contradiction!r}; expected True or False")
        self.redraw_on_contradiction = bool(redraw_on_contradiction)
        self.max_tries = check_int(max_tries, "max_tries", 1)
        self.salt = str(salt)
        self.board: np.ndarray | None = None

    def start(self, run: RunState) -> None:
        if run.family is not None:
            raise ValueError(f"PosteriorSampling draws FrozenLake maps of independent tiles; it does not run on task "
                             f"family {run.family.name!r} (run it on FrozenLake maps, without family=)")
        n_states = run.n_states
        self._outcomes = slip_outcomes(int(round(np.sqrt(n_states))), run.model.is_slippery)
        self._keys = _stream_keys(run.keys, self.salt)
        self.board = np.zeros((run.n_runs, n_states), dtype=np.int8)
        self._sampled_codes = run.knowledge.codes.copy()
        self._policy = np.zeros((run.n_runs, n_states), dtype=np.int64)
        self.samples = np.zeros(run.n_runs, dtype=np.int64)
        self.tries = np.zeros(run.n_runs, dtype=np.int64)
        self.fallbacks = np.zeros(run.n_runs, dtype=np.int64)
        self.contradictions = np.zeros(run.n_runs, dtype=np.int64)
        self.plan_calls = self.plan_iterations = 0
        self._redraw(run, run.rows)

    def _redraw(self, run: RunState, runs: np.ndarray) -> None:
        with np.errstate(over="ignore"):  # uint64 arithmetic wraps, as SplitMix64 intends
            keys = splitmix64_mix(self._keys[runs] + (self.samples[runs].astype(np.uint64) + np.uint64(1)) * GOLDEN)
        codes = run.knowledge.codes[runs]
        boards, tries, fallback = sample_maps(codes, run.model.start[runs], keys, self.frozen_probability,
                                              self.max_tries)
        q, policy, iterations = plan_q_tables(boards, self._outcomes, self.gamma, self._policy[runs])
        run.q[runs] = q
        self.board[runs], self._policy[runs], self._sampled_codes[runs] = boards, policy, codes
        self.samples[runs] += 1
        self.tries[runs] += tries
        self.fallbacks[runs] += fallback
        self.plan_calls += 1
        self.plan_iterations += iterations

    def step(self, run: RunState) -> None:
        codes, rows = run.knowledge.codes, run.rows
        due = run.ended.copy()
        if self.resample == "on_new_knowledge" and due.any():
            ended = np.flatnonzero(due)
            due[ended] = (codes[ended] != self._sampled_codes[ended]).any(axis=1)
        if self.redraw_on_contradiction:
            # only the two tiles of this transition can have been learnt at this step
            wrong = np.zeros(run.n_runs, dtype=bool)
            for tile in (run.state, run.next_state):
                code = codes[rows, tile]
                wrong |= (code != UNKNOWN) & (code != self.board[rows, tile])
            self.contradictions += wrong & ~run.ended
            due |= wrong
        runs = np.flatnonzero(due)
        if runs.size:
            self._redraw(run, runs)

    def outputs(self) -> dict[str, Any]:
        return {"psrl_samples": self.samples, "psrl_tries": self.tries, "psrl_fallbacks": self.fallbacks,
                "psrl_contradictions": self.contradictions, "psrl_plan_calls": self.plan_calls,
                "psrl_plan_iterations": self.plan_iterations}
