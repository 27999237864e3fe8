"""Write a value to TensorBoard at the step it belongs to, not at the logger's next dump.

SB3's ``logger.record`` keeps only the latest value of a key until the next ``logger.dump(step)``, which
writes it at *that* step: a value computed at step 5,000 and dumped at step 5,832 lands at 5,832, and
two values recorded between dumps leave one point. The functions here write straight to the
logger's TensorBoard writer(s) with the step given, so every point is kept where it was computed, and
record the value for the logger's other formats (stdout, csv, json) as before, excluded from
TensorBoard there (no duplicate point at the dump's step).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
from stable_baselines3.common.logger import TensorBoardOutputFormat

#: the logger formats that are not TensorBoard: a value written directly is recorded only for them
NOT_TENSORBOARD = "tensorboard"


def tensorboard_writers(logger: Any) -> list[Any]:
    """The ``SummaryWriter`` of every TensorBoard format of an SB3 logger (``[]``: none, or no logger).

    :param logger: an SB3 ``Logger`` (``model.logger``) or ``None``.
    :return: the writers.
    """
    formats = getattr(logger, "output_formats", None) or []
    return [f.writer for f in formats if isinstance(f, TensorBoardOutputFormat) and f.writer is not None]


def has_tensorboard(logger: Any) -> bool:
    """Whether an SB3 logger writes TensorBoard event files."""
    return bool(tensorboard_writers(logger))


def _step(step: int) -> int:
    if isinstance(step, bool) or not isinstance(step, (int, np.integer)) or step < 0:
        raise ValueError(f"step is {step!r}; expected a non-negative integer (a timestep)")
    return int(step)


def write_scalars(logger: Any, values: Mapping[str, float], step: int) -> None:
    """Write each scalar to TensorBoard at ``step`` now, and record it for the logger's other formats.

    :param logger: an SB3 ``Logger``.
    :param values: tag -> value (floats; NaN is written as NaN).
    :param step: the timestep the values were computed at.
    """
    step = _step(step)
    for writer in tensorboard_writers(logger):
        for tag, value in values.items():
            writer.add_scalar(tag, float(value), step)
    for tag, value in values.items():
        logger.record(tag, float(value), exclude=NOT_TENSORBOARD)


def write_image(logger: Any, tag: str, image: np.ndarray, step: int) -> None:
    """Write an RGB image (``uint8 [H, W, 3]``) to TensorBoard at ``step`` now (TensorBoard only).

    :param logger: an SB3 ``Logger``.
    :param tag: the image's tag.
    :param image: the image.
    :param step: the timestep it shows.
    """
    step = _step(step)
    image = np.asarray(image)
    if image.dtype != np.uint8 or image.ndim != 3 or image.shape[2] != 3:
        raise ValueError(f"image must be uint8 [H, W, 3]; got {image.dtype} {image.shape}")
    for writer in tensorboard_writers(logger):
        writer.add_image(tag, image, step, dataformats="HWC")


def write_png(logger: Any, tag: str, png: bytes, height: int, width: int, step: int) -> None:
    """Write an already encoded RGB PNG image to TensorBoard at ``step`` now (TensorBoard only).

    Cheaper than :func:`write_image` for an image that encodes well as an indexed PNG (the policy image):
    SummaryWriter's ``add_image`` converts to float and encodes 24-bit RGB.

    :param logger: an SB3 ``Logger``.
    :param tag: the image's tag.
    :param png: the PNG file's bytes.
    :param height: its height in pixels.
    :param width: its width in pixels.
    :param step: the timestep it shows.
    """
    from tensorboard.compat.proto.summary_pb2 import Summary

    step = _step(step)
    image = Summary.Image(height=int(height), width=int(width), colorspace=3, encoded_image_string=png)
    summary = Summary(value=[Summary.Value(tag=tag, image=image)])
    for writer in tensorboard_writers(logger):
        writer.file_writer.add_summary(summary, step)


def write_figure(logger: Any, tag: str, figure: Any, step: int) -> None:
    """Write a matplotlib figure to TensorBoard at ``step`` now, then close it (TensorBoard only).

    :param logger: an SB3 ``Logger``.
    :param tag: the image's tag.
    :param figure: a matplotlib ``Figure``.
    :param step: the timestep it shows.
    """
    import matplotlib.pyplot as plt

    step = _step(step)
    try:
        for writer in tensorboard_writers(logger):
            writer.add_figure(tag, figure, step, close=False)
    finally:
        plt.close(figure)
