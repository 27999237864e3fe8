"""The core contract: the SB3 agents and the lockstep engine, configured from the same row, learn alike.

For every row named, :func:`cross_check` trains the SB3 agent (``QLearning`` or ``GANQLearning``, every
setting passed explicitly from the row's spec and :mod:`gan_transfer.presets`, none left to the agents'
defaults) on each map and seed, one gymnasium env each, and runs the row on the engine on the same maps
and seeds. Each loop keeps its own random stream, so they agree statistically, not bit for bit: the
check is the paired difference (agent - engine) of their final exact success, over maps x seeds, with
a 95 % bootstrap interval. A row *fails* when the interval excludes 0 and the difference exceeds
:data:`TOLERANCE` in size. Below :data:`MIN_PAIRED_RUNS` paired runs (maps x seeds) no verdict is given: the
interval of a handful of runs is noise (2 maps x 1 seed can "disagree" where 8 maps x 3 seeds agree).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from gan_transfer import presets
from gan_transfer.benchmark.methods import JobConfig, run_method
from gan_transfer.benchmark.metrics import Interval, bootstrap_difference
from gan_transfer.benchmark.priors import untrained_like
from gan_transfer.benchmark.specs import REFERENCES, MethodSpec, q_settings
from gan_transfer.envs.model import evaluate_greedy

#: the largest difference of final exact success the contract lets through even when the interval excludes 0
TOLERANCE = 0.05
#: the fewest paired runs (maps x seeds) a verdict is given on
MIN_PAIRED_RUNS = 10


@dataclass(frozen=True)
class CrossCheck:
    """One row's agreement between the SB3 agent and the engine.

    :param method: the row.
    :param sb3: ``[M, S]`` the agent's final exact success per map and seed.
    :param engine: ``[M, S]`` the engine's.
    :param difference: mean of ``sb3 - engine`` with its 95 % interval (paired by map and seed).
    """

    method: str
    sb3: np.ndarray
    engine: np.ndarray
    difference: Interval

    @property
    def n_runs(self) -> int:
        """The paired runs compared (maps x seeds)."""
        return int(np.size(self.sb3))

    @property
    def decided(self) -> bool:
        """Whether there are enough paired runs for a verdict (at least :data:`MIN_PAIRED_RUNS`)."""
        return self.n_runs >= MIN_PAIRED_RUNS

    @property
    def passed(self) -> bool:
        """Not both: an interval that excludes 0, and a difference larger than :data:`TOLERANCE` (also true
        without a verdict: see :attr:`decided`)."""
        if not self.decided or not np.isfinite(self.difference.low) or not np.isfinite(self.difference.high):
            return True
        return not (self.difference.excludes(0.0) and abs(self.difference.value) > TOLERANCE)

    @property
    def verdict(self) -> str:
        """``"agree"``, ``"DISAGREE (...)"`` or ``"no verdict (...)"`` below :data:`MIN_PAIRED_RUNS` runs."""
        if not self.decided:
            return f"no verdict ({self.n_runs} paired runs; a verdict needs at least {MIN_PAIRED_RUNS})"
        return "agree" if self.passed else f"DISAGREE (interval excludes 0 and |difference| > {TOLERANCE})"


def agent_settings(spec: MethodSpec, prior: Any, cfg: JobConfig, size: int | None = None) -> tuple[str, dict[str, Any]]:
    """The SB3 agent that runs a row, and every keyword it is built with.

    :param spec: the row (a learning row with TD; global search alone, the yardstick and ``cond_proposal``
        have no agent counterpart).
    :param prior: the prior of the row's slot (``None`` if it uses none).
    :param cfg: the job's settings (search sizes, loss, the budget).
    :param size: the map side (a ``q="sized"`` row's settings are tuned for it and the budget).
    :return: ``("QLearning" | "GANQLearning", keywords)``.
    :raises ValueError: the row has no agent counterpart.
    """
    why = ("it does not learn by TD" if spec.kind != "learn" or not spec.td else
           "the agent recomputes its gradient every step" if spec.refresh_every != 1 else
           "the agent searches its prior's samples only" if spec.source == "uniform" else None)
    if why:
        raise ValueError(f"method {spec.name!r} has no SB3 agent counterpart ({why})")
    q = q_settings(spec, size, cfg.timesteps)
    start = q.get("q_init_value")
    base = {"learning_rate": q["learning_rate"], "gamma": q["gamma"],
            "exploration_initial_eps": q["exploration_initial_eps"],
            "exploration_final_eps": q["exploration_final_eps"], "exploration_fraction": q["exploration_fraction"],
            "failure_penalty": q["failure_penalty"], "q_init": "zeros" if start is None else float(start),
            "l2_target": None, "l2_beta": 0.0, "l2_mode": "pair", "exploration": spec.exploration,
            "ucb_bonus": q.get("ucb_bonus", presets.UCB_EXPLORATION["ucb_bonus"])}
    if spec.exploration == "ucb" and start is None:
        base["q_init"] = None  # the agent's own v_max default, as the engine's
    if spec.prior is None:
        return "QLearning", base
    if spec.term == "l2":
        return "QLearning", {**base, "l2_target": np.asarray(prior.mean_table, dtype=np.float64),
                             "l2_beta": spec.beta, "l2_mode": spec.mode}
    grad = spec.term == "grad"
    return "GANQLearning", {
        **base, "prior": prior if spec.discriminator == "trained" else untrained_like(prior),
        "prior_update": spec.mode if grad else None, "prior_beta": spec.beta if grad else 0.0,
        "prior_loss": cfg.loss, "prior_warmup_episodes": spec.warmup, "prior_max_step": spec.max_step,
        "prior_anneal_fraction": None, "init": "global_search" if spec.source == "prior" else "zeros",
        "n_samples": cfg.hybrid_n if spec.scoring == "rollout" else cfg.hybrid_exact_n,
        "search_episodes": cfg.search_episodes, "search_scoring": "rollouts" if spec.scoring == "rollout" else "exact",
        "requery_every": spec.requery_every, "requery_samples": spec.requery_samples,
        "proposal_beta": spec.proposal_beta, "proposal_mode": spec.proposal_mode,
        "proposal_init": spec.proposal_init, "requery_on_change": spec.requery_on_change, "assume_goal": True,
    }


def agent_final_success(spec: MethodSpec, maps: Sequence[Sequence[str]], seeds: Sequence[int], cfg: JobConfig,
                        prior: Any) -> np.ndarray:
    """The SB3 agent's final exact success on each map and seed, ``[M, S]`` (one env per run)."""
    import gymnasium as gym

    import gan_transfer  # noqa: F401  (registers the env)
    from gan_transfer.agents import GANQLearning, QLearning

    name, kwargs = agent_settings(spec, prior, cfg, len(maps[0]))
    cls = {"QLearning": QLearning, "GANQLearning": GANQLearning}[name]
    out = np.zeros((len(maps), len(seeds)))
    for i, rows in enumerate(maps):
        for j, s in enumerate(seeds):
            env = gym.make("RandomisedFrozenLake-v0", desc=list(rows), reward="sparse",
                           max_episode_steps=cfg.max_steps)
            agent = cls(env, seed=int(s), **kwargs)
            agent.learn(cfg.timesteps)
            out[i, j] = evaluate_greedy([rows], agent.q_table.copy(), max_steps=cfg.max_steps)[0]
    return out


def cross_check(
    rows: Sequence[MethodSpec], maps: Sequence[Sequence[str]], seeds: Sequence[int], cfg: JobConfig,
    priors: Mapping[str, Any], n_boot: int = 2000,
) -> list[CrossCheck]:
    """Run every row with the SB3 agent and with the engine on the same maps and seeds.

    :param rows: the rows (see :func:`agent_settings` for which have an agent counterpart).
    :param maps: the held-out maps.
    :param seeds: the seeds.
    :param cfg: the budget (``timesteps``), step limit and search sizes.
    :param priors: the prior of each slot the rows use.
    :param n_boot: bootstrap replicates of the interval.
    :return: one :class:`CrossCheck` per row, in order.
    """
    for spec in rows:  # every row is refused before any of them runs
        agent_settings(spec, priors.get(spec.prior), cfg, len(maps[0]))
    checks = []
    for spec in rows:
        prior = priors.get(spec.prior)
        sb3 = agent_final_success(spec, maps, seeds, cfg, prior)
        res = run_method(spec, maps, seeds, cfg, prior)
        engine = np.stack([res[int(s)]["success"][:, -1] for s in seeds], axis=1)
        checks.append(CrossCheck(spec.name, sb3, engine, bootstrap_difference(sb3, engine, n_boot=n_boot, rng=0)))
    return checks


def format_checks(checks: Sequence[CrossCheck]) -> str:
    """A plain-text table of :func:`cross_check`'s figures, one line per row."""
    head = f"{'method':<22} {'SB3 agent':>10} {'engine':>10} {'SB3 - engine [95 % interval]':>32}  verdict"
    lines = [head, "-" * len(head)]
    for c in checks:
        diff = format(c.difference, ".3f")
        lines.append(f"{c.method:<22} {c.sb3.mean():>10.3f} {c.engine.mean():>10.3f} {diff:>32}  {c.verdict}")
    return "\n".join(lines)


def run_cross_check(
    methods: Sequence[str] = REFERENCES,
    n_maps: int = 3,
    seeds: int = 3,
    timesteps: int = 20_000,
    prior: Any = "default",
    conditional_prior: Any = "conditional_4x4",
    mixture_prior: Any = None,
    extra_priors: Mapping[str, Any] | None = None,
    device: str | None = None,
    preset: str = "quick",
    n_boot: int = 2000,
    any_size_prior: Any = "conditional",
) -> tuple[list[CrossCheck], dict[str, Any]]:
    """:func:`cross_check` on held-out maps, its priors loaded as ``run_benchmark`` loads them.

    :param methods: the rows.
    :param n_maps: held-out maps (the benchmark's fixed random subset).
    :param seeds: seeds ``0 .. seeds-1``.
    :param timesteps: the budget per run.
    :param prior: the unconditional GAN (``"default"``: the shipped one).
    :param conditional_prior: the conditional prior of every ``cond_*`` row but ``cond_any``
        (``"conditional_4x4"``: the shipped 4x4-only one).
    :param mixture_prior: the mixture prior, for its rows.
    :param extra_priors: ``{name: prior}`` for ``cond_pull_<name>`` rows.
    :param device: torch device of the priors.
    :param preset: whose search sizes a hybrid row uses.
    :param n_boot: bootstrap replicates.
    :param any_size_prior: the any-size conditional prior of ``cond_any`` (``"conditional"``: the shipped one).
    :return: the checks and what they ran on (``maps``, ``seeds``, ``timesteps``).
    """
    from gan_transfer.benchmark.runner import fill_slots, pick_maps, resolve_preset, resolve_rows
    from gan_transfer.dataset.build import default_max_steps

    if int(n_maps) < 1:
        raise ValueError(f"the cross-check needs at least 1 map, got {n_maps}")
    chosen = resolve_preset(preset, methods, seeds=seeds, n_maps=n_maps, timesteps=timesteps, eval_every=timesteps)
    rows = resolve_rows(chosen.methods, extra_priors, require_reference=False)
    given = {"gan": prior, "mixture": mixture_prior, "conditional": conditional_prior, "any_size": any_size_prior,
             **dict(extra_priors or {})}
    priors = fill_slots(rows, given, device)
    maps = pick_maps(priors, chosen)
    from gan_transfer.prior.grid_conditional import fit_size

    priors = {slot: fit_size(p, len(maps[0]) ** 2) for slot, p in priors.items()}  # an any-size prior at this side
    cfg = JobConfig(chosen.timesteps, chosen.timesteps, tuple(chosen.search_ns), chosen.search_episodes,
                    chosen.search_exact_max, chosen.hybrid_n, chosen.hybrid_exact_n,
                    max_steps=default_max_steps(len(maps[0])))
    seed_list = list(range(chosen.seeds))
    checks = cross_check(rows, maps, seed_list, cfg, priors, n_boot=n_boot)
    return checks, {"maps": maps, "seeds": seed_list, "timesteps": chosen.timesteps}
