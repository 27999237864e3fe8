"""Global search on the lockstep engine's streams: the best of N tables per map, scored by rollouts or exactly.

Rollout scoring plays greedy episodes of every table on the map and counts their timesteps (the curve
of a search row is the best table found so far); exact scoring uses the known model and costs no
timesteps (the thesis's accounting). Each (map, table) pair draws from its own counter stream, so a
table's score does not depend on how many others are scored.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from gan_transfer.engine import run_key, stream_uniforms
from gan_transfer.envs.model import MapModel, build_model, evaluate_greedy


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


def best_first(scores: np.ndarray) -> np.ndarray:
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
        best = best_first(scores)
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


def shift_curve(grid: np.ndarray, before: np.ndarray, learn: np.ndarray, offset: np.ndarray,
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
