"""Fresh figures beside the published ones: what ``gan-transfer benchmark ... --compare PUBLISHED`` prints.

A reproduction writes under ``runs/`` (never into ``benchmarks/results/``: :mod:`gan_transfer.publishing`);
:func:`compare_results` then reads the fresh folder's and the published folder's metric tables
(``summary.csv`` of a benchmark, ``scale_summary.csv`` and ``scale_targets.json`` of the scale preset) and
lists every figure both hold: the fresh value, the published value with its interval, their difference and
whether the fresh value falls inside the published interval. It also says where the two runs differ in
configuration (maps, seeds, budget, each row's configuration hash), since a smaller reproduction is
expected to differ by more than a published interval. Nothing is run and nothing published is written.
"""

from __future__ import annotations

import csv
import io
import math
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from gan_transfer.benchmark.tables import text_columns

#: the benchmark figures compared (columns of ``summary.csv``), when both folders have them
BENCHMARK_FIGURES = ("auc", "regret", "final", "final_fraction", "success_at", "success_end")
#: the scale figures compared (``scale_summary.csv``); ``success@end`` is each size's success at its budget
SCALE_FIGURES = ("regret", "regret_ratio/best_prior_free", "success@end")
#: the largest metric table read (bytes)
MAX_TABLE_BYTES = 32 << 20
#: two figures are the same up to rounding when they agree to the 6 significant digits the tables keep: the figures
#: of a rerun whose decisions are the same (the tie rule, gan_transfer.ties) differ by ~1e-15, far below
SAME_RTOL, SAME_ATOL = 5e-6, 1e-9


def _number(text: str) -> float | None:
    try:
        x = float(text)
    except (TypeError, ValueError):
        return None
    return x if math.isfinite(x) else None


def _read_csv(path: Path) -> list[dict[str, str]]:
    """A metric table's rows, its size bounded."""
    if not path.is_file():
        raise ValueError(f"{path} is missing: is {path.parent} a results folder (run the benchmark first)?")
    size = path.stat().st_size
    if size > MAX_TABLE_BYTES:
        raise ValueError(f"{path} is {size:,} bytes; a metric table is at most {MAX_TABLE_BYTES:,}")
    with open(path, newline="", encoding="utf-8") as fh:
        return list(csv.DictReader(fh))


def _config(folder: Path) -> dict[str, Any]:
    from gan_transfer.jsonio import read_json

    path = folder / "config.json"
    return read_json(path, "benchmark configuration", max_bytes=16 << 20) if path.is_file() else {}


def _cell(value: float | None, low: float | None = None, high: float | None = None) -> str:
    if value is None:
        return "n/a"
    if low is None or high is None:
        return f"{value:.3f}"
    return f"{value:.3f} [{low:.3f}, {high:.3f}]"


def _line(name: Sequence[str], fresh: tuple, published: tuple) -> list[str]:
    f, p = fresh[0], published[0]
    diff = "n/a" if f is None or p is None else f"{f - p:+.3f}"
    inside = ("n/a" if f is None or published[1] is None or published[2] is None
              else "yes" if published[1] <= f <= published[2] else "no")
    same = "n/a" if f is None or p is None else "yes" if abs(f - p) <= SAME_ATOL + SAME_RTOL * abs(p) else "no"
    return [*name, _cell(f), _cell(*published), diff, inside, same]


def run_folders(root: str | os.PathLike) -> list[Path]:
    """The folders of a results root that hold run files: the root itself, or its ``size_*``/family folders."""
    root = Path(root)
    return [root] if (root / "runs").is_dir() else sorted(p for p in root.iterdir() if (p / "runs").is_dir())


def _provenance_notes(fresh: Path, published: Path) -> list[str]:
    from gan_transfer.provenance import folder_provenance

    def lines(root: Path) -> list[str]:
        return list(dict.fromkeys(line for f in run_folders(root) for line in folder_provenance(f)))

    return [f"made by (this run): {'; '.join(lines(fresh))}", f"made by (published): {'; '.join(lines(published))}"]


def _setting(config: Mapping[str, Any]) -> str:
    p = config.get("preset") or {}
    return f"{config.get('n_maps', p.get('n_maps'))} maps x {p.get('seeds')} seeds x {p.get('timesteps')} timesteps"


def _config_notes(fresh: Mapping[str, Any], published: Mapping[str, Any], where: str = "") -> list[str]:
    """Where the two configurations differ (each row's configuration hash, and the setting)."""
    notes = []
    if _setting(fresh) != _setting(published):
        notes.append(f"{where}this run: {_setting(fresh)}; published: {_setting(published)} (a smaller run is "
                     "expected to differ by more than the published interval)")
    rows_f, rows_p = fresh.get("rows") or {}, published.get("rows") or {}
    same = [n for n in rows_f if n in rows_p and rows_f[n].get("config_hash") == rows_p[n].get("config_hash")]
    other = [n for n in rows_f if n in rows_p and n not in same]
    if same:
        notes.append(f"{where}same configuration (hash) as published: {', '.join(same)}")
    if other:
        notes.append(f"{where}another configuration than published: {', '.join(other)}")
    return notes


def _compare_benchmark(fresh: Path, published: Path) -> tuple[list[list[str]], list[str]]:
    rows_f = {r["method"]: r for r in _read_csv(fresh / "summary.csv")}
    rows_p = {r["method"]: r for r in _read_csv(published / "summary.csv")}
    lines = []
    for name in (n for n in rows_f if n in rows_p):
        for fig in BENCHMARK_FIGURES:
            f, p = rows_f[name], rows_p[name]
            if fig not in f or fig not in p or (_number(f[fig]) is None and _number(p[fig]) is None):
                continue
            lines.append(_line([name, fig], (_number(f[fig]),),
                               (_number(p[fig]), _number(p.get(f"{fig}_lo", "")), _number(p.get(f"{fig}_hi", "")))))
    only = sorted(set(rows_f) - set(rows_p))
    notes = _config_notes(_config(fresh), _config(published))
    if only:
        notes.append(f"not in the published results: {', '.join(only)}")
    return lines, notes


def _scale_table(folder: Path) -> dict[tuple[str, str, str], tuple]:
    out: dict[tuple[str, str, str], tuple] = {}
    budgets: dict[str, str] = {}
    rows = _read_csv(folder / "scale_summary.csv")
    for r in rows:
        budgets[r["size"]] = r.get("budget", "")
    for r in rows:
        fig = r["figure"]
        if fig == f"success@{budgets[r['size']]}":
            fig = "success@end"
        if fig in SCALE_FIGURES:
            out[(r["size"], r["row"], fig)] = (_number(r["value"]), _number(r["low"]), _number(r["high"]))
    return out


def _compare_scale(fresh: Path, published: Path) -> tuple[list[list[str]], list[str]]:
    from gan_transfer.benchmark.scale_report import size_folders

    tf, tp = _scale_table(fresh), _scale_table(published)
    lines = [_line([f"{k[0]}x{k[0]}", k[1], k[2]], tf[k], tp[k]) for k in tf if k in tp]
    notes = []
    pub_sizes = size_folders(published)
    for n, folder in size_folders(fresh).items():
        if n in pub_sizes:
            notes += _config_notes(_config(folder), _config(pub_sizes[n]), f"{n}x{n}: ")
        else:
            notes.append(f"{n}x{n}: not in the published results")
    return lines, notes


def _targets(fresh: Path, published: Path) -> list[str]:
    from gan_transfer.jsonio import read_json

    def load(folder: Path) -> dict[str, Any]:
        path = folder / "scale_targets.json"
        if not path.is_file():
            return {}
        return {t["key"]: t for t in read_json(path, "scale targets", max_bytes=8 << 20).get("targets", [])
                if isinstance(t, dict) and "key" in t}

    tf, tp = load(fresh), load(published)
    out = []
    for key, t in tf.items():
        p = tp.get(key, {})
        fv, pv = (t.get("value") or {}).get("value"), (p.get("value") or {}).get("value")
        out.append(f"{key}: this run {t.get('status', 'n/a')} ({_cell(fv)}), published {p.get('status', 'n/a')} "
                   f"({_cell(pv)})")
    return out


def compare_results(fresh: str | os.PathLike, published: str | os.PathLike) -> str:
    """The fresh figures beside the published ones, as plain text.

    :param fresh: the results folder just written (a benchmark's, or the scale preset's root).
    :param published: the published folder to compare with (e.g. ``benchmarks/results/scale``).
    :return: the comparison: one line per (row, figure) both hold, then the configuration notes.
    :raises ValueError: a folder holds no metric table, or the two are not of the same kind.
    """
    fresh, published = Path(fresh), Path(published)
    if not published.is_dir():
        raise ValueError(f"--compare {str(published)!r} is not a folder of published results")
    scale = (published / "scale_summary.csv").is_file()
    if scale != (fresh / "scale_summary.csv").is_file():
        kinds = ("a scale results folder", "a benchmark results folder")
        raise ValueError(f"{fresh} is {kinds[not (fresh / 'scale_summary.csv').is_file()]} but {published} is "
                         f"{kinds[not scale]}; compare like with like")
    if scale:
        lines, notes = _compare_scale(fresh, published)
        header = ["size", "row", "figure"]
    else:
        lines, notes = _compare_benchmark(fresh, published)
        header = ["row", "figure"]
    out = [f"compare: {fresh} (this run) with {published} (published); difference = this run - published; "
           "'inside' = this run's value lies in the published 95 % interval; 'same' = the two agree within "
           f"rounding (|difference| <= {SAME_ATOL:g} + {SAME_RTOL:g} x |published|: the tables' 6 digits)"]
    if lines:
        out.append(text_columns([*header, "this run", "published [95 % interval]", "difference", "inside", "same"],
                                lines, keep=len(header)))
    else:
        out.append("no figure in common (no row of this run is in the published results)")
    if scale:
        out += ["", "targets:", *(f"  {t}" for t in _targets(fresh, published))]
    notes += _provenance_notes(fresh, published)
    out += ["", *notes]
    return "\n".join(out)


def write_comparison(fresh: str | os.PathLike, published: str | os.PathLike) -> tuple[str, Path]:
    """:func:`compare_results`, also written to ``<fresh>/compare.txt`` (atomically).

    :return: ``(text, path)``.
    """
    from gan_transfer.outputs import write_text_atomic

    text = compare_results(fresh, published)
    buf = io.StringIO(text + "\n")
    return text, write_text_atomic(Path(fresh) / "compare.txt", buf.getvalue())
