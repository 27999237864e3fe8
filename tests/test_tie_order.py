"""The planner rows' order among tied actions: what each order picks, and that today's order changes nothing."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from gan_transfer.benchmark import families as fb
from gan_transfer.engine import KnowledgeTracking, ModelBasedPlanner, run_lockstep
from gan_transfer.engine.belief_planner import BeliefPlanner
from gan_transfer.engine.family_posterior import ExactPosteriorPlanner
from gan_transfer.engine.tie_order import TieOrder, forward_action
from gan_transfer.families.minigrid import FORWARD
from gan_transfer.families.registry import get_family
from gan_transfer.ties import TIE_RTOL, prefer_ties, settle_ties

FAMILY = "SimpleCrossingS9N3"


def test_prefer_ties_picks_the_preferred_tied_action_and_keeps_the_rest():
    q = np.array([[[0.5, 0.5, 0.5], [0.2, 0.9, 0.9], [0.7, 0.1, 0.3], [0.0, 0.0, 0.0]]])
    out = prefer_ties(q, np.array([1, 2, 0]))  # forward (2) first, then left, then right
    np.testing.assert_array_equal(np.argmax(out, axis=-1), [[2, 2, 0, 2]])
    np.testing.assert_array_equal(out.max(axis=-1), q.max(axis=-1))  # the planners' warm start is unchanged
    np.testing.assert_array_equal(out[0, 2], q[0, 2])  # no tie: the state is left as it was
    assert np.abs(out - q).max() < 1e-7  # no real gap is made
    # a later settle keeps the choice (the others lie beyond the tolerance), including on an all-zero state
    np.testing.assert_array_equal(np.argmax(settle_ties(out), axis=-1), np.argmax(out, axis=-1))
    # equal ranks keep the first index, and values a few ulps apart count as tied
    near = np.array([[1.0, 1.0 - 0.1 * TIE_RTOL, 0.3]])
    assert np.argmax(prefer_ties(near, np.array([0, 0, 0]))) == 0
    assert np.argmax(prefer_ties(near, np.array([1, 0, 2]))) == 1


def _tables(ties: str, seeds: list[int], layouts: list, runs: list[int]) -> np.ndarray:
    family = get_family(FAMILY)
    res = run_lockstep(layouts, runs, seeds, 10, 10, epsilon=0.05, td=False, family=family,
                       components=[KnowledgeTracking(), ModelBasedPlanner(ties=ties)])
    return res.q_tables


def test_forward_first_moves_forward_on_every_tie_and_changes_nothing_else():
    layouts = get_family(FAMILY).layout_set(9, "test", 2)
    first, forward = _tables("first", [0, 0], layouts, [0, 1]), _tables("forward", [0, 0], layouts, [0, 1])
    best = first.max(axis=-1)
    tied_forward = first[..., FORWARD] == best  # the first order's tables are settled: ties are exactly equal
    chosen = np.argmax(forward, axis=-1)
    assert tied_forward.any() and (np.argmax(first, axis=-1)[tied_forward] != FORWARD).any()  # the order matters
    assert (chosen[tied_forward] == FORWARD).all()
    np.testing.assert_array_equal(chosen[~tied_forward], np.argmax(first, axis=-1)[~tied_forward])
    np.testing.assert_allclose(forward, first, rtol=0, atol=1e-7)


def test_random_order_follows_the_run_not_its_batch():
    layouts = get_family(FAMILY).layout_set(9, "test", 2)
    together = _tables("random", [0, 1], [layouts[0]], [0, 0])
    alone = _tables("random", [1], [layouts[0]], [0])
    np.testing.assert_array_equal(together[1], alone[0])  # its seed and layout decide, not its batch-mates
    np.testing.assert_array_equal(_tables("random", [0, 1], [layouts[0]], [0, 0]), together)  # deterministic
    assert (np.argmax(together[0], axis=-1) != np.argmax(together[1], axis=-1)).any()  # two seeds, two orders


def test_every_planner_takes_the_order():
    family = get_family(FAMILY)
    layouts = family.layout_set(9, "test", 1)
    tables = {}
    for ties in ("first", "forward"):
        res = run_lockstep(layouts, [0], [0], 10, 10, epsilon=0.05, td=False, family=family,
                           components=[KnowledgeTracking(), ExactPosteriorPlanner(ties=ties)])
        tables[ties] = res.q_tables
    tied = tables["first"][..., FORWARD] == tables["first"].max(axis=-1)
    assert tied.any() and (np.argmax(tables["forward"], axis=-1)[tied] == FORWARD).all()
    assert isinstance(ExactPosteriorPlanner(ties="random").ties, TieOrder)
    with pytest.raises(ValueError, match="ties is 'sideways'"):
        BeliefPlanner(lambda codes: codes, (), ties="sideways")


def test_todays_order_keeps_every_hash_and_another_order_changes_it():
    family = get_family(FAMILY)
    grid, ids = fb.evaluation_grid(100), ["x"]
    base = fb.FAMILY_ROWS["model_based"]
    assert "ties" not in base.settings()  # the published hashes are computed without it
    assert fb.config_hash(family, replace(base, ties="first"), 100, grid, ids) == \
        fb.config_hash(family, base, 100, grid, ids)
    hashes = {fb.config_hash(family, replace(base, ties=t), 100, grid, ids) for t in ("first", "forward", "random")}
    assert len(hashes) == 3
    assert fb.FAMILY_ROWS[fb.FORWARD_YARDSTICK].settings() == {**base.settings(), "ties": "forward"}
    with pytest.raises(ValueError, match="learns"):
        replace(fb.FAMILY_ROWS["vanilla"], ties="forward")
    with pytest.raises(ValueError, match="ties is 'up'"):
        replace(base, ties="up")


def test_forward_needs_a_forward_action_before_any_work(tmp_path):
    assert forward_action(get_family(FAMILY)) == FORWARD
    with pytest.raises(ValueError, match="row 'model_based_forward': ties 'forward' needs a family with a forward"):
        fb.run_families(out=tmp_path, families=["FrozenLake"], sizes=[4], n_layouts=1, seeds=1, timesteps=100,
                        rows=("model_based", fb.FORWARD_YARDSTICK))
    assert not (tmp_path / "FrozenLake_4").exists()
    example = dict(next(e for e in fb.FAMILIES_PRESET.entries if ":" in e.family).skip)
    assert fb.FORWARD_YARDSTICK in example  # the preset leaves it out of the example family, saying why
