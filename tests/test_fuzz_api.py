"""Fuzzing the public API: a bad value of any argument is a ValueError naming it, before any work, writing nothing.

Covers the agents' constructors, ``learn`` and ``load``, and the env's keyword arguments.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

import gan_transfer  # noqa: F401  (registers the env)
from gan_transfer import GANQLearning, QLearning

CLASSIC = ("SFFF", "FHFH", "FFFH", "HFFG")


def make_env() -> gym.Env:
    return gym.make("RandomisedFrozenLake-v0", desc=CLASSIC)


#: (argument, bad value, a pattern the message must hold)
Q_CASES: list[tuple[str, Any, str]] = [
    *[("learning_rate", v, "learning_rate") for v in (0.0, -1, 1.5, math.inf, math.nan, "0.1", None, True)],
    *[("gamma", v, "gamma") for v in (-0.1, 1.5, math.nan, "0.9", None, [0.9])],
    *[("exploration_initial_eps", v, "exploration_initial_eps") for v in (-0.1, 2, "1", None)],
    *[("exploration_final_eps", v, "exploration_final_eps") for v in (1.5, math.inf, "x")],
    *[("exploration_fraction", v, "exploration_fraction") for v in (0.0, 1.5, "0.5", None)],
    *[("failure_penalty", v, "failure_penalty") for v in (-0.01, 2.0, 1e300, math.nan, "0.01")],
    *[("l2_beta", v, "l2_beta") for v in (2.5, 50, -1, math.inf, "0.5", None)],
    *[("l2_mode", v, "update") for v in ("bogus", 3, ["pair"])],
    *[("exploration", v, "exploration") for v in ("bogus", 1, None)],
    *[("ucb_bonus", v, "ucb_bonus") for v in (-1, 1e3, 1e300, "0.01", None)],
    *[("q_init", v, "q_init") for v in ("ones", 1e7, -1e300, math.nan, True)],
    *[("stats_window_size", v, "stats_window_size") for v in (0, 10**19, 1.5, "100", True, None)],
    *[("tensorboard_log", v, "tensorboard_log") for v in (5, ["runs"], 1.5)],
    *[("verbose", v, "verbose") for v in (-1, 3, 1.0, "1", None)],
    *[("seed", v, "seed") for v in (-1, 2**40, 1.5, "1", [1])],
    *[("device", v, "device") for v in (5, None, "nonsense", ["cpu"])],
    *[("policy", v, "policy") for v in ("MlpPolicy", 3, [1], int)],
]

GAN_CASES: list[tuple[str, Any, str]] = [
    *[("prior", v, "prior") for v in (5, [1], None, 1.5)],
    *[("prior_update", v, "update") for v in ("bogus", 3)],
    *[("prior_beta", v, "prior_beta") for v in (-1, 11, 1e9, "0.5")],
    *[("prior_loss", v, "prior_loss") for v in ("bogus", 1)],
    *[("prior_warmup_episodes", v, "prior_warmup_episodes") for v in (-1, 1.5, 10**19, "10")],
    *[("prior_max_step", v, "prior_max_step") for v in (0.0, 5.0, math.nan, "0.01")],
    *[("prior_anneal_fraction", v, "prior_anneal_fraction") for v in (0.0, 1.5, "0.5")],
    *[("init", v, "init") for v in ("bogus", 0, None)],
    *[("n_samples", v, "n_samples") for v in (0, 10**7, 1.5, "50", True)],
    *[("search_episodes", v, "search_episodes") for v in (0, 10**19, 2.5)],
    *[("search_scoring", v, "search_scoring") for v in ("bogus", 1)],
    *[("requery_every", v, "requery_every") for v in (0, 10**19, "10")],
    *[("requery_samples", v, "requery_samples") for v in (0, 10**8, 1.5, "8")],
    *[("proposal_beta", v, "proposal_beta") for v in (-0.1, 2.5, 50, math.inf, "0.05")],
    *[("proposal_mode", v, "update") for v in ("bogus", None)],
    *[("proposal_init", v, "proposal_init") for v in ("yes", 1, None)],
    *[("requery_on_change", v, "requery_on_change") for v in ("yes", 1)],
    *[("assume_goal", v, "assume_goal") for v in ("yes", 0)],
]

LEARN_CASES: list[tuple[str, Any, str]] = [
    *[("total_timesteps", v, "total_timesteps") for v in (1.5, "100", True, None, 0, -5, 10**13, math.nan, [100])],
    *[("log_interval", v, "log_interval") for v in (0, 1.5, "10")],
    *[("tb_log_name", v, "tb_log_name") for v in (3, "", None)],
    *[("reset_num_timesteps", v, "reset_num_timesteps") for v in ("yes", 1, None)],
    *[("progress_bar", v, "progress_bar") for v in ("no", 0)],
]

LOAD_CASES: list[tuple[str, Any, str]] = [
    *[("custom_objects", v, "custom_objects") for v in ([1], "x", {1: 2})],
    *[("print_system_info", v, "print_system_info") for v in ("yes", 1)],
    *[("force_reset", v, "force_reset") for v in ("no", 0)],
    *[("trust_pickled_data", v, "trust_pickled_data") for v in ("yes", 1)],
    *[("device", v, "device") for v in (5, None)],
]

ENV_CASES: list[tuple[str, Any, str]] = [
    *[("size", v, "size") for v in (1000, 65, 2.0, "4", None, True)],
    *[("p", v, "p ") for v in (0.0, 1.5, "0.8", None, math.nan)],
    *[("map_seed", v, "map_seed") for v in ("a", 1.5, -1, 2**40, [1])],
    *[("desc", v, "desc") for v in (5, [1, 2], ["S" * 65] * 65, "S" * 5000, {"a": 1})],
    *[("is_slippery", v, "is_slippery") for v in ("no", 1, None)],
    *[("reward", v, "reward") for v in ("bogus", ["sparse"], 1)],
    *[("resample", v, "resample") for v in ("always", None)],
    *[("schedule", v, "schedule") for v in ("bogus", ["thesis"])],
]


def test_the_suite_holds_at_least_100_bad_values() -> None:
    assert len(Q_CASES) + len(GAN_CASES) + len(LEARN_CASES) + len(LOAD_CASES) + len(ENV_CASES) >= 100


def _nothing_written(folder: Path, before: list[str]) -> None:
    assert sorted(p.name for p in folder.rglob("*")) == before


@pytest.mark.parametrize(("name", "value", "pattern"), Q_CASES, ids=[f"{n}={v!r}"[:40] for n, v, _ in Q_CASES])
def test_a_bad_qlearning_argument_is_named(name: str, value: Any, pattern: str, tmp_path: Path,
                                            monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    with pytest.raises(ValueError, match=pattern):
        QLearning(make_env(), **{name: value})
    _nothing_written(tmp_path, [])


@pytest.mark.parametrize(("name", "value", "pattern"), GAN_CASES, ids=[f"{n}={v!r}"[:40] for n, v, _ in GAN_CASES])
def test_a_bad_ganqlearning_argument_is_named(name: str, value: Any, pattern: str, tmp_path: Path,
                                               monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    prior = "conditional_4x4" if name.startswith(("requery", "proposal", "assume")) else "default"
    kwargs = {"prior": prior, name: value}
    if name in ("n_samples", "search_episodes", "search_scoring"):
        kwargs["init"] = "global_search"
    with pytest.raises(ValueError, match=pattern):
        GANQLearning(make_env(), **kwargs)
    _nothing_written(tmp_path, [])


@pytest.fixture(scope="module")
def agent() -> QLearning:
    return QLearning(make_env(), seed=0)


@pytest.mark.parametrize(("name", "value", "pattern"), LEARN_CASES,
                         ids=[f"{n}={v!r}"[:40] for n, v, _ in LEARN_CASES])
def test_a_bad_learn_argument_is_named_before_any_step(name: str, value: Any, pattern: str, agent: QLearning) -> None:
    kwargs = {"total_timesteps": 100, name: value}
    steps = agent.num_timesteps
    with pytest.raises(ValueError, match=pattern):
        agent.learn(**kwargs)
    assert agent.num_timesteps == steps


def test_learn_takes_an_integral_float(agent: QLearning) -> None:
    agent.learn(100.0)
    assert agent.num_timesteps >= 100


@pytest.fixture(scope="module")
def saved(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("saved") / "agent.zip"
    QLearning(make_env(), seed=0).learn(200).save(path)
    return path


@pytest.mark.parametrize(("name", "value", "pattern"), LOAD_CASES, ids=[f"{n}={v!r}"[:40] for n, v, _ in LOAD_CASES])
def test_a_bad_load_argument_is_named(name: str, value: Any, pattern: str, saved: Path) -> None:
    with pytest.raises(ValueError, match=pattern):
        QLearning.load(saved, env=make_env(), **{name: value})


@pytest.mark.parametrize("path", [5, None, [1], 1.5])
def test_load_needs_a_path_or_a_file_object(path: Any) -> None:
    with pytest.raises(ValueError, match="path or a readable binary file object"):
        QLearning.load(path)


@pytest.mark.parametrize(("name", "value", "pattern"), ENV_CASES, ids=[f"{n}={v!r}"[:40] for n, v, _ in ENV_CASES])
def test_a_bad_env_argument_is_named(name: str, value: Any, pattern: str) -> None:
    kwargs = {name: value}
    if name in ("size", "p", "map_seed", "schedule"):
        kwargs.setdefault("size", 4)
    with pytest.raises(ValueError, match=pattern):
        gym.make("RandomisedFrozenLake-v0", **kwargs).reset(seed=0)


def test_the_env_size_bound_keeps_a_large_map_cheap() -> None:
    env = gym.make("RandomisedFrozenLake-v0", size=64, map_seed=0)
    env.reset(seed=0)
    assert env.observation_space.n == 4096 and np.isfinite(env.unwrapped.P[0][0][0][0])


BENCH_CASES: list[tuple[str, Any, str]] = [
    ("preset", 5, "preset"), ("seeds", 1.5, "seeds"), ("seeds", "2", "seeds"), ("seeds", True, "seeds"),
    ("seeds", 10**9, "seeds"), ("n_maps", "3", "n_maps"), ("timesteps", 1.5, "timesteps"),
    ("eval_every", "x", "eval_every"), ("methods", "", "methods"), ("methods", "vanilla", "methods"),
    ("methods", [1], "methods"), ("methods", [], "methods"), ("progress", "yes", "progress"), ("report", 1, "report"),
    ("torch_threads", -1, "torch_threads"), ("torch_threads", 1.5, "torch_threads"), ("device", 5, "device"),
    ("address", 5, "address"), ("max_steps", "x", "max_steps"), ("publish", "no", "publish"),
    ("executor", 5, "executor"), ("tuned_record", 5, "tuned_record"),
]
SCALE_CASES: list[tuple[str, Any, str]] = [
    ("sizes", 5, "sizes"), ("sizes", [1.5], "sizes"), ("sizes", ["4"], "sizes"), ("sizes", [1000], "sizes"),
    ("sizes", "4", "sizes"), ("seeds", "2", "seeds"), ("n_maps", 1.5, "n_maps"), ("timesteps", True, "timesteps"),
    ("methods", "", "methods"), ("executor", 3, "executor"), ("torch_threads", "1", "torch_threads"),
    ("progress", "x", "progress"), ("report", None, "report"),
]


@pytest.mark.parametrize(("name", "value", "pattern"), BENCH_CASES,
                         ids=[f"{n}={v!r}"[:40] for n, v, _ in BENCH_CASES])
def test_a_bad_run_benchmark_argument_is_named_before_any_work(name: str, value: Any, pattern: str,
                                                               tmp_path: Path) -> None:
    from gan_transfer.benchmark.runner import run_benchmark

    out = tmp_path / "results"
    with pytest.raises(ValueError, match=pattern):
        run_benchmark(**{"out": out, "progress": False, name: value})
    assert not out.exists()


@pytest.mark.parametrize(("name", "value", "pattern"), SCALE_CASES,
                         ids=[f"{n}={v!r}"[:40] for n, v, _ in SCALE_CASES])
def test_a_bad_run_scale_argument_is_named_before_any_work(name: str, value: Any, pattern: str,
                                                           tmp_path: Path) -> None:
    from gan_transfer.benchmark.scale import run_scale

    out = tmp_path / "scale"
    with pytest.raises(ValueError, match=pattern):
        run_scale(**{"out": out, "progress": False, name: value})
    assert not out.exists()


def test_a_bad_output_path_type_is_named() -> None:
    from gan_transfer.benchmark.runner import run_benchmark
    from gan_transfer.benchmark.scale import run_scale

    with pytest.raises(ValueError, match="out is 5"):
        run_benchmark(out=5, progress=False)
    with pytest.raises(ValueError, match="out is 5"):
        run_scale(out=5, progress=False)
