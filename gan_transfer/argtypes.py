"""Argument types of the command line: each option's value checked as argparse parses it.

Every function here returns an argparse ``type=`` callable that turns the string into the value or
raises :class:`argparse.ArgumentTypeError` with one uniform message, so every bad value ends as
argparse's usage line and ``gan-transfer <command>: error: argument --flag: <message>`` (exit status
2) before the command does any work. Numbers are bounded on both sides, and the upper bounds of sizes
and counts keep the process well under 4 GiB of memory. This module needs nothing but the standard
library, so building the parser stays light.
"""

from __future__ import annotations

import argparse
import math
import re
from collections.abc import Callable

#: the largest seed any command takes (numpy's generators accept any non-negative integer; this keeps the
#: seed an int64 wherever it is stored)
MAX_SEED = 2**63 - 1
#: the largest map side (a checkpoint's cap, gan_transfer.prior.limits.MAX_MAP_SIZE: 64 x 64 = 4,096 states)
MAX_MAP_SIZE = 64
#: the largest number of torch or worker threads
MAX_THREADS = 1024
#: a torch device name: cpu, cuda, cuda:<i> or auto (whether the device exists is checked before any work)
_DEVICE = re.compile(r"^(cpu|auto|cuda(:[0-9]{1,3})?)$")
#: how a help text says its default itself: ``(default ...)``, ``(default: ...)`` or ``; default ...``
_SAYS_DEFAULT = re.compile(r"[(;,]\s*default\b|\bdefault:", re.IGNORECASE)


def _bounds(low: float | None, high: float | None, low_open: bool = False) -> str:
    """``[1, 1,000]``, ``(0, 1]``, ``>= 0`` ...: the range in words, for messages."""

    def fmt(x: float) -> str:
        return f"{x:,}" if isinstance(x, int) else f"{x:g}"

    if low is not None and high is not None:
        return f"{'(' if low_open else '['}{fmt(low)}, {fmt(high)}]"
    if low is not None:
        return f"{'>' if low_open else '>='} {fmt(low)}"
    return f"<= {fmt(high)}" if high is not None else "any"


def bounded_int(low: int | None = None, high: int | None = None, name: str = "bounded_int") -> Callable[[str], int]:
    """An integer in ``[low, high]`` (a bound of ``None``: none on that side).

    Written as digits (``1000``, ``-3``) or as a number with an integral value (``1e3``, ``2000.0``).

    :param low: smallest value accepted.
    :param high: largest value accepted.
    :param name: the function's name (argparse shows it in its usage of the type).
    :return: the argparse ``type=`` callable.
    """
    what = f"an integer in {_bounds(low, high)}"

    def parse(text: str) -> int:
        value: int | None
        try:
            value = int(text)
        except ValueError:
            try:
                number = float(text)
            except ValueError:
                number = math.nan
            value = int(number) if math.isfinite(number) and number == int(number) else None
        if value is None:
            raise argparse.ArgumentTypeError(f"expected {what}, got {text!r}")
        if (low is not None and value < low) or (high is not None and value > high):
            raise argparse.ArgumentTypeError(f"{value:,} is out of range; expected {what}")
        return value

    parse.__name__ = name
    return parse


def positive_int(upper: int | None = None) -> Callable[[str], int]:
    """An integer in ``[1, upper]``."""
    return bounded_int(1, upper, "positive_int")


def non_negative_int(upper: int | None = None) -> Callable[[str], int]:
    """An integer in ``[0, upper]``."""
    return bounded_int(0, upper, "non_negative_int")


def seed() -> Callable[[str], int]:
    """A seed: an integer in ``[0, 2**63 - 1]``."""
    return bounded_int(0, MAX_SEED, "seed")


def map_size(low: int = 2, high: int = MAX_MAP_SIZE) -> Callable[[str], int]:
    """A map side in ``[low, high]``."""
    return bounded_int(low, high, "map_size")


def finite_float(
    low: float | None = None, high: float | None = None, low_open: bool = False, name: str = "finite_float"
) -> Callable[[str], float]:
    """A finite number in ``[low, high]`` (``(low, high]`` when ``low_open``); never NaN or infinite.

    :param low: smallest value (excluded when ``low_open``).
    :param high: largest value accepted.
    :param low_open: exclude ``low`` itself.
    :param name: the function's name.
    :return: the argparse ``type=`` callable.
    """
    what = f"a finite number in {_bounds(low, high, low_open)}"

    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected {what}, got {text!r}") from None
        below = low is not None and (value <= low if low_open else value < low)
        if not math.isfinite(value) or below or (high is not None and value > high):
            raise argparse.ArgumentTypeError(f"{text!r} is out of range; expected {what}")
        return value

    parse.__name__ = name
    return parse


def positive_float(upper: float | None = None) -> Callable[[str], float]:
    """A finite number in ``(0, upper]``."""
    return finite_float(0.0, upper, low_open=True, name="positive_float")


def fraction(low_open: bool = False, high: float = 1.0) -> Callable[[str], float]:
    """A number in ``[0, high]`` (``(0, high]`` when ``low_open``): a probability or a share."""
    return finite_float(0.0, high, low_open=low_open, name="fraction")


def int_list(low: int, high: int, max_items: int = 64, name: str = "int_list") -> Callable[[str], tuple[int, ...]]:
    """Comma-separated integers, each in ``[low, high]``, at least one and at most ``max_items``, no repeats.

    :return: the argparse ``type=`` callable, giving a tuple in the order written.
    """
    element = bounded_int(low, high)

    def parse(text: str) -> tuple[int, ...]:
        parts = [p.strip() for p in text.split(",")]
        if not text.strip() or any(not p for p in parts):
            raise argparse.ArgumentTypeError(f"expected comma-separated integers in {_bounds(low, high)} "
                                             f"such as {low},{min(low + 2, high)}, got {text!r}")
        if len(parts) > max_items:
            raise argparse.ArgumentTypeError(f"{len(parts)} values; at most {max_items}")
        values = tuple(element(p) for p in parts)
        if len(set(values)) != len(values):
            raise argparse.ArgumentTypeError(f"{text!r} repeats a value")
        return values

    parse.__name__ = name
    return parse


def name_list(name: str = "name_list") -> Callable[[str], tuple[str, ...]]:
    """Comma-separated names, at least one, none empty (``--methods a,b``); which names exist is the command's check.

    :return: the argparse ``type=`` callable, giving a tuple in the order written.
    """

    def parse(text: str) -> tuple[str, ...]:
        parts = [p.strip() for p in text.split(",")]
        if not text.strip() or any(not p for p in parts):
            raise argparse.ArgumentTypeError(f"expected comma-separated names such as a,b (none empty), got {text!r}")
        return tuple(parts)

    parse.__name__ = name
    return parse


def non_empty(name: str = "text") -> Callable[[str], str]:
    """A string that is not empty or blank (a path, a name)."""

    def parse(text: str) -> str:
        if not text.strip():
            raise argparse.ArgumentTypeError(f"expected a non-empty value, got {text!r}")
        return text

    parse.__name__ = name
    return parse


def file_name() -> Callable[[str], str]:
    """A file name with no folder part (``--name``)."""

    def parse(text: str) -> str:
        if not text.strip() or "/" in text or "\\" in text or text in (".", ".."):
            raise argparse.ArgumentTypeError(f"{text!r} must be a file name (no folder part)")
        return text

    parse.__name__ = "file_name"
    return parse


def device() -> Callable[[str], str]:
    """A torch device name: ``cpu``, ``cuda``, ``cuda:<i>`` or ``auto`` (checked to exist before any work)."""

    def parse(text: str) -> str:
        if not _DEVICE.match(text):
            raise argparse.ArgumentTypeError(f"{text!r} is not a torch device; expected cpu, cuda, cuda:<i> or auto")
        return text

    parse.__name__ = "device"
    return parse


def says_default(text: str) -> bool:
    """Whether a help text states its default itself (``(default: every CPU)``, ``...; default the preset's``)."""
    return bool(_SAYS_DEFAULT.search(text))


def format_default(value: object) -> str:
    """A default as a user would type it: lists and tuples space- or comma-separated, as their option takes them."""
    if isinstance(value, (list, tuple)):
        return " ".join(map(str, value))
    return str(value)


class DefaultsHelpFormatter(argparse.HelpFormatter):
    """Every option's help ends with its default: ``(default: 1000)``, ``(default: off)`` for a flag.

    A help text that already says its default (:func:`says_default`) is left as written: an option whose
    default is ``None`` says there what happens when it is not given. ``--help`` and ``--version`` show none.
    """

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ""
        if not action.option_strings or says_default(text) or action.default is argparse.SUPPRESS:
            return text
        if isinstance(action, (argparse._HelpAction, argparse._VersionAction)):
            return text
        if isinstance(action, (argparse._StoreTrueAction, argparse._StoreFalseAction)):
            return f"{text} (default: {'off' if isinstance(action, argparse._StoreTrueAction) else 'on'})"
        if action.default is None:
            return text
        shown = format_default(action.default)
        if action.type is not None and getattr(action.type, "__name__", "") == "int_list":
            shown = ",".join(map(str, action.default))
        return f"{text} (default: {shown.replace('%', '%%')})"
