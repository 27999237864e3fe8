"""The knowledge tracker learns tiles only from transitions: a hole on termination without reward, not truncation."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import gan_transfer  # noqa: F401
from gan_transfer.envs.knowledge import (
    FROZEN,
    GOAL,
    HOLE,
    UNKNOWN,
    KnowledgeTracker,
    check_knowledge,
    one_hot,
    unknown_knowledge,
)
from gan_transfer.prior.conditional_gan import true_codes

MAP = ("SFFF", "FHFH", "FFFH", "HFFG")


def test_initial_assumptions():
    k = KnowledgeTracker(16, n_runs=2)
    assert k.codes.shape == (2, 16)
    assert np.all(k.codes[:, 0] == FROZEN) and np.all(k.codes[:, 15] == GOAL)
    assert np.all(k.codes[:, 1:15] == UNKNOWN)
    k2 = KnowledgeTracker(16, assume_goal=False, start=None)
    assert np.all(k2.codes == UNKNOWN)


def test_rules_termination_truncation_goal():
    k = KnowledgeTracker(16, n_runs=3, assume_goal=False)
    # run 0 falls in a hole (terminated, no reward); run 1 is truncated at a state; run 2 reaches G
    changed = k.observe([4, 2, 14], [5, 3, 15], [0.0, 0.0, 1.0], [True, False, True])
    assert changed.all()
    assert k.codes[0, 5] == HOLE and k.codes[0, 4] == FROZEN
    assert k.codes[1, 3] == FROZEN and k.codes[1, 2] == FROZEN  # truncation is not termination
    assert k.codes[2, 15] == GOAL and k.codes[2, 14] == FROZEN
    # nothing new: no change reported
    assert not k.observe([4], [5], [0.0], [True], runs=[0])[0]


def test_subset_of_runs_and_validation():
    k = KnowledgeTracker(16, n_runs=4)
    k.observe([0, 0], [1, 4], [0.0, 0.0], [False, True], runs=[1, 3])
    assert k.codes[1, 1] == FROZEN and k.codes[3, 4] == HOLE
    assert k.codes[0, 1] == UNKNOWN and k.codes[2, 4] == UNKNOWN
    with pytest.raises(ValueError, match="one entry per run"):
        k.observe([0], [1, 2], [0.0], [False], runs=[0])
    with pytest.raises(ValueError, match="n_runs"):
        KnowledgeTracker(16, n_runs=0)
    k.reset([3])
    assert k.codes[3, 4] == UNKNOWN and k.codes[3, 15] == GOAL


def test_tracker_on_real_env_never_contradicts_the_map():
    """An agent acting at random in the real env learns only true tile types, never reading the map."""
    env = gym.make("RandomisedFrozenLake-v0", desc=list(MAP), reward="sparse")
    rng = np.random.default_rng(0)
    k = KnowledgeTracker(16)
    obs, _ = env.reset(seed=0)
    for _ in range(3000):
        a = int(rng.integers(4))
        nxt, r, term, trunc, _ = env.step(a)
        k.observe([obs], [nxt], [r], [term])
        obs = nxt
        if term or trunc:
            obs, _ = env.reset()
    truth = true_codes([MAP])[0]
    known = k.codes[0] != UNKNOWN
    assert np.all(k.codes[0][known] == truth[known])
    assert np.sum(known) >= 12  # a random walker reaches most tiles of this map in 3,000 steps
    assert k.assumed_map(0)[1][1] == "H"
    assert k.known_fraction()[0] == known.mean()


def test_assumed_map_unknown_is_frozen():
    k = KnowledgeTracker(16)
    assert k.assumed_map() == ("SFFF", "FFFF", "FFFF", "FFFG")
    k.observe([0], [4], [0.0], [True])
    assert k.assumed_map() == ("SFFF", "HFFF", "FFFF", "FFFG")
    with pytest.raises(ValueError, match="goal is not known"):
        KnowledgeTracker(16, assume_goal=False).assumed_map()


def test_encodings():
    codes = np.array([0, 1, 2, 3] * 4, dtype=np.int8)
    oh = one_hot(codes)
    assert oh.shape == (16, 4) and np.all(oh.sum(-1) == 1) and np.all(np.argmax(oh, -1) == codes)
    assert np.array_equal(check_knowledge(codes, 16), oh)
    assert np.array_equal(check_knowledge(oh, 16), oh)
    assert np.all(unknown_knowledge(16, 3) == UNKNOWN)
    with pytest.raises(ValueError, match="0..3"):
        one_hot(np.array([4]))
    with pytest.raises(ValueError, match="exactly one 1"):
        check_knowledge(np.zeros((16, 4)), 16)
    with pytest.raises(ValueError, match="shape"):
        check_knowledge(np.zeros(7, dtype=np.int8), 16)
