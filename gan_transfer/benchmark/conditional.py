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

The random streams are the lockstep engine's (:func:`gan_transfer.engine.streams.run_key`, ``stream_uniforms``),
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

from gan_transfer.envs.model import optimal_value
from gan_transfer.updates import PRIOR_UPDATES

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


def _components(spec: ConditionalSpec, prior: Any) -> list:
    """The engine components of one conditional method (or of the model-based yardstick)."""
    import torch

    from gan_transfer.engine import KnowledgeTracking, ModelBasedPlanner, PriorTerm, ProposalPull
    from gan_transfer.envs.knowledge import one_hot

    if spec.kind == "model_based":
        return [KnowledgeTracking(), ModelBasedPlanner(gamma=MODEL_BASED_GAMMA)]
    pull = ProposalPull(lambda codes, seed: prior.propose(codes, spec.n_samples, seed=seed)[0], beta=spec.pull_beta,
                        mode=spec.pull_mode, requery_every=spec.requery_every, init=spec.init_from_proposal,
                        replace_table=not spec.td)
    comps = [KnowledgeTracking(), pull]
    if spec.grad_beta:
        device = prior.device

        def grad_fn(q: np.ndarray, codes: np.ndarray) -> np.ndarray:
            k = torch.as_tensor(one_hot(codes), device=device)
            return prior.grad_torch(torch.from_numpy(q).to(device), k).double().cpu().numpy()

        comps.append(PriorTerm(grad_fn, spec.grad_mode, spec.grad_beta, spec.grad_max_step, 0, 1, condition=pull))
    return comps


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

    :return: ``{seed: {"success": [M, T], "shaped": [M, T], "online": [M, T], "episodes": [M],
        "search_steps": [M], "known": [M, T], "requeries": [M], "prior_step_max", "seconds"}}``.
    """
    from gan_transfer.engine import EpsilonSchedule, run_lockstep

    if int(timesteps) < 1 or int(eval_every) < 1 or timesteps % eval_every:
        raise ValueError(f"timesteps ({timesteps}) must be a positive multiple of eval_every ({eval_every})")
    if spec.kind == "conditional" and not getattr(prior, "conditional", False):
        raise ValueError(f"method {spec.name} needs a conditional prior (ConditionalPolicyGAN)")
    if not seeds:
        raise ValueError("no seeds given")
    t_start = time.perf_counter()
    n_maps, seeds = len(maps), [int(s) for s in seeds]
    eps = MODEL_BASED_EPSILON if spec.kind == "model_based" else EpsilonSchedule(*TUNED["epsilon"])
    res = run_lockstep(maps, np.tile(np.arange(n_maps), len(seeds)), np.repeat(seeds, n_maps), int(timesteps),
                       int(eval_every), learning_rate=TUNED["learning_rate"], gamma=TUNED["gamma"], epsilon=eps,
                       max_steps=max_steps, window=window, components=_components(spec, prior),
                       td=spec.kind == "conditional" and spec.td, progress=progress, progress_desc=spec.name)
    seconds = (time.perf_counter() - t_start) / len(seeds)
    requeries = res.extra.get("requeries", np.zeros(len(res.episodes), dtype=np.int64))
    out: dict[int, dict[str, np.ndarray]] = {}
    for i, s in enumerate(seeds):
        sl = slice(i * n_maps, (i + 1) * n_maps)
        out[s] = {"success": res.success[sl], "shaped": res.shaped[sl], "online": res.online[sl],
                  "episodes": res.episodes[sl], "search_steps": np.zeros(n_maps, dtype=np.int64),
                  "known": res.extra["known"][sl], "requeries": requeries[sl],
                  "prior_step_max": np.array(res.prior_step_max), "seconds": np.array(seconds)}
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
