"""One validator for hyperparameter ranges, shared by the SB3 agents and both engines.

Every learning rate, discount, exploration probability and step size the package accepts is
checked here, so the agents (:class:`~gan_transfer.agents.QLearning`, ``GANQLearning``), the
dataset engine and the lockstep engine refuse the same values with the same message, e.g.
``ValueError("learning_rate is inf; expected a finite value in (0, 1]")``. A schedule (a callable
of the progress remaining, SB3's convention) is checked at the start, the middle and the end of
training. This module needs nothing but numpy and the standard library.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np

#: Progress-remaining points (SB3's convention: 1 at the start of training, 0 at the end) where a
#: schedule's value is checked.
SCHEDULE_CHECK_POINTS = (1.0, 0.5, 0.0)


def _expected(low: float, high: float, low_open: bool, high_open: bool) -> str:
    if math.isinf(low) and math.isinf(high):
        return "a finite number"
    opening = "(" if low_open or math.isinf(low) else "["
    closing = ")" if high_open or math.isinf(high) else "]"
    return f"a finite value in {opening}{low:g}, {high:g}{closing}"


def as_number(value: Any, name: str) -> float:
    """``value`` as a Python float, refusing what is not a real number (strings, bools, None, arrays).

    :param value: the value given.
    :param name: the hyperparameter's name, for the error message.
    :return: the value as a float (may be NaN or infinite; see :func:`check_finite`).
    """
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ValueError(f"{name} is {value!r}; expected a number")
    return float(value)


def check_range(
    value: Any,
    name: str,
    low: float = -math.inf,
    high: float = math.inf,
    low_open: bool = False,
    high_open: bool = False,
) -> float:
    """A finite number in the interval from ``low`` to ``high``, or a ``ValueError`` naming it.

    :param value: the value given.
    :param name: the hyperparameter's name.
    :param low: the lower bound.
    :param high: the upper bound (``inf``: none).
    :param low_open: ``low`` itself is refused.
    :param high_open: ``high`` itself is refused.
    :return: the value as a float.
    """
    number = as_number(value, name)
    inside = (number > low if low_open else number >= low) and (number < high if high_open else number <= high)
    if not math.isfinite(number) or not inside:
        raise ValueError(f"{name} is {number}; expected {_expected(low, high, low_open, high_open)}")
    return number


def check_finite(value: Any, name: str) -> float:
    """Any finite number.

    :param value: the value given.
    :param name: the hyperparameter's name.
    :return: the value as a float.
    """
    return check_range(value, name)


def check_nonnegative(value: Any, name: str) -> float:
    """A finite number ``>= 0`` (step sizes, penalties).

    :param value: the value given.
    :param name: the hyperparameter's name.
    :return: the value as a float.
    """
    return check_range(value, name, 0.0)


def check_positive(value: Any, name: str) -> float:
    """A finite number ``> 0`` (bounds, scales).

    :param value: the value given.
    :param name: the hyperparameter's name.
    :return: the value as a float.
    """
    return check_range(value, name, 0.0, low_open=True)


def check_probability(value: Any, name: str) -> float:
    """A probability in ``[0, 1]``.

    :param value: the value given.
    :param name: the hyperparameter's name.
    :return: the value as a float.
    """
    return check_range(value, name, 0.0, 1.0)


def check_fraction(value: Any, name: str, allow_zero: bool = False) -> float:
    """A share of something in ``(0, 1]`` (``[0, 1]`` with ``allow_zero``), e.g. ``exploration_fraction``.

    :param value: the value given.
    :param name: the hyperparameter's name.
    :param allow_zero: accept 0.
    :return: the value as a float.
    """
    return check_range(value, name, 0.0, 1.0, low_open=not allow_zero)


def check_gamma(value: Any, name: str = "gamma") -> float:
    """A discount factor in ``[0, 1]``.

    :param value: the value given.
    :param name: the hyperparameter's name.
    :return: the value as a float.
    """
    return check_probability(value, name)


def check_epsilon(value: Any, name: str = "epsilon") -> float:
    """An exploration probability in ``[0, 1]``.

    :param value: the value given.
    :param name: the hyperparameter's name.
    :return: the value as a float.
    """
    return check_probability(value, name)


def check_schedule(
    schedule: Callable[[float], float],
    name: str,
    check: Callable[[Any, str], float],
) -> Callable[[float], float]:
    """A schedule whose values at :data:`SCHEDULE_CHECK_POINTS` all pass ``check``.

    :param schedule: a callable of the progress remaining (1 at the start of training, 0 at the end).
    :param name: the hyperparameter's name.
    :param check: the check of one value, e.g. :func:`check_epsilon`.
    :return: the schedule, unchanged.
    """
    for progress in SCHEDULE_CHECK_POINTS:
        try:
            value = schedule(progress)
        except Exception as err:  # a user's callable: report whatever it raised as a bad setting
            raise ValueError(f"{name} schedule failed at progress_remaining {progress}: {err!r}") from None
        check(value, f"{name} (the schedule's value at progress_remaining {progress})")
    return schedule


def check_learning_rate(value: Any, name: str = "learning_rate") -> Any:
    """A learning rate in ``(0, 1]``, or a schedule whose values are (checked at the start, middle and end).

    A TD step size above 1 overshoots its target and diverges; an infinite one turns the table NaN.

    :param value: a number or a callable of the progress remaining.
    :param name: the hyperparameter's name.
    :return: the value as a float, or the schedule unchanged.
    """

    def one(v: Any, label: str) -> float:
        return check_range(v, label, 0.0, 1.0, low_open=True)

    if callable(value):
        return check_schedule(value, name, one)
    return one(value, name)


def check_int(value: Any, name: str, minimum: int | None = None) -> int:
    """An integer (not a bool, not a float) ``>= minimum``.

    :param value: the value given.
    :param name: the hyperparameter's name.
    :param minimum: the smallest value accepted (``None``: any).
    :return: the value as a Python int.
    """
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
        raise ValueError(f"{name} is {value!r}; expected an integer")
    if minimum is not None and value < minimum:
        raise ValueError(f"{name} is {value}; expected an integer >= {minimum}")
    return int(value)


def check_choice(value: Any, name: str, choices: tuple[Any, ...]) -> Any:
    """One of ``choices``.

    :param value: the value given.
    :param name: the hyperparameter's name.
    :param choices: the accepted values.
    :return: the value.
    """
    if not any(value == c and type(value) is type(c) for c in choices):
        raise ValueError(f"unknown {name} {value!r}; expected one of {choices}")
    return value
