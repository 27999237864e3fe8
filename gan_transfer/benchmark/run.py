"""Run every transfer method of thesis chapter 6 on held-out maps, several seeds, resumably.

Each method x seed is one result file ``<out>/runs/<method>__seed<k>.npz`` written atomically (a
temporary file renamed) as soon as it is computed; a rerun with the same configuration skips the files
that exist (a file made with another configuration is refused, never silently mixed; a damaged one is
named in a warning and recomputed). Learning methods run on the lockstep engine
(:mod:`gan_transfer.engine.lockstep`), all missing seeds of a method in one batch; global search
rolls out greedy policies on the same counter streams. Every figure is exact (the known model)
unless labelled *online* (the thesis's rolling mean of training-episode returns).

Methods (``METHOD_SPECS``): the thesis's vanilla Q-learning; a tuned vanilla (the package's QLearning
defaults); the L2 pull toward the prior's mean training table (whole / pair / row); the
discriminator gradient (whole / pair / row); global search (best of N generated tables); hybrid
(global search, then pair updates). Controls: the same searches with uniform [0, 1) tables, the
gradient methods with an untrained discriminator.
"""

from __future__ import annotations

import hashlib
import json
import os
import time
import warnings
import zipfile
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from gan_transfer.engine import EpsilonSchedule, PriorTerm, run_key, run_lockstep, stream_uniforms
from gan_transfer.distributed import EXECUTORS as EXECUTORS  # the dataset's executors: process, ray
from gan_transfer.distributed import check_ray_address, init_ray, resolve_executor
from gan_transfer.envs.maps import all_valid_maps, as_map, map_id, split_maps
from gan_transfer.envs.model import MapModel, build_model, evaluate_greedy, optimal_value
from gan_transfer.outputs import atomic_write, check_output_dir, write_text_atomic
from gan_transfer.updates import THESIS_FAILURE_PENALTY, l2_gradient

RESULT_FORMAT = 1

#: The thesis author's Q-learning (ch. 4, author's code).
THESIS_Q = {"learning_rate": 0.8, "gamma": 0.95, "epsilon": 0.1, "failure_penalty": THESIS_FAILURE_PENALTY}
#: ``QLearning``'s defaults (a DQN-like schedule); epsilon 1 -> 0.05 over the first half of the budget.
TUNED_Q = {"learning_rate": 0.1, "gamma": 0.99, "epsilon": (1.0, 0.05, 0.5), "failure_penalty": 0.0}


@dataclass(frozen=True)
class MethodSpec:
    """One benchmarked method.

    :param name: file-safe key.
    :param label: human-readable name for tables and plots.
    :param kind: ``"learn"`` (lockstep Q-learning, optionally from a searched table) or ``"search"``.
    :param q: ``"thesis"`` or ``"tuned"`` Q-learning settings.
    :param term: ``None``, ``"l2"`` (toward the prior's mean table) or ``"disc"`` (discriminator gradient).
    :param mode: the prior term's ``whole`` / ``pair`` / ``row``.
    :param beta: the prior term's step size.
    :param warmup: episodes per run before the prior term starts.
    :param discriminator: ``"trained"`` or ``"untrained"`` (control: fresh random weights).
    :param refresh_every: gradient recomputed every this many steps.
    :param max_step: bound on each entry of a prior step (``None``: unbounded, the thesis).
    :param source: tables searched: ``"generator"`` or ``"uniform"`` (control); ``None`` for none.
    :param n_samples: tables sampled by a hybrid's search.
    :param scoring: ``"rollout"`` (episodes counted in the timesteps) or ``"exact"`` (the known model,
        not counted: the thesis's accounting).
    :param control: whether this is a control rather than a thesis method.
    :param thesis: the thesis's row this method reproduces (key of ``THESIS_AUC``), if any.
    """

    name: str
    label: str
    kind: str = "learn"
    q: str = "thesis"
    term: str | None = None
    mode: str = "pair"
    beta: float = 0.5
    warmup: int = 0
    discriminator: str = "trained"
    refresh_every: int = 1
    max_step: float | None = None
    source: str | None = None
    n_samples: int = 0
    scoring: str = "rollout"
    control: bool = False
    thesis: str | None = None


def _specs() -> dict[str, MethodSpec]:
    s: list[MethodSpec] = [
        MethodSpec("vanilla", "vanilla Q-learning (thesis settings)", thesis="vanilla"),
        MethodSpec("vanilla_tuned", "vanilla Q-learning, tuned (QLearning defaults)", q="tuned", control=True),
    ]
    for mode in ("whole", "pair", "row"):
        s.append(MethodSpec(f"l2_{mode}", f"L2 toward mean table, {mode}", term="l2", mode=mode, beta=0.5))
    # thesis (author's code): beta 0.3 whole, 0.5 pair/row; warm-up 1,000 (pair) / 5,000 (row) episodes;
    # the whole-table warm-up is not stated: 1,000 as for pair.
    disc = {"whole": (0.3, 1000), "pair": (0.5, 1000), "row": (0.5, 5000)}
    for mode, (beta, warm) in disc.items():
        s.append(MethodSpec(f"disc_{mode}", f"discriminator gradient, {mode}", term="disc", mode=mode, beta=beta,
                            warmup=warm, thesis=mode))
        s.append(MethodSpec(f"disc_{mode}_untrained", f"discriminator gradient, {mode}, untrained D", term="disc",
                            mode=mode, beta=beta, warmup=warm, discriminator="untrained", control=True))
    s.append(MethodSpec("disc_pair_bounded", "discriminator gradient, pair, step bounded at 0.1 (GANQLearning "
                        "default)", term="disc", beta=0.5, warmup=1000, max_step=0.1))
    s.append(MethodSpec("disc_pair_k10", "discriminator gradient, pair, refreshed every 10 steps", term="disc",
                        beta=0.5, warmup=1000, refresh_every=10))
    s.append(MethodSpec("search_gan", "global search, generated tables", kind="search", source="generator"))
    s.append(MethodSpec("search_uniform", "global search, uniform random tables", kind="search", source="uniform",
                        control=True))
    # the Gaussian-mixture prior (non-adversarial baseline, --mixture-prior): its gradient with the
    # discriminator's step sizes and warm-ups, global search on its samples, and the exact hybrid
    for mode, (beta, warm) in disc.items():
        s.append(MethodSpec(f"mix_{mode}", f"mixture prior gradient, {mode}", term="mix", mode=mode, beta=beta,
                            warmup=warm))
    s.append(MethodSpec("search_mixture", "global search, mixture samples", kind="search", source="mixture"))
    s.append(MethodSpec("hybrid_exact_mixture", "hybrid: best mixture sample (exact, not counted), then mixture "
                        "pair", term="mix", beta=0.5, warmup=1000, source="mixture", scoring="exact"))
    for source, ctrl, tag in (("generator", False, ""), ("uniform", True, "_uniform")):
        what = "generated" if source == "generator" else "uniform random"
        s.append(MethodSpec(f"hybrid{tag}", f"hybrid: best {what} table (rollouts counted), then pair", term="disc",
                            beta=0.5, warmup=1000, source=source, scoring="rollout", control=ctrl,
                            thesis="hybrid" if not ctrl else None))
        s.append(MethodSpec(f"hybrid_exact{tag}", f"hybrid: best {what} table (exact, not counted), then pair",
                            term="disc", beta=0.5, warmup=1000, source=source, scoring="exact", control=ctrl))
    return {m.name: m for m in s}


METHOD_SPECS: dict[str, MethodSpec] = _specs()
#: Methods that need the mixture prior (``mixture_prior=``): never in a preset's default list.
MIXTURE_METHODS = tuple(n for n, m in METHOD_SPECS.items() if m.term == "mix" or m.source == "mixture")


@dataclass(frozen=True)
class Preset:
    """A benchmark size.

    :param name: the preset's name.
    :param n_maps: test maps used (``None``: all of the split's test maps); a fixed random subset.
    :param seeds: number of seeds.
    :param timesteps: learning budget per run.
    :param eval_every: timesteps between exact evaluations.
    :param methods: method names run.
    :param search_ns: global search sample sizes reported (the thesis's table 7.2).
    :param search_episodes: rollout episodes per table when scoring by rollouts.
    :param search_exact_max: largest N for which the exact best-of-N (not counted) is also computed.
    :param hybrid_n: tables sampled by the hybrid with rollout scoring.
    :param hybrid_exact_n: tables sampled by the hybrid with exact scoring (the thesis used 10,000).
    :param n_boot: bootstrap replicates of every interval.
    :param map_size: the map side the preset is for (``None``: the prior's); the step limit follows the
        size (100, and 200 from 8x8 up, as gymnasium's).
    """

    name: str
    n_maps: int | None
    seeds: int
    timesteps: int
    eval_every: int
    methods: tuple[str, ...]
    search_ns: tuple[int, ...] = (1, 10, 1000, 5000, 10_000, 100_000)
    search_episodes: int = 10
    search_exact_max: int = 100_000
    hybrid_n: int = 100
    hybrid_exact_n: int = 10_000
    n_boot: int = 2000
    map_size: int | None = None


ALL_METHODS = tuple(METHOD_SPECS)
PRESETS: dict[str, Preset] = {
    "quick": Preset(
        "quick", n_maps=12, seeds=5, timesteps=20_000, eval_every=1000,
        methods=("vanilla", "vanilla_tuned", "l2_pair", "disc_pair", "disc_pair_untrained", "search_gan",
                 "search_uniform", "hybrid_exact", "hybrid_exact_uniform"),
        search_ns=(1, 10, 100, 1000), search_exact_max=1000, hybrid_n=10, hybrid_exact_n=1000, n_boot=500,
    ),
    # sized for under an hour on 2 shared cores: the discriminator's gradient costs ~15-20 us per table-step
    "standard": Preset(
        "standard", n_maps=20, seeds=5, timesteps=100_000, eval_every=5000,
        methods=tuple(m for m in METHOD_SPECS if m != "hybrid_uniform" and m not in MIXTURE_METHODS),
        search_ns=(1, 10, 1000, 5000, 10_000), search_exact_max=10_000, hybrid_n=100, hybrid_exact_n=10_000,
    ),
    "thesis": Preset("thesis", n_maps=None, seeds=5, timesteps=500_000, eval_every=5000,
                     methods=tuple(m for m in ALL_METHODS if m not in MIXTURE_METHODS), search_exact_max=10_000),
    # 8x8 maps (needs an 8x8 prior, --prior): the quick preset's methods and controls, the 200-step limit.
    # About 10 minutes on 2 shared CPU cores (with three mixture rows). 8x8 episodes run ~50 steps, so at
    # 50k timesteps only about half of the runs pass the thesis's 1,000-episode warm-up of the gradient rows.
    "8x8": Preset(
        "8x8", n_maps=12, seeds=3, timesteps=50_000, eval_every=2500,
        methods=("vanilla", "vanilla_tuned", "l2_pair", "disc_pair", "disc_pair_untrained", "search_gan",
                 "search_uniform", "hybrid_exact", "hybrid_exact_uniform"),
        search_ns=(1, 10, 100, 1000), search_exact_max=1000, hybrid_n=10, hybrid_exact_n=1000, n_boot=500,
        map_size=8,
    ),
}


@dataclass
class BenchmarkResult:
    """What :func:`run_benchmark` returns.

    :param out: the results folder.
    :param report: path of the Markdown report.
    :param csv: path of the raw CSV (one row per method x seed x map x evaluation point).
    :param plots: paths of the PNG plots.
    :param summary: path of the per-method metric table (CSV).
    :param seconds: wall-clock seconds of this call.
    :param computed: (method, seed) pairs computed by this call.
    :param reused: (method, seed) pairs whose finished result files were loaded instead.
    """

    out: Path
    report: Path
    csv: Path
    plots: list[Path]
    summary: Path
    seconds: float
    computed: list[tuple[str, int]] = field(default_factory=list)
    tables: dict[str, Any] = field(default_factory=dict)
    reused: list[tuple[str, int]] = field(default_factory=list)


# ------------------------------------------------------------------------------------ helpers
def _atomic_save_npz(path: Path, **arrays: np.ndarray) -> None:
    """Write an ``.npz`` atomically (:func:`gan_transfer.outputs.atomic_write`): a kill leaves no partial file."""
    atomic_write(path, lambda fh: np.savez_compressed(fh, **arrays))


#: arrays every result file holds, whatever the method
_RESULT_KEYS = ("config_hash", "map_ids", "grid", "success", "shaped", "online")


def read_result(path: Path) -> dict[str, np.ndarray]:
    """Every array of one result file, read in full (no pickles).

    :param path: a ``<method>__seed<k>.npz`` file.
    :return: ``{name: array}``.
    :raises ValueError: the file is not a readable result file (truncated, not a zip, a damaged member,
        a pickled array, or a missing or misshapen array); the message names the file.
    """
    try:
        with np.load(path, allow_pickle=False) as f:
            arrays = {k: f[k] for k in f.files}
    except (OSError, EOFError, ValueError, zipfile.BadZipFile, KeyError) as err:
        raise ValueError(f"result file {str(path)!r} is damaged ({type(err).__name__}: {err})") from None
    missing = [k for k in _RESULT_KEYS if k not in arrays]
    if missing:
        raise ValueError(f"result file {str(path)!r} is damaged: it lacks {missing}")
    n_maps, n_points = len(arrays["map_ids"]), len(arrays["grid"])
    bad = [k for k in ("success", "shaped", "online") if arrays[k].shape != (n_maps, n_points)]
    if arrays["config_hash"].ndim != 0 or arrays["map_ids"].ndim != 1 or bad:
        raise ValueError(f"result file {str(path)!r} is damaged: arrays of the wrong shape "
                         f"({bad or ['config_hash', 'map_ids']})")
    return arrays


def _q_settings(spec: MethodSpec, timesteps: int) -> dict[str, Any]:
    cfg = dict(THESIS_Q if spec.q == "thesis" else TUNED_Q)
    eps = cfg.pop("epsilon")
    cfg["epsilon"] = EpsilonSchedule(*eps) if isinstance(eps, tuple) else float(eps)
    return cfg


def prior_grad_fn(prior: Any, loss: str = "squared"):
    """The discriminator term for the lockstep engine: one batched autograd call per step (Q scale)."""
    import torch

    device = prior.device

    def grad_fn(q: np.ndarray) -> np.ndarray:
        g = prior.grad_torch(torch.from_numpy(q).to(device), loss)
        return g.double().cpu().numpy()

    return grad_fn


def _search_tables(prior: Any, source: str, n: int, seed: int, n_states: int) -> np.ndarray:
    if source == "generator":
        return prior.sample(n, seed=int(seed))
    if source == "uniform":
        return np.random.default_rng([int(seed), 7919]).random((n, n_states, 4))
    if source == "mixture":
        return prior.sample(n, seed=int(seed))
    raise ValueError(f"unknown search source {source!r}")


def greedy_rollout_scores(
    model: MapModel, map_index: int, policies: np.ndarray, seed: int, episodes: int, max_steps: int = 100
) -> tuple[np.ndarray, np.ndarray]:
    """Mean success of ``episodes`` greedy episodes of each policy on one map, and the steps they took.

    Each (map, policy) pair draws from its own counter stream keyed by ``(seed, map id)`` and the
    policy's index, so a table's score does not depend on how many others are evaluated.

    :param policies: ``[N, n_states]`` greedy actions.
    :return: ``(scores [N], steps [N])``.
    """
    n = len(policies)
    base = np.uint64(run_key(int(seed), "search:" + model.map_ids[map_index]))
    with np.errstate(over="ignore"):
        keys = base + (np.arange(n, dtype=np.uint64) + np.uint64(1)) * np.uint64(0xD1B54A32D192ED03)
    keys = np.repeat(keys, episodes) + np.tile(np.arange(episodes, dtype=np.uint64) << np.uint64(40), n)
    pol = np.repeat(policies, episodes, axis=0)
    outcomes, terminal, goal = model.outcomes[map_index], model.terminal[map_index], model.goal[map_index]
    state = np.full(len(keys), model.start[map_index])
    alive = np.arange(len(keys))
    success = np.zeros(len(keys))
    steps = np.zeros(len(keys), dtype=np.int64)
    for t in range(max_steps):
        if alive.size == 0:
            break
        u = stream_uniforms(keys[alive], t, 1)[:, 0]
        s = state[alive]
        nxt = outcomes[s, pol[alive, s], (u * 3.0).astype(np.int64)]
        steps[alive] += 1
        success[alive] = goal[nxt]
        state[alive] = nxt
        alive = alive[~terminal[nxt]]
    return success.reshape(n, episodes).mean(axis=1), steps.reshape(n, episodes).sum(axis=1)


def _best_first(scores: np.ndarray) -> np.ndarray:
    """Running argmax (first index among ties) of ``scores [..., N]``: best index among the first n+1."""
    run_max = np.maximum.accumulate(scores, axis=-1)
    n = scores.shape[-1]
    idx = np.broadcast_to(np.arange(n), scores.shape)
    is_new = np.concatenate([np.ones(scores.shape[:-1] + (1,), bool), scores[..., 1:] > run_max[..., :-1]], axis=-1)
    return np.maximum.accumulate(np.where(is_new, idx, 0), axis=-1)


def run_search(
    model: MapModel, tables: np.ndarray, seed: int, episodes: int, ns: Sequence[int], exact_max: int,
    grid: np.ndarray, progress: bool = False, desc: str = "search", max_steps: int = 100,
) -> dict[str, np.ndarray]:
    """Global search on every map: best of the first N tables, scored by rollouts (counted) and exactly.

    :param tables: ``[N_max, n_states, 4]`` candidate tables, in sampling order.
    :param grid: evaluation timesteps for the anytime curve (best-so-far by rollout score).
    :return: arrays keyed ``search_success [M, len(ns)]``, ``search_shaped``, ``search_steps``,
        ``search_exact_success`` (NaN where N > exact_max), ``success [M, T]``, ``shaped``, ``chosen``
        ``[M, len(ns)]`` table indices, and ``cum_steps [M, N_max]``.
    """
    n_max = len(tables)
    policies = np.argmax(tables, axis=-1)
    m_count = model.n_maps
    out = {k: np.zeros((m_count, len(ns))) for k in ("search_success", "search_shaped", "search_steps")}
    out["search_exact_success"] = np.full((m_count, len(ns)), np.nan)
    out["chosen"] = np.zeros((m_count, len(ns)), dtype=np.int64)
    out["success"] = np.zeros((m_count, len(grid)))
    out["shaped"] = np.zeros((m_count, len(grid)))
    out["cum_steps"] = np.zeros((m_count, n_max), dtype=np.int64)
    zero_q = np.zeros((1,) + tables.shape[1:])
    iterator = range(m_count)
    if progress:
        from tqdm.auto import tqdm

        iterator = tqdm(iterator, desc=desc, unit="map", leave=False)
    for m in iterator:
        single = build_model([model.maps[m]])
        scores, steps = greedy_rollout_scores(model, m, policies, seed, episodes, max_steps)
        cum = np.cumsum(steps)
        best = _best_first(scores)
        out["cum_steps"][m] = cum
        for j, n in enumerate(ns):
            out["chosen"][m, j] = best[n - 1]
            out["search_steps"][m, j] = cum[n - 1]
        # anytime curve: the best table among those whose rollouts are complete by timestep t
        done = np.searchsorted(cum, grid, side="right")
        cand = np.unique(np.concatenate([best[np.maximum(done - 1, 0)], out["chosen"][m]]))
        vals_s = dict(zip(cand, evaluate_greedy(single, tables[cand], "sparse", max_steps, cross=True)[0]))
        vals_r = dict(zip(cand, evaluate_greedy(single, tables[cand], "inverse_steps", max_steps, cross=True)[0]))
        zs = evaluate_greedy(single, zero_q, "sparse", max_steps)[0]
        zr = evaluate_greedy(single, zero_q, "inverse_steps", max_steps)[0]
        for k, d in enumerate(done):
            out["success"][m, k] = vals_s[best[d - 1]] if d > 0 else zs
            out["shaped"][m, k] = vals_r[best[d - 1]] if d > 0 else zr
        for j in range(len(ns)):
            out["search_success"][m, j] = vals_s[out["chosen"][m, j]]
            out["search_shaped"][m, j] = vals_r[out["chosen"][m, j]]
        n_exact = min(max([n for n in ns if n <= exact_max], default=0), n_max)
        if n_exact:
            exact = evaluate_greedy(single, tables[:n_exact], "sparse", max_steps, cross=True)[0]
            run_best = np.maximum.accumulate(exact)
            for j, n in enumerate(ns):
                if n <= exact_max:
                    out["search_exact_success"][m, j] = run_best[n - 1]
    return out


def _shift_curve(grid: np.ndarray, before: np.ndarray, learn: np.ndarray, offset: np.ndarray,
                 eval_every: int) -> np.ndarray:
    """Curve of a run that learns from ``offset[m]`` timesteps on: ``before`` until then, then the
    learning curve at the latest evaluation at or before ``t - offset`` (timesteps counted honestly)."""
    out = before.copy()
    for m in range(len(offset)):
        elapsed = grid - offset[m]
        ok = elapsed >= 0
        k = np.minimum(elapsed[ok] // eval_every, learn.shape[1] - 1).astype(np.int64)
        out[m, ok] = learn[m, k]
    return out


# ------------------------------------------------------------------------------- method jobs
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
    max_steps: int = 100


def _config_hash(spec: MethodSpec, cfg: JobConfig, map_ids: Sequence[str], prior_id: str) -> str:
    blob = json.dumps({"spec": asdict(spec), "cfg": asdict(cfg), "maps": list(map_ids), "prior": prior_id,
                       "format": RESULT_FORMAT}, sort_keys=True)
    return hashlib.sha256(blob.encode()).hexdigest()[:16]


def run_method(
    spec: MethodSpec, maps: Sequence[Sequence[str]], seeds: Sequence[int], cfg: JobConfig, prior: Any,
    progress: bool = False, torch_threads: int = 1,
) -> dict[int, dict[str, np.ndarray]]:
    """Run one method on every map for every seed given (one lockstep batch); arrays per seed.

    :param torch_threads: torch threads for the discriminator's gradient. One is the default: the batch
        is small enough that a second thread gains little on an idle machine and costs many times over
        on a busy one (spinning threads fight for the cores).

    :return: ``{seed: {"success": [M, T], "shaped": [M, T], "online": [M, T], ...}}``.
    """
    import torch

    model = build_model(maps)
    n_maps = model.n_maps
    grid = np.arange(cfg.timesteps // cfg.eval_every + 1) * cfg.eval_every
    seeds = [int(s) for s in seeds]
    results: dict[int, dict[str, np.ndarray]] = {s: {} for s in seeds}
    t0 = time.perf_counter()
    if spec.kind == "search":
        n_max = max(cfg.search_ns)
        for s in seeds:
            tables = _search_tables(prior, spec.source, n_max, s, model.n_states)
            res = run_search(model, tables, s, cfg.search_episodes, cfg.search_ns, cfg.search_exact_max, grid,
                             progress, f"{spec.name} seed {s}", max_steps=cfg.max_steps)
            res["online"] = np.full((n_maps, len(grid)), np.nan)
            res.pop("cum_steps")
            results[s] = res
        for s in seeds:
            results[s]["seconds"] = np.array((time.perf_counter() - t0) / len(seeds))
        return results

    run_maps = np.tile(np.arange(n_maps), len(seeds))
    run_seeds = np.repeat(seeds, n_maps)
    q_init = None
    offsets = np.zeros(len(run_maps), dtype=np.int64)
    before = None
    if spec.source is not None:
        n = cfg.hybrid_n if spec.scoring == "rollout" else cfg.hybrid_exact_n
        q_init = np.zeros((len(run_maps), model.n_states, 4))
        before_s, before_r = (np.zeros((len(run_maps), len(grid))) for _ in range(2))
        for i, s in enumerate(seeds):
            tables = _search_tables(prior, spec.source, n, s, model.n_states)
            rows = slice(i * n_maps, (i + 1) * n_maps)
            if spec.scoring == "rollout":
                res = run_search(model, tables, s, cfg.search_episodes, (n,), 0, grid, max_steps=cfg.max_steps)
                q_init[rows] = tables[res["chosen"][:, 0]]
                offsets[rows] = res["search_steps"][:, 0]
                before_s[rows], before_r[rows] = res["success"], res["shaped"]
            else:
                exact = evaluate_greedy(model, tables, "sparse", cfg.max_steps, cross=True)  # [M, N]
                q_init[rows] = tables[np.argmax(exact, axis=1)]
        before = (before_s, before_r)
    prior_term = None
    if spec.term == "l2":
        target = np.asarray(prior.mean_table, dtype=np.float64)
        prior_term = PriorTerm(lambda q: l2_gradient(q, target), spec.mode, spec.beta, None, spec.warmup,
                               spec.refresh_every)
    elif spec.term == "mix":
        prior_term = PriorTerm(prior_grad_fn(prior, cfg.loss), spec.mode, spec.beta, spec.max_step, spec.warmup,
                               spec.refresh_every)
    elif spec.term == "disc":
        from gan_transfer.prior import PolicyGAN

        d_prior = prior if spec.discriminator == "trained" else PolicyGAN.untrained_like(prior, seed=1234)
        prior_term = PriorTerm(prior_grad_fn(d_prior, cfg.loss), spec.mode, spec.beta, spec.max_step, spec.warmup,
                               spec.refresh_every)
    previous_threads = torch.get_num_threads()
    torch.set_num_threads(int(torch_threads))
    try:
        res = run_lockstep(model, run_maps, run_seeds, cfg.timesteps, cfg.eval_every, max_steps=cfg.max_steps,
                           reward="sparse", q_init=q_init, prior=prior_term, progress=progress,
                           progress_desc=spec.name, **_q_settings(spec, cfg.timesteps))
    finally:
        torch.set_num_threads(previous_threads)
    success, shaped, online = res.success, res.shaped, res.online
    if before is not None and spec.scoring == "rollout":
        success = _shift_curve(grid, before[0], success, offsets, cfg.eval_every)
        shaped = _shift_curve(grid, before[1], shaped, offsets, cfg.eval_every)
        online = _shift_curve(grid, np.zeros_like(online), online, offsets, cfg.eval_every)
    seconds = (time.perf_counter() - t0) / len(seeds)
    for i, s in enumerate(seeds):
        rows = slice(i * n_maps, (i + 1) * n_maps)
        results[s] = {
            "success": success[rows], "shaped": shaped[rows], "online": online[rows],
            "episodes": res.episodes[rows], "search_steps": offsets[rows],
            "nonfinite": np.isin(np.arange(rows.start, rows.stop), res.extra["nonfinite_runs"]),
            "prior_step_max": np.array(res.prior_step_max), "seconds": np.array(seconds),
        }
    return results


def _ray_run_method(*args: Any, **kwargs: Any) -> dict[int, dict[str, np.ndarray]]:
    return run_method(*args, **kwargs)


# ------------------------------------------------------------------------------- the runner
def resolve_prior(prior: Any) -> Any:
    """A PolicyGAN from ``"default"``, a path, or a PolicyGAN."""
    from gan_transfer.prior import PolicyGAN, load_prior

    if isinstance(prior, PolicyGAN):
        return prior
    return load_prior(prior)


def resolve_mixture_prior(prior: Any) -> Any:
    """A :class:`~gan_transfer.prior.mixture.MixturePrior` from a checkpoint path, or the object itself."""
    from gan_transfer.prior.mixture import MixturePrior, load_mixture_prior

    return prior if isinstance(prior, MixturePrior) else load_mixture_prior(prior)


def held_out_maps(prior: Any, n_maps: int | None, seed: int = 0) -> list[tuple[str, ...]]:
    """The held-out maps of the prior's split (a fixed random subset of ``n_maps`` if given).

    The prior's checkpoint lists its test maps; if it does not, its split is rebuilt from
    ``all_valid_maps`` with the split seed and test fraction its metadata records. A prior whose
    training maps overlap these maps is refused.
    """
    from gan_transfer.prior import check_disjoint

    if prior.test_map_ids:
        test = sorted(prior.test_map_ids)
    else:
        info = prior.dataset_info or {}
        split_seed = info.get("split_seed")
        if split_seed is None:
            raise ValueError("the prior records neither its test maps nor its split seed; cannot pick held-out maps")
        frac = float(info.get("test_fraction", 0.2))
        _, test_maps = split_maps(all_valid_maps(prior.size), frac, int(split_seed))
        test = [map_id(m) for m in test_maps]
    check_disjoint(prior, test)
    if n_maps is not None:
        if n_maps < 1:
            raise ValueError(f"n_maps is {n_maps}; expected at least 1")
        if n_maps < len(test):
            pick = np.sort(np.random.default_rng(seed).choice(len(test), n_maps, replace=False))
            test = [test[i] for i in pick]
    return [as_map(t) for t in test]


def _prior_id(prior: Any) -> str:
    """A content hash of the prior: its tensors (weights, BatchNorm statistics, mean table, split) and
    Q scale, so that bit-identical priors loaded from different paths share their results."""
    h = hashlib.sha256(json.dumps({"q_scale": prior.q_scale, "size": prior.size}, sort_keys=True).encode())
    tensors = prior.to_tensors()
    for k in sorted(tensors):
        h.update(k.encode())
        h.update(tensors[k].numpy().tobytes())
    return h.hexdigest()[:16]


def run_benchmark(
    preset: str | Preset = "quick",
    out: str | os.PathLike | None = None,
    prior: Any = "default",
    executor: str = "process",
    methods: Sequence[str] | None = None,
    seeds: int | None = None,
    n_maps: int | None = None,
    timesteps: int | None = None,
    eval_every: int | None = None,
    progress: bool = True,
    report: bool = True,
    torch_threads: int = 1,
    mixture_prior: Any = None,
    device: str | None = None,
    address: str | None = None,
) -> BenchmarkResult:
    """Run (or resume) a benchmark and write its results folder.

    :param preset: ``"quick"``, ``"standard"``, ``"thesis"`` or a :class:`Preset`.
    :param out: results folder (default ``runs/benchmark/<preset>``); existing results of the same
        configuration are reused, a damaged one is recomputed (with a warning naming it), and results of
        another configuration are refused. The folder is checked before any work.
    :param prior: ``"default"`` (shipped prior), a checkpoint path, or a PolicyGAN.
    :param executor: ``"process"`` (the jobs run in this process) or ``"ray"`` (one Ray task per method x
        seed). ``"local"``, the old name of ``"process"``, is accepted with a ``DeprecationWarning``.
    :param methods: override the preset's method list.
    :param seeds: override the number of seeds.
    :param n_maps: override the number of test maps.
    :param timesteps: override the learning budget.
    :param eval_every: override the evaluation interval.
    :param progress: show progress bars.
    :param report: write the CSV, Markdown report and plots (otherwise only the per-run files).
    :param torch_threads: torch threads per job for the discriminator's gradient (see :func:`run_method`).
    :param mixture_prior: a :class:`~gan_transfer.prior.mixture.MixturePrior` or its checkpoint, trained on the
        same split; its methods (``MIXTURE_METHODS``) are added to the preset's unless ``methods`` is given.
    :param device: torch device of the discriminator's gradient (``"cpu"``, ``"cuda[:i]"``, ``"auto"``;
        default: where the prior was loaded, the CPU).
    :param address: Ray cluster address (``executor="ray"`` only; ``None``: an initialised Ray, else
        ``RAY_ADDRESS``, else a new local Ray). One that does not answer fails within a minute
        (:func:`gan_transfer.distributed.init_ray`).
    :return: a :class:`BenchmarkResult`.
    """
    executor = resolve_executor(executor, address, legacy_local=True)
    if isinstance(preset, str):
        if preset not in PRESETS:
            raise ValueError(f"unknown preset {preset!r}; expected one of {tuple(PRESETS)}")
        preset = PRESETS[preset]
    overrides = {k: v for k, v in (("seeds", seeds), ("n_maps", n_maps), ("timesteps", timesteps),
                                   ("eval_every", eval_every)) if v is not None}
    if methods is not None:
        overrides["methods"] = tuple(methods)
    elif mixture_prior is not None:
        overrides["methods"] = tuple(preset.methods) + tuple(m for m in MIXTURE_METHODS if m not in preset.methods)
    preset = replace(preset, **overrides)
    if mixture_prior is None and any(m in MIXTURE_METHODS for m in preset.methods):
        raise ValueError(f"methods {[m for m in preset.methods if m in MIXTURE_METHODS]} need a mixture prior "
                         "(mixture_prior= / --mixture-prior)")
    if device is not None:
        from gan_transfer.prior.device import resolve_device

        device = resolve_device(device)
    unknown = [m for m in preset.methods if m not in METHOD_SPECS]
    if unknown:
        raise ValueError(f"unknown methods {unknown}; expected names from {tuple(METHOD_SPECS)}")
    if "vanilla" not in preset.methods:
        raise ValueError("the method list must include 'vanilla': every comparison is against it")
    if int(torch_threads) < 1:
        raise ValueError(f"torch_threads is {torch_threads}; expected at least 1")
    if preset.seeds < 1:
        raise ValueError(f"seeds is {preset.seeds}; expected at least 1")
    if preset.timesteps < 1 or preset.eval_every < 1 or preset.timesteps % preset.eval_every:
        raise ValueError(f"timesteps ({preset.timesteps}) must be a positive multiple of eval_every "
                         f"({preset.eval_every})")
    if min(preset.search_ns) < 1:
        raise ValueError(f"search sample sizes must be positive, got {preset.search_ns}")
    out = Path(out) if out is not None else Path("runs") / "benchmark" / preset.name
    check_output_dir(out, "benchmark results folder")
    check_output_dir(out / "runs", "the results folder's runs/ folder")
    if executor == "ray":
        check_ray_address(address)  # a dead cluster address fails here, before the prior is even loaded
    t0 = time.perf_counter()
    prior = resolve_prior(prior)
    if device is not None:
        prior.to(device)
    if preset.map_size is not None and prior.size != preset.map_size:
        raise ValueError(f"preset {preset.name!r} is for {preset.map_size}x{preset.map_size} maps, but the prior is "
                         f"for {prior.size}x{prior.size}; pass --prior with a {preset.map_size}x{preset.map_size} one")
    maps = held_out_maps(prior, preset.n_maps)
    prior.check_fits(len(maps[0]) ** 2)
    ids = [map_id(m) for m in maps]
    mixture = None
    if mixture_prior is not None:
        from gan_transfer.prior import check_disjoint

        mixture = resolve_mixture_prior(mixture_prior)
        mixture.check_fits(prior.n_states)
        check_disjoint(mixture, ids)
    run_dir = out / "runs"
    run_dir.mkdir(parents=True, exist_ok=True)
    from gan_transfer.dataset.build import default_max_steps

    cfg = JobConfig(preset.timesteps, preset.eval_every, tuple(preset.search_ns), preset.search_episodes,
                    preset.search_exact_max, preset.hybrid_n, preset.hybrid_exact_n,
                    max_steps=default_max_steps(prior.size))
    pid = _prior_id(prior)
    mid = _prior_id(mixture) if mixture is not None else None
    seed_list = list(range(preset.seeds))

    todo: list[tuple[MethodSpec, list[int], str]] = []
    reused: list[tuple[str, int]] = []
    for name in preset.methods:
        spec = METHOD_SPECS[name]
        chash = _config_hash(spec, cfg, ids, mid if name in MIXTURE_METHODS else pid)
        missing = []
        for s in seed_list:
            path = run_dir / f"{name}__seed{s}.npz"
            if not path.exists():
                missing.append(s)
                continue
            try:
                stored = read_result(path)
            except ValueError as err:
                # a file cut short by a crash of an older version, or damaged on disk: recompute it
                warnings.warn(f"{err}; recomputing it", RuntimeWarning, stacklevel=2)
                missing.append(s)
                continue
            if str(stored["config_hash"]) != chash:
                raise ValueError(f"{path} was made with another configuration (maps, prior, budget or "
                                 "method settings); use another --out folder or delete it")
            reused.append((name, s))
        if missing:
            todo.append((spec, missing, chash))

    computed: list[tuple[str, int]] = []

    def save(spec: MethodSpec, chash: str, per_seed: dict[int, dict[str, np.ndarray]]) -> None:
        for s, arrays in per_seed.items():
            _atomic_save_npz(run_dir / f"{spec.name}__seed{s}.npz", config_hash=np.array(chash),
                             map_ids=np.array(ids), grid=np.arange(cfg.timesteps // cfg.eval_every + 1)
                             * cfg.eval_every, **arrays)
            computed.append((spec.name, s))

    if executor == "ray" and todo:
        started_here = init_ray(address)  # a dead address fails within a minute, before any work
        import ray

        try:
            remote = ray.remote(_ray_run_method)
            prior_ref = ray.put(prior)
            mix_ref = ray.put(mixture) if mixture is not None else None
            # one task per (method, seed): a cluster spreads them; results do not depend on the split
            futures = {remote.remote(spec, maps, [s], cfg, mix_ref if spec.name in MIXTURE_METHODS else prior_ref,
                                     False, torch_threads): (spec, chash)
                       for spec, missing, chash in todo for s in missing}
            pending = list(futures)
            while pending:
                ready, pending = ray.wait(pending, num_returns=1)
                spec, chash = futures[ready[0]]
                save(spec, chash, ray.get(ready[0]))
        finally:
            if started_here:
                ray.shutdown()
    else:
        for spec, missing, chash in todo:
            job_prior = mixture if spec.name in MIXTURE_METHODS else prior
            save(spec, chash, run_method(spec, maps, missing, cfg, job_prior, progress=progress,
                                         torch_threads=torch_threads))

    config = {"preset": asdict(preset), "job": asdict(cfg), "prior_id": pid, "n_maps": len(maps),
              "prior_training": prior.training_info, "executor": executor, "address": address,
              "device": str(prior.device),
              "mixture_prior_id": mid, "mixture_training": None if mixture is None else mixture.training_info,
              "tuned": "nothing: every hyperparameter is the thesis's (author's code) or QLearning's default"}
    write_text_atomic(out / "config.json", json.dumps(config, indent=2, sort_keys=True, default=str) + "\n")
    seconds = time.perf_counter() - t0
    result = BenchmarkResult(out=out, report=out / "report.md", csv=out / "curves.csv", plots=[],
                             summary=out / "summary.csv", seconds=seconds, computed=computed, reused=reused)
    if report:
        from gan_transfer.benchmark.report import write_report

        data = load_results(out, preset.methods, seed_list, ids)
        opt = {"sparse": optimal_value(maps, "sparse", cfg.max_steps),
               "inverse_steps": optimal_value(maps, "inverse_steps", cfg.max_steps)}
        write_report(result, data, opt, preset, ids, config)
    return result


def load_results(out: Path, methods: Sequence[str], seeds: Sequence[int], ids: Sequence[str]) -> dict[str, dict]:
    """Stack the per-seed files of each method: ``{method: {key: [M, S, ...]}}`` plus ``grid``.

    :raises FileNotFoundError: a result file is missing.
    :raises ValueError: a result file is damaged or holds other maps (the message names it).
    """
    data: dict[str, dict] = {}
    for name in methods:
        per = []
        for s in seeds:
            path = Path(out) / "runs" / f"{name}__seed{s}.npz"
            if not path.is_file():
                raise FileNotFoundError(f"result file {str(path)!r} is missing; rerun the benchmark to compute it")
            arrays = read_result(path)
            if list(arrays["map_ids"]) != list(ids):
                raise ValueError(f"result file {str(path)!r} holds other maps than this run's")
            per.append(arrays)
        keys = [k for k in per[0] if k not in ("config_hash", "map_ids", "grid")]
        d = {k: np.stack([p[k] for p in per], axis=1) if np.ndim(per[0][k]) >= 1 else np.array([p[k] for p in per])
             for k in keys}
        d["grid"] = per[0]["grid"]
        data[name] = d
    return data


# ----------------------------------------------------------------------------- cross-check
def cross_check(
    maps: Sequence[Sequence[str]], seeds: Sequence[int], timesteps: int, eval_every: int,
    settings: str = "thesis", prior: Any = None, prior_update: str | None = None,
) -> dict[str, np.ndarray]:
    """Learn the same maps with the SB3 agents (one env each) and with the lockstep engine.

    :param settings: ``"thesis"`` or ``"tuned"`` Q-learning settings.
    :param prior: a PolicyGAN for ``prior_update`` (``GANQLearning``), else ``QLearning``.
    :param prior_update: ``None`` or ``"pair"`` / ``"row"`` / ``"whole"``.
    :return: ``{"grid", "sb3": [M, S, T], "lockstep": [M, S, T]}`` exact success curves.
    """
    import gymnasium as gym

    import gan_transfer  # noqa: F401  (registers the env)
    from gan_transfer.agents import GANQLearning, QLearning

    spec = METHOD_SPECS["vanilla" if settings == "thesis" else "vanilla_tuned"]
    if prior_update is not None:
        spec = replace(METHOD_SPECS[f"disc_{prior_update}"], q=spec.q)
    q = _q_settings(spec, timesteps)
    eps = q["epsilon"]
    agent_kw = {"learning_rate": q["learning_rate"], "gamma": q["gamma"], "failure_penalty": q["failure_penalty"]}
    if isinstance(eps, EpsilonSchedule):
        agent_kw.update(exploration_initial_eps=eps.start, exploration_final_eps=eps.end,
                        exploration_fraction=eps.fraction)
    else:
        agent_kw.update(exploration_initial_eps=eps, exploration_final_eps=eps, exploration_fraction=1.0)
    grid = np.arange(timesteps // eval_every + 1) * eval_every
    sb3 = np.zeros((len(maps), len(seeds), len(grid)))
    for i, rows in enumerate(maps):
        for j, s in enumerate(seeds):
            env = gym.make("RandomisedFrozenLake-v0", desc=list(rows), reward="sparse")
            if prior_update is None:
                agent = QLearning(env, seed=int(s), **agent_kw)
            else:
                agent = GANQLearning(env, prior=prior, prior_update=prior_update, prior_beta=spec.beta,
                                     prior_warmup_episodes=spec.warmup, prior_max_step=None, seed=int(s),
                                     **agent_kw)
            curve = sb3[i, j]
            curve[0] = evaluate_greedy([rows], agent.q_table.copy())[0]
            agent.learn(timesteps, callback=_eval_callback(rows, eval_every, curve))
    model = build_model(maps)
    run_maps = np.repeat(np.arange(len(maps)), len(seeds))
    run_seeds = np.tile(np.asarray(seeds), len(maps))
    term = None
    if prior_update is not None:
        term = PriorTerm(prior_grad_fn(prior), prior_update, spec.beta, None, spec.warmup)
    res = run_lockstep(model, run_maps, run_seeds, timesteps, eval_every, prior=term, **q)
    return {"grid": grid, "sb3": sb3, "lockstep": res.success.reshape(len(maps), len(seeds), len(grid))}


def _eval_callback(rows: Sequence[str], every: int, curve: np.ndarray):
    """An SB3 callback that fills ``curve[k]`` with the exact success of the greedy table at k * every steps."""
    from stable_baselines3.common.callbacks import BaseCallback

    class EvalEvery(BaseCallback):
        def _on_step(self) -> bool:
            if self.num_timesteps % every == 0 and self.num_timesteps // every < len(curve):
                curve[self.num_timesteps // every] = evaluate_greedy([rows], self.model.q_table.copy())[0]
            return True

    return EvalEvery()


def tensorboard_example(
    prior: Any, rows: Sequence[str], log_dir: str | os.PathLike, timesteps: int = 20_000, seed: int = 0
) -> Path:
    """Train one ``GANQLearning`` agent (pair update) on a held-out map with a TensorBoard log.

    :param prior: the PolicyGAN.
    :param rows: the map.
    :param log_dir: TensorBoard folder.
    :param timesteps: training budget.
    :param seed: the agent's seed.
    :return: the folder of the run's event file.
    """
    import gymnasium as gym

    import gan_transfer  # noqa: F401  (registers the env)
    from gan_transfer.agents import GANQLearning

    env = gym.make("RandomisedFrozenLake-v0", desc=list(rows), reward="sparse")
    agent = GANQLearning(env, prior=prior, prior_update="pair", tensorboard_log=str(log_dir), seed=int(seed))
    agent.learn(int(timesteps), tb_log_name="demo_gan_pair")
    return Path(agent.logger.get_dir() or log_dir)
