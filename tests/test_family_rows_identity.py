"""The lockstep engine's results pinned: every families row and the FrozenLake paths, on small cases.

What is exact on every CPU is compared exactly: the episode counts, the timesteps, the integer outputs and each
final table's greedy actions (planners' ties are settled by the package's tie rule, :mod:`gan_transfer.ties`, so
no action rests on the last bit of a solve). Floats (Q values, exact evaluation numbers, shaped returns) come from
linear solves and BLAS products whose last bits depend on the CPU's kernel, and are compared within
:data:`RTOL`/:data:`ATOL`. The reference is ``tests/data/identity_reference.npz``; it was recorded from the code
before the engine's per-step cost was cut, then re-recorded once when the tie rule came in (the cases the rule
does not touch gave the old bit-for-bit digests on the recording machine). ``python
tests/test_family_rows_identity.py --record`` re-records it (only when the algorithm is meant to change);
bit-for-bit checks for a refactor on one machine: ``python benchmarks/check_bit_identity.py``.
"""

from __future__ import annotations

import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from gan_transfer.benchmark.families import (
    EXAMPLE_FAMILY,
    FAMILY_ROWS,
    GridEvaluation,
    evaluation_grid,
    held_out_layouts,
    resolve_family,
    run_row,
)
from gan_transfer.engine import (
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
from gan_transfer.engine.belief_planner import BeliefPlanner
from gan_transfer.families.registry import get_family

MAPS = [("SFFF", "FHFH", "FFFH", "HFFG"), ("SFFF", "FFFF", "FFFF", "FFFG"), ("SFHF", "FFFF", "HFFH", "FHFG")]
MAPS8 = [("SFFFFFFF", "FFFFFFFF", "FFFHFFFF", "FFFFFHFF", "FFFHFFFF", "FHHFFFHF", "FHFFHFHF", "FFFHFFFG")]
#: the families rows pinned (named, not read from FAMILY_ROWS: a new row has no digest yet)
ROWS = ("vanilla", "optimistic", "ucb", "model_based", "psrl", "posterior_planner")
#: (family, size, layouts, seeds, budget) of the families cases
FAMILY_CASES = {"lava": ("LavaCrossingS9N2", 9, 3, (0, 1), 1500), "lake": (EXAMPLE_FAMILY, 6, 2, (0, 1), 600)}


#: float tolerance: float64 solves and sums differ by ~1e-15 relative across BLAS kernels
RTOL, ATOL = 1e-9, 1e-12
REFERENCE = Path(__file__).resolve().parent / "data" / "identity_reference.npz"
Arrays = dict[str, np.ndarray]


def _result_arrays(res: Any, **more: Any) -> Arrays:
    out = {"timesteps": res.timesteps, "success": res.success, "shaped": res.shaped, "online": res.online,
           "episodes": res.episodes, "q_tables": res.q_tables, "greedy": np.argmax(res.q_tables, axis=-1),
           "prior": np.array([res.prior_calls, res.prior_step_max])}
    out.update({f"extra_{k}": np.asarray(res.extra[k]) for k in sorted(res.extra) if k != "nonfinite_runs"})
    out.update(more)
    return {k: np.asarray(v) for k, v in out.items()}


def _family_row(case: str, row: str) -> Arrays:
    name, size, n, seeds, budget = FAMILY_CASES[case]
    family = resolve_family(name)
    layouts = held_out_layouts(family, size, n)
    out = run_row(family, FAMILY_ROWS[row], layouts, list(seeds), evaluation_grid(budget))
    return {f"{k}_{s}": np.asarray(out[s][k]) for s in seeds for k in ("success", "returns", "episodes")}


def _family_engine(case: str, row: str) -> Arrays:
    """A planner row through the engine itself: its tables, episode counts and outputs (``known`` included)."""
    from gan_transfer.engine.family_posterior import FamilyPosteriorSampling, PosteriorMeanPlanner

    planner = {"model_based": lambda: ModelBasedPlanner(gamma=0.99), "psrl": lambda: FamilyPosteriorSampling(0.99),
               "posterior_planner": lambda: PosteriorMeanPlanner(0.99, n_draws=32)}[row]()
    name, size, n, seeds, budget = FAMILY_CASES[case]
    family = resolve_family(name)
    layouts = held_out_layouts(family, size, n)
    res = run_lockstep(layouts, np.tile(np.arange(n), len(seeds)), np.repeat(seeds, n), budget, budget // 3,
                       gamma=0.99, epsilon=0.1, td=False, components=[KnowledgeTracking(), planner], family=family)
    return _result_arrays(res)


def _belief_row() -> Arrays:
    family = get_family("LavaCrossingS9N2")
    layouts = held_out_layouts(family, 9, 3)
    grid = evaluation_grid(1000)
    evaluation = GridEvaluation(grid)

    def belief(codes: np.ndarray) -> np.ndarray:  # known lava nearby raises a cell's lava belief: not constant
        lava = (codes == 2).mean(axis=1, keepdims=True)
        p = np.stack(np.broadcast_arrays(0.7 - 0.5 * lava, 0.2 + 0 * lava, 0.1 + 0.5 * lava), axis=-1)
        return np.broadcast_to(p, codes.shape + (3,)).copy()

    planner = BeliefPlanner(belief, ("floor", "wall", "lava"), gamma=0.99)
    res = run_lockstep(layouts, np.tile(np.arange(3), 2), np.repeat([0, 1], 3), 1000, 1000, gamma=0.99,
                       epsilon=0.1, td=False, components=[KnowledgeTracking(), planner, evaluation], family=family)
    return _result_arrays(res, eval_success=evaluation.success, eval_returns=evaluation.returns)


def _maps(**kwargs: Any) -> Callable[[], Arrays]:
    def run() -> Arrays:
        rest = dict(kwargs)
        maps, timesteps = rest.pop("maps", MAPS), rest.pop("timesteps", 2000)
        n = len(maps)
        res = run_lockstep(maps, np.tile(np.arange(n), 2), np.repeat([0, 7], n), timesteps, 500, **rest)
        return _result_arrays(res)
    return run


def _propose(codes: np.ndarray, seed: int, previous: np.ndarray | None) -> np.ndarray:
    """A deterministic stand-in for a conditional prior's proposal: known holes low, the rest by the seed."""
    base = np.random.default_rng(seed % 2**32).random((1, codes.shape[1], 4))
    return np.where((codes == 1)[..., None], -0.5, base) + (0.0 if previous is None else 0.1 * previous)


def _pulled() -> Arrays:
    pull = ProposalPull(_propose, beta=0.1, mode="pair", requery_every=2, requery_on_change=True)
    term = PriorTerm(lambda q, codes: q - 0.3 * (codes[..., None] == 0), mode="row", beta=0.05, max_step=0.01,
                     warmup_episodes=1, refresh_every=3, condition=pull)
    return _maps(components=[KnowledgeTracking(), pull, term])()


def _frozen_lake_family() -> Arrays:
    family = get_family("FrozenLake")
    res = run_lockstep(MAPS, [0, 1, 2, 0], [0, 0, 0, 3], 2000, 500, epsilon=0.05, td=False,
                       components=[KnowledgeTracking(), ModelBasedPlanner()], family=family)
    q = run_lockstep(MAPS, [0, 1, 2, 0], [0, 0, 0, 3], 2000, 500, epsilon=0.1, family=family)
    planned, learnt = _result_arrays(res), _result_arrays(q)
    return {**{f"planner_{k}": v for k, v in planned.items()}, **{f"td_{k}": v for k, v in learnt.items()}}


#: each case's arrays
CASES: dict[str, Callable[[], Arrays]] = {
    **{f"{case}-{row}": (lambda c=case, r=row: _family_row(c, r)) for case in FAMILY_CASES for row in ROWS},
    **{f"{case}-{row}-engine": (lambda c=case, r=row: _family_engine(c, r)) for case in FAMILY_CASES
       for row in ("model_based", "psrl", "posterior_planner")},
    "lava-belief_planner": _belief_row,
    "maps-vanilla": _maps(),
    "maps-vanilla-8x8-schedule-penalty": lambda: _maps(maps=MAPS8, epsilon=EpsilonSchedule(1.0, 0.05, 0.5),
                                                       failure_penalty=0.01, learning_rate=0.5, gamma=0.99,
                                                       timesteps=3000)(),
    "maps-optimistic": _maps(q_init=1.0),
    "maps-ucb": lambda: _maps(epsilon=0.0, exploration=UCBExploration(0.5))(),
    "maps-model_based": lambda: _maps(epsilon=0.05, td=False, components=[KnowledgeTracking(),
                                                                           ModelBasedPlanner()])(),
    "maps-psrl": lambda: _maps(epsilon=0.05, td=False, components=[KnowledgeTracking(), PosteriorSampling()])(),
    "maps-l2": lambda: _maps(components=[l2_pull(np.full((16, 4), 0.3), "pair", 0.1, warmup_episodes=2)])(),
    "frozen_lake_family": _frozen_lake_family,
    "maps-proposal-conditioned-term": _pulled,
    "maps-prior-term-whole": lambda: _maps(components=[PriorTerm(lambda q: 0.1 * q, "whole", 0.1,
                                                                 warmup_episodes=3)])(),
}



#: the cases of a second or more (the example family's particle sampler behind every posterior draw)
SLOW = {"lake-posterior_planner", "lake-posterior_planner-engine"}


def compare(case: str, found: Arrays, reference: Arrays) -> list[str]:
    """Every difference of a case's arrays from the reference: names, dtypes, shapes, exact integers, floats."""
    lines = []
    for name in sorted(set(found) | set(reference)):
        if name not in found or name not in reference:
            lines.append(f"{case}/{name}: {'missing' if name not in found else 'not in the reference'}")
            continue
        a, b = found[name], reference[name]
        if a.dtype != b.dtype or a.shape != b.shape:
            lines.append(f"{case}/{name}: {a.dtype}{a.shape} against the reference's {b.dtype}{b.shape}")
        elif a.dtype.kind == "f":
            if not np.allclose(a, b, rtol=RTOL, atol=ATOL, equal_nan=True):
                worst = float(np.nanmax(np.abs(a - b))) if a.size else 0.0
                lines.append(f"{case}/{name}: floats differ beyond rtol {RTOL}, atol {ATOL} (largest {worst:.3g})")
        elif not np.array_equal(a, b):
            lines.append(f"{case}/{name}: {int(np.sum(a != b))} of {a.size} values differ")
    return lines


def load_reference() -> dict[str, Arrays]:
    """The recorded arrays, per case (read without pickles)."""
    out: dict[str, Arrays] = {}
    with np.load(REFERENCE, allow_pickle=False) as data:
        for key in data.files:
            case, name = key.split("/", 1)
            out.setdefault(case, {})[name] = data[key]
    return out


@pytest.fixture(scope="module")
def reference() -> dict[str, Arrays]:
    return load_reference()


@pytest.mark.parametrize("case", [pytest.param(c, marks=pytest.mark.slow) if c in SLOW else c for c in sorted(CASES)])
def test_results_match_the_recording(case: str, reference: dict[str, Arrays]) -> None:
    assert case in reference, f"no recorded arrays for {case}"
    assert compare(case, CASES[case](), reference[case]) == []


def test_compare_names_what_changed() -> None:
    base = {"episodes": np.array([3, 4]), "q": np.array([0.5, 0.25])}
    assert compare("c", base, base) == []
    assert compare("c", {**base, "q": base["q"] * (1 + 1e-12)}, base) == []  # a last-bit difference is tolerated
    assert compare("c", {**base, "q": base["q"] + 1e-6}, base) == ["c/q: floats differ beyond rtol 1e-09, atol "
                                                                    "1e-12 (largest 1e-06)"]
    assert compare("c", {**base, "episodes": np.array([3, 5])}, base) == ["c/episodes: 1 of 2 values differ"]
    assert compare("c", {"episodes": base["episodes"]}, base) == ["c/q: missing"]


def _record() -> None:
    arrays = {f"{case}/{name}": value for case in sorted(CASES) for name, value in CASES[case]().items()}
    REFERENCE.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(REFERENCE, **arrays)
    print(f"wrote {REFERENCE} ({len(CASES)} cases, {len(arrays)} arrays)")


if __name__ == "__main__":
    if sys.argv[1:] == ["--record"]:
        _record()
    else:
        recorded = load_reference()
        failed = [line for case in sorted(CASES) for line in compare(case, CASES[case](), recorded.get(case, {}))]
        print("\n".join(failed) or f"all {len(CASES)} cases match the recording")
        sys.exit(1 if failed else 0)
