"""The lockstep engine's results pinned bit for bit: every families row and the FrozenLake paths, on small cases.

The digests were recorded from the code before the engine's per-step cost was cut (the families benchmark's
planner rows; the two proposal and prior-term cases from that code too, added later); any change of a random draw,
its order, a Q table, an episode count or an evaluation number changes a digest. Run
``python tests/test_family_rows_identity.py`` to print the digests of the current code.

The evaluation numbers come from exact linear solves (LAPACK): another numpy build or CPU may round them
differently, so a digest mismatch on another machine is first to be checked against the code of the recording.
"""

from __future__ import annotations

import hashlib
import sys
from collections.abc import Callable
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


def _digest(*arrays: Any) -> str:
    h = hashlib.sha256()
    for a in arrays:
        a = np.ascontiguousarray(np.asarray(a))
        h.update(str((a.dtype.str, a.shape)).encode())
        h.update(a.tobytes())
    return h.hexdigest()[:20]


def _result_digest(res: Any, *more: Any) -> str:
    extra = [np.asarray(res.extra[k]) for k in sorted(res.extra) if k != "nonfinite_runs"]
    return _digest(res.timesteps, res.success, res.shaped, res.online, res.episodes, res.q_tables,
                   np.array([res.prior_calls, res.prior_step_max]), *extra, *more)


def _family_row(case: str, row: str) -> str:
    name, size, n, seeds, budget = FAMILY_CASES[case]
    family = resolve_family(name)
    layouts = held_out_layouts(family, size, n)
    out = run_row(family, FAMILY_ROWS[row], layouts, list(seeds), evaluation_grid(budget))
    return _digest(*[out[s][k] for s in seeds for k in ("success", "returns", "episodes")])


def _family_engine(case: str, row: str) -> str:
    """A planner row through the engine itself: its tables, episode counts and outputs (``known`` included)."""
    from gan_transfer.engine.family_posterior import FamilyPosteriorSampling, PosteriorMeanPlanner

    planner = {"model_based": lambda: ModelBasedPlanner(gamma=0.99), "psrl": lambda: FamilyPosteriorSampling(0.99),
               "posterior_planner": lambda: PosteriorMeanPlanner(0.99, n_draws=32)}[row]()
    name, size, n, seeds, budget = FAMILY_CASES[case]
    family = resolve_family(name)
    layouts = held_out_layouts(family, size, n)
    res = run_lockstep(layouts, np.tile(np.arange(n), len(seeds)), np.repeat(seeds, n), budget, budget // 3,
                       gamma=0.99, epsilon=0.1, td=False, components=[KnowledgeTracking(), planner], family=family)
    return _result_digest(res)


def _belief_row() -> str:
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
    return _result_digest(res, evaluation.success, evaluation.returns)


def _maps(**kwargs: Any) -> Callable[[], str]:
    def run() -> str:
        rest = dict(kwargs)
        maps, timesteps = rest.pop("maps", MAPS), rest.pop("timesteps", 2000)
        n = len(maps)
        res = run_lockstep(maps, np.tile(np.arange(n), 2), np.repeat([0, 7], n), timesteps, 500, **rest)
        return _result_digest(res)
    return run


def _propose(codes: np.ndarray, seed: int, previous: np.ndarray | None) -> np.ndarray:
    """A deterministic stand-in for a conditional prior's proposal: known holes low, the rest by the seed."""
    base = np.random.default_rng(seed % 2**32).random((1, codes.shape[1], 4))
    return np.where((codes == 1)[..., None], -0.5, base) + (0.0 if previous is None else 0.1 * previous)


def _pulled() -> str:
    pull = ProposalPull(_propose, beta=0.1, mode="pair", requery_every=2, requery_on_change=True)
    term = PriorTerm(lambda q, codes: q - 0.3 * (codes[..., None] == 0), mode="row", beta=0.05, max_step=0.01,
                     warmup_episodes=1, refresh_every=3, condition=pull)
    return _maps(components=[KnowledgeTracking(), pull, term])()


def _frozen_lake_family() -> str:
    family = get_family("FrozenLake")
    res = run_lockstep(MAPS, [0, 1, 2, 0], [0, 0, 0, 3], 2000, 500, epsilon=0.05, td=False,
                       components=[KnowledgeTracking(), ModelBasedPlanner()], family=family)
    q = run_lockstep(MAPS, [0, 1, 2, 0], [0, 0, 0, 3], 2000, 500, epsilon=0.1, family=family)
    return _result_digest(res) + _result_digest(q)


#: each case's digest, from the code before the per-step cost was cut
CASES: dict[str, Callable[[], str]] = {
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

RECORDED = {
    'frozen_lake_family': 'db744855bf0b08fc93bfae62a3b836522102f0e1',
    'lake-model_based': '8624dd6faf8ccf0aef24',
    'lake-model_based-engine': '43a3456b2de6f0fd568b',
    'lake-optimistic': 'c7c206bf383d0d62c0f4',
    'lake-posterior_planner': '3d14adffb3b602f0090b',
    'lake-posterior_planner-engine': 'f00ceebc8b52489f265a',
    'lake-psrl': 'edf832e2189c286a688d',
    'lake-psrl-engine': 'e36e588cd41e543c28ec',
    'lake-ucb': '0ed9584e28935443db0f',
    'lake-vanilla': 'fa4902c578779e0d628d',
    'lava-belief_planner': '1b53e158ebf536c447b9',
    'lava-model_based': '25aeaabcfc27147e084a',
    'lava-model_based-engine': 'd7b1db6e2d9d124d1e04',
    'lava-optimistic': '18474365bd40fff40d02',
    'lava-posterior_planner': '7bb51e4b8d8da4d67c56',
    'lava-posterior_planner-engine': 'bc5ca288563b25a42b45',
    'lava-psrl': '76dc53122993a144d2a3',
    'lava-psrl-engine': '13d0431d7187f1277442',
    'lava-ucb': '864a13e886e698af9de0',
    'lava-vanilla': '7967464eb04bdb266314',
    'maps-l2': '91158a86f04af73cafd6',
    'maps-model_based': '433d4d9ca883e829ce00',
    'maps-optimistic': '8b39bfb10e259ccf6bf2',
    'maps-psrl': 'dbf6319a02a841da3898',
    'maps-ucb': 'd0d52a4762a7c8c6fd90',
    'maps-vanilla': '0be47abb3f476556dda3',
    'maps-proposal-conditioned-term': '06a0461f1a73d69e8c00',
    'maps-prior-term-whole': '3f7a03191d5530e587c9',
    'maps-vanilla-8x8-schedule-penalty': 'd0c66d83ef6712819b6e',
}


#: the cases of a second or more (the example family's particle sampler behind every posterior draw)
SLOW = {"lake-posterior_planner", "lake-posterior_planner-engine"}


@pytest.mark.parametrize("case", [pytest.param(c, marks=pytest.mark.slow) if c in SLOW else c for c in sorted(CASES)])
def test_results_are_bit_identical_to_the_recording(case: str) -> None:
    assert case in RECORDED, f"no recorded digest for {case}"
    assert CASES[case]() == RECORDED[case]


def test_every_case_has_a_recording() -> None:
    assert set(RECORDED) == set(CASES)


if __name__ == "__main__":
    for name in sorted(CASES) if len(sys.argv) < 2 else sys.argv[1:]:
        print(f"    {name!r}: {CASES[name]()!r},", flush=True)
