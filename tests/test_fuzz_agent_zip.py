"""Fuzzing the agent zip: crafted files are refused (a ValueError naming the file), in bounded memory, writing nothing.

Every case starts from a real agent's zip (a ``QLearning`` and a conditional ``GANQLearning``) and changes one
field of its ``agent.json``; ``load`` must refuse it with a ``ValueError`` whose message names the file (a
field of the wrong type or out of range included), write nothing, and the size cases must stay far below
4 GiB of resident memory (measured in a subprocess, ``ru_maxrss``).
"""

from __future__ import annotations

import copy
import json
import subprocess
import sys
import zipfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

import gymnasium as gym
import pytest
from peak_memory import PEAK_KB

import gan_transfer  # noqa: F401  (registers the env)
from gan_transfer import GANQLearning, QLearning

CLASSIC = ("SFFF", "FHFH", "FFFH", "HFFG")
#: peak resident memory a refused size case may reach (the interpreter with torch is about 300 MB)
PEAK_LIMIT_MB = 1200


def make_env() -> gym.Env:
    return gym.make("RandomisedFrozenLake-v0", desc=CLASSIC)


@pytest.fixture(scope="module")
def bases(tmp_path_factory: pytest.TempPathFactory) -> dict[str, tuple[dict, bytes]]:
    """The ``agent.json`` and tensor bytes of a trained ``QLearning`` and of a conditional ``GANQLearning``."""
    folder = tmp_path_factory.mktemp("bases")
    out = {}
    for name, agent in (("q", QLearning(make_env(), seed=0).learn(300)),
                        ("gan", GANQLearning(make_env(), prior="conditional_4x4", seed=0).learn(300))):
        path = folder / f"{name}.zip"
        agent.save(path)
        with zipfile.ZipFile(path) as archive:
            out[name] = (json.loads(archive.read("agent.json")), archive.read("tensors.safetensors"))
    return out


def _set(path: tuple[Any, ...], value: Any) -> Callable[[dict], None]:
    def change(doc: dict) -> None:
        node = doc
        for key in path[:-1]:
            node = node[key]
        node[path[-1]] = value

    return change


def _attr(name: str, value: Any) -> Callable[[dict], None]:
    return _set(("attributes", name), value)


def _add_key(doc: dict) -> None:
    doc["evil"] = 1


def _serialized(doc: dict) -> None:
    doc["attributes"]["_prior_metadata"] = {":type:": "x", ":serialized:": "gASV"}


#: (case id, which base, the change to agent.json)
CASES: list[tuple[str, str, Callable[[dict], None]]] = [
    ("policy-list", "q", _set(("policy",), ["QTablePolicy"])),
    ("policy-int", "q", _set(("policy",), 3)),
    ("policy-unknown", "q", _set(("policy",), "MlpPolicy")),
    ("algorithm-list", "q", _set(("algorithm",), ["QLearning"])),
    ("algorithm-other", "q", _set(("algorithm",), "PPO")),
    ("dtype-list", "q", _set(("tensors", 0, "dtype"), ["float64"])),
    ("dtype-unknown", "q", _set(("tensors", 0, "dtype"), "float128")),
    ("shape-negative", "q", _set(("tensors", 0, "shape"), [-16, 4])),
    ("shape-string", "q", _set(("tensors", 0, "shape"), "16x4")),
    ("shape-huge", "q", _set(("tensors", 0, "shape"), [10**9, 4])),
    ("tensor-name-list", "q", _set(("tensors", 0, "name"), ["q_table"])),
    ("tensors-not-list", "q", _set(("tensors",), {"q_table": 1})),
    ("obs-n-string", "q", _set(("observation_space", "n"), "16")),
    ("obs-n-zero", "q", _set(("observation_space", "n"), 0)),
    ("obs-n-huge", "q", _set(("observation_space", "n"), 10**12)),
    ("obs-space-list", "q", _set(("observation_space",), [16])),
    ("action-space-box", "q", _set(("action_space", "type"), "Box")),
    ("lr-string", "q", _set(("learning_rate",), "0.1")),
    ("lr-five", "q", _set(("learning_rate",), 5)),
    ("lr-schedule-kind-list", "q", _set(("learning_rate",), {"schedule": ["linear"]})),
    ("lr-schedule-start-2", "q", _set(("learning_rate",), {"schedule": "linear", "start": 2.0, "end": 0.1,
                                                          "end_fraction": 0.5})),
    ("gamma-string", "q", _attr("gamma", "0.9")),
    ("gamma-two", "q", _attr("gamma", 2.0)),
    ("l2-beta-50", "q", _attr("l2_beta", 50.0)),
    ("failure-penalty-huge", "q", _attr("failure_penalty", 1e300)),
    ("ucb-bonus-list", "q", _attr("ucb_bonus", [0.01])),
    ("stats-window-1e19", "q", _attr("_stats_window_size", 10**19)),
    ("stats-window-zero", "q", _attr("_stats_window_size", 0)),
    ("verbose-string", "q", _attr("verbose", "1")),
    ("verbose-99", "q", _attr("verbose", 99)),
    ("seed-negative", "q", _attr("seed", -1)),
    ("seed-2-40", "q", _attr("seed", 2**40)),
    ("seed-float", "q", _attr("seed", 1.5)),
    ("last-obs-out-of-space", "q", _attr("_last_obs", [999999])),
    ("last-obs-negative", "q", _attr("_last_obs", [-1])),
    ("last-obs-string", "q", _attr("_last_obs", ["a"])),
    ("last-obs-two-for-one-env", "q", _attr("_last_obs", [0, 0])),
    ("exploration-bogus", "q", _attr("exploration", "bogus")),
    ("exploration-list", "q", _attr("exploration", ["ucb"])),
    ("q-init-bogus", "q", _attr("q_init", "bogus")),
    ("q-init-value-huge", "q", _attr("q_init_value", 1e300)),
    ("exploration-rate-2", "q", _attr("exploration_rate", 2.0)),
    ("num-timesteps-negative", "q", _attr("num_timesteps", -1)),
    ("num-timesteps-2-70", "q", _attr("num_timesteps", 2**70)),
    ("rng-state-list", "q", _attr("_rng_state", [1, 2])),
    ("rng-state-bad", "q", _attr("_rng_state", {"bit_generator": "PCG64", "state": "x"})),
    ("ep-info-string", "q", _attr("ep_info_buffer", [{"r": "x", "l": 1, "t": 0.0}])),
    ("ep-success-int", "q", _attr("ep_success_buffer", [1])),
    ("unknown-attribute", "q", _attr("evil", 1)),
    ("l2-mode-list", "q", _attr("l2_mode", ["pair"])),
    ("tensorboard-log-int", "q", _attr("tensorboard_log", 5)),
    ("n-envs-zero", "q", _attr("n_envs", 0)),
    ("format-version-2", "q", _set(("format_version",), 2)),
    ("system-info-list", "q", _set(("system_info",), ["linux"])),
    ("package-version-list", "q", _set(("package_version",), [0, 1])),
    ("extra-document-key", "q", _add_key),
    ("serialized-field", "gan", _serialized),
    ("requery-samples-1e6", "gan", _attr("requery_samples", 10**6)),
    ("requery-samples-string", "gan", _attr("requery_samples", "8")),
    ("n-samples-1e7-search", "gan", lambda d: (_attr("n_samples", 10**7)(d), _attr("init", "global_search")(d))),
    ("proposal-beta-50", "gan", _attr("proposal_beta", 50.0)),
    ("prior-beta-huge", "gan", _attr("prior_beta", 1e9)),
    ("prior-max-step-5", "gan", _attr("prior_max_step", 5.0)),
    ("prior-update-list", "gan", _attr("prior_update", ["pair"])),
    ("init-bogus", "gan", _attr("init", "bogus")),
    ("proposal-init-string", "gan", _attr("proposal_init", "yes")),
    ("query-requeries-negative", "gan", _attr("_query_record", {"requeries": -1, "next_requery": 0,
                                                                "started": True})),
    ("prior-metadata-list", "gan", _attr("_prior_metadata", [1])),
    ("search-episodes-huge", "gan", _attr("search_episodes", 10**19)),
]

#: the cases whose refusal must stay bounded in memory (checked in a subprocess)
SIZE_CASES = ("requery-samples-1e6", "n-samples-1e7-search", "stats-window-1e19", "shape-huge", "obs-n-huge")


def _write(folder: Path, case: str, bases: dict, change: Callable[[dict], None], base: str) -> Path:
    doc, blob = copy.deepcopy(bases[base][0]), bases[base][1]
    change(doc)
    path = folder / f"{case}.zip"
    with zipfile.ZipFile(path, "w") as archive:
        archive.writestr("agent.json", json.dumps(doc))
        archive.writestr("tensors.safetensors", blob)
    return path


def test_the_suite_holds_at_least_40_crafted_files() -> None:
    assert len(CASES) >= 40 and len({c for c, _, _ in CASES}) == len(CASES)


@pytest.mark.parametrize(("case", "base", "change"), CASES, ids=[c for c, _, _ in CASES])
def test_a_crafted_agent_zip_is_refused_naming_the_file_and_writes_nothing(
    case: str, base: str, change: Callable[[dict], None], bases: dict, tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.chdir(tmp_path)
    path = _write(tmp_path, case, bases, change, base)
    before = sorted(p.name for p in tmp_path.rglob("*"))
    cls = QLearning if base == "q" else GANQLearning
    with pytest.raises(ValueError) as err:
        cls.load(path, env=make_env(), force_reset=False).learn(50)
    assert str(path) in str(err.value), str(err.value)
    assert sorted(p.name for p in tmp_path.rglob("*")) == before


_PROBE = PEAK_KB + """
import resource, sys
import gymnasium as gym
import gan_transfer
from gan_transfer import GANQLearning, QLearning
cls = QLearning if sys.argv[2] == "q" else GANQLearning
try:
    cls.load(sys.argv[1], env=gym.make("RandomisedFrozenLake-v0", desc=("SFFF", "FHFH", "FFFH", "HFFG")))
    print("LOADED")
except ValueError as err:
    print("ValueError")
print(_peak_kb() // 1024)
"""


@pytest.mark.slow
@pytest.mark.parametrize("case", SIZE_CASES)
def test_a_size_case_is_refused_within_bounded_memory(case: str, bases: dict, tmp_path: Path) -> None:
    base, change = next((b, c) for name, b, c in CASES if name == case)
    path = _write(tmp_path, case, bases, change, base)
    done = subprocess.run([sys.executable, "-c", _PROBE, str(path), base], capture_output=True, text=True, timeout=120,
                          check=True)
    kind, peak_mb = done.stdout.split()
    assert kind == "ValueError"
    assert int(peak_mb) < PEAK_LIMIT_MB
