"""The families benchmark's closing table: each entry's rows, read back from the ``summary.csv`` the run wrote.

``gan-transfer benchmark --preset families`` ends with it (stdout), so a run says what it found without opening
``report.md``: per family and size, every row's greedy-success regret (the area between the optimum's exact success
and the greedy policy's, per step), its ratio to the yardstick (the summary's ``yardstick`` column:
``model_based_forward`` on MiniGrid, ``model_based`` on the example family) with the paired 95 % bootstrap interval,
and the mean final success over the optimum. The figures are those of the report (read from the file it
wrote, not recomputed), so the table and ``report.md`` cannot disagree.
"""

from __future__ import annotations

import csv
import os
from collections.abc import Iterable
from pathlib import Path

#: the summary's columns the table shows
COLUMNS = ("family", "size", "row", "regret_success", "ratio", "ratio_low", "ratio_high", "final_fraction")


def read_summary(path: str | os.PathLike) -> list[dict[str, str]]:
    """The rows of a families ``summary.csv``.

    :param path: the file.
    :return: one dict per line, by column name.
    :raises ValueError: the file lacks a column the table needs (naming it and the file).
    """
    path = Path(path)
    with path.open(newline="") as f:
        rows = list(csv.DictReader(f))
    if rows:
        missing = [c for c in COLUMNS if c not in rows[0]]
        if missing:
            raise ValueError(f"{str(path)!r} lacks the column(s) {missing}: not a families summary.csv")
    return rows


def _number(text: str, spec: str) -> str:
    """A summary cell as a figure (an empty cell, a row without the figure, as '-')."""
    try:
        return format(float(text), spec)
    except (TypeError, ValueError):
        return "-"


def results_table(summary: str | os.PathLike, entries: Iterable[tuple[str, int]] | None = None) -> str:
    """The closing table of a families run: one block per entry, one line per row.

    :param summary: the run's ``summary.csv``.
    :param entries: ``(family name, size)`` of the entries to show, in order (default: every entry of the file);
        the file may hold other runs' families (two benchmarks into one ``--out``).
    :return: the table, plain text.
    """
    rows = read_summary(summary)
    order: list[tuple[str, int]] = []
    for r in rows:
        key = (r["family"], int(r["size"]))
        if key not in order:
            order.append(key)
    wanted = list(entries) if entries is not None else order
    width = max([len(r["row"]) for r in rows] + [len("row")])
    lines = ["results (greedy-success regret per step, lower is better; ratio to the entry's yardstick, "
             "paired bootstrap interval):"]
    for family, size in wanted:
        block = [r for r in rows if r["family"] == family and int(r["size"]) == int(size)]
        lines.append(f"{family} {size}x{size}" + ("" if block else ": no rows in the summary"))
        if not block:
            continue
        # the yardstick the report took (a summary written before the column: model_based, the only one then)
        yardstick = next((r["yardstick"] for r in block if r.get("yardstick")), "model_based")
        ratio_head = f"ratio to {yardstick} [95 % CI]"
        lines.append(f"  {'row':<{width}}  {'regret':>10}  {ratio_head:<32}  {'final / optimum':>15}")
        for r in block:
            ratio = (f"{_number(r['ratio'], '.3f')} [{_number(r['ratio_low'], '.3f')}, "
                     f"{_number(r['ratio_high'], '.3f')}]")
            lines.append(f"  {r['row']:<{width}}  {_number(r['regret_success'], '10.4g')}  {ratio:<32}  "
                         f"{_number(r['final_fraction'], '15.3f')}")
    return "\n".join(lines)
