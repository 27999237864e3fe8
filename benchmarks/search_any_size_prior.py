"""The any-size conditional prior's settings, searched on validation maps only, with the rule fixed in advance.

Candidates: each trained prior (its l1 weight) x the exploration of ``cond_pull`` (``QLearning``'s
epsilon 1 -> 0.05 over half the budget, or a constant 0.05 as the model-based yardstick) x the pull's
step (0.05, the 4x4 prior's choice, or 0.2). Every candidate re-queries only after new knowledge
(``requery_on_change``). Each runs at the ``scale`` benchmark's budgets of the training-range sizes
4x4 (50k), 6x6 (50k) and 8x8 (100k) on validation maps (4x4: a fixed subset of the 4x4-only prior's
validation maps; larger: the first maps of the generator's validation seed range that no candidate
prior trained on), 2 seeds.

Rule (fixed before the search ran): the score of a run is its regret over 0-budget divided by the
budget (the mean shortfall of exact greedy success from the map's optimum over the run, in [0, 1]);
the candidate with the lowest mean score over every (size, map, seed) wins, unless an earlier
candidate in the listed order (smaller l1 weight index first, then epsilon schedule, then pull step)
is within noise of it (a paired 95 % bootstrap interval of the difference that contains 0), in which
case the first such candidate wins.

``python benchmarks/search_any_size_prior.py --priors l1w1000=runs/grid/l1_1000,l1w100=runs/grid/l1_100
--out benchmarks/results/any_size_search`` writes ``record.json`` (every candidate's score and interval,
the maps, the command) and every run's curves (``runs/<candidate>__size<n>.npz``, with the seconds it took),
resuming from those (files of the first search, before the l1-weight-100 prior was added, hold no time).
"""

from __future__ import annotations

import argparse
import json
import shlex
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from gan_transfer.benchmark.methods import JobConfig, run_method
from gan_transfer.benchmark.metrics import bootstrap_difference, bootstrap_mean, cumulative_regret
from gan_transfer.benchmark.specs import METHOD_SPECS
from gan_transfer.benchmark.tune_q import validation_maps
from gan_transfer.dataset.safe_npz import NpzReader
from gan_transfer.envs.map_sets import map_set
from gan_transfer.envs.maps import map_id
from gan_transfer.envs.model import default_max_steps, optimal_value
from gan_transfer.outputs import atomic_write, write_text_atomic
from gan_transfer.prior.registry import load_any_prior

SIZES = {4: 50_000, 6: 50_000, 8: 100_000}
EVAL_EVERY = {4: 1000, 6: 2500, 8: 2500}
EPSILONS = {"eps_tuned": (), "eps_005": (("exploration_initial_eps", 0.05), ("exploration_final_eps", 0.05),
                                         ("exploration_fraction", 1.0))}
PULLS = (0.05, 0.2)
N_MAPS, SEEDS = 10, (0, 1)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--priors", required=True, help="name=path,... in the rule's order")
    p.add_argument("--out", required=True)
    args = p.parse_args(argv)
    out = Path(args.out)
    (out / "runs").mkdir(parents=True, exist_ok=True)
    priors = dict(item.split("=", 1) for item in args.priors.split(","))
    only_4x4 = load_any_prior("conditional_4x4")
    base = METHOD_SPECS["cond_pull"]
    cands = [(f"{pn}__{en}__pull{b}", pn, replace(base, q_overrides=ov, proposal_beta=b, requery_on_change=True))
             for pn in priors for en, ov in EPSILONS.items() for b in PULLS]
    # above 4x4: the first maps of the validation seed range that no candidate prior trained on (fresh draws
    # collide with training draws, about 4 % on 6x6)
    trained = set().union(*(load_any_prior(path).train_map_ids for path in priors.values()))
    maps = {n: validation_maps(n, N_MAPS, only_4x4)[0] if n == 4 else
            map_set(n, "validation", N_MAPS, exclude=trained) for n in SIZES}
    scores: dict[str, list[np.ndarray]] = {c[0]: [] for c in cands}
    seconds: dict[str, float] = {}
    for name, pname, spec in cands:
        seconds[name] = 0.0
        for n, budget in SIZES.items():
            prior = load_any_prior(priors[pname], expected_n_states=n * n)
            train = set(prior.train_map_ids)
            if any(map_id(m) in train for m in maps[n]):
                raise SystemExit(f"a validation map of size {n} is a training map of {pname}")
            path = out / "runs" / f"{name}__size{n}.npz"
            cfg = JobConfig(budget, EVAL_EVERY[n], (1,), 1, 1, 1, 1, max_steps=default_max_steps(n))
            if path.is_file():  # a finished run: its curves and the time it took when it ran
                with NpzReader(path, max_bytes=1 << 28) as f:  # bounded and never unpickled
                    success, grid = f.read("success"), f.read("grid")
                    took = float(f.read("seconds")) if "seconds" in f.names else float("nan")
            else:
                t0 = time.perf_counter()
                res = run_method(spec, maps[n], list(SEEDS), cfg, prior)
                took = time.perf_counter() - t0
                success = np.stack([res[s]["success"] for s in SEEDS], axis=1)  # [M, S, T]
                grid = cfg.grid
                arrays = {"success": success, "grid": grid, "maps": np.array([map_id(m) for m in maps[n]]),
                          "seconds": np.array(took)}
                atomic_write(path, lambda fh, a=arrays: np.savez(fh, **a))
            seconds[name] += took
            opt = optimal_value(maps[n], "sparse", default_max_steps(n))
            regret = cumulative_regret(grid, success, opt) * 1000.0 / budget  # [M, S], mean shortfall
            scores[name].append(regret)
        seconds[name] = round(seconds[name], 1) if np.isfinite(seconds[name]) else None  # None: not recorded
        print(f"{name}: score {np.mean(np.concatenate(scores[name])):.4f} ({seconds[name]} s)", flush=True)
    flat = {k: np.concatenate(v, axis=0) for k, v in scores.items()}
    means = {k: float(v.mean()) for k, v in flat.items()}
    best = min(means, key=means.get)
    winner = best
    for name, _, _ in cands:
        iv = bootstrap_difference(flat[name], flat[best], n_boot=2000, rng=0)
        if name == best or (iv.low <= 0.0 <= iv.high):
            winner = name
            break
    record = {
        "what": "the any-size conditional prior (its l1 weight) and cond_pull's exploration and pull step, searched on "
                "validation maps only",
        "rule": __doc__.split("Rule (fixed before the search ran): ")[1].split("\n\n")[0].replace("\n", " "),
        "sizes_budgets": {str(n): b for n, b in SIZES.items()}, "seeds": list(SEEDS),
        "maps": {str(n): [map_id(m) for m in maps[n]] for n in SIZES},
        "priors": priors,
        "candidates": [{"name": name, "prior": pn, "q_overrides": [list(x) for x in spec.q_overrides],
                        "proposal_beta": spec.proposal_beta, "requery_on_change": True,
                        "score": round(means[name], 6),
                        "interval": [round(bootstrap_mean(flat[name], n_boot=2000, rng=0).low, 6),
                                     round(bootstrap_mean(flat[name], n_boot=2000, rng=0).high, 6)],
                        "score_by_size": {str(n): round(float(s.mean()), 6) for n, s in zip(SIZES, scores[name])},
                        "seconds": seconds[name]} for name, pn, spec in cands],
        "lowest": best, "chosen": winner,
        "command": "python benchmarks/search_any_size_prior.py " + " ".join(shlex.quote(a) for a in
                                                                             (argv or sys.argv[1:])),
    }
    write_text_atomic(out / "record.json", json.dumps(record, indent=2) + "\n")
    print(f"lowest {best}; chosen {winner}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
