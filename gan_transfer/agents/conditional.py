"""The conditional prior's part of ``GANQLearning``: what the agent knows of its map, and the prior's proposal under it.

The agent learns its map's tiles from its own transitions only (a
:class:`~gan_transfer.envs.knowledge.KnowledgeTracker`: the tile it acts in is frozen; an episode that
terminates without reward ends in a hole, one with reward on the goal; the goal assumed bottom-right
when ``assume_goal``), and every ``requery_every`` episodes asks the conditional prior for the best of
``n_samples`` tables generated under that knowledge, scored by the conditional discriminator: the
*proposal*. The knowledge assumes one map per agent (``resample="never"``).

Its state lives where the agent saves it: the knowledge, the knowledge of the latest query (the
discriminator is conditioned on it) and the proposal are tensors of the agent's tensor store
(:data:`TENSORS`; this class works on numpy views of them), the counters a :class:`QueryRecord`. So a
saved and loaded agent goes on knowing what it knew, with the same proposal and the same next query.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import torch as th

from gan_transfer.agents import serialization as ser
from gan_transfer.envs.knowledge import FROZEN, N_CODES, TILE_CODES, KnowledgeTracker
from gan_transfer.hyperparameters import MAX_EPISODES, check_int, check_sample_count

#: The tensors a conditional agent stores, by name: the current knowledge codes ``[n_states]`` (int8),
#: the codes of the latest query ``[n_states]`` (int8) and the latest proposal ``[n_states, n_actions]``.
TENSORS = ("knowledge", "queried", "proposal")


@dataclass
class QueryRecord:
    """The conditional part's counters (saved in the agent's zip).

    :param requeries: queries made so far (0: no proposal yet).
    :param next_requery: the lifetime episode count at which the next query is due.
    :param started: the table has been started from the first proposal (only a new agent's is).
    """

    requeries: int = 0
    next_requery: int = 0
    started: bool = False


#: How a :class:`QueryRecord` travels in the agent's zip.
QUERY_RECORD = ser.Record(QueryRecord, {"requeries": ser.Int(0), "next_requery": ser.Int(0), "started": ser.Bool()})


def initial_tensors(n_states: int, n_actions: int, assume_goal: bool) -> dict[str, th.Tensor]:
    """The stored tensors of an agent that knows nothing yet (only the start tile and, if assumed, the goal).

    :param n_states: states of the map.
    :param n_actions: actions.
    :param assume_goal: the goal is known to be the bottom-right tile.
    :return: ``{name: tensor}`` for every name of :data:`TENSORS`.
    """
    codes = KnowledgeTracker(n_states, 1, assume_goal=assume_goal, start=0).codes[0]
    return {
        "knowledge": th.from_numpy(codes.copy()),
        "queried": th.from_numpy(codes.copy()),
        "proposal": th.zeros((n_states, n_actions), dtype=th.float64),
    }


def _episode_reward(info: dict[str, Any]) -> float:
    # only reaching G pays, so a positive episode return (Monitor's record) means the last step reached it
    episode = info.get("episode")
    return float(episode["r"]) if episode is not None else float(info.get("is_success", False))


class ConditionalQuery:
    """The agent's knowledge of its map and the conditional prior's latest proposal under it.

    :param prior: a conditional prior (``propose(codes, n, seed)``, ``numpy_discriminator(codes)``).
    :param stored: the agent's stored tensors by name (:data:`TENSORS`); this object works on numpy
        views of them, so the agent's zip holds its state.
    :param requery_every: episodes between two queries.
    :param n_samples: tables generated per query.
    :param assume_goal: the tracker's assumption (the goal bottom-right).
    :param record: the counters.
    :param requery_on_change: skip a due query when nothing was learnt since the last one (the next
        one is due ``requery_every`` episodes later), as the benchmark's ``requery_on_change`` rows.
    :raises ValueError: stored knowledge with a code outside 0..3, a proposal of the wrong shape, or more
        samples than fit in memory at the map's size
        (:func:`gan_transfer.hyperparameters.check_sample_count`).
    """

    def __init__(
        self,
        prior: Any,
        stored: dict[str, th.Tensor],
        requery_every: int,
        n_samples: int,
        assume_goal: bool,
        record: QueryRecord,
        requery_on_change: bool = False,
    ) -> None:
        missing = [name for name in TENSORS if name not in stored]
        if missing:
            raise ValueError(f"a conditional agent stores its knowledge and proposal as tensors; {missing} are missing")
        knowledge, queried, proposal = (stored[name].numpy() for name in TENSORS)
        n_states = int(prior.n_states)
        if knowledge.shape != (n_states,) or queried.shape != (n_states,) or proposal.shape[0] != n_states:
            raise ValueError(f"the stored knowledge {knowledge.shape}, queried knowledge {queried.shape} and proposal "
                             f"{proposal.shape} do not fit the prior's {n_states} states")
        for what, codes in (("knowledge", knowledge), ("knowledge of the latest query", queried)):
            if codes.min() < 0 or codes.max() >= N_CODES:
                raise ValueError(f"the stored {what} holds codes outside 0..{N_CODES - 1} ({', '.join(TILE_CODES)})")
        self.prior, self.record = prior, record
        self.requery_every = check_int(requery_every, "requery_every", 1, MAX_EPISODES)
        # the tables of one query fit in memory at this map's size (an any-size prior plans on each one's belief)
        self.n_samples = check_sample_count(n_samples, "requery_samples", n_states, bool(getattr(prior, "any_size",
                                                                                                    False)))
        self.requery_on_change = bool(requery_on_change)
        self.tracker = KnowledgeTracker(n_states, 1, assume_goal=assume_goal, start=0)
        self.tracker.codes = knowledge.reshape(1, n_states)  # the stored tensor, not a copy
        self.queried, self.proposal = queried, proposal

    @property
    def knowledge(self) -> np.ndarray:
        """The current knowledge codes ``[n_states]`` (frozen 0, hole 1, goal 2, unknown 3), a copy."""
        return self.tracker.codes[0].copy()

    def discriminator(self) -> Any:
        """The conditional discriminator under the knowledge of the latest query (one table at a time, numpy)."""
        return self.prior.numpy_discriminator(self.queried)

    def step(self, s: int, a: int, episodes: int, progress_remaining: float) -> None:
        """After a TD step: the agent acted in ``s``, so ``s`` is a non-terminal tile."""
        self.tracker.codes[0, s] = FROZEN

    def end_episodes(self, infos: list[dict[str, Any]], dones: np.ndarray) -> None:
        """Learn the tiles the ended episodes stopped on: a hole, the goal, or (truncated) a frozen tile.

        :param infos: the VecEnv's infos of this step.
        :param dones: ``[n_envs]`` which episodes ended.
        """
        for i in np.flatnonzero(dones):
            info = infos[i]
            last = info.get("terminal_observation")
            if last is None:
                continue
            truncated = bool(info.get("TimeLimit.truncated", False))
            self.tracker.end_episode([int(np.asarray(last).reshape(-1)[0])], [_episode_reward(info)], [not truncated])

    def due(self, episodes: int) -> bool:
        """Whether a query is due after ``episodes`` lifetime episodes (with ``requery_on_change``, and
        something new is known)."""
        if episodes < self.record.next_requery:
            return False
        if self.requery_on_change and np.array_equal(self.tracker.codes[0], self.queried):
            self.record.next_requery = (episodes // self.requery_every + 1) * self.requery_every
            return False
        return True

    def query(self, episodes: int, seed: int) -> float:
        """Ask the prior for the best of ``n_samples`` tables under the current knowledge: the new proposal.

        :param episodes: the agent's lifetime episodes (the next query is due ``requery_every`` later).
        :param seed: seed of the generator's noise.
        :return: the proposal's score by the conditional discriminator.
        """
        codes = self.tracker.codes[0]
        # the latest proposal may start a planning prior's computation: the same tables, fewer planning steps
        warm = self.proposal[None] if self.record.requeries else None
        tables, scores = self.prior.propose(codes, self.n_samples, seed=int(seed), warm_start=warm)
        self.proposal[:] = tables[0]
        self.queried[:] = codes
        self.record.requeries += 1
        self.record.next_requery = (episodes // self.requery_every + 1) * self.requery_every
        return float(scores[0])

    def known_fraction(self) -> float:
        """Fraction of the tiles not unknown."""
        return float(self.tracker.known_fraction()[0])
