"""Global search (thesis chapter 6): sample tables from a prior's generator, score their greedy policies, keep the best.

Scoring by ``"rollouts"`` plays greedy episodes on the agent's own VecEnv (those timesteps are the
agent's, counted in ``num_timesteps``); ``"exact"`` evaluates each greedy policy on the env's current
map with the exact model (:func:`~gan_transfer.envs.model.evaluate_greedy`) and costs no timesteps.
What the search did is kept in a :class:`SearchRecord`, saved with the agent.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from stable_baselines3.common.vec_env import VecEnv

from gan_transfer.agents import serialization as ser
from gan_transfer.envs.model import evaluate_greedy
from gan_transfer.hyperparameters import MAX_EPISODES, check_int, check_sample_count
from gan_transfer.ties import first_best

SCORINGS = ("rollouts", "exact")


@dataclass
class SearchRecord:
    """What global search did (saved in the agent's zip).

    :param done: a search has run (``learn`` runs one only when none has).
    :param timesteps: the timesteps its rollouts took (also counted in ``num_timesteps``).
    :param uncounted: the timesteps of a search run by hand, added to ``num_timesteps`` by the next ``learn``
        (which resets the counter first).
    :param result: the best and mean score, the best sample's index, its timesteps and scoring.
    """

    done: bool = False
    timesteps: int = 0
    uncounted: int = 0
    result: dict[str, Any] = field(default_factory=dict)


#: How a :class:`SearchRecord` travels in the agent's zip.
SEARCH_RECORD = ser.Record(SearchRecord, {"done": ser.Bool(), "timesteps": ser.Int(0), "uncounted": ser.Int(0),
                                          "result": ser.PlainDict()})


def check_scoring(scoring: str) -> str:
    """Validate a scoring name."""
    if not isinstance(scoring, str) or scoring not in SCORINGS:
        raise ValueError(f"unknown search_scoring {scoring!r}; expected one of {SCORINGS}")
    return scoring


def check_sample_counts(prior: Any, n_states: int, init: str, n_samples: int, requery_samples: int) -> None:
    """The tables ``prior`` would generate at once fit in memory at ``n_states`` states.

    Global search generates ``n_samples`` (``init="global_search"``), a conditional prior's query
    ``requery_samples``; each count is bounded by :func:`gan_transfer.hyperparameters.check_sample_count`
    (an any-size prior plans on its belief, which costs more per table on a large map).

    :param prior: the agent's prior (``conditional``, ``any_size`` read).
    :param n_states: the table's states.
    :param init: the agent's ``init``.
    :param n_samples: global search's samples.
    :param requery_samples: a conditional query's samples.
    """
    plans = bool(getattr(prior, "any_size", False))
    if init == "global_search":
        check_sample_count(n_samples, "n_samples", n_states, plans)
    if getattr(prior, "conditional", False):
        check_sample_count(requery_samples, "requery_samples", n_states, plans)


def rollout_scores(env: VecEnv, tables: np.ndarray, episodes: int) -> tuple[np.ndarray, int]:
    """Mean return of ``episodes`` greedy episodes per table on ``env`` (each table from a fresh reset).

    :param env: the agent's VecEnv.
    :param tables: ``[n, n_states, n_actions]``.
    :param episodes: episodes per table.
    :return: ``(scores [n], timesteps taken)``.
    """
    n_envs = env.num_envs
    scores = np.zeros(len(tables))
    steps = 0
    for k, table in enumerate(tables):
        obs = env.reset()
        episode_return = np.zeros(n_envs)
        finished: list[float] = []
        while len(finished) < episodes:
            obs, rewards, dones, _ = env.step(np.argmax(table[obs], axis=1))
            steps += n_envs
            episode_return += rewards
            for i in np.flatnonzero(dones):
                finished.append(float(episode_return[i]))
                episode_return[i] = 0.0
        scores[k] = np.mean(finished[:episodes])
    return scores, steps


class GlobalSearch:
    """Best of ``n_samples`` tables from a prior's generator by the score of their greedy policies.

    :param n_samples: tables sampled.
    :param episodes: greedy episodes per table when scoring by rollouts.
    :param scoring: ``"rollouts"`` or ``"exact"``.
    :param record: where the search records what it did.
    """

    def __init__(self, n_samples: int, episodes: int, scoring: str, record: SearchRecord) -> None:
        self.n_samples = check_sample_count(n_samples, "n_samples")
        self.episodes = check_int(episodes, "search_episodes", 1, MAX_EPISODES)
        self.scoring = check_scoring(scoring)
        self.record = record

    def run(
        self, prior: Any, env: VecEnv, seed: int, knowledge: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """Sample, score, record; the env is left mid-episode after rollouts (the caller resets it).

        :param prior: a prior with ``sample(n, seed=...)`` (and ``knowledge=`` when conditional).
        :param env: the agent's VecEnv.
        :param seed: seed of the samples.
        :param knowledge: codes ``[n_states]`` to sample under (a conditional prior), else ``None``.
        :return: ``(the best table, the scores [n_samples])``.
        """
        check_sample_count(self.n_samples, "n_samples", int(env.observation_space.n),
                           bool(getattr(prior, "any_size", False)))
        if knowledge is None:
            tables = prior.sample(self.n_samples, seed=seed)
        else:
            tables = prior.sample(self.n_samples, seed=seed, knowledge=knowledge)
        tables = np.asarray(tables, dtype=np.float64)
        if self.scoring == "exact":
            from gan_transfer.envs.task import frozen_lake_task

            task = frozen_lake_task(env)
            scores = evaluate_greedy([task.map], tables, reward=task.reward, max_steps=task.max_steps, cross=True,
                                     is_slippery=task.is_slippery)[0]
            steps = 0
        else:
            scores, steps = rollout_scores(env, tables, self.episodes)
        # exact scores are solves' sums (their last bits vary with the CPU); rollout scores are counts
        best = int(first_best(scores)) if self.scoring == "exact" else int(np.argmax(scores))
        self.record.done = True
        self.record.timesteps += steps
        self.record.result = {"best_score": float(scores[best]), "mean_score": float(np.mean(scores)),
                              "best_index": best, "timesteps": steps, "scoring": self.scoring}
        return tables[best], scores
