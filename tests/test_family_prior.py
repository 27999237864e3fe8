"""The task-family layout prior: belief, planner on the belief, checkpoint round trip and refusals."""

from __future__ import annotations

import json

import numpy as np
import pytest

from gan_transfer.engine import KnowledgeTracking, ModelBasedPlanner, run_lockstep
from gan_transfer.engine.belief_planner import BeliefPlanner, plan_on_belief
from gan_transfer.families.exact import optimal_q_tables
from gan_transfer.families.registry import get_family
from gan_transfer.families.sampling import layout_knowledge
from gan_transfer.prior.family_prior import load_family_prior
from gan_transfer.prior.family_train import family_sets, train_family_prior

TINY = dict(n_train=6, n_validation=2, masks_per_layout=4, widths=(4, 6), depth=2, epochs=2, batch_size=16)


@pytest.fixture(scope="module")
def gap_prior():
    return train_family_prior(get_family("LavaGapS5"), **TINY)


@pytest.fixture(scope="module")
def crossing_prior():
    return train_family_prior(get_family("LavaCrossingS9N1"), **TINY)


def test_belief_is_a_distribution_per_cell_and_certain_on_known_cells(crossing_prior):
    family = get_family("LavaCrossingS9N1")
    codes = family.knowledge(9, 3).codes.copy()
    codes[1, 20] = 2  # a known lava cell
    belief = crossing_prior.belief(codes)
    assert belief.shape == (3, 81, len(crossing_prior.classes))
    np.testing.assert_allclose(belief.sum(axis=-1), 1.0, atol=1e-12)
    assert belief.min() >= 0
    lava = crossing_prior.classes.index("lava")
    assert belief[1, 20, lava] == 1.0
    assert crossing_prior.classes == ("floor", "lava")  # walls and the goal are never unknown in S9N1


def test_records_training_and_validation_ids_and_never_the_test_set(crossing_prior):
    family = get_family("LavaCrossingS9N1")
    meta = crossing_prior.metadata
    train, validation = family_sets(family, 9, TINY["n_train"], TINY["n_validation"])
    assert meta["train_layout_ids"]["9"] == ["".join(x) for x in train]
    assert meta["validation_layout_ids"]["9"] == ["".join(x) for x in validation]
    assert not set(meta["train_layout_ids"]["9"]) & set(meta["validation_layout_ids"]["9"])
    assert {c["width"] for c in meta["selection"]["candidates"]} == {4, 6}
    best = min(meta["selection"]["candidates"], key=lambda c: c["validation_log_loss"])
    assert meta["width"] == best["width"] == meta["selection"]["chosen_width"]


def test_same_seed_same_network():
    family = get_family("LavaGapS5")
    a = train_family_prior(family, **{**TINY, "widths": (4,)})
    b = train_family_prior(family, **{**TINY, "widths": (4,)})
    for key, value in a.network.state_dict().items():
        assert np.array_equal(value.numpy(), b.network.state_dict()[key].numpy())


def test_checkpoint_round_trip(tmp_path, gap_prior):
    gap_prior.save(tmp_path / "p")
    loaded = load_family_prior(tmp_path / "p", get_family("LavaGapS5"))
    codes = get_family("LavaGapS5").knowledge(5, 2).codes
    np.testing.assert_array_equal(loaded.belief(codes), gap_prior.belief(codes))
    assert loaded.metadata["train_layout_ids"] == gap_prior.metadata["train_layout_ids"]


def test_wrong_family_and_size_are_errors_naming_both(tmp_path, gap_prior):
    gap_prior.save(tmp_path / "p")
    with pytest.raises(ValueError, match="'LavaGapS5'.*'LavaCrossingS9N1'"):
        load_family_prior(tmp_path / "p", get_family("LavaCrossingS9N1"))
    with pytest.raises(ValueError, match="serves sizes \\[5\\]; size 9"):
        gap_prior.belief(get_family("LavaCrossingS9N1").knowledge(9).codes)
    with pytest.raises(ValueError, match="'LavaGapS5'.*'FrozenLake'"):
        gap_prior.check_family(get_family("FrozenLake"))


def test_crafted_checkpoints_are_refused_before_allocation(tmp_path, gap_prior):
    stem = tmp_path / "p"
    _, meta_path = gap_prior.save(stem)
    meta = json.loads(meta_path.read_text())
    meta["width"] = 10**6
    meta_path.write_text(json.dumps(meta))
    with pytest.raises(ValueError, match="width"):
        load_family_prior(stem)
    meta["width"] = gap_prior.metadata["width"] + 1  # a valid architecture the file does not hold
    meta_path.write_text(json.dumps(meta))
    with pytest.raises(ValueError, match="tensor"):
        load_family_prior(stem)
    meta["format"] = "something else"
    meta_path.write_text(json.dumps(meta))
    with pytest.raises(ValueError, match="not a task-family prior"):
        load_family_prior(stem)


def test_plan_on_a_one_hot_belief_is_the_exact_plan():
    family = get_family("LavaCrossingS9N2")
    layout = family.layout_set(9, "train", 1)[0]
    truth = layout_knowledge(family, [layout])[0]
    classes = ("floor", "wall", "lava")
    known = family.knowledge(9).codes[0].copy()
    rng = np.random.default_rng(0)
    seen = rng.random(81) < 0.4
    known[seen] = truth[seen]
    # belief: unknown cells free -> the yardstick's plan on the assumed layout
    free = np.eye(3)[np.zeros(81, dtype=int)]
    model = family.exact_model([family.assumed_layout(known, 9)])
    expected = optimal_q_tables(model, 0.99, tol=1e-10, stationary_reward=True)[0]
    got = plan_on_belief(family, 9, known, free, classes)
    np.testing.assert_allclose(got[~model.terminal[0]], expected[~model.terminal[0]], atol=1e-6)
    # belief: the truth -> the plan on the true layout
    exact = np.eye(3)[np.array([{0: 0, 1: 1, 2: 2, 3: 0}[c] for c in truth])]
    model = family.exact_model([layout])
    expected = optimal_q_tables(model, 0.99, tol=1e-10, stationary_reward=True)[0]
    got = plan_on_belief(family, 9, family.knowledge(9).codes[0], exact, classes)
    np.testing.assert_allclose(got[~model.terminal[0]], expected[~model.terminal[0]], atol=1e-6)


def test_bad_belief_is_refused():
    family = get_family("LavaGapS5")
    codes = family.knowledge(5).codes[0]
    with pytest.raises(ValueError, match="belief has shape"):
        plan_on_belief(family, 5, codes, np.ones((25, 3)) / 3, ("floor", "lava"))
    with pytest.raises(ValueError, match="summing to 1"):
        plan_on_belief(family, 5, codes, np.ones((25, 2)), ("floor", "lava"))


def test_belief_planner_in_the_engine_reaches_the_goal(gap_prior):
    family = get_family("LavaGapS5")
    layouts = family.all_layouts(5)
    kw = dict(gamma=0.99, epsilon=0.05, td=False, family=family)
    prior = run_lockstep(layouts, [0, 1, 2], [0, 0, 0], 400, 100,
                         components=[KnowledgeTracking(), BeliefPlanner(gap_prior.belief, gap_prior.classes)], **kw)
    yard = run_lockstep(layouts, [0, 1, 2], [0, 0, 0], 400, 100,
                        components=[KnowledgeTracking(), ModelBasedPlanner()], **kw)
    assert prior.success.shape == yard.success.shape
    assert np.all(prior.success[:, -1] == 1.0)  # three small layouts: both planners solve them within 400 steps
    assert np.all(prior.extra["belief_plans"] >= 1)


def test_command_line_checks_before_work_and_never_overwrites(tmp_path, capsys):
    from gan_transfer.cli import main

    args = ["train-family-prior", "--family", "LavaGapS5", "--n-train", "3", "--n-validation", "1",
            "--masks-per-layout", "2", "--widths", "4", "--depth", "1", "--epochs", "1"]
    out = tmp_path / "p"
    assert main([*args, "--out", str(out), "--epochs", "0"]) == 2
    assert "epochs" in capsys.readouterr().err and not out.exists()
    assert main([*args, "--out", "gan_transfer/prior/pretrained"]) == 2
    assert "--publish" in capsys.readouterr().err
    assert main([*args, "--out", str(out)]) == 0
    meta = json.loads((out / "family_LavaGapS5.json").read_text())
    assert meta["training"]["command"].startswith("gan-transfer train-family-prior --family LavaGapS5")
    assert main([*args, "--out", str(out)]) == 2
    assert "--overwrite" in capsys.readouterr().err
    load_family_prior(out / "family_LavaGapS5", get_family("LavaGapS5"))


def test_plan_on_the_true_layouts_belief_is_its_q_star_on_frozen_lake():
    family = get_family("FrozenLake")
    layout = family.layout_set(8, "train", 1)[0]
    truth = layout_knowledge(family, [layout])[0]
    belief = np.eye(2)[np.where(truth == 1, 1, 0)]  # frozen, hole (the start and goal are frozen-like: known)
    codes = family.knowledge(8).codes[0]
    model = family.exact_model([layout])
    expected = optimal_q_tables(model, 0.99, tol=1e-12, stationary_reward=True)[0]
    got = plan_on_belief(family, 8, codes, belief, ("frozen", "hole"), tol=1e-12)
    np.testing.assert_allclose(got[~model.terminal[0]], expected[~model.terminal[0]], atol=1e-8)


def test_the_env_names_its_family_and_a_prior_of_another_is_refused(tmp_path, gap_prior):
    import gymnasium as gym

    from gan_transfer.families.registration import register_envs
    from gan_transfer.prior.family_shipped import family_of_env, resolve_family_prior, shipped_family_priors

    register_envs()
    env = gym.make("gan_transfer/LavaCrossingS9N1-v0", layout_seed=0)
    assert family_of_env(env) == "LavaCrossingS9N1"
    gap_prior.save(tmp_path / "gap")
    with pytest.raises(ValueError, match="trained on task family 'LavaGapS5'.*of task family 'LavaCrossingS9N1'"):
        resolve_family_prior(tmp_path / "gap", family_of_env(env))
    assert resolve_family_prior(tmp_path / "gap", "LavaGapS5").family_name == "LavaGapS5"
    assert "LavaGapS5" not in shipped_family_priors()
    with pytest.raises(ValueError, match="no shipped layout prior for task family 'LavaGapS5'"):
        resolve_family_prior("conditional", "LavaGapS5")
    with pytest.raises(ValueError, match="needs the env's family"):
        resolve_family_prior("conditional", None)


def test_every_shipped_family_prior_loads_and_serves_its_family():
    from gan_transfer.prior.family_shipped import resolve_family_prior, shipped_family_priors

    shipped = shipped_family_priors()
    assert {"LavaCrossingS9N2", "SimpleCrossingS9N2"} <= set(shipped)
    for name in shipped:
        prior = resolve_family_prior("conditional", name)
        family = get_family(name)
        prior.check_family(family, family.sizes[0])
        meta = prior.metadata
        assert meta["training"]["command"].startswith(f"gan-transfer train-family-prior --family {name} ")
        assert meta["train_layout_ids"] and meta["validation_layout_ids"] and meta["selection"]["candidates"]
        held_out = {"".join(x) for x in family.layout_set(family.sizes[0], "test", 20)}
        assert not held_out & set(meta["train_layout_ids"][str(family.sizes[0])])
        belief = prior.belief(family.knowledge(family.sizes[0], 2).codes)
        np.testing.assert_allclose(belief.sum(axis=-1), 1.0, atol=1e-12)
