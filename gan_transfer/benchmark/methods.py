"""One row's job: its spec turned into engine components and settings, run on every map for the seeds given.

A learning row (and the yardstick) runs on the lockstep engine (:func:`gan_transfer.engine.run_lockstep`),
all the seeds given in one batch; a search row runs :func:`gan_transfer.benchmark.search.run_search`.
What a job returns per seed is what a result file holds (:mod:`gan_transfer.benchmark.results`).
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from gan_transfer import presets
from gan_transfer.benchmark.priors import (
    conditional_grad_fn,
    prior_grad_fn,
    proposal_fn,
    search_tables,
    untrained_like,
)
from gan_transfer.benchmark.search import run_search, shift_curve
from gan_transfer.benchmark.specs import PSRL_FROZEN_PROBABILITY, Q_SETTINGS, MethodSpec, q_settings
from gan_transfer.engine import (
    Component,
    EpsilonSchedule,
    KnowledgeTracking,
    ModelBasedPlanner,
    PosteriorSampling,
    PriorTerm,
    ProposalPull,
    UCBExploration,
    l2_pull,
    run_lockstep,
)
from gan_transfer.envs.model import MapModel, build_model, evaluate_greedy
from gan_transfer.ties import first_best


@dataclass(frozen=True)
class JobConfig:
    """Everything a method job needs besides the maps and the prior (hashed into every result file)."""

    timesteps: int
    eval_every: int
    search_ns: tuple[int, ...]
    search_episodes: int
    search_exact_max: int
    hybrid_n: int
    hybrid_exact_n: int
    loss: str = "squared"
    #: the episode's step limit; the runner sets :func:`gan_transfer.envs.model.default_max_steps` of the size
    max_steps: int = 100

    @property
    def grid(self) -> np.ndarray:
        """The evaluation grid: 0, eval_every, ..., timesteps."""
        return np.arange(self.timesteps // self.eval_every + 1) * self.eval_every


def engine_settings(spec: MethodSpec, size: int | None = None, timesteps: int | None = None) -> dict[str, Any]:
    """The engine's Q-learning keywords of a row, from its settings (:func:`~gan_transfer.benchmark.specs.q_settings`).

    :param spec: the row.
    :param size: the map side (a ``q="sized"`` row's settings are tuned for it).
    :param timesteps: the budget (likewise).
    :return: ``learning_rate``, ``gamma``, ``epsilon`` (a constant, or an :class:`EpsilonSchedule`),
        ``failure_penalty`` and ``td``; with UCB exploration ``exploration`` (a fresh
        :class:`~gan_transfer.engine.UCBExploration`, epsilon 0), and with ``q_init_value`` (epsilon-greedy)
        ``q_init``, the optimistic start.
    """
    q = q_settings(spec, size, timesteps)
    start, end = q["exploration_initial_eps"], q["exploration_final_eps"]
    epsilon = float(start) if start == end else EpsilonSchedule(start, end, q["exploration_fraction"])
    # the yardstick learns no TD: its learning rate is never used
    out = {"learning_rate": q.get("learning_rate", 1.0), "gamma": q["gamma"], "epsilon": epsilon,
           "failure_penalty": q.get("failure_penalty", 0.0), "td": spec.td}
    if spec.exploration == "ucb":  # greedy on its optimistic tables, from v_max (the tuned q_init_value)
        out["epsilon"] = 0.0
        out["exploration"] = UCBExploration(q.get("ucb_bonus", presets.UCB_EXPLORATION["ucb_bonus"]),
                                            q.get("q_init_value"))
    elif q.get("q_init_value") is not None:
        out["q_init"] = float(q["q_init_value"])
    return out


def components(spec: MethodSpec, prior: Any, loss: str = "squared") -> list[Component]:
    """The engine components of a row (search's initial tables aside).

    :param spec: the row.
    :param prior: the prior of the row's slot (``None`` if it uses none).
    :param loss: the discriminator's loss.
    :return: the components, in the order the engine applies them.
    """
    if spec.kind == "model_based" and spec.planner == "posterior":
        return [KnowledgeTracking(), PosteriorSampling(frozen_probability=PSRL_FROZEN_PROBABILITY,
                                                       gamma=Q_SETTINGS[spec.q]["gamma"])]
    if spec.kind == "model_based":
        return [KnowledgeTracking(), ModelBasedPlanner(gamma=Q_SETTINGS[spec.q]["gamma"])]
    comps: list[Component] = []
    pull = None
    if spec.proposal:
        pull = ProposalPull(proposal_fn(prior, spec.requery_samples), beta=spec.proposal_beta,
                            mode=spec.proposal_mode, requery_every=spec.requery_every, init=spec.proposal_init,
                            replace_table=not spec.td, requery_on_change=spec.requery_on_change)
        comps += [KnowledgeTracking(), pull]
    if spec.term == "l2":
        comps.append(l2_pull(prior.mean_table, spec.mode, spec.beta, spec.warmup, spec.refresh_every))
    elif spec.term == "grad":
        if pull is not None:
            grad_fn = conditional_grad_fn(prior, loss)
        else:
            grad_fn = prior_grad_fn(prior if spec.discriminator == "trained" else untrained_like(prior), loss)
        comps.append(PriorTerm(grad_fn, spec.mode, spec.beta, spec.max_step, spec.warmup, spec.refresh_every,
                               condition=pull))
    return comps


def _search_job(spec: MethodSpec, model: MapModel, seeds: list[int], cfg: JobConfig, prior: Any,
                progress: bool) -> dict[int, dict[str, np.ndarray]]:
    t0 = time.perf_counter()
    results: dict[int, dict[str, np.ndarray]] = {}
    for s in seeds:
        tables = search_tables(prior, spec.source, max(cfg.search_ns), s, model.n_states)
        res = run_search(model, tables, s, cfg.search_episodes, cfg.search_ns, cfg.search_exact_max, cfg.grid,
                         progress, f"{spec.name} seed {s}", max_steps=cfg.max_steps)
        res["online"] = np.full((model.n_maps, len(cfg.grid)), np.nan)
        res.pop("cum_steps")
        results[s] = res
    for s in seeds:
        results[s]["seconds"] = np.array((time.perf_counter() - t0) / len(seeds))
    return results


def _searched_start(spec: MethodSpec, model: MapModel, seeds: list[int], cfg: JobConfig, prior: Any):
    """A hybrid's starting tables (the best found per map and seed) and, with rollouts counted, its
    timesteps spent and curves until learning starts."""
    n_maps, grid = model.n_maps, cfg.grid
    n = cfg.hybrid_n if spec.scoring == "rollout" else cfg.hybrid_exact_n
    q_init = np.zeros((len(seeds) * n_maps, model.n_states, 4))
    offsets = np.zeros(len(seeds) * n_maps, dtype=np.int64)
    before_s, before_r = (np.zeros((len(seeds) * n_maps, len(grid))) for _ in range(2))
    for i, s in enumerate(seeds):
        tables = search_tables(prior, spec.source, n, s, model.n_states)
        rows = slice(i * n_maps, (i + 1) * n_maps)
        if spec.scoring == "rollout":
            res = run_search(model, tables, s, cfg.search_episodes, (n,), 0, grid, max_steps=cfg.max_steps)
            q_init[rows] = tables[res["chosen"][:, 0]]
            offsets[rows] = res["search_steps"][:, 0]
            before_s[rows], before_r[rows] = res["success"], res["shaped"]
        else:
            exact = evaluate_greedy(model, tables, "sparse", cfg.max_steps, cross=True)  # [M, N]
            q_init[rows] = tables[first_best(exact)]  # exact scores: ties within the tolerance to the first
    return q_init, offsets, (before_s, before_r)


def run_method(
    spec: MethodSpec, maps: Sequence[Sequence[str]], seeds: Sequence[int], cfg: JobConfig, prior: Any,
    progress: bool = False, torch_threads: int = 1,
) -> dict[int, dict[str, np.ndarray]]:
    """Run one row on every map for every seed given (one lockstep batch); arrays per seed.

    :param spec: the row.
    :param maps: the held-out maps.
    :param seeds: the seeds.
    :param cfg: budget, grid and search sizes.
    :param prior: the prior of the row's slot (``None`` if it uses none).
    :param progress: a progress bar.
    :param torch_threads: torch threads for the prior's batched calls. One is the default: the batch
        is small enough that a second thread gains little on an idle machine and costs many times over
        on a busy one (spinning threads fight for the cores).
    :return: ``{seed: {"success": [M, T], "shaped": [M, T], "online": [M, T], ...}}``.
    """
    import torch

    model = build_model(maps)
    seeds = [int(s) for s in seeds]
    if spec.kind == "search":
        return _search_job(spec, model, seeds, cfg, prior, progress)
    t0 = time.perf_counter()
    n_maps, grid = model.n_maps, cfg.grid
    q_init, offsets, before = None, np.zeros(len(seeds) * n_maps, dtype=np.int64), None
    if spec.source is not None:
        q_init, offsets, before = _searched_start(spec, model, seeds, cfg, prior)
    settings = engine_settings(spec, model.size, cfg.timesteps)
    start_value = settings.pop("q_init", None)  # the optimistic start, unless the row searched its start
    if q_init is None and start_value is not None:
        q_init = start_value
    previous_threads = torch.get_num_threads()
    torch.set_num_threads(int(torch_threads))
    try:
        res = run_lockstep(model, np.tile(np.arange(n_maps), len(seeds)), np.repeat(seeds, n_maps), cfg.timesteps,
                           cfg.eval_every, max_steps=cfg.max_steps, reward="sparse", q_init=q_init,
                           components=components(spec, prior, cfg.loss), progress=progress,
                           progress_desc=spec.name, **settings)
    finally:
        torch.set_num_threads(previous_threads)
    success, shaped, online = res.success, res.shaped, res.online
    if before is not None and spec.scoring == "rollout":
        success = shift_curve(grid, before[0], success, offsets, cfg.eval_every)
        shaped = shift_curve(grid, before[1], shaped, offsets, cfg.eval_every)
        online = shift_curve(grid, np.zeros_like(online), online, offsets, cfg.eval_every)
    seconds = (time.perf_counter() - t0) / len(seeds)
    per_run = {k: res.extra[k] for k in ("known", "requeries") if k in res.extra}
    results: dict[int, dict[str, np.ndarray]] = {}
    for i, s in enumerate(seeds):
        rows = slice(i * n_maps, (i + 1) * n_maps)
        results[s] = {
            "success": success[rows], "shaped": shaped[rows], "online": online[rows],
            "episodes": res.episodes[rows], "search_steps": offsets[rows],
            "nonfinite": np.isin(np.arange(rows.start, rows.stop), res.extra["nonfinite_runs"]),
            "prior_step_max": np.array(res.prior_step_max), "seconds": np.array(seconds),
            **{k: v[rows] for k, v in per_run.items()},
        }
    return results
