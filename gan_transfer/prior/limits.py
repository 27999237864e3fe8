"""What a prior checkpoint may ask for: the caps, and typed readers of its metadata fields.

A checkpoint's JSON declares an architecture, and the networks are built from it; a file that
declares ``generator_hidden: [25000, 25000]`` or ``size: 100000`` would make the loader allocate
gigabytes before any tensor is compared. Every field is therefore read here first, with its type and
range checked, and the parameter count it implies is compared with a cap, before anything is built.

The caps admit every prior this package makes at every map size up to :data:`MAX_MAP_SIZE`
(``64 x 64`` = 4,096 states): the thesis's Policy GAN at ``64 x 64`` has about 17.6 M generator and
8.5 M discriminator parameters, the conditional GAN about 8.5 M each, and a convolutional prior that
serves any size has far fewer. A Gaussian mixture holds ``K * d * d`` precision entries for ``d =
4 * n_states``, so its cap admits, for example, 12,016 components at ``4 x 4``, 759 at ``8 x 8`` or 47 at ``16 x 16``.

Every error is a ``ValueError`` naming the file (``source``) and the field.
"""

from __future__ import annotations

import math
from typing import Any

#: largest map side a checkpoint may declare (64 x 64 = 4,096 states)
MAX_MAP_SIZE = 64
#: most parameters (weights, biases, BatchNorm affine and statistics) one network may hold: 200 MB of float32
MAX_NETWORK_PARAMS = 50_000_000
#: most hidden layers one network may declare
MAX_HIDDEN_LAYERS = 32
#: most float64 entries (weights, means, precision factors) a Gaussian-mixture prior may hold: 400 MB
MAX_MIXTURE_PARAMS = 50_000_000
#: most bytes one stored tensor of map ids may hold (65,536 ids of 64 x 64 maps; 16 M of 4 x 4 maps)
MAX_MAP_ID_BYTES = 1 << 28
#: most bytes one map-id tensor of a prior stored in an agent's zip may hold: a prior's ids are those of the dataset
#: it was trained on, at most ``gan-transfer dataset``'s 16,777,216 states (a byte each: the CLI's
#: ``MAX_DATASET_STATES``); the shipped 4x4 prior's hold 61 kB
MAX_AGENT_MAP_ID_BYTES = 1 << 24
#: longest free-text field (a description, the package version) a checkpoint may hold
MAX_TEXT_CHARS = 4096


def _where(source: str, field: str) -> str:
    return f"{source}: field {field!r}"


def get_field(meta: dict[str, Any], field: str, source: str) -> Any:
    """The value at a dotted ``field`` (``"architecture.z_dim"``) of ``meta``, or a ValueError if absent.

    :param meta: the parsed metadata.
    :param field: dot-separated keys.
    :param source: the file, named in the error.
    :return: the value.
    """
    value: Any = meta
    for key in field.split("."):
        if not isinstance(value, dict) or key not in value:
            raise ValueError(f"{_where(source, field)} is missing")
        value = value[key]
    return value


def int_field(meta: dict[str, Any], field: str, source: str, low: int, high: int) -> int:
    """An integer field (JSON int, not bool or float) in ``[low, high]``.

    :return: the value.
    """
    value = get_field(meta, field, source)
    if isinstance(value, bool) or not isinstance(value, int):
        raise ValueError(f"{_where(source, field)} is {value!r}; expected an integer")
    if not low <= value <= high:
        raise ValueError(f"{_where(source, field)} is {value}; expected an integer in [{low}, {high}]")
    return value


def float_field(
    meta: dict[str, Any],
    field: str,
    source: str,
    low: float = -math.inf,
    high: float = math.inf,
    low_open: bool = False,
) -> float:
    """A finite number field in ``[low, high]`` (``(low, high]`` when ``low_open``).

    :return: the value as a float.
    """
    value = get_field(meta, field, source)
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ValueError(f"{_where(source, field)} is {value!r}; expected a finite number")
    if value > high or value < low or (low_open and value == low):
        bracket = "(" if low_open else "["
        raise ValueError(f"{_where(source, field)} is {value}; expected a number in {bracket}{low}, {high}]")
    return float(value)


def widths_field(meta: dict[str, Any], field: str, source: str) -> tuple[int, ...]:
    """A non-empty list of at most :data:`MAX_HIDDEN_LAYERS` positive layer widths, each within the network cap.

    :return: the widths.
    """
    value = get_field(meta, field, source)
    if not isinstance(value, list) or not value or len(value) > MAX_HIDDEN_LAYERS:
        raise ValueError(
            f"{_where(source, field)} is {_short(value)}; expected a list of 1 to {MAX_HIDDEN_LAYERS} layer widths"
        )
    for w in value:
        if isinstance(w, bool) or not isinstance(w, int) or not 1 <= w <= MAX_NETWORK_PARAMS:
            cap = MAX_NETWORK_PARAMS
            raise ValueError(f"{_where(source, field)} holds {w!r}; layer widths are integers in [1, {cap}]")
    return tuple(value)


def size_field(meta: dict[str, Any], source: str) -> tuple[int, int]:
    """The map side ``size`` (2 to :data:`MAX_MAP_SIZE`) and the ``n_states`` it implies (checked if present).

    :return: ``(size, n_states)``.
    """
    size = int_field(meta, "size", source, 2, MAX_MAP_SIZE)
    n_states = size * size
    if "n_states" in meta and (isinstance(meta["n_states"], bool) or meta["n_states"] != n_states):
        raise ValueError(f"{_where(source, 'n_states')} is {meta['n_states']!r}, but size {size} has {n_states} states")
    if "n_actions" in meta and (isinstance(meta["n_actions"], bool) or meta["n_actions"] != 4):
        raise ValueError(f"{_where(source, 'n_actions')} is {meta['n_actions']!r}; the maps have 4 actions")
    return size, n_states


def q_range_field(meta: dict[str, Any], source: str) -> tuple[float, float]:
    """``q_scale.low`` < ``q_scale.high``, both finite.

    :return: ``(low, high)``.
    """
    low = float_field(meta, "q_scale.low", source)
    high = float_field(meta, "q_scale.high", source)
    if not high > low:
        raise ValueError(f"{_where(source, 'q_scale')} has low {low} >= high {high}")
    return low, high


def _same(value: Any, expected: Any) -> bool:
    """Equal and of the same JSON type (``true`` is not ``1``, ``"0"`` is not ``0``), lists element by element."""
    if isinstance(expected, list):
        return isinstance(value, list) and len(value) == len(expected) and all(map(_same, value, expected))
    if isinstance(expected, bool) or isinstance(value, bool):
        return isinstance(value, bool) and isinstance(expected, bool) and value == expected
    if isinstance(expected, (int, float)) and not isinstance(expected, bool):
        return isinstance(value, (int, float)) and value == expected
    return type(value) is type(expected) and value == expected


def constant_field(meta: dict[str, Any], field: str, source: str, expected: Any) -> None:
    """A field the format fixes (``conditional: true``, ``covariance_type: "full"``): absent, or exactly ``expected``.

    :raises ValueError: the field holds anything else.
    """
    try:
        value = get_field(meta, field, source)
    except ValueError:
        return
    if not _same(value, expected):
        raise ValueError(f"{_where(source, field)} is {_short(value)}; this format has {expected!r}")


def text_fields(meta: dict[str, Any], source: str, *fields: str) -> None:
    """Free-text fields (descriptions, the package version): absent, or strings of at most :data:`MAX_TEXT_CHARS`.

    :raises ValueError: naming the first field that is not a short string.
    """
    for field in fields:
        try:
            value = get_field(meta, field, source)
        except ValueError:
            continue
        if not isinstance(value, str) or len(value) > MAX_TEXT_CHARS:
            raise ValueError(f"{_where(source, field)} is {_short(value)}; expected a string of at most "
                             f"{MAX_TEXT_CHARS} characters")


def optional_dict(meta: dict[str, Any], field: str, source: str) -> dict[str, Any]:
    """A free-form record (``dataset``, ``training``): a JSON object, or absent/null for an empty one."""
    value = meta.get(field)
    if value is None:
        return {}
    if not isinstance(value, dict):
        raise ValueError(f"{_where(source, field)} is a {type(value).__name__}; expected a JSON object")
    return dict(value)


def optional_bool(meta: dict[str, Any], field: str, source: str, default: bool = False) -> bool:
    """A boolean flag, ``default`` when absent."""
    value = meta.get(field, default)
    if not isinstance(value, bool):
        raise ValueError(f"{_where(source, field)} is {value!r}; expected true or false")
    return value


def check_params(n_params: int, field: str, source: str, cap: int = MAX_NETWORK_PARAMS, what: str = "network") -> None:
    """Refuse a declared architecture whose parameter count is over ``cap``, before anything is allocated.

    :param n_params: parameters the declared fields imply (an exact Python int: no overflow).
    :param field: the field(s) that declare it, named in the error.
    """
    if n_params > cap:
        raise ValueError(
            f"{_where(source, field)} declares a {what} of {n_params:,} parameters, over the {cap:,}-parameter cap"
        )


def mlp_params(sizes: list[int] | tuple[int, ...]) -> int:
    """Weights and biases of a chain of linear layers ``sizes[0] -> sizes[1] -> ... -> sizes[-1]``."""
    return sum(a * b + b for a, b in zip(sizes[:-1], sizes[1:]))


def _short(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 80 else text[:77] + "..."
