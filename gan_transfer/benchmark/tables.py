"""The reports' text tables: Markdown and plain text, with no column that holds nothing.

A cell that could not be computed reads ``n/a (why)`` (:class:`~gan_transfer.benchmark.metrics.Interval`
formats itself so); a column whose every cell is ``n/a`` (or ``-``) says nothing, so it is left out.
"""

from __future__ import annotations

from collections.abc import Sequence


def is_na(cell: str) -> bool:
    """Whether a cell holds no figure: ``n/a``, ``n/a (why)`` or ``-``."""
    cell = str(cell).strip()
    return cell in ("n/a", "-", "") or cell.startswith("n/a (")


def kept_columns(header: Sequence[str], rows: Sequence[Sequence[str]], keep: int = 1) -> list[int]:
    """The columns that hold a figure in at least one row (the first ``keep`` always)."""
    return [j for j in range(len(header)) if j < keep or any(not is_na(r[j]) for r in rows)]


def md_table(header: Sequence[str], rows: Sequence[Sequence[str]], keep: int = 1) -> list[str]:
    """A Markdown table without the columns that hold nothing.

    :param header: the column titles.
    :param rows: the cells of each row (as many as ``header``).
    :param keep: the first ``keep`` columns are always kept (the row names).
    :return: the table's lines (header, rule, rows); none when no row or no figure is left.
    """
    cols = kept_columns(header, rows, keep)
    if not rows or len(cols) <= keep:
        return []
    lines = ["| " + " | ".join(str(header[j]) for j in cols) + " |", "|" + "---|" * len(cols)]
    lines += ["| " + " | ".join(str(r[j]) for j in cols) + " |" for r in rows]
    return lines


def text_columns(header: Sequence[str], rows: Sequence[Sequence[str]], keep: int = 1) -> str:
    """A plain-text table (left-aligned first column, right-aligned others) without the columns that hold nothing.

    :param header: the column titles.
    :param rows: the cells of each row.
    :param keep: the first ``keep`` columns are always kept.
    :return: the table, its header underlined.
    """
    cols = kept_columns(header, rows, keep)
    width = {j: max(len(str(header[j])), *(len(str(r[j])) for r in rows)) for j in cols}

    def line(cells: Sequence[str]) -> str:
        return "  ".join(f"{str(cells[j]):<{width[j]}}" if j == 0 else f"{str(cells[j]):>{width[j]}}" for j in cols)

    head = line(header)
    return "\n".join([head, "-" * len(head), *(line(r) for r in rows)])
