"""What a TensorBoard run of an agent holds with no callback: the exact evaluation at its own steps, the policy
image, and hparams that name only the settings in use (event files read back)."""

from __future__ import annotations

import io

import gymnasium as gym
import numpy as np
import pytest
from PIL import Image
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.env_util import make_vec_env
from tensorboard.backend.event_processing.event_accumulator import EventAccumulator
from tensorboard.plugins.hparams import plugin_data_pb2

import gan_transfer  # noqa: F401
from gan_transfer import GANQLearning, QLearning
from gan_transfer.benchmark.priors import prior_id
from gan_transfer.callbacks import auto_eval_freq, policy_image
from gan_transfer.callbacks.policy_image import LEGEND_WIDTH
from gan_transfer.envs.model import evaluate_greedy, optimal_value
from gan_transfer.envs.task import frozen_lake_task

EVAL_TAGS = ("eval/exact_success", "eval/exact_success_fraction")


def read_events(folder, n_files: int = 1) -> EventAccumulator:
    """Every event file of a run's folder (one per ``learn``), in order."""
    assert len(sorted(folder.rglob("events.out.tfevents.*"))) == n_files
    acc = EventAccumulator(str(folder), size_guidance={"scalars": 0, "images": 0, "tensors": 0})
    acc.Reload()
    return acc


def read_hparams(acc: EventAccumulator) -> dict:
    raw = acc.PluginTagToContent("hparams")["_hparams_/session_start_info"]
    info = plugin_data_pb2.HParamsPluginData.FromString(raw).session_start_info
    return {k: getattr(v, v.WhichOneof("kind")) for k, v in info.hparams.items()}


def decode(event) -> np.ndarray:
    return np.asarray(Image.open(io.BytesIO(event.encoded_image_string)).convert("RGB"))


class Snapshots(BaseCallback):
    """The table (and knowledge) at every ``every``-th timestep: what the agent's evaluation saw then."""

    def __init__(self, every: int) -> None:
        super().__init__()
        self.every = every
        self.tables: dict[int, np.ndarray] = {}
        self.knowledge: dict[int, np.ndarray | None] = {}

    def _on_step(self) -> bool:
        if self.num_timesteps % self.every == 0:
            self.tables[self.num_timesteps] = self.model.q_table.copy()
            known = getattr(self.model, "knowledge", None)
            self.knowledge[self.num_timesteps] = None if known is None else known.copy()
        return True


@pytest.fixture(scope="module")
def conditional_run(tmp_path_factory):
    """A default conditional agent on a 4x4 map, 3,000 steps, an evaluation every 500 steps."""
    folder = tmp_path_factory.mktemp("tb")
    env = gym.make("RandomisedFrozenLake-v0", size=4, map_seed=3)
    model = GANQLearning(env, prior="conditional", tensorboard_log=str(folder), eval_freq=500, seed=0)
    snapshots = Snapshots(500)
    model.learn(3000, callback=snapshots, tb_log_name="cond")
    return model, snapshots, read_events(folder / "cond_1"), frozen_lake_task(env)


def test_every_evaluation_is_at_its_step_with_the_exact_value(conditional_run):
    model, snapshots, acc, task = conditional_run
    steps = list(range(0, 3001, 500))
    best = optimal_value([task.map])[0]
    for tag in EVAL_TAGS:
        assert [e.step for e in acc.Scalars(tag)] == steps, tag  # none missing, none moved, no other step
    success = [e.value for e in acc.Scalars("eval/exact_success")]
    fraction = [e.value for e in acc.Scalars("eval/exact_success_fraction")]
    assert [t for t, _ in model.exact_evaluations] == steps
    np.testing.assert_allclose(success, [v["eval/exact_success"] for _, v in model.exact_evaluations], rtol=1e-6)
    for step in steps[1:]:  # recomputed from the table the agent held at that step
        direct = evaluate_greedy([task.map], snapshots.tables[step][None])[0]
        assert success[step // 500] == pytest.approx(direct, rel=1e-6, abs=1e-7)
        assert fraction[step // 500] == pytest.approx(direct / best, rel=1e-6, abs=1e-7)
    assert success[-1] > 0.5  # the conditional prior solves this map quickly


def test_the_policy_image_is_logged_with_each_evaluation(conditional_run):
    model, snapshots, acc, task = conditional_run
    images = acc.Images("policy/map")
    assert [e.step for e in images] == list(range(0, 3001, 500))
    for event in images[1:]:
        expected = policy_image(task.map, snapshots.tables[event.step], snapshots.knowledge[event.step])
        logged = decode(event)  # the map at the top left, its legend to the right
        assert logged.shape[1] == expected.shape[1] + LEGEND_WIDTH
        np.testing.assert_array_equal(logged[: expected.shape[0], : expected.shape[1]], expected)
    assert "qtable/heatmap" not in acc.Tags()["images"]  # the heatmap stays the callback's


def test_hparams_name_the_prior_and_the_real_start(conditional_run):
    model, _, acc, _ = conditional_run
    hp = read_hparams(acc)
    # TensorBoard stores a bool as a number
    assert hp == pytest.approx({k: float(v) if isinstance(v, bool) else v for k, v in model.hyperparameters().items()})
    assert hp["init"] == "proposal" and hp["prior"] == "conditional" and hp["conditional"] == 1.0
    assert hp["prior_id"] == prior_id(model.prior) and len(hp["prior_id"]) == 16
    assert hp["eval_freq"] == 500 and hp["prior_update"] == "none"
    # settings the agent does not use are not logged
    for unused in ("prior_beta", "prior_warmup_episodes", "prior_anneal_fraction", "n_samples", "search_episodes",
                   "l2_beta", "ucb_bonus", "q_init_value"):
        assert unused not in hp, unused
    metrics = plugin_data_pb2.HParamsPluginData.FromString(acc.PluginTagToContent("hparams")["_hparams_/experiment"])
    names = {m.name.tag for m in metrics.experiment.metric_infos}
    assert set(EVAL_TAGS) <= names


def test_hparams_of_each_kind_of_agent_hold_only_its_settings(tmp_path):
    env = gym.make("RandomisedFrozenLake-v0", size=4, map_seed=3)
    vanilla = QLearning(env).hyperparameters()
    assert vanilla["init"] == "zeros" and "ucb_bonus" not in vanilla and "l2_beta" not in vanilla
    assert vanilla["learning_rate"] == 0.1 and vanilla["eval_freq"] == auto_eval_freq(16)
    ucb = QLearning(env, exploration="ucb", q_init=1.0).hyperparameters()
    assert ucb["init"] == "value" and ucb["q_init_value"] == 1.0 and ucb["ucb_bonus"] > 0
    for unused in ("learning_rate", "exploration_initial_eps", "exploration_final_eps", "exploration_fraction"):
        assert unused not in ucb, unused
    l2 = QLearning(env, l2_target=np.zeros((16, 4)), l2_mode="row").hyperparameters()
    assert l2["l2_mode"] == "row" and l2["l2_beta"] == 0.5
    gan = GANQLearning(env, prior="default").hyperparameters()
    assert gan["prior"] == "default" and gan["init"] == "zeros" and gan["prior_update"] == "pair"
    assert gan["prior_anneal_fraction"] == 0.5 and "requery_every" not in gan and "n_samples" not in gan
    search = GANQLearning(env, prior="default", init="global_search", prior_update=None,
                          search_scoring="exact").hyperparameters()
    assert search["init"] == "global_search" and search["n_samples"] == 50 and "search_episodes" not in search
    assert "prior_beta" not in search


def test_eval_freq_default_setting_saving_and_errors(tmp_path):
    assert [auto_eval_freq(n * n) for n in (4, 8, 16)] == [2000, 4000, 16000]
    for size in (4, 8):
        env = gym.make("RandomisedFrozenLake-v0", size=size, map_seed=1)
        assert QLearning(env).eval_freq == auto_eval_freq(size * size)
    env = gym.make("RandomisedFrozenLake-v0", size=4, map_seed=1)
    model = QLearning(env, eval_freq=700, seed=0)
    model.save(tmp_path / "a.zip")
    assert QLearning.load(tmp_path / "a.zip", env=env).eval_freq == 700
    assert QLearning.load(tmp_path / "a.zip").eval_freq == 700
    for bad in (-1, 2.5, "sometimes", True):
        with pytest.raises(ValueError, match="eval_freq"):
            QLearning(env, eval_freq=bad)


def test_no_evaluation_when_off_without_tensorboard_or_without_a_known_model(tmp_path):
    env = gym.make("RandomisedFrozenLake-v0", size=4, map_seed=3)
    off = QLearning(env, tensorboard_log=str(tmp_path), eval_freq=0, seed=0).learn(1000, tb_log_name="off")
    acc = read_events(tmp_path / "off_1")
    assert not set(EVAL_TAGS) & set(acc.Tags()["scalars"]) and acc.Tags()["images"] == []
    assert off.exact_evaluations == []
    assert QLearning(env, eval_freq=100, seed=0).learn(500).exact_evaluations == []  # no TensorBoard: no cost
    cliff = QLearning(gym.make("CliffWalking-v1"), tensorboard_log=str(tmp_path), eval_freq=100, seed=0)
    cliff.learn(500, tb_log_name="cliff")  # no known model: trains, logs no eval/*
    assert not set(EVAL_TAGS) & set(read_events(tmp_path / "cliff_1").Tags()["scalars"])


def test_several_envs_evaluate_at_the_first_step_past_each_multiple(tmp_path):
    venv = make_vec_env("RandomisedFrozenLake-v0", n_envs=3, env_kwargs=dict(size=4, map_seed=3), seed=0)
    model = QLearning(venv, tensorboard_log=str(tmp_path), eval_freq=200, seed=0).learn(1200, tb_log_name="vec")
    steps = [e.step for e in read_events(tmp_path / "vec_1").Scalars("eval/exact_success")]
    assert steps == [t for t, _ in model.exact_evaluations]
    # the counter moves 3 at a time: one point per multiple of 200, at the first count that reached it
    assert steps == [0] + [-(-k * 200 // 3) * 3 for k in range(1, 7)]


def test_learning_on_continues_the_evaluation_grid(tmp_path):
    env = gym.make("RandomisedFrozenLake-v0", size=4, map_seed=3)
    model = QLearning(env, tensorboard_log=str(tmp_path), eval_freq=400, seed=0).learn(1000, tb_log_name="go")
    model.learn(1000, tb_log_name="go", reset_num_timesteps=False)
    steps = [e.step for e in read_events(tmp_path / "go_1", n_files=2).Scalars("eval/exact_success")]
    # the two files' events come back in the files' name order, which a busy machine can swap within one second;
    # what matters is that each grid point is written once
    assert sorted(steps) == [0, 400, 800, 1200, 1600, 2000]
