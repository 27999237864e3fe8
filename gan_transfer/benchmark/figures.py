"""What every benchmark figure obeys: legends outside the data, no text under :data:`MIN_FONT_PT`, written
atomically.

:func:`save_figure` renders a figure to memory and writes the PNG with
:func:`gan_transfer.outputs.atomic_write`, so a killed or failed write leaves the previous plot or none.
:func:`legend_outside` places an axes' legend to the right of its data (constrained layout makes room for it).
:func:`small_texts` and :func:`legends_over_data` are the checks the tests run on every figure.
"""

from __future__ import annotations

import io
import os
import textwrap
from pathlib import Path
from typing import Any

from gan_transfer.outputs import atomic_write

#: the smallest font of any text in a benchmark figure, in points (at the PNG's own DPI a point is dpi/72 pixels)
MIN_FONT_PT = 8.0
#: legend entries are wrapped at this many characters
LEGEND_WIDTH = 48


def wrap_label(text: str, width: int = LEGEND_WIDTH) -> str:
    """A legend label wrapped onto lines of at most ``width`` characters."""
    return textwrap.fill(str(text), width)


def legend_outside(ax: Any, fontsize: float = MIN_FONT_PT) -> Any:
    """The axes' legend, to the right of its data (``None`` when nothing is labelled).

    :param ax: a matplotlib axes.
    :param fontsize: the legend's font size (at least :data:`MIN_FONT_PT`).
    :return: the legend.
    """
    handles, labels = ax.get_legend_handles_labels()
    if not handles:
        return None
    return ax.legend(handles, [wrap_label(lab) for lab in labels], loc="upper left", bbox_to_anchor=(1.02, 1.0),
                     borderaxespad=0.0, fontsize=max(float(fontsize), MIN_FONT_PT), framealpha=0.9)


def save_figure(fig: Any, path: str | os.PathLike, dpi: int) -> Path:
    """Write ``fig`` as a PNG atomically, then close it.

    :param fig: a matplotlib figure.
    :param path: the PNG.
    :param dpi: its resolution.
    :return: ``path``.
    """
    import matplotlib.pyplot as plt

    buf = io.BytesIO()
    try:
        fig.savefig(buf, format="png", dpi=dpi)
    finally:
        plt.close(fig)
    data = buf.getvalue()
    return atomic_write(path, lambda fh: fh.write(data))


def small_texts(fig: Any, min_pt: float = MIN_FONT_PT) -> list[str]:
    """Every visible, non-empty text of ``fig`` set in less than ``min_pt`` points (``"text (size)"``)."""
    from matplotlib.text import Text

    out = []
    for t in fig.findobj(Text):
        if t.get_visible() and t.get_text().strip() and t.get_fontsize() < min_pt:
            out.append(f"{t.get_text()!r} ({t.get_fontsize():g} pt)")
    return out


def legends_over_data(fig: Any) -> list[str]:
    """The titles of the axes whose legend overlaps their data area (the figure is drawn to measure them)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    canvas = FigureCanvasAgg(fig)  # a closed figure keeps no canvas that can draw
    canvas.draw()
    renderer = canvas.get_renderer()
    out = []
    for ax in fig.axes:
        leg = ax.get_legend()
        if leg is None or not ax.get_visible():
            continue
        box, area = leg.get_window_extent(renderer), ax.get_window_extent(renderer)
        if box.overlaps(area):
            out.append(ax.get_title() or "an axes")
    return out
