"""Planners' knowledge states as training examples of the task-family prior, and the validation planning regret."""

from __future__ import annotations

import json

import numpy as np
import pytest

from gan_transfer.families.registry import get_family
from gan_transfer.families.sampling import layout_knowledge
from gan_transfer.prior.family_masks import planner_examples, planning_regret
from gan_transfer.prior.family_train import train_family_prior

TINY = dict(n_train=4, n_validation=2, masks_per_layout=2, widths=(4,), depth=1, epochs=1, batch_size=16,
            mask_max_timesteps=200)


def test_planner_states_are_what_the_planner_knew_and_start_from_the_frame():
    family = get_family("LavaCrossingS9N1")
    layouts = family.all_layouts(9)[:3]
    codes, truth = planner_examples(family, layouts, 2, seed=0, timesteps=400)
    unknown = len(family.knowledge_codes) - 1
    assert codes.shape == truth.shape and codes.shape[1] == 81
    known = codes != unknown
    assert np.array_equal(codes[known], truth[known])  # what it knows is the truth
    start = family.knowledge(9).codes[0]
    assert np.array_equal(codes[:6], np.repeat(start[None], 6, axis=0))  # every run's first state: the frame
    assert len(codes) <= 6 * (81 + 1)  # a state per learnt cell at most, and the start
    assert (known.sum(axis=1) > known[0].sum()).any()  # the planners learnt cells
    assert set(map(tuple, truth)) <= set(map(tuple, layout_knowledge(family, layouts).astype(np.int64)))


def test_planning_regret_of_the_true_layouts_belief_is_at_most_the_yardsticks():
    family = get_family("LavaCrossingS9N2")
    layout = family.layout_set(9, "validation", 1)
    truth = layout_knowledge(family, layout)[0]
    classes = ("floor", "wall", "lava")
    oracle = np.eye(3)[np.array([{0: 0, 1: 1, 2: 2, 3: 0}[c] for c in truth])]
    yard = planning_regret(family, layout, 3, seed=0, timesteps=400)
    best = planning_regret(family, layout, 3, 0, 400, lambda c: np.repeat(oracle[None], len(c), axis=0), classes)
    assert yard.shape == best.shape == (3,)
    assert np.all(best >= -1e-9) and best.mean() <= yard.mean() + 1e-12
    assert np.array_equal(yard, planning_regret(family, layout, 3, seed=0, timesteps=400))  # same seed, same runs


def test_selection_by_planning_regret_records_every_candidate_and_keeps_the_lowest():
    family = get_family("LavaGapS5")
    prior = train_family_prior(family, **TINY, planner_runs=1, refine_runs=1, refine_epochs=1,
                               select_by="planning_regret", validation_runs=2)
    sel = prior.metadata["selection"]
    assert [c["round"] for c in sel["candidates"]] == [1, 2] and sel["candidates"][1]["refine_masks"] > 0
    regrets = [c["validation_planning_regret"] for c in sel["candidates"]]
    assert sel["chosen_candidate"] == int(np.argmin(regrets)) and "planning regret" in sel["metric"]
    n_validation = len(prior.metadata["validation_layout_ids"]["5"])
    assert sel["validation_yardstick_regret"] >= 0 and sel["validation_runs"] == 2 * n_validation
    t = prior.metadata["training"]
    assert (t["planner_runs"], t["refine_runs"], t["refine_epochs"], t["select_by"]) == (1, 1, 1, "planning_regret")


@pytest.mark.parametrize("bad, match", [(dict(refine_runs=1), "refine_epochs"), (dict(select_by="loss"), "select_by"),
                                        (dict(planner_runs=-1), "planner_runs"),
                                        (dict(validation_runs=0), "validation_runs")])
def test_bad_settings_are_refused_before_work(bad, match):
    with pytest.raises(ValueError, match=match):
        train_family_prior(get_family("LavaGapS5"), **{**TINY, **bad})


def test_command_line_records_the_new_settings(tmp_path):
    from gan_transfer.cli import main

    out = tmp_path / "p"
    assert main(["train-family-prior", "--family", "LavaGapS5", "--out", str(out), "--n-train", "3",
                 "--n-validation", "1", "--masks-per-layout", "2", "--widths", "4", "--depth", "1", "--epochs", "1",
                 "--planner-runs", "1", "--select-by", "planning_regret", "--validation-runs", "1"]) == 0
    meta = json.loads((out / "family_LavaGapS5.json").read_text())
    assert meta["training"]["command"].endswith("--planner-runs 1 --select-by planning_regret --validation-runs 1")
    assert meta["training"]["select_by"] == "planning_regret"
