"""GANQLearning on a task family's env: the family's layout prior, planned on (the families benchmark's prior row)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from stable_baselines3.common.callbacks import BaseCallback

from gan_transfer import GANQLearning
from gan_transfer.agents import family_conditional as fc
from gan_transfer.engine import KnowledgeTracking, run_lockstep
from gan_transfer.engine.belief_planner import BeliefPlanner, plan_on_belief
from gan_transfer.families import exact
from gan_transfer.families.registration import register_envs
from gan_transfer.families.registry import get_family
from gan_transfer.prior.family_shipped import resolve_family_prior, shipped_family_priors

FAMILY = "SimpleCrossingS9N2"


@pytest.fixture(scope="module")
def test_layout() -> tuple[tuple[str, ...], int]:
    """The family's first held-out test layout and the seed that draws it."""
    family = get_family(FAMILY)
    layout = family.layout_set(9, "test", 1)[0]
    return layout, family.seed_of(layout)


def make_env(seed: int, name: str = FAMILY) -> gym.Env:
    register_envs()
    return gym.make(f"gan_transfer/{name}-v0", layout_seed=seed)


def exact_success(family_name: str, layout: tuple[str, ...] | str, q: np.ndarray) -> float:
    model = get_family(family_name).exact_model([layout])
    return float(exact.evaluate_greedy(model, q[None]).success[0])


def test_the_one_liner_takes_the_shipped_prior_with_the_rows_defaults(test_layout) -> None:
    layout, seed = test_layout
    model = GANQLearning(make_env(seed), prior="conditional", seed=0)
    hp = model.hyperparameters()
    assert (hp["family"], hp["td"], hp["init"], hp["prior"]) == (FAMILY, False, "plan", "conditional")
    assert (hp["gamma"], hp["exploration_initial_eps"], hp["exploration_final_eps"]) == (0.99, 0.05, 0.05)
    assert "learning_rate" not in hp and model.family_plans == 1
    # the table it starts from is the plan on the shipped prior's belief under the family's initial knowledge
    family, prior = get_family(FAMILY), resolve_family_prior("conditional", FAMILY)
    codes = family.knowledge(9, 1).codes
    np.testing.assert_array_equal(model.knowledge, codes[0])
    expected = plan_on_belief(family, 9, codes[0], prior.belief(codes)[0], prior.classes, 0.99)
    np.testing.assert_allclose(model.q_table, expected)


def test_the_agent_solves_a_test_layout_within_a_few_hundred_steps_as_the_engine_row_does(test_layout) -> None:
    layout, seed = test_layout
    family, prior = get_family(FAMILY), resolve_family_prior("conditional", FAMILY)
    best = float(exact.optimal_value(family.exact_model([layout]), "success")[0])
    model = GANQLearning(make_env(seed), prior="conditional", seed=0).learn(400)
    assert exact_success(FAMILY, layout, model.q_table) == best == 1.0
    assert model.family_plans > 1 and (model.knowledge != family.knowledge(9, 1).codes[0]).any()
    row = run_lockstep([layout], [0], [0], 400, 400, gamma=0.99, epsilon=0.05, td=False, family=family,
                       components=[KnowledgeTracking(), BeliefPlanner(prior.belief, prior.classes, gamma=0.99)])
    assert row.success[0, -1] == best


def test_a_path_prior_is_the_same_as_the_shipped_name(test_layout) -> None:
    _, seed = test_layout
    path = shipped_family_priors()[FAMILY]
    by_path = GANQLearning(make_env(seed), prior=str(path), seed=0)
    by_name = GANQLearning(make_env(seed), prior="conditional", seed=0)
    assert by_path.hyperparameters()["prior_id"] == by_name.hyperparameters()["prior_id"]
    assert by_path.hyperparameters()["prior"] == str(path)
    np.testing.assert_array_equal(by_path.q_table, by_name.q_table)


def test_a_prior_of_another_family_is_refused_naming_both(test_layout) -> None:
    _, seed = test_layout
    other = shipped_family_priors()["LavaCrossingS9N2"]
    with pytest.raises(ValueError, match=f"trained on task family 'LavaCrossingS9N2'.*of task family '{FAMILY}'"):
        GANQLearning(make_env(seed), prior=other)


def test_a_family_without_a_shipped_prior_is_refused_naming_it() -> None:
    with pytest.raises(ValueError, match="no shipped layout prior for task family 'LavaCrossingS9N1'; shipped: "):
        GANQLearning(make_env(0, "LavaCrossingS9N1"), prior="conditional")


@pytest.mark.parametrize("kwargs, match", [
    ({"prior": "default"}, "takes its layout prior.*got 'default'"),
    ({"prior": "conditional", "learning_rate": 0.5}, r"no TD update: \['learning_rate'\] do not apply"),
    ({"prior": "conditional", "failure_penalty": 0.01}, r"\['failure_penalty'\] do not apply"),
    ({"prior": "conditional", "prior_update": "pair"}, "prior_update='pair'.*do not apply"),
    ({"prior": "conditional", "init": "global_search"}, "init='global_search'.*do not apply"),
])
def test_settings_that_do_not_apply_to_a_family_prior_are_refused(test_layout, kwargs, match) -> None:
    with pytest.raises(ValueError, match=match):
        GANQLearning(make_env(test_layout[1]), **kwargs)


def test_an_env_with_three_actions_and_no_family_is_refused_with_a_clear_error() -> None:
    pytest.importorskip("minigrid")
    from gan_transfer.families.minigrid_env import MiniGridTask

    # the tabular wrapper made by hand on MiniGrid's own env: no id of ours, no family attribute
    bare = MiniGridTask(gym.make("MiniGrid-LavaCrossingS9N2-v0").unwrapped, layout_seed=3)
    with pytest.raises(ValueError, match="3 actions and names no task family.*use QLearning here"):
        GANQLearning(bare, prior="conditional")


def test_save_and_load_keep_the_knowledge_the_plan_and_the_next_steps(test_layout, tmp_path) -> None:
    _, seed = test_layout
    model = GANQLearning(make_env(seed), prior="conditional", seed=3).learn(150)
    model.save(tmp_path / "agent.zip")
    loaded = GANQLearning.load(tmp_path / "agent.zip", env=make_env(seed))
    np.testing.assert_array_equal(loaded.q_table, model.q_table)
    np.testing.assert_array_equal(loaded.knowledge, model.knowledge)
    assert loaded.family_plans == model.family_plans and loaded.hyperparameters() == model.hyperparameters()
    bare = GANQLearning.load(tmp_path / "agent.zip")  # a registered family: found from the prior's name
    action, _ = bare.predict(np.array([40]), deterministic=True)
    assert action.tolist() == [int(np.argmax(model.q_table[40]))]
    # both go on alike (same generator state, same knowledge, same plan)
    model.learn(150, reset_num_timesteps=False)
    loaded.learn(150, reset_num_timesteps=False)
    np.testing.assert_array_equal(loaded.q_table, model.q_table)
    np.testing.assert_array_equal(loaded.knowledge, model.knowledge)


def test_a_zip_loaded_on_an_env_of_another_family_is_refused(test_layout, tmp_path) -> None:
    model = GANQLearning(make_env(test_layout[1]), prior="conditional", seed=0)
    model.save(tmp_path / "agent.zip")
    with pytest.raises(ValueError, match=f"prior of task family '{FAMILY}'; the env is of task family "
                                         "'LavaCrossingS9N2'"):
        GANQLearning.load(tmp_path / "agent.zip", env=make_env(3, "LavaCrossingS9N2"))


def test_stored_knowledge_outside_the_familys_codes_is_refused() -> None:
    import torch as th

    family, prior = get_family(FAMILY), resolve_family_prior("conditional", FAMILY)
    stored = fc.initial_tensors(family, 9)
    stored["knowledge"][5] = 9
    with pytest.raises(ValueError, match=r"stored knowledge holds codes outside 0\.\.4"):
        fc.FamilyPlanner(family, 9, prior, stored, np.zeros((324, 3)), 0.99, fc.PlanRecord())
    stored = {"knowledge": th.zeros(80, dtype=th.int8), "planned": th.zeros(81, dtype=th.int8)}
    with pytest.raises(ValueError, match=r"shape \(80,\).*needs \(81,\) int8"):
        fc.FamilyPlanner(family, 9, prior, stored, np.zeros((324, 3)), 0.99, fc.PlanRecord())


def test_damaged_prior_tensors_are_refused_before_anything_is_built() -> None:
    prior = resolve_family_prior("conditional", FAMILY)
    tensors = fc.prior_tensors(prior)
    name = sorted(tensors)[0]
    tensors[name] = tensors[name].flatten()[:-1]
    with pytest.raises(ValueError, match=f"tensor '{name}' has shape"):
        fc.prior_from_tensors(tensors, prior.metadata, "the agent's layout prior")


def test_same_seed_same_table_and_another_seed_another_run(test_layout) -> None:
    _, seed = test_layout
    runs = [GANQLearning(make_env(seed), prior="conditional", seed=s).learn(300) for s in (5, 5, 6)]
    np.testing.assert_array_equal(runs[0].q_table, runs[1].q_table)
    np.testing.assert_array_equal(runs[0].knowledge, runs[1].knowledge)
    assert runs[0]._rng.bit_generator.state != runs[2]._rng.bit_generator.state


def test_sb3_callbacks_run_and_can_stop_training(test_layout) -> None:
    class StopAt(BaseCallback):
        def __init__(self) -> None:
            super().__init__()
            self.calls = 0

        def _on_step(self) -> bool:
            self.calls += 1
            assert "new_obs" in self.locals and "infos" in self.locals
            return self.calls < 50

    callback = StopAt()
    model = GANQLearning(make_env(test_layout[1]), prior="conditional", seed=0).learn(500, callback=callback)
    assert callback.calls == 50 and model.num_timesteps == 50


def test_tensorboard_learn_evaluates_with_the_familys_exact_model(test_layout, tmp_path) -> None:
    pytest.importorskip("tensorboard")
    layout, seed = test_layout
    model = GANQLearning(make_env(seed), prior="conditional", seed=0, tensorboard_log=str(tmp_path), eval_freq=100)
    model.learn(300)
    steps = [step for step, _ in model.exact_evaluations]
    assert steps == [0, 100, 200, 300]
    last = model.exact_evaluations[-1][1]
    assert last["eval/exact_success"] == exact_success(FAMILY, layout, model.q_table)
    assert any(p.name.startswith("events") for p in tmp_path.rglob("*"))


def test_the_example_family_env_takes_its_prior_by_path(tmp_path) -> None:
    from gan_transfer.families.loader import load_family_file

    family = load_family_file("examples/clustered_lake.py:ClusteredLake")
    layout = family.layout_set(6, "test", 1)[0]
    env = family.make_env(layout)
    assert fc.env_family(env) is family
    model = GANQLearning(env, prior="examples/family_ClusteredLake", seed=0)
    assert model.hyperparameters()["family"] == "ClusteredLake" and model.q_table.shape == (36, 4)
    with pytest.raises(ValueError, match="no shipped layout prior for task family 'ClusteredLake'"):
        GANQLearning(env, prior="conditional")
    model.learn(200)
    model.save(tmp_path / "lake.zip")
    loaded = GANQLearning.load(tmp_path / "lake.zip", env=family.make_env(layout))
    np.testing.assert_array_equal(loaded.q_table, model.q_table)
    with pytest.raises(ValueError, match="task family 'ClusteredLake', which is not registered"):
        GANQLearning.load(tmp_path / "lake.zip")


def test_frozen_lake_envs_keep_their_priors() -> None:
    env = get_family("FrozenLake").make_env(("SFFF", "FHFH", "FFFH", "HFFG"))
    assert fc.env_family(env).name == "FrozenLake"
    model = GANQLearning(env, prior="conditional", seed=0)
    assert model.hyperparameters()["prior_format"] != "gan_transfer.family_prior" and model.family_plans == 0
