"""The agents' parts (discriminator term, pulls, global search, conditional query), their saved state, the step loop."""

from __future__ import annotations

import io
import json
import zipfile

import gymnasium as gym
import numpy as np
import pytest
from safetensors.torch import load as load_safetensors
from safetensors.torch import save as save_safetensors
from stable_baselines3.common.callbacks import BaseCallback

import gan_transfer  # noqa: F401  (registers the env)
from gan_transfer import GANQLearning, QLearning
from gan_transfer.agents import serialization as ser
from gan_transfer.agents.conditional import QUERY_RECORD, ConditionalQuery, QueryRecord, initial_tensors
from gan_transfer.agents.prior_terms import TERM_RECORD, DiscriminatorTerm, L2Pull, TermRecord
from gan_transfer.agents.search import SEARCH_RECORD, SearchRecord
from gan_transfer.envs.knowledge import FROZEN, GOAL, UNKNOWN
from gan_transfer.presets import CONDITIONAL, GAN_DEFAULT_TERM, THESIS_PRIOR_BETA, THESIS_PRIOR_WARMUP, TUNED_Q


def make_env(**kwargs) -> gym.Env:
    kwargs.setdefault("map_seed", 7)
    kwargs.setdefault("reward", "sparse")
    return gym.make("RandomisedFrozenLake-v0", **kwargs)


class ActionLog(BaseCallback):
    def __init__(self) -> None:
        super().__init__()
        self.actions: list[int] = []

    def _on_step(self) -> bool:
        self.actions.append(int(self.locals["actions"][0]))
        return True


# ----------------------------------------------------------------------------- the parts alone


class FixedGradient:
    """A discriminator stand-in whose gradient is a fixed table."""

    def __init__(self, grad: np.ndarray) -> None:
        self.value = grad

    def grad(self, q: np.ndarray, loss: str) -> np.ndarray:
        return self.value


def test_discriminator_term_warms_up_fades_out_and_records():
    q = np.zeros((4, 4))
    record = TermRecord()
    term = DiscriminatorTerm(q, FixedGradient(np.full((4, 4), 2.0)), "squared", 0.5, "pair", 0.3, 2, 0.5, record)
    assert term.weight(1, 1.0) == 0.0  # warm-up: 1 of 2 episodes
    assert term.weight(2, 1.0) == 0.5 and term.weight(2, 0.75) == 0.25 and term.weight(2, 0.5) == 0.0
    term.step(1, 2, 1, 1.0)
    assert not q.any() and record.steps == 1  # counted, did nothing
    term.step(1, 2, 2, 1.0)  # 0.5 * 2 = 1.0, bounded at 0.3
    assert q[1, 2] == pytest.approx(-0.3) and np.count_nonzero(q) == 1
    assert record.steps == 2 and record.abs_change == pytest.approx(0.3)
    assert record.mean_abs_change == pytest.approx(0.15)
    ones = FixedGradient(np.ones((4, 4)))
    constant = DiscriminatorTerm(q, ones, "squared", 0.5, "whole", None, 0, None, TermRecord())
    assert constant.weight(0, 0.0) == 0.5  # never faded


def test_l2_pull_follows_a_target_changed_in_place():
    q, target = np.zeros((4, 4)), np.ones((4, 4))
    pull = L2Pull(q, target, 0.5, "whole")
    pull.step(0, 0, 0, 1.0)
    np.testing.assert_allclose(q, 0.5)
    target[:] = -1.0  # a new proposal, written into the same array
    pull.step(0, 0, 0, 1.0)
    np.testing.assert_allclose(q, -0.25)
    with pytest.raises(ValueError, match="shape"):
        L2Pull(q, np.zeros((3, 4)), 0.5, "pair")


@pytest.mark.parametrize("codec,value", [
    (TERM_RECORD, TermRecord(1.5, 7)),
    (SEARCH_RECORD, SearchRecord(True, 40, 0, {"best_score": 0.5, "scoring": "exact"})),
    (QUERY_RECORD, QueryRecord(3, 40, True)),
])
def test_records_round_trip_through_plain_json_and_refuse_other_fields(codec, value):
    text = json.dumps(codec.encode(value, "record"))
    assert codec.decode(json.loads(text), "record") == value
    with pytest.raises(ValueError, match="exactly the fields"):
        codec.decode({**json.loads(text), "extra": 1}, "record")
    with pytest.raises(ValueError):
        codec.decode({k: "x" for k in json.loads(text)}, "record")


class TinyConditionalPrior:
    """A conditional prior stand-in: proposes the knowledge codes as a table (one column), scores 0.5."""

    n_states = 4

    def propose(self, codes, n_samples, seed=0, warm_start=None):
        table = np.zeros((1, 4, 4))
        table[0, :, 0] = codes
        return table, np.array([0.5])

    def numpy_discriminator(self, codes):
        return ("discriminator under", tuple(int(c) for c in codes))


def test_conditional_query_learns_tiles_queries_and_schedules_the_next():
    stored = initial_tensors(4, 4, assume_goal=True)
    record = QueryRecord()
    query = ConditionalQuery(TinyConditionalPrior(), stored, requery_every=5, n_samples=2, assume_goal=True,
                             record=record)
    assert query.knowledge.tolist() == [FROZEN, UNKNOWN, UNKNOWN, GOAL]
    query.step(1, 0, 0, 1.0)  # acted in state 1: frozen
    infos = [{"terminal_observation": 2, "TimeLimit.truncated": False, "episode": {"r": 0.0, "l": 3, "t": 0.0}}]
    query.end_episodes(infos, np.array([True]))  # terminated without reward in 2: a hole
    assert query.knowledge.tolist() == [FROZEN, FROZEN, 1, GOAL]
    assert stored["knowledge"].tolist() == [FROZEN, FROZEN, 1, GOAL]  # the stored tensor is the knowledge
    assert query.due(0) and query.query(episodes=7, seed=0) == 0.5
    assert record.requeries == 1 and record.next_requery == 10 and not query.due(9) and query.due(10)
    assert stored["queried"].tolist() == [FROZEN, FROZEN, 1, GOAL]
    np.testing.assert_array_equal(stored["proposal"].numpy()[:, 0], [FROZEN, FROZEN, 1, GOAL])
    assert query.discriminator() == ("discriminator under", (FROZEN, FROZEN, 1, GOAL))
    stored["knowledge"][1] = 9
    with pytest.raises(ValueError, match="codes outside 0..3"):
        ConditionalQuery(TinyConditionalPrior(), stored, 5, 2, True, QueryRecord())


# ----------------------------------------------------------------------------- presets and the step loop


def test_agents_read_their_defaults_from_the_presets():
    agent = GANQLearning(make_env(map_seed=3), prior="default")
    assert agent.learning_rate == TUNED_Q["learning_rate"] and agent.gamma == TUNED_Q["gamma"]
    assert (agent.prior_update, agent.prior_beta, agent.prior_warmup_episodes) == (
        GAN_DEFAULT_TERM["prior_update"], GAN_DEFAULT_TERM["prior_beta"], GAN_DEFAULT_TERM["prior_warmup_episodes"])
    assert agent.prior_max_step == GAN_DEFAULT_TERM["prior_max_step"]
    assert agent.prior_anneal_fraction == GAN_DEFAULT_TERM["prior_anneal_fraction"]
    row = GANQLearning(make_env(map_seed=3), prior="default", prior_update="row")
    assert (row.prior_beta, row.prior_warmup_episodes) == (THESIS_PRIOR_BETA["row"], THESIS_PRIOR_WARMUP["row"])
    cond = GANQLearning(make_env(), prior="conditional")
    assert cond.prior_update is None
    assert {k: getattr(cond, k) for k in ("proposal_beta", "proposal_mode", "proposal_init")} == {
        k: CONDITIONAL[k] for k in ("proposal_beta", "proposal_mode", "proposal_init")}
    assert (cond.requery_every, cond.requery_samples) == (CONDITIONAL["requery_every"], CONDITIONAL["requery_samples"])


def test_one_env_explores_with_one_uniform_then_one_uniform_action():
    """The step loop's draws: ``rng.random()`` for the coin, ``rng.integers(n)`` only when it explores."""
    seed, steps = 5, 300
    log = ActionLog()
    agent = QLearning(make_env(), seed=seed, exploration_initial_eps=0.5, exploration_final_eps=0.5)
    agent.learn(steps, callback=log)
    rng = np.random.default_rng(np.random.SeedSequence(seed).spawn(2)[0])
    explored = []  # (the action taken, the random action the stream gives) where the coin says explore
    for a in log.actions:
        if rng.random() < 0.5:
            explored.append((a, int(rng.integers(4))))
    assert len(explored) > 100 and all(a == b for a, b in explored)
    assert agent._rng.bit_generator.state == rng.bit_generator.state  # nothing else drew from it


class Peek(BaseCallback):
    """Records, at every step, a local of ``learn`` and the step loop's transition."""

    def __init__(self) -> None:
        super().__init__()
        self.seen: list[tuple] = []

    def _on_step(self) -> bool:
        loc = self.locals
        self.seen.append((loc["tb_log_name"], loc["total_timesteps"], int(loc["actions"][0]), int(loc["new_obs"][0]),
                          bool(loc["dones"][0]), float(loc["rewards"][0])))
        return True


def test_callbacks_see_learns_and_the_step_loops_locals_at_every_step():
    alone, listed, other = Peek(), Peek(), Peek()
    QLearning(make_env(), seed=3).learn(400, callback=alone, tb_log_name="run_a")
    QLearning(make_env(), seed=3).learn(400, callback=[listed, other], tb_log_name="run_a")
    assert len(alone.seen) == 400 and alone.seen == listed.seen == other.seen  # top-level and child callbacks
    assert {s[:2] for s in alone.seen} == {("run_a", 400)}
    assert len({s[2:4] for s in alone.seen}) > 10  # the values move with the steps


def test_a_table_started_by_hand_saves_and_loads(tmp_path):
    table = np.random.default_rng(0).uniform(0, 1, (16, 4))
    agent = QLearning(make_env(), q_init=table, seed=0)
    agent.save(tmp_path / "q.zip")
    loaded = QLearning.load(tmp_path / "q.zip", env=make_env())
    assert loaded.q_init == "table"
    np.testing.assert_array_equal(loaded.q_table, table)


# ----------------------------------------------------------------------------- the conditional agent saved


def conditional_agent(**kwargs) -> GANQLearning:
    # the conditional gradient on too, so that the discriminator's knowledge must come back as well
    return GANQLearning(make_env(), prior="conditional", prior_update="pair", prior_warmup_episodes=0,
                        requery_every=3, requery_on_change=False, seed=0, **kwargs)


def test_knowledge_proposal_and_query_counters_survive_a_round_trip(tmp_path):
    agent = conditional_agent().learn(1500)
    assert agent.requeries > 5 and (agent.knowledge != UNKNOWN).sum() > 4
    agent.save(tmp_path / "cond.zip")
    loaded = GANQLearning.load(tmp_path / "cond.zip", env=make_env())
    np.testing.assert_array_equal(loaded.knowledge, agent.knowledge)
    np.testing.assert_array_equal(loaded.proposal, agent.proposal)
    assert loaded.requeries == agent.requeries and loaded._query_record == agent._query_record
    np.testing.assert_array_equal(loaded._query.queried, agent._query.queried)
    assert loaded._term_record == agent._term_record and loaded.prior_term_mean_abs_change > 0.0
    with zipfile.ZipFile(tmp_path / "cond.zip") as zf:
        names = [t["name"] for t in json.loads(zf.read(ser.JSON_MEMBER))["tensors"]]
    assert {"extra.conditional.knowledge", "extra.conditional.queried", "extra.conditional.proposal"} <= set(names)


def test_learn_after_a_round_trip_continues_as_the_saved_agent_would(tmp_path):
    """Bit for bit: the saved agent and its loaded copy, each given a fresh env seeded alike, learn on identically.

    An agent's env cannot be saved, so the comparison restores the env stream on both sides (a fresh
    env, reset with one seed). It is not ``learn(3000)`` against ``learn(1500)`` twice: with
    ``reset_num_timesteps=False`` SB3 stretches the schedules over the new total, so the first 1,500
    steps of one ``learn(3000)`` explore differently.
    """
    agent = conditional_agent().learn(1500)
    agent.save(tmp_path / "cond.zip")
    loaded = GANQLearning.load(tmp_path / "cond.zip", env=make_env())
    agent.set_env(make_env())
    for model in (agent, loaded):
        model.env.seed(123)
        model.learn(1500, reset_num_timesteps=False)
    np.testing.assert_array_equal(loaded.q_table, agent.q_table)
    np.testing.assert_array_equal(loaded.proposal, agent.proposal)
    np.testing.assert_array_equal(loaded.knowledge, agent.knowledge)
    assert loaded.requeries == agent.requeries and loaded._query_record == agent._query_record
    assert loaded.exploration_rate == agent.exploration_rate and loaded.num_timesteps == agent.num_timesteps == 3000
    assert loaded._rng.bit_generator.state == agent._rng.bit_generator.state
    assert loaded._term_record == agent._term_record


def test_a_zip_whose_knowledge_holds_a_bad_code_is_refused(tmp_path):
    conditional_agent().learn(300).save(tmp_path / "cond.zip")
    with zipfile.ZipFile(tmp_path / "cond.zip") as zf:
        document, tensors = zf.read(ser.JSON_MEMBER), load_safetensors(zf.read(ser.TENSORS_MEMBER))
    tensors["extra.conditional.knowledge"][5] = 7
    blob = save_safetensors({k: v.contiguous() for k, v in tensors.items()})
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w") as zf:
        zf.writestr(ser.JSON_MEMBER, document, compress_type=zipfile.ZIP_DEFLATED)
        zf.writestr(ser.TENSORS_MEMBER, blob, compress_type=zipfile.ZIP_STORED)
    buffer.seek(0)
    with pytest.raises(ValueError, match="codes outside 0..3"):
        GANQLearning.load(buffer, env=make_env())


def test_global_search_record_is_saved(tmp_path):
    agent = GANQLearning(make_env(map_seed=3), prior="default", init="global_search", n_samples=4, search_episodes=2,
                         seed=0)
    agent.learn(500)
    assert agent.search_timesteps > 0 and agent.search_result["scoring"] == "rollouts"
    agent.save(tmp_path / "search.zip")
    loaded = GANQLearning.load(tmp_path / "search.zip", env=make_env(map_seed=3))
    assert loaded._search_record == agent._search_record
    loaded.learn(100, reset_num_timesteps=False)  # the search ran already: not again
    assert loaded.search_timesteps == agent.search_timesteps and loaded.num_timesteps == agent.num_timesteps + 100
