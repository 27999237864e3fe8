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
