"""The agents' zip format: plain JSON plus safetensors, checked in full before anything is allocated.

Stable-Baselines3's own zips keep the algorithm's attributes in a ``data`` JSON member whose
non-JSON fields (spaces, schedules, numpy arrays) are cloudpickled, and its tensors in ``.pth``
members read by ``torch.load``: a crafted ``data`` member runs code on load (SB3 issue #2281).
This format has exactly two members and nothing in it is ever unpickled:

- ``agent.json``: the algorithm's class name, the package and format versions, the spaces described
  as ``{"type": "Discrete", "n": 16, "start": 0}``, the learning rate as a float or a declared
  schedule (SB3's :class:`~stable_baselines3.common.utils.ConstantSchedule` or
  :class:`~stable_baselines3.common.utils.LinearSchedule`), every saved attribute as plain JSON,
  and the name, dtype and shape of every tensor;
- ``tensors.safetensors``: the Q-table (``q_table``) and the algorithm's extra tensors
  (``extra.<name>``: the L2 target, a prior's weights), raw bytes behind a JSON header.

Reading checks the zip's members and their declared sizes first, then parses the JSON (with
:func:`gan_transfer.jsonio.parse_json`: bounded size and depth), then parses the safetensors header
by hand and compares it with the tensors the JSON declares, and only then reads the tensor bytes.
Every refusal is a ``ValueError`` naming the file and the problem: every field is type- and
range-checked (a list where a dtype, a policy name or a number belongs included), and so are the
values the constructor re-checks on load (a setting out of its bounds,
:mod:`gan_transfer.hyperparameters`) and the last observations (state indices of the saved space,
one per env), so a crafted file cannot reach ``learn`` with an index outside the table.

A file never chooses a path: ``load`` ignores the ``tensorboard_log`` stored in the zip (SB3's
``load`` restores it) and takes a folder only from its own arguments
(``load(path, env, tensorboard_log=...)``); no other stored field is used as a path. Nor does a file
size an allocation: the table and tensor shapes are bounded here, and the counts of generated tables
(``n_samples``, ``requery_samples``) and ``stats_window_size`` by the constructor's checks.

Limits (a file beyond them is refused before it is read; a legitimate file is far below them: the
shipped 4x4 prior is under 4 MB, a 16x16 map has 256 states, a 1000x1000 map 10**6):

- :data:`MAX_N_STATES` states, :data:`MAX_N_ACTIONS` actions;
- :data:`MAX_TENSOR_BYTES` bytes of tensors in all, :data:`MAX_TENSORS` tensors;
- :data:`MAX_JSON_BYTES` bytes of JSON, :data:`MAX_HEADER_BYTES` bytes of safetensors header.
"""

from __future__ import annotations

import collections
import io
import json  # writing only: every read goes through gan_transfer.jsonio.parse_json
import math
import os
import pathlib
import struct
import tempfile
import zipfile
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any, BinaryIO

import numpy as np
import torch as th
from gymnasium import spaces
from safetensors import SafetensorError
from safetensors.torch import load as load_safetensors_bytes
from safetensors.torch import save as save_safetensors_bytes
from stable_baselines3.common.utils import ConstantSchedule, FloatSchedule, LinearSchedule

from gan_transfer.hyperparameters import check_fraction, check_learning_rate
from gan_transfer.jsonio import parse_json

FORMAT = "gan_transfer.agent"
FORMAT_VERSION = 1
JSON_MEMBER = "agent.json"
TENSORS_MEMBER = "tensors.safetensors"
Q_TABLE = "q_table"
EXTRA_PREFIX = "extra."

#: Most states an agent zip may declare (a 1000x1000 map; the package's largest maps are 16x16).
MAX_N_STATES = 1_000_000
#: Most actions an agent zip may declare (FrozenLake has 4).
MAX_N_ACTIONS = 1024
#: Most bytes of tensors in one zip, the Q-table included (the shipped priors are under 4 MB).
MAX_TENSOR_BYTES = 512 * 1024 * 1024
#: Most tensors in one zip (the shipped priors have about 40).
MAX_TENSORS = 10_000
#: Largest ``agent.json`` (a real one is a few kB to a few tens of kB).
MAX_JSON_BYTES = 4 * 1024 * 1024
#: Largest safetensors header (about 100 bytes per tensor).
MAX_HEADER_BYTES = 4 * 1024 * 1024
#: Longest tensor name.
MAX_NAME_LENGTH = 512
#: Largest zip file read: the members at their limits, plus the zip's own records.
MAX_ZIP_BYTES = MAX_TENSOR_BYTES + MAX_HEADER_BYTES + MAX_JSON_BYTES + (1 << 20)

#: torch dtype name -> (safetensors dtype code, bytes per element): the dtypes an agent zip may hold.
DTYPES: dict[str, tuple[str, int]] = {
    "float64": ("F64", 8),
    "float32": ("F32", 4),
    "float16": ("F16", 2),
    "bfloat16": ("BF16", 2),
    "int64": ("I64", 8),
    "int32": ("I32", 4),
    "int16": ("I16", 2),
    "int8": ("I8", 1),
    "uint8": ("U8", 1),
    "bool": ("BOOL", 1),
}
_CODE_TO_DTYPE = {code: name for name, (code, _) in DTYPES.items()}
_DOCUMENT_KEYS = {
    "format", "format_version", "algorithm", "package_version", "system_info", "policy",
    "observation_space", "action_space", "learning_rate", "attributes", "tensors",
}  # fmt: skip
_SB3_MEMBERS = {"data", "policy.pth", "pytorch_variables.pth", "_stable_baselines3_version"}
_FIXED_ZIP_TIME = (1980, 1, 1, 0, 0, 0)

PathOrFile = str | os.PathLike | BinaryIO | io.BufferedIOBase


class PickledZipError(ValueError):
    """The file is a zip in SB3's own (pickled) format: reading it can run code, so it is refused."""


# ----------------------------------------------------------------------------- attribute codecs


class Codec:
    """How one attribute travels as plain JSON: ``encode`` at save, ``decode`` (with checks) at load."""

    def encode(self, value: Any, name: str) -> Any:
        """The attribute as plain JSON (a ``ValueError`` if it cannot be)."""
        return to_plain_json(value, name)

    def decode(self, value: Any, name: str) -> Any:
        """The attribute from its JSON, or a ``ValueError`` naming what is wrong with it."""
        raise NotImplementedError


class Bool(Codec):
    """``true`` / ``false``."""

    def decode(self, value: Any, name: str) -> bool:
        if not isinstance(value, bool):
            raise ValueError(f"attribute {name!r} is {_short(value)}; expected true or false")
        return value


#: Largest integer an attribute may hold (numpy's int64): a larger one overflows where it is used.
MAX_INT = 2**63 - 1


class Int(Codec):
    """An integer in ``[minimum, maximum]``."""

    def __init__(self, minimum: int | None = 0, maximum: int = MAX_INT) -> None:
        self.minimum, self.maximum = minimum, maximum

    def encode(self, value: Any, name: str) -> int:
        return int(value)

    def decode(self, value: Any, name: str) -> int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ValueError(f"attribute {name!r} is {_short(value)}; expected an integer")
        if self.minimum is not None and value < self.minimum:
            raise ValueError(f"attribute {name!r} is {value}; expected an integer >= {self.minimum}")
        if value > self.maximum:
            raise ValueError(f"attribute {name!r} is {_short(value)}; expected an integer <= {self.maximum:,}")
        return value


class Float(Codec):
    """A finite number in ``[low, high]``."""

    def __init__(self, low: float = -math.inf, high: float = math.inf) -> None:
        self.low, self.high = low, high

    def encode(self, value: Any, name: str) -> float:
        return float(value)

    def decode(self, value: Any, name: str) -> float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ValueError(f"attribute {name!r} is {_short(value)}; expected a number")
        if not (math.isfinite(value) and self.low <= value <= self.high):
            raise ValueError(f"attribute {name!r} is {value}; expected a finite value in [{self.low}, {self.high}]")
        return float(value)


class Str(Codec):
    """A string, one of ``choices`` when given."""

    def __init__(self, choices: tuple[str, ...] | None = None, max_length: int = 4096) -> None:
        self.choices, self.max_length = choices, max_length

    def decode(self, value: Any, name: str) -> str:
        if not isinstance(value, str) or len(value) > self.max_length:
            raise ValueError(f"attribute {name!r} is {_short(value)}; expected a string")
        if self.choices is not None and value not in self.choices:
            raise ValueError(f"attribute {name!r} is {value!r}; expected one of {self.choices}")
        return value


class Optional(Codec):
    """``null`` or what ``inner`` accepts."""

    def __init__(self, inner: Codec) -> None:
        self.inner = inner

    def encode(self, value: Any, name: str) -> Any:
        return None if value is None else self.inner.encode(value, name)

    def decode(self, value: Any, name: str) -> Any:
        return None if value is None else self.inner.decode(value, name)


class PlainDict(Codec):
    """A JSON object of plain values (a prior's metadata, a search result), kept as it is."""

    def decode(self, value: Any, name: str) -> dict:
        if not isinstance(value, dict):
            raise ValueError(f"attribute {name!r} is {_short(value)}; expected a JSON object")
        _refuse_pickled_fields(value, name)
        return value


class Record(Codec):
    """A dataclass of plain fields (the state of one part of an agent), each field checked by its own codec.

    :param cls: the dataclass; built from the decoded fields by keyword.
    :param fields: field name -> codec; the JSON object must have exactly these keys.
    """

    def __init__(self, cls: type, fields: dict[str, Codec]) -> None:
        self.cls, self.fields = cls, dict(fields)

    def encode(self, value: Any, name: str) -> dict[str, Any]:
        return {key: codec.encode(getattr(value, key), f"{name}.{key}") for key, codec in self.fields.items()}

    def decode(self, value: Any, name: str) -> Any:
        if not isinstance(value, dict) or set(value) != set(self.fields):
            raise ValueError(f"attribute {name!r} is {_short(value)}; expected a JSON object with exactly the "
                             f"fields {sorted(self.fields)}")
        return self.cls(**{key: codec.decode(value[key], f"{name}.{key}") for key, codec in self.fields.items()})


class EpisodeInfos(Codec):
    """SB3's ``ep_info_buffer``: a deque of Monitor records ``{"r": return, "l": length, "t": time}``."""

    def __init__(self, maxlen_attribute: str = "_stats_window_size") -> None:
        self.maxlen_attribute = maxlen_attribute

    def encode(self, value: Any, name: str) -> list[dict[str, float]] | None:
        if value is None:
            return None
        return [{"r": float(ep["r"]), "l": int(ep["l"]), "t": float(ep["t"])} for ep in value]

    def decode(self, value: Any, name: str) -> list[dict[str, float]] | None:
        if value is None:
            return None
        if not isinstance(value, list) or len(value) > 1_000_000:
            raise ValueError(f"attribute {name!r} must be a list of episode records")
        records = []
        for ep in value:
            if not isinstance(ep, dict) or set(ep) != {"r", "l", "t"}:
                raise ValueError(f"attribute {name!r} holds {_short(ep)}; expected {{'r': ..., 'l': ..., 't': ...}}")
            records.append({"r": Float().decode(ep["r"], f"{name}.r"), "l": Int(0).decode(ep["l"], f"{name}.l"),
                            "t": Float().decode(ep["t"], f"{name}.t")})
        return records


class Flags(Codec):
    """SB3's ``ep_success_buffer``: a deque of booleans."""

    def encode(self, value: Any, name: str) -> list[bool] | None:
        return None if value is None else [bool(v) for v in value]

    def decode(self, value: Any, name: str) -> list[bool] | None:
        if value is None:
            return None
        if not isinstance(value, list) or len(value) > 1_000_000 or not all(isinstance(v, bool) for v in value):
            raise ValueError(f"attribute {name!r} must be a list of true/false flags")
        return value


class States(Codec):
    """The last observations of a VecEnv, ``[n_envs]`` state indices (``null`` before the first reset)."""

    def encode(self, value: Any, name: str) -> list[int] | None:
        if value is None:
            return None
        return [int(v) for v in np.asarray(value).reshape(-1)]

    def decode(self, value: Any, name: str) -> np.ndarray | None:
        if value is None:
            return None
        if (not isinstance(value, list) or not value or len(value) > 1_000_000
                or not all(isinstance(v, int) and not isinstance(v, bool) and 0 <= v < MAX_N_STATES for v in value)):
            raise ValueError(f"attribute {name!r} must be a list of state indices")
        return np.asarray(value, dtype=np.int64)


class RngState(Codec):
    """The state of a numpy ``Generator``'s bit generator (ints in plain JSON); checked by setting it."""

    def decode(self, value: Any, name: str) -> dict | None:
        if value is None:
            return None
        expected = np.random.default_rng().bit_generator.state
        if not isinstance(value, dict) or value.get("bit_generator") != expected["bit_generator"]:
            raise ValueError(f"attribute {name!r} is not a {expected['bit_generator']} generator state")
        try:
            np.random.default_rng().bit_generator.state = value
        except (TypeError, ValueError, KeyError, OverflowError) as err:
            raise ValueError(f"attribute {name!r} is not a valid generator state: {err}") from None
        return value


def check_last_obs(last_obs: np.ndarray | None, n_states: int, n_envs: int, where: str) -> None:
    """A loaded agent's last observations: one state index of its space per env (``None``: reset first).

    :param last_obs: the decoded ``_last_obs``.
    :param n_states: the observation space's size.
    :param n_envs: the agent's number of envs.
    :param where: the file, for the message.
    """
    if last_obs is None:
        return
    if last_obs.shape != (n_envs,):
        raise ValueError(f"{where}: attribute '_last_obs' holds {last_obs.size} observations for {n_envs} envs")
    if last_obs.size and (last_obs.min() < 0 or last_obs.max() >= n_states):
        raise ValueError(f"{where}: attribute '_last_obs' holds the state {int(last_obs.max())}; the observation "
                         f"space has states 0..{n_states - 1}")


def restore_deque(values: list | None, maxlen: int) -> collections.deque | None:
    """SB3's episode buffers are deques of ``maxlen`` ``stats_window_size``."""
    return None if values is None else collections.deque(values, maxlen=maxlen)


def _short(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 80 else text[:77] + "..."


def to_plain_json(value: Any, name: str, depth: int = 0) -> Any:
    """``value`` as plain JSON types (numpy scalars and tuples converted), or a ``ValueError`` naming it."""
    if depth > 32:
        raise ValueError(f"attribute {name!r} nests too deeply to be saved")
    if value is None or isinstance(value, (bool, str)):
        return value
    if isinstance(value, (np.bool_,)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        if not math.isfinite(float(value)):
            raise ValueError(f"attribute {name!r} holds the non-finite number {value}; it cannot be saved")
        return float(value)
    if isinstance(value, (list, tuple)):
        return [to_plain_json(v, name, depth + 1) for v in value]
    if isinstance(value, dict):
        if not all(isinstance(k, str) for k in value):
            raise ValueError(f"attribute {name!r} has non-string keys; it cannot be saved as JSON")
        return {k: to_plain_json(v, name, depth + 1) for k, v in value.items()}
    raise ValueError(
        f"attribute {name!r} is a {type(value).__name__}, which has no plain-JSON form; this format never "
        "pickles, so exclude it (save(path, exclude=[...])) or store it in a JSON-able form"
    )


def _refuse_pickled_fields(value: Any, where: str) -> None:
    """Refuse SB3's ``{":type:": ..., ":serialized:": <cloudpickle>}`` anywhere in a JSON value."""
    stack = [value]
    while stack:
        item = stack.pop()
        if isinstance(item, dict):
            if ":serialized:" in item or ":type:" in item:
                raise ValueError(
                    f"{where} holds a ':serialized:' field (an SB3 cloudpickle); this format never unpickles"
                )
            stack.extend(item.values())
        elif isinstance(item, list):
            stack.extend(item)


# ----------------------------------------------------------------------------- spaces and schedules


def encode_space(space: spaces.Space, what: str) -> dict[str, Any]:
    """A ``Discrete`` space as ``{"type": "Discrete", "n": n, "start": start}``."""
    if not isinstance(space, spaces.Discrete):
        raise ValueError(f"the {what} space {space!r} is not Discrete; only tabular agents are saved in this format")
    return {"type": "Discrete", "n": int(space.n), "start": int(space.start)}


def decode_space(desc: Any, what: str, maximum: int) -> spaces.Discrete:
    """The ``Discrete`` space described by :func:`encode_space`, with at most ``maximum`` elements."""
    if not isinstance(desc, dict) or set(desc) != {"type", "n", "start"} or desc["type"] != "Discrete":
        raise ValueError(f"the {what} space must be described as {{'type': 'Discrete', 'n': ..., 'start': ...}}, "
                         f"got {_short(desc)}")
    n, start = desc["n"], desc["start"]
    for key, v in (("n", n), ("start", start)):
        if isinstance(v, bool) or not isinstance(v, int):
            raise ValueError(f"the {what} space's {key} is {_short(v)}; expected an integer")
    if not 1 <= n <= maximum:
        raise ValueError(f"the {what} space has {n} elements; this format accepts 1 to {maximum}")
    if abs(start) > MAX_N_STATES:
        raise ValueError(f"the {what} space starts at {start}; expected a small integer")
    return spaces.Discrete(n, start=start)


def _unwrap_schedule(schedule: Any) -> Any:
    return schedule.value_schedule if type(schedule) is FloatSchedule else schedule


def encode_learning_rate(learning_rate: Any, cls_name: str) -> float | dict[str, Any]:
    """The learning rate as a float or a declared schedule; any other callable is refused.

    :param learning_rate: a number, SB3's ``ConstantSchedule`` / ``LinearSchedule`` (wrapped in a
        ``FloatSchedule`` or not).
    :param cls_name: the algorithm's name, for the message.
    :return: its plain-JSON description.
    """
    schedule = _unwrap_schedule(learning_rate)
    if not callable(schedule):
        return float(schedule)
    if type(schedule) is ConstantSchedule:
        return {"schedule": "constant", "value": float(schedule.val)}
    if type(schedule) is LinearSchedule:
        return {"schedule": "linear", "start": float(schedule.start), "end": float(schedule.end),
                "end_fraction": float(schedule.end_fraction)}
    raise ValueError(
        f"{cls_name}.save cannot store the learning_rate {learning_rate!r}: an arbitrary callable could only be "
        "pickled, and loading a pickle can run code. Use a float or a declared schedule, "
        "stable_baselines3.common.utils.LinearSchedule(start, end, end_fraction) or ConstantSchedule(value)"
    )


def decode_learning_rate(desc: Any) -> float | ConstantSchedule | LinearSchedule:
    """The learning rate described by :func:`encode_learning_rate`, checked to lie in (0, 1]."""
    if isinstance(desc, dict):
        kind = desc.get("schedule")
        if not isinstance(kind, str):
            kind = None
        keys = {"constant": {"schedule", "value"}, "linear": {"schedule", "start", "end", "end_fraction"}}
        if kind not in keys or set(desc) != keys[kind]:
            raise ValueError(f"learning_rate {_short(desc)} is not a declared schedule "
                             "({'schedule': 'constant', 'value': v} or {'schedule': 'linear', 'start': a, 'end': b, "
                             "'end_fraction': f})")
        if kind == "constant":
            return ConstantSchedule(check_learning_rate(desc["value"]))
        fraction = check_fraction(desc["end_fraction"], "learning_rate schedule's end_fraction")
        return LinearSchedule(check_learning_rate(desc["start"], "learning_rate schedule's start"),
                              check_learning_rate(desc["end"], "learning_rate schedule's end"), fraction)
    return check_learning_rate(desc)


# ----------------------------------------------------------------------------- tensors


@dataclass(frozen=True)
class TensorSpec:
    """Name, dtype (torch name without ``torch.``) and shape of one stored tensor."""

    name: str
    dtype: str
    shape: tuple[int, ...]

    @property
    def nbytes(self) -> int:
        """Bytes of the tensor's data (exact: Python integers do not overflow)."""
        return math.prod(self.shape) * DTYPES[self.dtype][1]

    def as_json(self) -> dict[str, Any]:
        """The spec as the JSON document stores it."""
        return {"name": self.name, "dtype": self.dtype, "shape": list(self.shape)}

    @classmethod
    def of(cls, name: str, tensor: th.Tensor) -> TensorSpec:
        """The spec of a tensor."""
        return cls(name, str(tensor.dtype).replace("torch.", ""), tuple(int(d) for d in tensor.shape))


def _check_total(specs: list[TensorSpec], where: str) -> None:
    if len(specs) > MAX_TENSORS:
        raise ValueError(f"{where} declares {len(specs)} tensors; this format accepts at most {MAX_TENSORS}")
    total = sum(s.nbytes for s in specs)
    if total > MAX_TENSOR_BYTES:
        raise ValueError(f"{where} declares {total} bytes of tensors, over the {MAX_TENSOR_BYTES}-byte limit "
                         f"(largest: {max(specs, key=lambda s: s.nbytes).name!r})")


def parse_tensor_specs(desc: Any, where: str) -> list[TensorSpec]:
    """The tensor list of ``agent.json``, checked: names unique, dtypes known, shapes small enough."""
    if not isinstance(desc, list):
        raise ValueError(f"{where}: 'tensors' must be a list of {{'name', 'dtype', 'shape'}} records")
    if len(desc) > MAX_TENSORS:
        raise ValueError(f"{where} declares {len(desc)} tensors; this format accepts at most {MAX_TENSORS}")
    specs: list[TensorSpec] = []
    for item in desc:
        if not isinstance(item, dict) or set(item) != {"name", "dtype", "shape"}:
            raise ValueError(f"{where}: tensor record {_short(item)} must have exactly 'name', 'dtype', 'shape'")
        name, dtype, shape = item["name"], item["dtype"], item["shape"]
        if not isinstance(name, str) or not 0 < len(name) <= MAX_NAME_LENGTH:
            raise ValueError(f"{where}: tensor name {_short(name)} must be a non-empty string")
        if not isinstance(dtype, str) or dtype not in DTYPES:
            raise ValueError(f"{where}: tensor {name!r} has dtype {_short(dtype)}; expected one of {tuple(DTYPES)}")
        specs.append(TensorSpec(name, dtype, _parse_shape(shape, f"{where}: tensor {name!r}")))
    names = [s.name for s in specs]
    if len(set(names)) != len(names):
        raise ValueError(f"{where} declares a tensor name twice")
    _check_total(specs, where)
    return specs


def check_declared_extras(extras: list[TensorSpec], exact: Mapping[str, TensorSpec], bounded: Mapping[str, int],
                          reason: str, where: str) -> None:
    """An agent's extra tensors as its class stores them, checked from ``agent.json`` before any byte is read.

    The bound of what one load reads (the format's own is :data:`MAX_TENSOR_BYTES`) is then the class's: a zip
    declaring a tensor its agent never stores, or one larger than the agent's spaces and prior imply, is refused
    before the tensor member is opened (a 500 MB extra tensor was read, and copied, before its error).

    :param extras: the declared tensors after the Q-table.
    :param exact: name -> the spec a tensor of that name must have (the Q-table's companions, a prior's layout).
    :param bounded: name prefix -> the most bytes each tensor under it may hold.
    :param reason: what the bounds are, for the error (``"a QLearning agent"``).
    :param where: the zip, named in the error.
    :raises ValueError: naming the first tensor refused and the bound.
    """
    for spec in extras:
        if spec.name in exact:
            if spec != exact[spec.name]:
                raise ValueError(f"{where}: tensor {spec.name!r} is {spec.dtype} {list(spec.shape)}; {reason} stores "
                                 f"it as {exact[spec.name].dtype} {list(exact[spec.name].shape)}")
            continue
        most = next((b for prefix, b in bounded.items() if spec.name.startswith(prefix)), None)
        if most is None:
            raise ValueError(f"{where}: tensor {spec.name!r} is not one {reason} stores (refused before reading)")
        if spec.nbytes > most:
            raise ValueError(f"{where}: tensor {spec.name!r} declares {spec.nbytes:,} bytes; {reason} stores at most "
                             f"{most:,} under {spec.name.rsplit('.', 1)[0]!r} (refused before reading)")


def _parse_shape(shape: Any, where: str) -> tuple[int, ...]:
    if not isinstance(shape, list) or len(shape) > 8:
        raise ValueError(f"{where} has shape {_short(shape)}; expected a list of at most 8 dimensions")
    for d in shape:
        if isinstance(d, bool) or not isinstance(d, int) or not 0 <= d <= MAX_TENSOR_BYTES:
            raise ValueError(f"{where} has shape {_short(shape)}; dimensions must be integers in "
                             f"[0, {MAX_TENSOR_BYTES}]")
    return tuple(shape)


def _check_safetensors_header(header: Any, specs: list[TensorSpec], data_size: int, where: str) -> None:
    """The safetensors header must describe exactly ``specs``, laid out back to back in ``data_size`` bytes."""
    if not isinstance(header, dict):
        raise ValueError(f"{where}: the safetensors header is not a JSON object")
    header = dict(header)
    meta = header.pop("__metadata__", None)
    if meta is not None and not (isinstance(meta, dict) and all(isinstance(v, str) for v in meta.values())):
        raise ValueError(f"{where}: the safetensors '__metadata__' must map strings to strings")
    declared = {s.name: s for s in specs}
    if set(header) != set(declared):
        missing, extra = sorted(set(declared) - set(header)), sorted(set(header) - set(declared))
        raise ValueError(f"{where}: the tensors do not match agent.json (missing {missing[:5]}, "
                         f"unexpected {extra[:5]})")
    spans = []
    for name, entry in header.items():
        spec = declared[name]
        if not isinstance(entry, dict) or set(entry) != {"dtype", "shape", "data_offsets"}:
            raise ValueError(f"{where}: header entry of {name!r} must have exactly 'dtype', 'shape', 'data_offsets'")
        dtype = _CODE_TO_DTYPE.get(entry["dtype"]) if isinstance(entry["dtype"], str) else None
        shape = _parse_shape(entry["shape"], f"{where}: header entry of {name!r}")
        if dtype != spec.dtype or shape != spec.shape:
            raise ValueError(f"{where}: tensor {name!r} is {entry['dtype']} {list(shape)} in the tensor file but "
                             f"{spec.dtype} {list(spec.shape)} in agent.json")
        offsets = entry["data_offsets"]
        if (not isinstance(offsets, list) or len(offsets) != 2
                or not all(isinstance(o, int) and not isinstance(o, bool) for o in offsets)):
            raise ValueError(f"{where}: tensor {name!r} has malformed data_offsets {_short(offsets)}")
        begin, end = offsets
        if not 0 <= begin <= end or end - begin != spec.nbytes:
            raise ValueError(f"{where}: tensor {name!r} spans bytes {begin}..{end}, but {spec.dtype} "
                             f"{list(spec.shape)} needs {spec.nbytes}")
        spans.append((begin, end))
    position = 0
    for begin, end in sorted(spans):
        if begin != position:
            raise ValueError(f"{where}: the tensor data has a gap or an overlap at byte {begin}")
        position = end
    if position != data_size:
        raise ValueError(f"{where}: the tensors fill {position} bytes, but the file holds {data_size}")


# ----------------------------------------------------------------------------- the zip itself


def zip_path(path: str | os.PathLike) -> pathlib.Path:
    """SB3's naming: a path without a suffix gets ``.zip``."""
    path = pathlib.Path(path)
    return path.with_name(path.name + ".zip") if path.suffix == "" else path


def _member(name: str, data: bytes, compress: int) -> tuple[zipfile.ZipInfo, bytes]:
    info = zipfile.ZipInfo(name, date_time=_FIXED_ZIP_TIME)
    info.compress_type = compress
    info.external_attr = 0o644 << 16
    return info, data


def write_agent_zip(path: PathOrFile, document: dict[str, Any], tensors: dict[str, th.Tensor]) -> pathlib.Path | None:
    """Write ``agent.json`` and ``tensors.safetensors`` (same bytes for the same agent: fixed timestamps).

    :param path: a file path (``.zip`` appended when it has no suffix; folders created; written
        atomically) or a writable binary file object.
    :param document: the JSON document (its ``tensors`` list is filled in here).
    :param tensors: name -> tensor, in the order they are declared.
    :return: the path written, or ``None`` for a file object.
    """
    specs = [TensorSpec.of(name, t) for name, t in tensors.items()]
    _check_total(specs, "this agent")
    for spec in specs:
        if spec.dtype not in DTYPES:
            raise ValueError(f"tensor {spec.name!r} has dtype {spec.dtype}; this format stores {tuple(DTYPES)}")
    for name, t in tensors.items():  # a diverged table is never saved (load would refuse it anyway)
        if t.is_floating_point() and not bool(th.isfinite(t).all()):
            raise ValueError(f"tensor {name!r} holds NaN or infinite values; this agent cannot be saved (a setting "
                             "diverged its table)")
    document = dict(document, tensors=[s.as_json() for s in specs])
    text = json.dumps(document, indent=1, sort_keys=True, allow_nan=False).encode()
    if len(text) > MAX_JSON_BYTES:
        raise ValueError(f"this agent's JSON is {len(text)} bytes, over the {MAX_JSON_BYTES}-byte limit")
    blob = save_safetensors_bytes({k: v.detach().cpu().contiguous().clone() for k, v in tensors.items()})
    members = [_member(JSON_MEMBER, text, zipfile.ZIP_DEFLATED), _member(TENSORS_MEMBER, blob, zipfile.ZIP_STORED)]
    if not isinstance(path, (str, os.PathLike)):
        if not hasattr(path, "write"):
            raise ValueError(f"save needs a path or a writable binary file object, got {type(path).__name__}")
        with zipfile.ZipFile(path, mode="w") as archive:
            for info, data in members:
                archive.writestr(info, data)
        return None
    target = zip_path(path)
    if target.is_dir():
        raise ValueError(f"{target} is a folder; give a file name such as {target / 'agent.zip'}")
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=target.parent, prefix=f".{target.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as fh, zipfile.ZipFile(fh, mode="w") as archive:
            for info, data in members:
                archive.writestr(info, data)
        os.chmod(tmp, 0o644)  # mkstemp makes 0600; an agent file is meant to be shared
        os.replace(tmp, target)
    except BaseException:
        pathlib.Path(tmp).unlink(missing_ok=True)
        raise
    return target


def describe(path: PathOrFile) -> str:
    """How a path or file object is named in messages."""
    if isinstance(path, (str, os.PathLike)):
        return str(path)
    return getattr(path, "name", None) or f"<{type(path).__name__}>"


@contextmanager
def naming(where: str) -> Iterator[None]:
    """Re-raise a ``ValueError`` whose message does not name ``where`` with ``where`` in front (a file's field).

    :param where: the file, as :func:`describe` names it.
    """
    try:
        yield
    except ValueError as err:
        if where in str(err):
            raise
        raise type(err)(f"{where}: {err}") from None


@contextmanager
def open_agent_zip(path: PathOrFile) -> Iterator[zipfile.ZipFile]:
    """Open an agent zip for reading, refusing a missing, oversized, damaged or odd archive.

    A path that does not exist is tried with ``.zip`` appended (SB3's convention). Members are
    listed from the zip's central directory; none is read here.
    """
    where = describe(path)
    if isinstance(path, (str, os.PathLike)):
        p = pathlib.Path(path)
        if not p.exists() and p.suffix != ".zip" and pathlib.Path(f"{p}.zip").exists():
            p = pathlib.Path(f"{p}.zip")
        if not p.is_file():
            raise FileNotFoundError(f"agent file {p} does not exist")
        where = str(p)
        size = p.stat().st_size
        if size > MAX_ZIP_BYTES:
            raise ValueError(f"{where} is {size} bytes, over the {MAX_ZIP_BYTES}-byte limit of an agent zip")
        handle: Any = p.open("rb")
    else:
        if not hasattr(path, "read"):
            raise ValueError(f"load needs a path or a readable binary file object, got {type(path).__name__}")
        if getattr(path, "seekable", lambda: False)():
            start = path.tell()
            size = path.seek(0, io.SEEK_END) - start
            path.seek(start)
            if size > MAX_ZIP_BYTES:
                raise ValueError(f"{where} is {size} bytes, over the {MAX_ZIP_BYTES}-byte limit of an agent zip")
            handle = path
        else:
            data = path.read(MAX_ZIP_BYTES + 1)
            if len(data) > MAX_ZIP_BYTES:
                raise ValueError(f"{where} is over the {MAX_ZIP_BYTES}-byte limit of an agent zip")
            handle = io.BytesIO(data)
    try:
        _check_directory(handle, where)
        try:
            archive = zipfile.ZipFile(handle)
        except (zipfile.BadZipFile, zipfile.LargeZipFile, OSError, EOFError, ValueError, struct.error) as err:
            raise ValueError(f"{where} is not a zip file (truncated, damaged or of another kind): {err}") from None
        with archive:
            _check_members(archive, where)
            yield archive
    finally:
        if handle is not path:
            handle.close()


def _check_directory(handle: Any, where: str) -> None:
    """Refuse a central directory with many entries before ``zipfile`` builds an object for each.

    Reads only the end-of-central-directory record (with ``zipfile``'s own finder), so a small file
    that declares millions of members costs nothing.
    """
    try:
        endrec = zipfile._EndRecData(handle)  # noqa: SLF001 (the stdlib's own EOCD reader; stable since 2.x)
        handle.seek(0)
    except (OSError, EOFError, ValueError, struct.error) as err:
        raise ValueError(f"{where} is not a zip file (truncated, damaged or of another kind): {err}") from None
    if endrec is None:
        raise ValueError(f"{where} is not a zip file (truncated, damaged or of another kind)")
    entries, directory_size = endrec[zipfile._ECD_ENTRIES_TOTAL], endrec[zipfile._ECD_SIZE]  # noqa: SLF001
    if entries > 64 or directory_size > (1 << 20):
        raise ValueError(f"{where} declares {entries} members in a {directory_size}-byte directory; an agent zip has 2")


def _check_members(archive: zipfile.ZipFile, where: str) -> None:
    infos = archive.infolist()
    if len(infos) > 64:
        raise ValueError(f"{where} has {len(infos)} members; an agent zip has 2")
    names = [i.filename for i in infos]
    if len(set(names)) != len(names):
        raise ValueError(f"{where} lists a member twice")
    for info in infos:
        if info.flag_bits & 0x1:
            raise ValueError(f"{where}: member {info.filename!r} is encrypted")
        if info.compress_type not in (zipfile.ZIP_STORED, zipfile.ZIP_DEFLATED):
            raise ValueError(f"{where}: member {info.filename!r} uses compression {info.compress_type}; "
                             "an agent zip is stored or deflated")
        if info.file_size > MAX_TENSOR_BYTES + MAX_HEADER_BYTES + 8:
            raise ValueError(f"{where}: member {info.filename!r} declares {info.file_size} bytes, over the limit")
        # deflate expands at most about 1032:1; a larger declared ratio is a lie or a bomb
        if info.compress_type == zipfile.ZIP_DEFLATED and info.file_size > 1032 * max(info.compress_size, 1) + 1024:
            raise ValueError(f"{where}: member {info.filename!r} declares {info.file_size} bytes from "
                             f"{info.compress_size} compressed bytes (a zip bomb)")


def is_pickled_sb3_zip(archive: zipfile.ZipFile) -> bool:
    """Whether the archive is in SB3's own format (a ``data`` member, ``.pth`` members), not this one."""
    names = set(archive.namelist())
    return JSON_MEMBER not in names and (bool(names & _SB3_MEMBERS) or any(n.endswith(".pth") for n in names))


def _read_member(archive: zipfile.ZipFile, name: str, limit: int, where: str) -> bytes:
    info = archive.getinfo(name)
    if info.file_size > limit:
        raise ValueError(f"{where}: member {name!r} is {info.file_size} bytes, over its {limit}-byte limit")
    try:
        with archive.open(info) as fh:
            data = fh.read(limit + 1)
    except (zipfile.BadZipFile, OSError, EOFError, ValueError, struct.error) as err:
        raise ValueError(f"{where}: member {name!r} is damaged or truncated: {err}") from None
    if len(data) != info.file_size:
        raise ValueError(f"{where}: member {name!r} holds {len(data)} bytes but declares {info.file_size}")
    return data


def read_document(archive: zipfile.ZipFile, where: str) -> dict[str, Any]:
    """``agent.json``, parsed and checked at the top level; its tensor list as :class:`TensorSpec`.

    :raises PickledZipError: the archive is in SB3's pickled format.
    :raises ValueError: anything else is wrong.
    """
    names = set(archive.namelist())
    if is_pickled_sb3_zip(archive):
        raise PickledZipError(where)
    expected = {JSON_MEMBER, TENSORS_MEMBER}
    if names != expected:
        raise ValueError(f"{where} is not a gan_transfer agent zip: members {sorted(names)[:6]}, expected "
                         f"exactly {sorted(expected)}")
    document = parse_json(_read_member(archive, JSON_MEMBER, MAX_JSON_BYTES, where), f"{where}:{JSON_MEMBER}")
    if not isinstance(document, dict):
        raise ValueError(f"{where}:{JSON_MEMBER} must hold a JSON object")
    if document.get("format") != FORMAT:
        raise ValueError(f"{where} is not a gan_transfer agent zip ('format' is {_short(document.get('format'))})")
    if document.get("format_version") != FORMAT_VERSION:
        raise ValueError(f"{where} has agent format version {_short(document.get('format_version'))}; this package "
                         f"reads version {FORMAT_VERSION}")
    if set(document) != _DOCUMENT_KEYS:
        missing, extra = sorted(_DOCUMENT_KEYS - set(document)), sorted(set(document) - _DOCUMENT_KEYS)
        raise ValueError(f"{where}:{JSON_MEMBER} has missing fields {missing} or unexpected fields {extra[:5]}")
    _refuse_pickled_fields(document, f"{where}:{JSON_MEMBER}")
    if not isinstance(document["attributes"], dict):
        raise ValueError(f"{where}:{JSON_MEMBER}: 'attributes' must be a JSON object")
    for key in ("algorithm", "policy"):
        if not isinstance(document[key], str) or not 0 < len(document[key]) <= 256:
            raise ValueError(f"{where}:{JSON_MEMBER}: {key!r} is {_short(document[key])}; expected a class name")
    if not isinstance(document["package_version"], str) or len(document["package_version"]) > 64:
        raise ValueError(f"{where}:{JSON_MEMBER}: 'package_version' is {_short(document['package_version'])}; "
                         "expected a version string")
    info = document["system_info"]
    if not isinstance(info, dict) or not all(isinstance(v, str) for v in info.values()):
        raise ValueError(f"{where}:{JSON_MEMBER}: 'system_info' must map strings to strings")
    document["tensors"] = parse_tensor_specs(document["tensors"], f"{where}:{JSON_MEMBER}")
    return document


def read_tensors(archive: zipfile.ZipFile, specs: list[TensorSpec], where: str) -> dict[str, th.Tensor]:
    """The tensors of ``tensors.safetensors``, after checking its header against ``specs``.

    The 8-byte header length and the header are read and checked first; the tensor bytes are read
    only when the header describes exactly the declared tensors and the member has exactly their size.
    Floating tensors must be finite.
    """
    source = f"{where}:{TENSORS_MEMBER}"
    info = archive.getinfo(TENSORS_MEMBER)
    size = info.file_size
    data_size = sum(s.nbytes for s in specs)
    # the member's declared size against what agent.json declares, before a byte of it is read (a smaller one
    # is named below, by what it lacks)
    if size > data_size + 8 + MAX_HEADER_BYTES:
        raise ValueError(f"{source} declares {size:,} bytes; agent.json's tensors take {data_size:,} bytes plus a "
                         f"header of at most {MAX_HEADER_BYTES:,}")
    # stored, not compressed (as save writes it): every byte it declares is a byte of the file, so a
    # small file cannot expand into large tensors
    if info.compress_type != zipfile.ZIP_STORED or info.compress_size != size:
        raise ValueError(f"{source} must be stored uncompressed ({size} bytes declared from "
                         f"{info.compress_size} in the file, compression {info.compress_type})")
    try:
        with archive.open(info) as fh:
            prefix = fh.read(8)
            if len(prefix) != 8:
                raise ValueError(f"{source} is truncated: no 8-byte header length")
            (header_len,) = struct.unpack("<Q", prefix)
            if header_len > MAX_HEADER_BYTES or 8 + header_len > size:
                raise ValueError(f"{source} declares a {header_len}-byte header in a {size}-byte member")
            header_bytes = fh.read(header_len)
            if len(header_bytes) != header_len:
                raise ValueError(f"{source} is truncated inside its header")
            header = parse_json(header_bytes, f"{source} header")
            _check_safetensors_header(header, specs, size - 8 - header_len, source)
            if size - 8 - header_len != data_size:  # also ensured by the header check; stated for clarity
                raise ValueError(f"{source} holds {size - 8 - header_len} bytes of tensor data, expected {data_size}")
            body = fh.read(data_size + 1)
    except (zipfile.BadZipFile, OSError, EOFError, struct.error) as err:
        raise ValueError(f"{source} is damaged or truncated: {err}") from None
    if len(body) != data_size:
        raise ValueError(f"{source} is truncated: {len(body)} of {data_size} bytes of tensor data")
    try:
        tensors = load_safetensors_bytes(prefix + header_bytes + body)
    except (SafetensorError, ValueError, RuntimeError) as err:
        raise ValueError(f"{source} is not a valid safetensors file: {err}") from None
    del body
    for spec in specs:
        t = tensors[spec.name]
        if t.is_floating_point() and not bool(th.isfinite(t).all()):
            raise ValueError(f"{source}: tensor {spec.name!r} contains NaN or infinite values")
    return tensors


def decode_attributes(
    raw: dict[str, Any], schema: dict[str, Codec], where: str
) -> dict[str, Any]:
    """Decode ``raw`` with ``schema``; an attribute the schema does not declare is refused.

    Attributes absent from ``raw`` (saved with ``exclude=``) keep the fresh agent's value.
    """
    unknown = sorted(set(raw) - set(schema))
    if unknown:
        raise ValueError(f"{where} has attributes this algorithm does not save: {unknown[:8]}")
    return {name: schema[name].decode(value, name) for name, value in raw.items()}
