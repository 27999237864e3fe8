"""Type and range checks of ``run_benchmark``'s and ``run_scale``'s arguments, before any work.

Each refusal is a ``ValueError`` naming the argument (``seeds=1.5``, ``methods=""``, ``progress="yes"``
were a ``TypeError`` deep in the run, or a run with the wrong settings, after the results folder was made).
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from typing import Any

from gan_transfer.hyperparameters import MAX_TIMESTEPS, check_bool, check_int

#: Largest number of seeds or maps of one benchmark (each run keeps a table and its curves).
MAX_RUNS_PER_AXIS = 100_000
#: Largest number of torch threads.
MAX_THREADS = 1024
#: The map sides a benchmark runs on (the priors' and the env's largest side is 64).
SIZE_RANGE = (2, 64)


def _short(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 80 else text[:77] + "..."


def _names(value: Any, name: str) -> None:
    if isinstance(value, str) or not isinstance(value, Sequence) or not value:
        raise ValueError(f"{name} is {_short(value)}; expected a non-empty list of method names (None: the preset's)")
    for item in value:
        if not isinstance(item, str) or not item:
            raise ValueError(f"{name} holds {_short(item)}; expected method names")


def check_run_arguments(**arguments: Any) -> None:
    """Check the arguments a benchmark call was given, by name (a name not listed here is the caller's to check).

    :param arguments: ``preset``, ``out``, ``methods``, ``seeds``, ``n_maps``, ``timesteps``, ``eval_every``,
        ``max_steps``, ``torch_threads``, ``progress``, ``report``, ``publish``, ``executor`` (a name or an
        open :class:`~gan_transfer.benchmark.executor.JobRunner`), ``workers``, ``device``, ``address``, ``sizes``,
        ``tuned_record``.
    """
    for name, value in arguments.items():
        if name == "preset":
            from gan_transfer.benchmark.specs import Preset

            if not isinstance(value, (str, Preset)):
                raise ValueError(f"preset is {_short(value)}; expected a preset name or a Preset")
        elif name in ("out", "tuned_record"):
            if value is not None and not isinstance(value, (str, os.PathLike)):
                raise ValueError(f"{name} is {_short(value)}; expected a path (str or pathlib.Path)")
        elif name == "methods":
            if value is not None:
                _names(value, name)
        elif name in ("seeds", "n_maps"):
            if value is not None:
                check_int(value, name, 1, MAX_RUNS_PER_AXIS)
        elif name in ("timesteps", "eval_every", "max_steps"):
            if value is not None:
                check_int(value, name, 1, MAX_TIMESTEPS)
        elif name == "torch_threads":
            check_int(value, name, 1, MAX_THREADS)
        elif name in ("progress", "report", "publish"):
            check_bool(value, name)
        elif name in ("executor", "device", "address"):
            from gan_transfer.benchmark.executor import JobRunner

            if value is not None and not isinstance(value, str) and not (name == "executor"
                                                                          and isinstance(value, JobRunner)):
                raise ValueError(f"{name} is {_short(value)}; expected a string")
        elif name == "workers":
            if value is not None:
                check_int(value, name, 1, MAX_THREADS)
        elif name == "sizes":
            if value is not None:
                if isinstance(value, (str, bytes)) or not isinstance(value, Sequence):
                    raise ValueError(f"sizes is {_short(value)}; expected a list of map sides")
                for size in value:
                    check_int(size, "sizes", *SIZE_RANGE)
