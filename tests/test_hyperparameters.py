"""One validator for hyperparameter ranges: the same values are refused, with the same message, everywhere."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest
from stable_baselines3.common.utils import LinearSchedule

import gan_transfer  # noqa: F401  (registers the env)
from gan_transfer import GANQLearning, QLearning
from gan_transfer.dataset.build import resolve_config
from gan_transfer.dataset.engine import check_q_learning_config
from gan_transfer.engine import EpsilonSchedule, PriorTerm, run_lockstep
from gan_transfer.hyperparameters import (
    check_epsilon,
    check_fraction,
    check_gamma,
    check_int,
    check_learning_rate,
    check_nonnegative,
    check_positive,
    check_range,
)

CLASSIC = ("SFFF", "FHFH", "FFFH", "HFFG")


def make_env() -> gym.Env:
    return gym.make("RandomisedFrozenLake-v0", map_seed=3)


@pytest.mark.parametrize("value", [math.inf, -math.inf, math.nan, 0.0, -0.1, 1.5, 5.0])
def test_learning_rate_outside_0_1_is_refused_with_one_message(value):
    with pytest.raises(ValueError, match=r"^learning_rate is .*; expected a finite value in \(0, 1\]$"):
        check_learning_rate(value)


def test_the_message_names_the_value():
    with pytest.raises(ValueError) as err:
        check_learning_rate(math.inf)
    assert str(err.value) == "learning_rate is inf; expected a finite value in (0, 1]"
    with pytest.raises(ValueError) as err:
        check_gamma(1.5)
    assert str(err.value) == "gamma is 1.5; expected a finite value in [0, 1]"


def test_accepted_values_come_back_as_floats():
    assert check_learning_rate(1) == 1.0 and isinstance(check_learning_rate(np.float32(0.5)), float)
    assert check_gamma(0.0) == 0.0 and check_gamma(1.0) == 1.0
    assert check_epsilon(0.0, "exploration_final_eps") == 0.0
    assert check_fraction(1.0, "exploration_fraction") == 1.0
    assert check_fraction(0.0, "x", allow_zero=True) == 0.0
    assert check_nonnegative(0.0, "l2_beta") == 0.0
    assert check_positive(1e-9, "prior_max_step") == 1e-9
    assert check_range(0.0, "test_fraction", 0.0, 1.0, high_open=True) == 0.0


@pytest.mark.parametrize("value", ["0.1", None, True, [0.1], np.array([0.1])])
def test_non_numbers_are_refused(value):
    with pytest.raises(ValueError, match="learning_rate is .*; expected a number"):
        check_learning_rate(value)


def test_ranges_and_open_ends():
    with pytest.raises(ValueError, match=r"exploration_fraction is 0.0; expected a finite value in \(0, 1\]"):
        check_fraction(0.0, "exploration_fraction")
    with pytest.raises(ValueError, match=r"expected a finite value in \[0, inf\)"):
        check_nonnegative(-1e-12, "l2_beta")
    with pytest.raises(ValueError, match=r"l2_beta is inf; expected a finite value in \[0, inf\)"):
        check_nonnegative(math.inf, "l2_beta")
    with pytest.raises(ValueError, match=r"prior_max_step is 0.0; expected a finite value in \(0, inf\)"):
        check_positive(0.0, "prior_max_step")
    with pytest.raises(ValueError, match=r"test_fraction is 1.0; expected a finite value in \[0, 1\)"):
        check_range(1.0, "test_fraction", 0.0, 1.0, high_open=True)
    with pytest.raises(ValueError, match="epsilon is 1.01"):
        check_epsilon(1.01)


def test_integers():
    assert check_int(np.int64(3), "n_samples", 1) == 3
    for bad in (2.0, True, "3"):
        with pytest.raises(ValueError, match="n_samples is .*; expected an integer"):
            check_int(bad, "n_samples", 1)
    with pytest.raises(ValueError, match="n_samples is 0; expected an integer >= 1"):
        check_int(0, "n_samples", 1)


def test_a_schedule_is_checked_at_the_start_middle_and_end():
    assert check_learning_rate(LinearSchedule(0.5, 0.01, 1.0))(1.0) == 0.5
    seen = []

    def spy(progress: float) -> float:
        seen.append(progress)
        return 0.1

    check_learning_rate(spy)
    assert sorted(seen) == [0.0, 0.5, 1.0]
    # fine at the start, too large at the end
    with pytest.raises(ValueError, match="at progress_remaining 0.0.*expected a finite value in"):
        check_learning_rate(lambda p: 0.5 if p > 0.0 else 2.0)

    def broken(progress: float) -> float:
        if progress == 0.5:
            raise ZeroDivisionError("boom")
        return 0.1

    with pytest.raises(ValueError, match="learning_rate schedule failed at progress_remaining 0.5: ZeroDivision"):
        check_learning_rate(broken)


# ----------------------------------------------------------------------------- every user of the validator


@pytest.mark.parametrize("learning_rate", [math.inf, 5.0, 0.0, math.nan])
def test_agents_refuse_learning_rates_the_engines_refuse(learning_rate):
    """The agents used to accept inf (learning NaN) and 5.0 (diverging); the dataset CLI refused them."""
    messages = []
    for build in (
        lambda: QLearning(make_env(), learning_rate=learning_rate),
        lambda: QLearning(make_env(), learning_rate=lambda _: learning_rate),
        lambda: check_q_learning_config(10, None, learning_rate, 0.95, 0.1, 100, "sparse", 1),
        lambda: resolve_config(learning_rate=learning_rate),
        lambda: run_lockstep([CLASSIC], [0], [0], 10, 10, learning_rate=learning_rate),
    ):
        with pytest.raises(ValueError, match="learning_rate") as err:
            build()
        messages.append(str(err.value).split(";")[1])
    assert messages[0] == messages[2] == messages[3] == messages[4] == " expected a finite value in (0, 1]"


def test_agent_ranges():
    with pytest.raises(ValueError, match="gamma is 1.5"):
        QLearning(make_env(), gamma=1.5)
    with pytest.raises(ValueError, match="exploration_initial_eps is -0.1"):
        QLearning(make_env(), exploration_initial_eps=-0.1)
    with pytest.raises(ValueError, match="exploration_final_eps is inf"):
        QLearning(make_env(), exploration_final_eps=math.inf)
    with pytest.raises(ValueError, match="exploration_fraction is 0.0"):
        QLearning(make_env(), exploration_fraction=0.0)
    with pytest.raises(ValueError, match="failure_penalty is nan"):
        QLearning(make_env(), failure_penalty=math.nan)
    with pytest.raises(ValueError, match="l2_beta is inf"):
        QLearning(make_env(), l2_beta=math.inf)
    with pytest.raises(ValueError, match="stats_window_size is 0"):
        QLearning(make_env(), stats_window_size=0)
    model = QLearning(make_env(), learning_rate=1.0, gamma=1.0, exploration_fraction=1.0)
    assert model.learning_rate == 1.0 and model.gamma == 1.0


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"prior_beta": math.inf}, "prior_beta is inf"),
        ({"prior_beta": -1.0}, "prior_beta is -1.0"),
        ({"prior_max_step": 0.0}, "prior_max_step is 0.0"),
        ({"prior_warmup_episodes": -1}, "prior_warmup_episodes is -1"),
        ({"prior_anneal_fraction": 1.5}, "prior_anneal_fraction is 1.5"),
        ({"n_samples": 0}, "n_samples is 0"),
        ({"requery_every": 0}, "requery_every is 0"),
        ({"proposal_beta": math.nan}, "proposal_beta is nan"),
        ({"learning_rate": 5.0}, "learning_rate is 5.0"),
    ],
)
def test_gan_agent_ranges(kwargs, message):
    with pytest.raises(ValueError, match=message):
        GANQLearning(make_env(), prior="default", **kwargs)


def test_engine_ranges():
    with pytest.raises(ValueError, match="gamma is 1.5; expected a finite value in"):
        check_q_learning_config(10, None, 0.5, 1.5, 0.1, 100, "sparse", 1)
    with pytest.raises(ValueError, match="epsilon is -0.5; expected a finite value in"):
        check_q_learning_config(10, None, 0.5, 0.9, -0.5, 100, "sparse", 1)
    with pytest.raises(ValueError, match="epsilon schedule fraction is 0.0"):
        EpsilonSchedule(1.0, 0.1, 0.0)
    with pytest.raises(ValueError, match="epsilon schedule start is 2.0"):
        EpsilonSchedule(2.0, 0.1, 0.5)
    with pytest.raises(ValueError, match="prior beta is inf"):
        PriorTerm(lambda q: q, "pair", math.inf)
    with pytest.raises(ValueError, match="failure_penalty is -1.0"):
        run_lockstep([CLASSIC], [0], [0], 10, 10, failure_penalty=-1.0)
    with pytest.raises(ValueError, match=r"gamma \(value iteration needs a discount below 1\) is 1.0"):
        resolve_config(solver="value-iteration", gamma=1.0)
    with pytest.raises(ValueError, match="test_fraction is 1.0"):
        resolve_config(test_fraction=1.0)


# ----------------------------------------------------------------------------- bounds on both sides

from gan_transfer.hyperparameters import (  # noqa: E402
    MAX_SEARCH_SAMPLES,
    check_count,
    check_failure_penalty,
    check_prior_beta,
    check_prior_max_step,
    check_pull_step,
    check_q_value,
    check_sample_count,
    check_setting,
    check_ucb_bonus,
    max_samples,
)


@pytest.mark.parametrize(("check", "value", "bound"), [
    (lambda v: check_pull_step(v, "l2_beta"), 2.5, r"l2_beta is 2.5; expected a finite value in \[0, 1\]"),
    (lambda v: check_pull_step(v, "proposal_beta"), 50, r"proposal_beta is 50.0; expected a finite value in \[0, 1\]"),
    (lambda v: check_pull_step(v, "proposal_beta"), -0.1, r"\[0, 1\]"),
    (check_failure_penalty, 1e300, r"failure_penalty is 1e\+300; expected a finite value in \[0, 1\]"),
    (check_ucb_bonus, 1e3, r"ucb_bonus is 1000.0; expected a finite value in \[0, 100\]"),
    (check_q_value, 1e7, r"q_init is 10000000.0; expected a finite value in \[-1e\+06, 1e\+06\]"),
    (check_q_value, -math.inf, r"q_init is -inf"),
    (check_prior_beta, 11, r"prior_beta is 11.0; expected a finite value in \[0, 10\]"),
    (check_prior_max_step, 2, r"prior_max_step is 2.0; expected a finite value in \(0, 1\]"),
    (check_prior_max_step, 0, r"\(0, 1\]"),
])
def test_every_setting_is_bounded_on_both_sides(check, value, bound):
    with pytest.raises(ValueError, match=bound):
        check(value)


def test_counts_have_an_upper_bound_named_in_the_message():
    with pytest.raises(ValueError, match=r"stats_window_size is 1(0){19}; expected an integer <= 1,000,000"):
        QLearning(make_env(), stats_window_size=10**19)
    with pytest.raises(ValueError, match=r"n_samples is 10000000; expected an integer <= 100,000 \(the upper bound\)"):
        GANQLearning(make_env(), prior="default", init="global_search", n_samples=10**7)
    with pytest.raises(ValueError, match=r"requery_samples is 100000000; expected an integer <= 100,000"):
        GANQLearning(make_env(), prior="conditional_4x4", requery_samples=10**8)
    assert check_count(1e5, "total_timesteps", 1, 10**6) == 100_000
    for bad in (1.5, "100", True, None, math.nan):
        with pytest.raises(ValueError, match="total_timesteps is .*; expected an integer"):
            check_count(bad, "total_timesteps", 1, 10**6)


def test_the_samples_of_a_planning_prior_are_bounded_by_their_memory_at_the_map_size():
    assert max_samples(16) == MAX_SEARCH_SAMPLES  # a 4x4 table costs little
    assert max_samples(16, plans=True) > 50_000 and max_samples(256, plans=True) < 1000
    assert max_samples(64 * 64, plans=True) < 8  # 64x64: about 600 MB a table (measured)
    with pytest.raises(ValueError, match=r"requery_samples is 1000; with this prior at 256 states at most 814 tables"):
        check_sample_count(1000, "requery_samples", 256, plans=True)
    env16 = gym.make("RandomisedFrozenLake-v0", size=16, map_seed=0)
    with pytest.raises(ValueError, match="requery_samples is 5000; with this prior at 256 states"):
        GANQLearning(env16, prior="conditional", requery_samples=5000)


def _preset_values():
    from gan_transfer import presets

    for name in dir(presets):
        table = getattr(presets, name)
        if name.isupper() and hasattr(table, "items"):
            for key, value in table.items():
                yield f"{name}.{key}", key, value


@pytest.mark.parametrize(("where", "key", "value"), list(_preset_values()))
def test_every_shipped_preset_stays_accepted(where, key, value):
    if value is not None and not isinstance(value, (str, bool)):
        check_setting(key, value, where)


def test_the_thesis_presets_and_the_shipped_rows_stay_accepted():
    from gan_transfer import presets
    from gan_transfer.benchmark.specs import METHOD_SPECS

    QLearning(make_env(), **QLearning.thesis_preset(), l2_target=np.zeros((16, 4)), l2_beta=presets.THESIS_L2_BETA)
    GANQLearning(make_env(), prior="default", **GANQLearning.thesis_preset())
    for beta in presets.THESIS_PRIOR_BETA.values():
        check_prior_beta(beta)
    check_prior_max_step(presets.BOUNDED_PRIOR_STEP)
    for spec in METHOD_SPECS.values():
        check_prior_beta(spec.beta, f"{spec.name}.beta")
        if spec.max_step is not None:
            check_prior_max_step(spec.max_step, f"{spec.name}.max_step")
        check_setting("proposal_beta", spec.proposal_beta, f"{spec.name}.proposal_beta")
        check_sample_count(spec.requery_samples, f"{spec.name}.requery_samples")
        for key, value in spec.q_overrides:
            check_setting(key, value, f"{spec.name}.{key}")


def test_every_grid_of_the_recorded_searches_stays_accepted():
    import json
    from pathlib import Path

    from gan_transfer.benchmark import tune, tune_q

    root = Path(__file__).resolve().parents[1]
    pretrained = root / "gan_transfer" / "prior" / "pretrained"
    records = sorted(pretrained.glob("*selection*.json"))
    assert len(records) >= 2
    checked = 0
    for path in records:
        rec = json.loads(path.read_text())
        if "grid" in rec:  # gan-transfer tune's record
            tune.parse_grid(rec["grid"])
            checked += 1
        for cand in rec.get("candidates", []):  # the any-size search's record
            check_setting("proposal_beta", cand["proposal_beta"], f"{path.name}:{cand['name']}")
            for key, value in cand["q_overrides"]:
                check_setting(key, value, f"{path.name}:{cand['name']}")
            checked += 1
    for path in [root / "benchmarks" / "results" / "any_size_search" / "record.json"]:
        for cand in json.loads(path.read_text())["candidates"]:
            check_setting("proposal_beta", cand["proposal_beta"])
            checked += 1
    tuned = json.loads((root / "gan_transfer" / "benchmark" / "tuned_baselines.json").read_text())
    for search in tuned["searches"]:
        families = {fam: body["grid"] for fam, body in search["families"].items()}
        tune_q.parse_grid(families, search["size"])
        for body in search["families"].values():
            for value in body["chosen"]["settings"].items():
                check_setting(*value)
        checked += 1
    for path in sorted((root / "benchmarks" / "results" / "defaults_search").glob("*.json")):
        for key, value in json.loads(path.read_text())["summary"].get("gan_kwargs", {}).items():
            check_setting(key, value, f"{path.name}:{key}")
    assert checked >= 20
