"""Batched lockstep runs of the experience-conditioned prior's methods and of the model-based yardstick.

Every run (map, seed) tracks its own tile knowledge (:class:`~gan_transfer.agents.knowledge.KnowledgeTracker`,
learnt only from its transitions, the goal assumed at the bottom-right as on every generated map).

- ``cond_*`` methods: Q-learning with ``QLearning``'s default (tuned) settings whose table starts from
  the conditional prior's proposal (best of ``n_samples`` generated tables under the run's knowledge,
  scored by the conditional discriminator), re-queried every ``requery_every`` episodes; after each TD
  step, the L2 pull toward the proposal (``Q -= beta (Q - proposal)``, whole / pair / row) and/or the
  conditional discriminator's gradient (``Q -= beta dL/dQ``, ``L = (1 - D(Q, knowledge))^2``).
  ``cond_proposal`` does no TD learning: its table *is* the latest proposal (what the prior alone knows).
- ``model_based``: **a yardstick, not a competitor**. It plans on the discovered map (unknown tiles
  assumed frozen) by value iteration (discount 0.99), replans when it finds a hole, and acts
  epsilon-greedily (0.05) on its plan. It uses the known transition rules, which no other row does.

The random streams are the lockstep engine's (:func:`gan_transfer.dataset.lockstep.run_key`, ``stream_uniforms``),
keyed by ``(seed, map id)``, so the slips and exploration coins are common with the vanilla rows of
:mod:`gan_transfer.benchmark.run`. The generator's noise at a re-query is drawn per step for the runs due
then, so (unlike the rest) it depends on the batch layout. Results come as
``{method: {seed: {"success": [M, T], "shaped", "online", "episodes", "search_steps", ...}}}``, the structure
of :func:`gan_transfer.benchmark.run.run_method`.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from gan_transfer.dataset.lockstep import LinearSchedule, run_key, stream_uniforms
from gan_transfer.envs.knowledge import HOLE, KnowledgeTracker
from gan_transfer.envs.model import build_model, evaluate_greedy, optimal_q_tables, optimal_value, step_rewards
from gan_transfer.updates import PRIOR_UPDATES, apply_prior_step, l2_gradient, td_target, td_update

#: ``QLearning``'s defaults, as the benchmark's tuned vanilla row uses them.
TUNED = {"learning_rate": 0.1, "gamma": 0.99, "epsilon": (1.0, 0.05, 0.5)}
MODEL_BASED_EPSILON = 0.05
MODEL_BASED_GAMMA = 0.99


@dataclass(frozen=True)
class ConditionalSpec:
    """One conditional method.

    :param name: file-safe key.
    :param label: human-readable name.
    :param kind: ``"conditional"`` or ``"model_based"``.
    :param td: whether the table learns by TD (``False``: it is the latest proposal).
    :param pull_beta: step of the pull toward the proposal (0: off).
    :param pull_mode: ``whole`` / ``pair`` / ``row``.
    :param grad_beta: step of the conditional discriminator's gradient (0: off).
    :param grad_mode: ``whole`` / ``pair`` / ``row``.
    :param grad_max_step: bound on each entry of a gradient step.
    :param requery_every: episodes between two re-queries of the prior.
    :param n_samples: generated tables per query (the best by the discriminator is the proposal).
    :param init_from_proposal: start the table at the first proposal (else zeros).
    """

    name: str
    label: str
    kind: str = "conditional"
    td: bool = True
    pull_beta: float = 0.0
    pull_mode: str = "whole"
    grad_beta: float = 0.0
    grad_mode: str = "pair"
    grad_max_step: float | None = 0.1
    requery_every: int = 10
    n_samples: int = 8
    init_from_proposal: bool = True

    def __post_init__(self) -> None:
        if self.kind not in ("conditional", "model_based"):
            raise ValueError(f"unknown kind {self.kind!r}; expected 'conditional' or 'model_based'")
        for name in ("pull_mode", "grad_mode"):
            if getattr(self, name) not in PRIOR_UPDATES:
                raise ValueError(f"{name} is {getattr(self, name)!r}; expected one of {PRIOR_UPDATES}")
        if not (self.pull_beta >= 0 and self.grad_beta >= 0):
            raise ValueError("pull_beta and grad_beta must be >= 0")
        if int(self.requery_every) < 1 or int(self.n_samples) < 1:
            raise ValueError("requery_every and n_samples must be >= 1")


CONDITIONAL_SPECS: dict[str, ConditionalSpec] = {
    s.name: s
    for s in (
        ConditionalSpec("model_based", "MODEL-BASED yardstick: plans on the discovered map (unknown = frozen), "
                        "replans on each hole, epsilon 0.05", kind="model_based"),
        ConditionalSpec("cond_proposal", "conditional prior only: the table is the latest proposal (no TD)", td=False),
        ConditionalSpec("cond_pull", "conditional prior: tuned Q-learning + pull toward the proposal (whole, 0.1)",
                        pull_beta=0.1),
        ConditionalSpec("cond_grad", "conditional prior: tuned Q-learning from the proposal + conditional "
                        "discriminator gradient (pair, 0.5, bounded 0.1)", grad_beta=0.5),
        ConditionalSpec("cond_pull_grad", "conditional prior: pull (whole, 0.1) + conditional gradient (pair, 0.5)",
                        pull_beta=0.1, grad_beta=0.5),
    )
}


def _plan(maps: list[tuple[str, ...]]) -> np.ndarray:
    """Discounted Q* of assumed maps (value iteration; the model-based yardstick's plan)."""
    return optimal_q_tables(maps, gamma=MODEL_BASED_GAMMA, tol=1e-8)


def run_conditional_lockstep(
    spec: ConditionalSpec,
    maps: Sequence[Sequence[str]],
    seeds: Sequence[int],
    timesteps: int,
    eval_every: int,
    prior: Any = None,
    max_steps: int = 100,
    window: int = 20,
    assume_goal: bool = True,
    progress: bool = False,
) -> dict[int, dict[str, np.ndarray]]:
    """One method on every map for every seed (one lockstep batch of ``len(maps) * len(seeds)`` runs).

    :param spec: the method.
    :param maps: the held-out maps.
    :param seeds: the seeds.
    :param timesteps: environment steps per run (a multiple of ``eval_every``).
    :param eval_every: timesteps between exact evaluations.
    :param prior: a :class:`~gan_transfer.prior.conditional_gan.ConditionalPolicyGAN` (not needed by
        the model-based yardstick).
    :param max_steps: episode step limit.
    :param window: episodes in the online reward's rolling mean.
    :param assume_goal: the trackers know the goal is bottom-right.
    :param progress: tqdm bar.
    :return: ``{seed: {"success": [M, T], "shaped": [M, T], "online": [M, T], "episodes": [M],
        "search_steps": [M], "known": [M, T], "requeries": [M], "prior_step_max", "seconds"}}``.
    """
    import torch

    if int(timesteps) < 1 or int(eval_every) < 1 or timesteps % eval_every:
        raise ValueError(f"timesteps ({timesteps}) must be a positive multiple of eval_every ({eval_every})")
    if spec.kind == "conditional":
        if not getattr(prior, "conditional", False):
            raise ValueError(f"method {spec.name} needs a conditional prior (ConditionalPolicyGAN)")
    if not seeds:
        raise ValueError("no seeds given")
    t_start = time.perf_counter()
    model = build_model(maps)
    n_maps, n_states = model.n_maps, model.n_states
    seeds = [int(s) for s in seeds]
    run_maps = np.tile(np.arange(n_maps), len(seeds))
    run_seeds = np.repeat(seeds, n_maps)
    n_runs = len(run_maps)
    rows = np.arange(n_runs)
    ids = model.map_ids
    keys = np.array([run_key(int(s), ids[m]) for m, s in zip(run_maps, run_seeds)], dtype=np.uint64)
    run_model = build_model([model.maps[m] for m in run_maps])
    outcomes, terminal, goal = model.outcomes[run_maps], model.terminal[run_maps], model.goal[run_maps]
    start = model.start[run_maps]
    goal_reward = step_rewards("sparse", model.size, int(max_steps))
    tracker = KnowledgeTracker(n_states, n_runs, assume_goal=assume_goal, start=0)
    lr, gamma = TUNED["learning_rate"], TUNED["gamma"]
    eps_schedule = LinearSchedule(*TUNED["epsilon"])
    torch_gen = torch.Generator().manual_seed(int(run_key(seeds[0], "conditional-noise:" + spec.name) >> 1))
    device = getattr(prior, "device", torch.device("cpu"))

    def query(runs: np.ndarray) -> np.ndarray:
        k = torch.as_tensor(tracker.one_hot()[runs], device=device)
        kk = k.repeat_interleave(spec.n_samples, dim=0)
        with torch.no_grad():
            z = torch.randn(len(kk), prior.z_dim, generator=torch_gen).to(device)
            tables = prior.generate_torch(z, kk)
            scores = torch.sigmoid(prior.logit_torch(tables, kk)).reshape(len(runs), spec.n_samples)
            best = torch.argmax(scores, dim=1)
            out = tables.reshape(len(runs), spec.n_samples, n_states, 4)[torch.arange(len(runs)), best]
        return out.double().cpu().numpy()

    requeries = np.zeros(n_runs, dtype=np.int64)
    if spec.kind == "model_based":
        q = _plan([tracker.assumed_map(i) for i in range(n_runs)])
        proposal = None
    else:
        proposal = query(rows)
        requeries += 1
        q = proposal.copy() if spec.init_from_proposal else np.zeros((n_runs, n_states, 4))

    state = start.copy()
    ep_t = np.zeros(n_runs, dtype=np.int64)
    ep_ret = np.zeros(n_runs)
    episodes = np.zeros(n_runs, dtype=np.int64)
    recent = np.zeros((n_runs, window))
    n_evals = timesteps // eval_every + 1
    success, shaped, online, known = (np.zeros((n_runs, n_evals)) for _ in range(4))
    step_max = 0.0

    def evaluate(k: int) -> None:
        success[:, k] = evaluate_greedy(run_model, q, reward="sparse", max_steps=max_steps)
        shaped[:, k] = evaluate_greedy(run_model, q, reward="inverse_steps", max_steps=max_steps)
        filled = np.minimum(episodes, window)
        online[:, k] = np.where(filled > 0, recent.sum(axis=1) / np.maximum(filled, 1), 0.0)
        known[:, k] = tracker.known_fraction()

    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=timesteps, desc=spec.name, unit="step", leave=False, mininterval=1.0)
    evaluate(0)
    for t in range(int(timesteps)):
        u = stream_uniforms(keys, t * 3, 3)
        eps = MODEL_BASED_EPSILON if spec.kind == "model_based" else eps_schedule(t, timesteps)
        greedy = np.argmax(q[rows, state], axis=1)
        action = np.where(u[:, 0] < eps, (u[:, 1] * 4.0).astype(np.int64), greedy)
        nxt = outcomes[rows, state, action, (u[:, 2] * 3.0).astype(np.int64)]
        ep_t += 1
        at_goal = goal[rows, nxt]
        term = terminal[rows, nxt]
        ended = term | (ep_t >= max_steps)
        r = np.where(at_goal, goal_reward[ep_t - 1], 0.0)
        before = tracker.codes[rows, nxt].copy()
        tracker.observe(state, nxt, r, term)
        if spec.kind == "model_based":
            found = np.flatnonzero((tracker.codes[rows, nxt] == HOLE) & (before != HOLE))
            if found.size:
                q[found] = _plan([tracker.assumed_map(i) for i in found])
        else:
            if spec.td:
                target = td_target(r, q[rows, nxt].max(axis=1), gamma, (~term).astype(np.float64))
                q[rows, state, action] = td_update(q[rows, state, action], target, lr)
                if spec.pull_beta:
                    apply_prior_step(q, l2_gradient(q, proposal), state, action, spec.pull_beta, spec.pull_mode)
                if spec.grad_beta:
                    g = prior.grad_torch(torch.from_numpy(q).to(device),
                                         torch.as_tensor(tracker.one_hot(), device=device)).double().cpu().numpy()
                    prev = q[rows, state].copy()
                    apply_prior_step(q, g, state, action, spec.grad_beta, spec.grad_mode, spec.grad_max_step)
                    step_max = max(step_max, float(np.max(np.abs(q[rows, state] - prev))))
        ep_ret += r
        done = np.flatnonzero(ended)
        if done.size:
            recent[done, episodes[done] % window] = ep_ret[done]
            episodes[done] += 1
            ep_ret[done] = 0.0
            ep_t[done] = 0
            nxt = nxt.copy()
            nxt[done] = start[done]
            if spec.kind == "conditional":
                due = done[episodes[done] % spec.requery_every == 0]
                if due.size:
                    proposal[due] = query(due)
                    requeries[due] += 1
                    if not spec.td:
                        q[due] = proposal[due]
        state = nxt
        if (t + 1) % eval_every == 0:
            evaluate((t + 1) // eval_every)
            if bar is not None:
                bar.update(eval_every)
    if bar is not None:
        bar.close()
    seconds = (time.perf_counter() - t_start) / len(seeds)
    out: dict[int, dict[str, np.ndarray]] = {}
    for i, s in enumerate(seeds):
        sl = slice(i * n_maps, (i + 1) * n_maps)
        out[s] = {"success": success[sl], "shaped": shaped[sl], "online": online[sl], "episodes": episodes[sl],
                  "search_steps": np.zeros(n_maps, dtype=np.int64), "known": known[sl], "requeries": requeries[sl],
                  "prior_step_max": np.array(step_max), "seconds": np.array(seconds)}
    return out


def run_conditional(
    maps: Sequence[Sequence[str]],
    seeds: Sequence[int],
    timesteps: int,
    eval_every: int,
    prior: Any = None,
    methods: Sequence[str] | Sequence[ConditionalSpec] = tuple(CONDITIONAL_SPECS),
    progress: bool = False,
    torch_threads: int = 1,
) -> dict[str, dict[int, dict[str, np.ndarray]]]:
    """Every conditional method (and the model-based yardstick) on the maps: ``{method: {seed: arrays}}``.

    :param maps: the held-out maps (the prior's test split).
    :param seeds: the seeds.
    :param timesteps: budget per run.
    :param eval_every: evaluation interval.
    :param prior: a conditional prior, its checkpoint path, or ``"conditional"`` (the shipped one).
    :param methods: names of :data:`CONDITIONAL_SPECS` or specs.
    :param progress: tqdm bars.
    :param torch_threads: torch threads while running.
    :return: per method, per seed, the arrays of :func:`run_conditional_lockstep`.
    """
    import torch

    unknown = [m for m in methods if isinstance(m, str) and m not in CONDITIONAL_SPECS]
    if unknown:
        raise ValueError(f"unknown conditional method(s) {unknown}; expected names from {tuple(CONDITIONAL_SPECS)}")
    specs = [CONDITIONAL_SPECS[m] if isinstance(m, str) else m for m in methods]
    if prior is not None and not getattr(prior, "conditional", False):
        from gan_transfer.prior.conditional_gan import load_any_prior

        prior = load_any_prior(prior)
    if prior is not None:
        from gan_transfer.prior.policy_gan import check_disjoint

        check_disjoint(prior, ["".join(m) for m in maps])
    previous = torch.get_num_threads()
    torch.set_num_threads(int(torch_threads))
    try:
        return {s.name: run_conditional_lockstep(s, maps, seeds, timesteps, eval_every, prior, progress=progress)
                for s in specs}
    finally:
        torch.set_num_threads(previous)


def summarize(
    results: dict[str, dict[int, dict[str, np.ndarray]]],
    maps: Sequence[Sequence[str]],
    timesteps_grid: np.ndarray,
    baselines: Sequence[str] = ("vanilla_tuned", "vanilla"),
    at: int = 10_000,
    n_boot: int = 2000,
) -> dict[str, dict[str, Any]]:
    """Regret (0 to the budget), success at ``at`` as a fraction of the optimum, zero-shot success, with 95 % intervals.

    :param results: ``{method: {seed: {"success": [M, T]}}}`` (conditional rows and the vanilla rows of
        :func:`gan_transfer.benchmark.run.run_method`, on the same maps and seeds).
    :param maps: the maps, in the results' order.
    :param timesteps_grid: ``[T]`` the evaluation grid.
    :param baselines: methods every row's regret is compared with (as a ratio of means), if present.
    :param at: timestep of the success-fraction figure (a grid point).
    :return: per method: ``regret``, ``success_at`` (fraction of optimum), ``zero_shot`` (success at 0),
        and ``regret_ratio_<baseline>``, each an :class:`~gan_transfer.benchmark.metrics.Interval`.
    """
    from gan_transfer.benchmark.metrics import bootstrap_mean, bootstrap_ratio, cumulative_regret, fraction_of_optimum

    grid = np.asarray(timesteps_grid)
    if at not in grid:
        raise ValueError(f"timestep {at} is not on the evaluation grid")
    k = int(np.flatnonzero(grid == at)[0])
    opt = optimal_value(maps, "sparse")
    curves = {m: np.stack([per[s]["success"] for s in sorted(per)], axis=1) for m, per in results.items()}
    regret = {m: cumulative_regret(grid, c, opt) for m, c in curves.items()}
    out: dict[str, dict[str, Any]] = {}
    for m, c in curves.items():
        row = {"regret": bootstrap_mean(regret[m], n_boot=n_boot),
               "success_at": bootstrap_mean(fraction_of_optimum(c[:, :, k], opt), n_boot=n_boot),
               "zero_shot": bootstrap_mean(c[:, :, 0], n_boot=n_boot),
               "success_end": bootstrap_mean(fraction_of_optimum(c[:, :, -1], opt), n_boot=n_boot)}
        for b in baselines:
            if b in regret and b != m:
                row[f"regret_ratio_{b}"] = bootstrap_ratio(regret[m], regret[b], n_boot=n_boot)
        out[m] = row
    return out


def format_summary(summary: dict[str, dict[str, Any]], at: int = 10_000) -> str:
    """A plain-text table of :func:`summarize`'s figures."""
    cols = ["regret", "regret_ratio_vanilla_tuned", "regret_ratio_vanilla", "success_at", "success_end", "zero_shot"]
    head = {"regret": "regret (succ x 1k steps)", "regret_ratio_vanilla_tuned": "regret / tuned vanilla",
            "regret_ratio_vanilla": "regret / thesis vanilla", "success_at": f"success@{at // 1000}k / optimum",
            "success_end": "success@end / optimum", "zero_shot": "zero-shot success"}
    lines = [" | ".join(["method"] + [head[c] for c in cols])]
    for m, row in summary.items():
        cells = [m] + [(f"{row[c]:.3f}" if c in row else "-") for c in cols]
        lines.append(" | ".join(cells))
    return "\n".join(lines)


def spec_dict(spec: ConditionalSpec) -> dict[str, Any]:
    """A spec as plain data (for configs and reports)."""
    return asdict(spec)


def vanilla_rows(
    maps: Sequence[Sequence[str]], seeds: Sequence[int], timesteps: int, eval_every: int,
    names: Sequence[str] = ("vanilla_tuned", "vanilla"), progress: bool = False,
) -> dict[str, dict[int, dict[str, np.ndarray]]]:
    """The benchmark's vanilla rows (:func:`gan_transfer.benchmark.run.run_method`) on the same maps and seeds."""
    from gan_transfer.benchmark.run import METHOD_SPECS, JobConfig, run_method

    cfg = JobConfig(int(timesteps), int(eval_every), (1,), 1, 1, 1, 1)
    return {n: run_method(METHOD_SPECS[n], maps, list(seeds), cfg, None, progress=progress) for n in names}


def evaluate_conditional(
    prior: Any,
    maps: Sequence[Sequence[str]],
    seeds: Sequence[int],
    timesteps: int = 50_000,
    eval_every: int = 1000,
    methods: Sequence[str] | Sequence[ConditionalSpec] = tuple(CONDITIONAL_SPECS),
    vanilla: Sequence[str] = ("vanilla_tuned", "vanilla"),
    at: int = 10_000,
    progress: bool = False,
) -> tuple[dict[str, dict[int, dict[str, np.ndarray]]], dict[str, dict[str, Any]]]:
    """Conditional rows, the model-based yardstick and the vanilla rows on the same maps and seeds, summarised.

    :return: ``(results, summary)``: :func:`run_conditional`'s structure (vanilla rows included) and
        :func:`summarize`'s figures.
    """
    results = vanilla_rows(maps, seeds, timesteps, eval_every, vanilla, progress)
    results.update(run_conditional(maps, seeds, timesteps, eval_every, prior, methods, progress))
    grid = np.arange(timesteps // eval_every + 1) * eval_every
    return results, summarize(results, maps, grid, baselines=tuple(vanilla), at=at)


def run_conditional_benchmark(
    out: str,
    prior: Any = "conditional",
    n_maps: int | None = 100,
    seeds: int = 5,
    timesteps: int = 50_000,
    eval_every: int = 1000,
    methods: Sequence[str] = tuple(CONDITIONAL_SPECS),
    vanilla: Sequence[str] = ("vanilla_tuned", "vanilla"),
    extra_priors: dict[str, Any] | None = None,
    at: int = 10_000,
    progress: bool = False,
) -> tuple[dict[str, dict[str, Any]], str]:
    """Run the conditional rows, the yardstick and the vanilla rows on the prior's held-out maps; write the results.

    Files: ``<out>/runs/<method>__seed<k>.npz`` (the arrays of :func:`run_conditional_lockstep`, plus
    ``map_ids`` and ``grid``, the layout of :mod:`gan_transfer.benchmark.run`), ``<out>/summary.txt``,
    ``<out>/summary.json`` and ``<out>/curves.png``.

    :param out: results folder.
    :param prior: the conditional prior (``"conditional"``: the shipped one), or its path.
    :param n_maps: held-out maps (a fixed random subset of the prior's test split, as the benchmark picks them).
    :param seeds: seeds ``0 .. seeds-1``.
    :param timesteps: budget per run.
    :param eval_every: evaluation interval.
    :param methods: conditional methods (names of :data:`CONDITIONAL_SPECS`).
    :param vanilla: vanilla rows of the benchmark run alongside.
    :param extra_priors: ``{suffix: prior}``: ``cond_pull`` again with each of these priors, as ``cond_pull_<suffix>``.
    :param at: timestep of the success-fraction figure.
    :return: ``(summary, text table)``.
    """
    import json
    from pathlib import Path

    from gan_transfer.benchmark.run import _atomic_save_npz, held_out_maps
    from gan_transfer.outputs import check_output_dir, write_text_atomic
    from gan_transfer.prior.conditional_gan import load_any_prior

    unknown = [m for m in methods if m not in CONDITIONAL_SPECS]
    if unknown:
        raise ValueError(f"unknown conditional method(s) {unknown}; expected names from {tuple(CONDITIONAL_SPECS)}")
    check_output_dir(out, "conditional benchmark results folder")  # before the runs, not after them
    prior = load_any_prior(prior)
    maps = held_out_maps(prior, n_maps)
    seed_list = list(range(int(seeds)))
    t0 = time.perf_counter()
    results = vanilla_rows(maps, seed_list, timesteps, eval_every, vanilla, progress)
    results.update(run_conditional(maps, seed_list, timesteps, eval_every, prior, methods, progress))
    extra_labels: dict[str, str] = {}
    for suffix, other in (extra_priors or {}).items():
        spec = CONDITIONAL_SPECS["cond_pull"]
        other_spec = ConditionalSpec(**{**asdict(spec), "name": f"cond_pull_{suffix}",
                                        "label": f"{spec.label}, prior {other}"})
        extra_labels[other_spec.name] = other_spec.label
        results.update(run_conditional(maps, seed_list, timesteps, eval_every, load_any_prior(other), [other_spec],
                                       progress))
    grid = np.arange(timesteps // eval_every + 1) * eval_every
    summary = summarize(results, maps, grid, baselines=tuple(vanilla), at=at)
    run_dir = Path(out) / "runs"
    run_dir.mkdir(parents=True, exist_ok=True)
    ids = np.array(["".join(m) for m in maps])
    for name, per in results.items():
        for s, arrays in per.items():
            _atomic_save_npz(run_dir / f"{name}__seed{s}.npz", map_ids=ids, grid=grid, **arrays)
    text = format_summary(summary, at=at)
    vanilla_labels = {"vanilla": "vanilla Q-learning, thesis settings",
                      "vanilla_tuned": "vanilla Q-learning, QLearning's default (tuned) settings"}
    labels = {**{n: vanilla_labels.get(n, n) for n in vanilla}, **{n: s.label for n, s in CONDITIONAL_SPECS.items()},
              **extra_labels}
    opt = optimal_value(maps, "sparse")
    header = (f"{len(maps)} held-out maps x {len(seed_list)} seeds, {timesteps} timesteps, exact success every "
              f"{eval_every}; regret = area between each map's optimum and the success curve (success x 1k steps); "
              f"mean optimum {opt.mean():.4f}; {time.perf_counter() - t0:.0f} s\n")
    legend = "\n".join(f"  {n}: {labels.get(n, n)}" for n in results)
    write_text_atomic(Path(out) / "summary.txt", header + text + "\n\n" + legend + "\n")
    as_json = {m: {k: {"value": v.value, "low": v.low, "high": v.high} for k, v in row.items()}
               for m, row in summary.items()}
    meta = {"n_maps": len(maps), "seeds": seed_list, "timesteps": timesteps, "eval_every": eval_every, "at": at,
            "prior": prior.training_info.get("command"), "methods": {m: labels.get(m, m) for m in results},
            "summary": as_json}
    write_text_atomic(Path(out) / "summary.json", json.dumps(meta, indent=2, default=str) + "\n")
    plot_curves(results, maps, grid, str(Path(out) / "curves.png"))
    return summary, header + text + "\n\n" + legend


def plot_curves(
    results: dict[str, dict[int, dict[str, np.ndarray]]], maps: Sequence[Sequence[str]], grid: np.ndarray, path: str,
) -> str:
    """PNG of each row's mean exact success as a fraction of the optimum, with a 95 % band over seeds.

    :return: the path written.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from gan_transfer.benchmark.metrics import fraction_of_optimum, seed_band
    from gan_transfer.benchmark.plotstyle import curve_styles

    opt = optimal_value(maps, "sparse")
    # "vanilla" (thesis settings) is the thick black reference; every other row has its own dash and marker
    styles = curve_styles(list(results), len(grid))
    fig, ax = plt.subplots(figsize=(8, 5.3))
    for name, per in results.items():
        curves = fraction_of_optimum(np.stack([per[s]["success"] for s in sorted(per)], axis=1), opt)
        mean, low, high = seed_band(curves)
        label = f"{name} (yardstick, not a competitor)" if name == "model_based" else name
        ax.plot(grid / 1000, mean, label=label, **styles[name])
        ax.fill_between(grid / 1000, low, high, color=styles[name]["color"], alpha=0.12, linewidth=0)
    n_seeds = max((len(per) for per in results.values()), default=0)
    ax.set_title(f"Experience-conditioned prior: exact success / optimum\n({len(maps)} maps x {n_seeds} seeds: "
                 "mean over maps, band = 95 % interval over seeds)", fontsize=10)
    ax.set_xlabel("timesteps (thousands)")
    ax.set_ylabel("exact success / map's optimum")
    ax.set_ylim(0, 1.02)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path
