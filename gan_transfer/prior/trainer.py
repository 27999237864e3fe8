"""One training loop for the neural priors: units of optimiser steps, the loss log, its logging and the checkpoint.

Each neural prior's ``fit`` (:meth:`PolicyGAN.fit <gan_transfer.prior.policy_gan.PolicyGAN.fit>`,
:meth:`ConditionalPolicyGAN.fit <gan_transfer.prior.conditional_gan.ConditionalPolicyGAN.fit>`,
:meth:`GridConditionalGAN.fit <gan_transfer.prior.grid_conditional.GridConditionalGAN.fit>`) checks its
data, builds a :class:`TrainingTask` (its networks, its optimisers, one unit's batches and one step's
losses) and hands it to a :class:`Trainer`, which owns everything the priors share:

- the loop: ``units`` units (an epoch of batches, or a single step), each a list of the task's batches;
  every random draw is the task's, in the task's order, so the loop adds no draw of its own;
- the loss log: the mean over a unit's steps of every scalar a step returns, plus the task's per-unit
  scalars (e.g. the score of held-out tables), one entry per unit;
- logging: the unit's scalars to TensorBoard (``prior/<key>``) every ``log_every`` units and at the last,
  and a tqdm bar;
- stopping: after ``max_seconds`` (checked before each unit; the units done are kept);
- divergence: a loss that turns NaN or infinite stops training with a ValueError naming the prior, the
  loss, the unit and the step;
- the networks in train mode during the loop and back in eval mode after it, whatever happens;
- the checkpoint: once the loop has finished and the prior has recorded its training (the ``finish``
  hook), the prior is saved at ``checkpoint`` (nothing is written when training fails).

The mixture prior (:mod:`gan_transfer.prior.mixture`) is fitted by scikit-learn's EM and has no loop here.
"""

from __future__ import annotations

import math
import os
import time
from abc import ABC, abstractmethod
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

import numpy as np
from torch import nn

UNITS = ("epoch", "step")


class ScalarWriter(Protocol):
    """What the trainer logs to: TensorBoard's ``SummaryWriter`` or anything with ``add_scalar``."""

    def add_scalar(self, tag: str, scalar_value: float, global_step: int) -> Any:
        """Record one scalar at one step."""


class TrainingTask(ABC):
    """What a prior supplies to the :class:`Trainer`: its networks, one unit's batches and one step's losses.

    Subclasses set :attr:`label`, :attr:`keys` and :attr:`loss_keys` (and :attr:`unit_keys` if
    :meth:`end_unit` adds scalars) and implement :meth:`modules`, :meth:`batches` and :meth:`step`.

    :param prior: the prior being trained (saved by :meth:`save`).
    """

    #: the prior's name in errors ("Policy GAN", ...)
    label: str = "prior"
    #: the scalars :meth:`step` returns, in order (the loss log's first keys)
    keys: tuple[str, ...] = ()
    #: those of :attr:`keys` that must stay finite (a NaN or infinite one is a ValueError)
    loss_keys: tuple[str, ...] = ()
    #: the scalars :meth:`end_unit` returns, logged after :attr:`keys`
    unit_keys: tuple[str, ...] = ()

    def __init__(self, prior: Any) -> None:
        self.prior = prior

    @abstractmethod
    def modules(self) -> Sequence[nn.Module]:
        """The networks put in train mode for the loop (and back in eval mode after it)."""

    @abstractmethod
    def batches(self) -> Iterable[Any]:
        """One unit's batches, drawn lazily (a generator draws the unit's shuffle when the unit starts)."""

    @abstractmethod
    def step(self, batch: Any) -> Sequence[float]:
        """One optimiser step on ``batch``; returns the values of :attr:`keys`."""

    def end_unit(self, means: dict[str, float]) -> Sequence[float]:
        """Scalars of :attr:`unit_keys` after a unit (``means``: the unit's means of :attr:`keys`)."""
        return ()

    def postfix(self, record: dict[str, float]) -> dict[str, Any]:
        """What the progress bar shows after a unit (``record``: the unit's entry of the loss log)."""
        return {}

    def save(self, path: str | os.PathLike) -> tuple[Path, Path]:
        """Write the prior's checkpoint at ``path`` (its ``save``); returns the two files written."""
        return self.prior.save(path)


@dataclass
class TrainingResult:
    """What :meth:`Trainer.run` did.

    :param history: the loss log: each key's value per unit done.
    :param units_done: units completed (fewer than asked when ``max_seconds`` stopped the loop).
    :param steps_done: optimiser steps over all units.
    :param seconds: wall-clock time of the loop.
    :param stopped_early: whether ``max_seconds`` stopped the loop.
    :param checkpoint: the two files written at the end (``None``: no checkpoint asked).
    """

    history: dict[str, list[float]]
    units_done: int = 0
    steps_done: int = 0
    seconds: float = 0.0
    stopped_early: bool = False
    checkpoint: tuple[Path, Path] | None = field(default=None)


def _check_count(name: str, value: Any, minimum: int = 1) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < minimum:
        raise ValueError(f"{name} is {value!r}; expected an integer >= {minimum}")
    return int(value)


class Trainer:
    """The loop every neural prior trains with (see the module's description).

    :param units: units to run (epochs or steps).
    :param unit: ``"epoch"`` (a unit is a pass of batches) or ``"step"`` (a unit is one step); names the
        unit in the bar and in errors.
    :param max_seconds: stop before the next unit once this many seconds have passed (``None``: every unit).
    :param log_every: write the unit's scalars every this many units (and at the last unit).
    :param log_dir: TensorBoard folder for ``prior/<key>`` scalars (``None``: none).
    :param writer: an object with ``add_scalar(tag, value, step)`` to log to instead of ``log_dir``
        (not closed by the trainer).
    :param progress_bar: show a tqdm bar over the units.
    :param description: the bar's label.
    :param bar_interval: the bar's shortest refresh interval in seconds.
    :param checkpoint: save the prior there once training has finished (a checkpoint stem; ``None``: no file).
    """

    def __init__(
        self,
        units: int,
        unit: str = "epoch",
        max_seconds: float | None = None,
        log_every: int = 1,
        log_dir: str | os.PathLike | None = None,
        writer: ScalarWriter | None = None,
        progress_bar: bool = False,
        description: str = "train",
        bar_interval: float = 0.1,
        checkpoint: str | os.PathLike | None = None,
    ) -> None:
        self.units = _check_count("units", units)
        if unit not in UNITS:
            raise ValueError(f"unit is {unit!r}; expected one of {UNITS}")
        self.unit = unit
        if max_seconds is not None and not (isinstance(max_seconds, (int, float)) and not isinstance(max_seconds, bool)
                                            and math.isfinite(max_seconds) and max_seconds > 0):
            raise ValueError(f"max_seconds is {max_seconds!r}; expected a positive number of seconds or None")
        self.max_seconds = None if max_seconds is None else float(max_seconds)
        self.log_every = _check_count("log_every", log_every)
        if log_dir is not None and writer is not None:
            raise ValueError("pass log_dir or writer, not both")
        self.log_dir = log_dir
        self.writer = writer
        self.progress_bar = bool(progress_bar)
        self.description = str(description)
        self.bar_interval = float(bar_interval)
        self.checkpoint = checkpoint

    def run(self, task: TrainingTask, finish: Callable[[TrainingResult], None] | None = None) -> TrainingResult:
        """Train: the units, the loss log, logging, then ``finish(result)`` and the checkpoint.

        :param task: the prior's networks, batches and losses.
        :param finish: called once the loop has ended without error, before the checkpoint is written
            (the prior records its training there, so the checkpoint holds it).
        :return: the loss log and counts.
        :raises ValueError: a loss of ``task.loss_keys`` turned NaN or infinite (naming ``task.label``), or a
            unit had no batch.
        """
        keys = tuple(task.keys)
        history: dict[str, list[float]] = {k: [] for k in (*keys, *task.unit_keys)}
        result = TrainingResult(history=history)
        loss_index = [(keys.index(k), k) for k in task.loss_keys]
        writer, own_writer = self.writer, False
        if self.log_dir is not None:
            from torch.utils.tensorboard import SummaryWriter

            writer, own_writer = SummaryWriter(log_dir=str(self.log_dir)), True
        bar = None
        if self.progress_bar:
            from tqdm.auto import tqdm

            bar = tqdm(total=self.units, desc=self.description, unit=self.unit, mininterval=self.bar_interval)
        modules = list(task.modules())
        t0 = time.perf_counter()
        for net in modules:
            net.train()
        try:
            for u in range(self.units):
                if self.max_seconds is not None and time.perf_counter() - t0 > self.max_seconds:
                    result.stopped_early = True
                    break
                sums = np.zeros(len(keys))
                count = 0
                for batch in task.batches():
                    values = task.step(batch)
                    count += 1
                    for i, key in loss_index:
                        if not math.isfinite(values[i]):
                            where = f"{self.unit} {u + 1}" + (f", step {count}" if self.unit == "epoch" else "")
                            raise ValueError(f"{task.label} training diverged: {key} is {values[i]} at {where} "
                                             "(try a smaller learning rate)")
                    sums += values
                if count == 0:
                    raise ValueError(f"{task.label}: {self.unit} {u + 1} has no batch to train on")
                result.steps_done += count
                means = sums / count
                for key, value in zip(keys, means):
                    history[key].append(float(value))
                extra = task.end_unit({k: history[k][-1] for k in keys})
                for key, value in zip(task.unit_keys, extra):
                    history[key].append(float(value))
                result.units_done = u + 1
                record = {k: v[-1] for k, v in history.items()}
                if writer is not None and (u % self.log_every == 0 or u == self.units - 1):
                    for key, value in record.items():
                        if not math.isnan(value):
                            writer.add_scalar(f"prior/{key}", value, u)
                if bar is not None:
                    bar.set_postfix(**task.postfix(record))
                    bar.update(1)
        finally:
            for net in modules:
                net.eval()
            if bar is not None:
                bar.close()
            if own_writer:
                writer.close()
        result.seconds = time.perf_counter() - t0
        if finish is not None:
            finish(result)
        if self.checkpoint is not None:
            result.checkpoint = task.save(self.checkpoint)
        return result
