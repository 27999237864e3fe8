"""One line style per method, so that every curve of a benchmark plot stays visible.

Methods that change nothing draw the same curve as vanilla (a discriminator update that is zero, a
control), so colour alone would hide one line under the other. Each method gets a distinct colour,
dash pattern and marker; vanilla is a thick black line drawn underneath, so a thinner curve lying
on it shows as a coloured dashed line inside a black one.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

#: tab10 without its grey (which reads as vanilla's black), then nine darker or brighter hues
COLOURS = ("tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple", "tab:brown", "tab:pink", "tab:olive",
           "tab:cyan", "navy", "darkgoldenrod", "teal", "darkred", "indigo", "magenta", "olivedrab", "deepskyblue",
           "sienna")
DASHES = ("-", "--", "-.", ":")
MARKERS = ("s", "^", "v", "D", "P", "X", "*")
#: the reference curve: under every other one and wider, so that a curve on top of it leaves it visible
BASELINE = "vanilla"
BASELINE_STYLE: dict[str, Any] = {"color": "black", "linestyle": "-", "marker": "o", "linewidth": 3.0, "zorder": 2}
#: markers per curve; each curve's markers start at a different point so that coinciding curves stagger them
MARKERS_PER_CURVE = 8


def curve_styles(names: Sequence[str], n_points: int) -> dict[str, dict[str, Any]]:
    """Matplotlib ``plot`` keywords for each method, distinct for up to 252 methods.

    :param names: every method that may appear, in a fixed order (a method keeps its style in every panel
        and plot drawn from the same order).
    :param n_points: points per curve (spaces the markers).
    :return: ``{name: {"color", "linestyle", "marker", "linewidth", "zorder", "markevery", "markersize"}}``.
    """
    every = max(1, n_points // MARKERS_PER_CURVE)
    styles: dict[str, dict[str, Any]] = {}
    i = 0
    for name in names:
        if name in styles:
            continue
        if name == BASELINE:
            style = dict(BASELINE_STYLE)
        else:
            # 18 colours x 4 dashes x 7 markers: the triple repeats only after lcm(18, 4, 7) = 252 methods
            style = {"color": COLOURS[i % len(COLOURS)], "linestyle": DASHES[i % len(DASHES)],
                     "marker": MARKERS[i % len(MARKERS)], "linewidth": 1.4, "zorder": 3}
            i += 1
        style["markevery"] = (len(styles) % every, every)
        style["markersize"] = 5.0
        styles[name] = style
    return styles
