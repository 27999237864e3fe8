"""The ``scale`` benchmark's cross-size report: regret and success at fixed budgets against map size, and the
issue's targets said plainly.

Read from the size folders :func:`~gan_transfer.benchmark.scale.run_scale` wrote (only finished sizes, those
with a ``size.json``). Per size and row: the regret over 0-budget (the area between each map's exact optimum
and the exact greedy success curve, in success x 1k timesteps, as the benchmark's report defines it),
the success at 10k, 20k, 50k and at the budget as a fraction of each map's optimum, and ratios of mean
regrets against the best prior-free baseline of that size, the model-based yardstick, PSRL and (on 4x4)
the 4x4-only prior. Every interval is a 95 % percentile bootstrap over maps x seeds, paired by map and
seed where two rows are compared (:mod:`gan_transfer.benchmark.metrics`).

The best prior-free baseline of a size is the row of :data:`~gan_transfer.benchmark.scale.PRIOR_FREE`
with the lowest mean regret on that size's held-out maps (the point estimate). Choosing it on the test
maps favours the baseline, so a ratio against it is, if anything, conservative for transfer.
"""

from __future__ import annotations

import csv
import io
import json
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from gan_transfer.benchmark import metrics as mt
from gan_transfer.benchmark.results import load_results
from gan_transfer.benchmark.scale import (
    FIXED_BUDGETS,
    PRIOR_4X4_ROW,
    PRIOR_FREE,
    SCALE_PLAN,
    TRANSFER_ROW,
    read_size_record,
)
from gan_transfer.benchmark.tables import is_na, md_table
from gan_transfer.envs.model import optimal_value
from gan_transfer.outputs import write_text_atomic

N_BOOT = 2000
#: the reference rows of the ratios (``best_prior_free`` is chosen per size)
REFERENCE_ROWS = ("best_prior_free", PRIOR_4X4_ROW, "model_based", "psrl")


@dataclass(frozen=True)
class Target:
    """One target of the issue, on the point estimate (the interval is reported beside it).

    :param key: a short name.
    :param text: the target as the issue states it.
    :param size: the map size it is about.
    :param metric: ``"regret_ratio"`` (against ``reference``) or ``"success"`` (at ``at`` timesteps).
    :param threshold: the bound.
    :param at_most: met when the figure is at most the bound (else: at least).
    :param reference: the ratio's reference row.
    :param at: the timestep of a success figure.
    :param stretch: a stretch goal.
    """

    key: str
    text: str
    size: int
    metric: str
    threshold: float
    at_most: bool
    reference: str | None = None
    at: int | None = None
    stretch: bool = False


TARGETS = (
    Target("8x8_regret", "8x8: regret over 0-100k at most 0.25x that of the best prior-free model-free baseline", 8,
           "regret_ratio", 0.25, True, reference="best_prior_free"),
    Target("8x8_success20k", "8x8: mean success at 20k timesteps at least 80 % of the optimum", 8, "success", 0.8,
           False, at=20_000),
    Target("8x8_vs_model_based", "8x8 (stretch): regret within 2x that of the model-based yardstick", 8,
           "regret_ratio", 2.0, True, reference="model_based", stretch=True),
    Target("12x12_success50k", "12x12 (absent from training): mean success at 50k timesteps at least 70 % of the "
           "optimum", 12, "success", 0.7, False, at=50_000),
    Target("4x4_regret", "4x4 (100 test maps): regret over 0-50k at most 1.1x that of the 4x4-only conditional "
           "prior", 4, "regret_ratio", 1.1, True, reference=PRIOR_4X4_ROW),
)


def _iv(iv: mt.Interval | None) -> dict[str, Any] | None:
    """An interval as JSON-able data: ``None`` for a missing end (never NaN), and why it is missing."""
    if iv is None:
        return None

    def num(x: float) -> float | None:
        return float(x) if np.isfinite(x) else None

    out: dict[str, Any] = {"value": num(iv.value), "low": num(iv.low), "high": num(iv.high)}
    if not iv.computed:
        out["reason"] = iv.reason or "undefined"
    return out


def _size_data(folder: Path) -> tuple[dict[str, Any], dict[str, dict], np.ndarray]:
    """One size's record, its rows' stacked results and each map's optimum."""
    rec = read_size_record(folder)
    plan = rec["plan"]
    data = load_results(folder, rec["rows"], range(int(plan["seeds"])), rec["map_ids"])
    opt = optimal_value(rec["map_ids"], "sparse", int(rec["max_steps"]))
    return rec, data, opt


def summarise_size(rec: Mapping[str, Any], data: Mapping[str, dict], opt: np.ndarray,
                   n_boot: int = N_BOOT) -> dict[str, Any]:
    """One size's figures: per row, regret and success at fixed budgets with intervals, ratios against the references.

    :param rec: the size's record (``size.json``).
    :param data: :func:`~gan_transfer.benchmark.results.load_results`'s arrays of its rows.
    :param opt: each map's exact optimum (sparse reward), ``[M]``.
    :param n_boot: bootstrap replicates.
    :return: ``{"size", "plan", "budget", "points", "best_prior_free", "rows": {row: {...}}}``.
    """
    kw = {"n_boot": n_boot, "rng": 0, "min_runs": mt.MIN_INTERVAL_RUNS}
    budget = int(rec["plan"]["timesteps"])
    points = [t for t in FIXED_BUDGETS if t < budget] + [budget]
    per_run: dict[str, dict[str, np.ndarray]] = {}
    for name, d in data.items():
        grid, succ = d["grid"], d["success"]
        runs = {"regret": mt.cumulative_regret(grid, succ, opt),
                # the regret as a share of the optimum's area: 1 - mean fraction of the optimum over the budget
                "regret_share": mt.cumulative_regret(grid, succ, opt) / (opt[:, None] * grid[-1] / mt.AREA_UNIT)}
        for t in points:
            k = int(np.flatnonzero(grid == t)[0])
            runs[f"success@{t}"] = mt.fraction_of_optimum(succ[:, :, k], opt)
        per_run[name] = runs
    free = [n for n in PRIOR_FREE if n in per_run]
    best = min(free, key=lambda n: float(per_run[n]["regret"].mean())) if free else None
    refs = {"best_prior_free": best, PRIOR_4X4_ROW: PRIOR_4X4_ROW, "model_based": "model_based", "psrl": "psrl"}
    rows: dict[str, Any] = {}
    for name, runs in per_run.items():
        row: dict[str, Any] = {k: _iv(mt.bootstrap_mean(v, **kw)) for k, v in runs.items()}
        row["seconds"] = float(np.sum(data[name].get("seconds", 0.0)))
        for ref, other in refs.items():
            if other is None or other not in per_run or other == name:
                row[f"regret_ratio/{ref}"] = None
                continue
            row[f"regret_ratio/{ref}"] = _iv(mt.bootstrap_ratio(runs["regret"], per_run[other]["regret"], **kw))
        rows[name] = row
    return {"size": int(rec["plan"]["size"]), "plan": dict(rec["plan"]), "budget": budget, "points": points,
            "best_prior_free": best, "rows": rows, "n_maps": len(rec["map_ids"]), "maps": rec.get("maps", {}),
            "max_steps": int(rec["max_steps"]), "optimum_mean": float(np.mean(opt)),
            "tuned_record": rec.get("tuned_record")}


def size_folders(out: str | os.PathLike) -> dict[int, Path]:
    """The finished size folders of a scale results folder (those with a ``size.json``), by size."""
    found = {}
    for folder in sorted(Path(out).glob("size_*")):
        tail = folder.name.removeprefix("size_")
        if tail.isdigit() and (folder / "size.json").is_file():
            found[int(tail)] = folder
    return dict(sorted(found.items()))


def summarise_scale(out: str | os.PathLike, n_boot: int = N_BOOT) -> dict[str, Any]:
    """Every finished size's figures (:func:`summarise_size`) and the targets' verdicts (:func:`assess_targets`).

    :param out: the scale results folder.
    :param n_boot: bootstrap replicates.
    :return: ``{"sizes": {n: ...}, "targets": [...], "psrl_gap": [...]}``.
    :raises ValueError: no size has finished.
    """
    folders = size_folders(out)
    if not folders:
        raise ValueError(f"{out} holds no finished size (size_<n>/size.json); run the scale benchmark first")
    sizes = {}
    for n, folder in folders.items():
        rec, data, opt = _size_data(folder)
        sizes[n] = summarise_size(rec, data, opt, n_boot)
    return {"sizes": sizes, "targets": assess_targets(sizes), "psrl_gap": psrl_gap(sizes)}


def _full_plan(s: Mapping[str, Any]) -> bool:
    """Whether a size ran at least the plan's budget, maps and seeds (a target is assessed only then)."""
    plan, ref = s["plan"], SCALE_PLAN.get(s["size"])
    return (ref is not None and int(plan["timesteps"]) == ref.timesteps and int(plan["n_maps"]) >= ref.n_maps
            and int(plan["seeds"]) >= ref.seeds)


def assess_targets(sizes: Mapping[int, Mapping[str, Any]]) -> list[dict[str, Any]]:
    """Each target's figure, interval and verdict: ``met``, ``missed`` or ``not run``.

    :param sizes: :func:`summarise_size`'s figures by size.
    :return: one dict per target of :data:`TARGETS`: its fields, ``status``, ``value`` (an interval or ``None``),
        ``full`` (the size ran the preset's full budget, maps and seeds; else the verdict is indicative only).
    """
    out = []
    for t in TARGETS:
        entry: dict[str, Any] = {"key": t.key, "text": t.text, "threshold": t.threshold, "at_most": t.at_most,
                                 "stretch": t.stretch, "status": "not run", "value": None, "full": False}
        s = sizes.get(t.size)
        row = None if s is None else s["rows"].get(TRANSFER_ROW)
        if row is not None:
            iv = row.get(f"regret_ratio/{t.reference}") if t.metric == "regret_ratio" else row.get(f"success@{t.at}")
            if iv is not None and iv["value"] is not None:
                met = iv["value"] <= t.threshold if t.at_most else iv["value"] >= t.threshold
                entry.update(status="met" if met else "missed", value=iv, full=_full_plan(s))
                if t.reference == "best_prior_free":
                    entry["reference_row"] = s["best_prior_free"]
        out.append(entry)
    return out


def psrl_gap(sizes: Mapping[int, Mapping[str, Any]]) -> list[dict[str, Any]]:
    """Per size, how far the learnt prior is from PSRL with the task family's own prior: the regret ratio
    ``cond_any / psrl`` and the success at the budget of both."""
    out = []
    for n, s in sizes.items():
        row, ps = s["rows"].get(TRANSFER_ROW), s["rows"].get("psrl")
        if row is None or ps is None:
            continue
        at = f"success@{s['budget']}"
        out.append({"size": n, "ratio": row["regret_ratio/psrl"], "regret": row["regret"], "psrl_regret": ps["regret"],
                    "success_end": row[at], "psrl_success_end": ps[at]})
    return out


# ------------------------------------------------------------------------------------------- the outputs
def _fmt(iv: Mapping[str, Any] | None, spec: str = ".3f") -> str:
    """``value [low, high]``; ``n/a (why)`` for what could not be computed; ``n/a`` where the row did not run."""
    if iv is None:
        return "n/a"
    why = iv.get("reason") or "undefined"
    if iv.get("value") is None:
        return f"n/a ({why})"
    if iv.get("low") is None or iv.get("high") is None or iv.get("reason"):
        return f"{iv['value']:{spec}} [n/a ({why})]"
    return f"{iv['value']:{spec}} [{iv['low']:{spec}}, {iv['high']:{spec}}]"


def _k(t: int) -> str:
    return f"{t // 1000}k" if t % 1000 == 0 else f"{t:,}"


def target_lines(targets: Sequence[Mapping[str, Any]]) -> list[str]:
    """The targets, one plain line each: ``MET`` / ``MISSED`` / ``NOT RUN``, the figure and its interval."""
    lines = []
    for t in targets:
        verdict = t["status"].upper()
        figure = "" if t["value"] is None else f": {_fmt(t['value'])} (bound {'<=' if t['at_most'] else '>='} " \
                                               f"{t['threshold']:g})"
        ref = f", against {t['reference_row']}" if t.get("reference_row") else ""
        note = "" if t["full"] or t["status"] == "not run" else " (indicative only: not the preset's full budget, " \
                                                                "maps and seeds)"
        lines.append(f"- **{verdict}** {t['text']}{figure}{ref}{note}")
    return lines


def psrl_lines(gap: Sequence[Mapping[str, Any]]) -> list[str]:
    """The PSRL gap, one line per size."""
    if not gap:
        return [f"- PSRL or {TRANSFER_ROW} did not run: the gap to a perfect model of the task family is not measured."]
    lines = []
    for g in gap:
        lines.append(f"- {g['size']}x{g['size']}: {TRANSFER_ROW}'s regret is {_fmt(g['ratio'], '.2f')}x PSRL's "
                     f"({_fmt(g['regret'], '.2f')} vs {_fmt(g['psrl_regret'], '.2f')}); success at the budget "
                     f"{_fmt(g['success_end'])} vs PSRL {_fmt(g['psrl_success_end'])} of the optimum.")
    return lines


def write_scale_csv(path: Path, summary: Mapping[str, Any]) -> None:
    """One line per size x row x figure: value and 95 % interval (empty where not computed, with the reason in
    ``note``), written atomically."""
    def num(x: float | None) -> str:
        return "" if x is None else f"{x:.6g}"

    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["size", "row", "figure", "value", "low", "high", "budget", "n_maps", "seeds", "best_prior_free",
                "note"])
    for n, s in summary["sizes"].items():
        for name, row in s["rows"].items():
            for key, iv in row.items():
                if key == "seconds" or iv is None:
                    continue
                w.writerow([n, name, key, num(iv["value"]), num(iv["low"]), num(iv["high"]), s["budget"], s["n_maps"],
                            s["plan"]["seeds"], s["best_prior_free"] or "", iv.get("reason", "")])
    write_text_atomic(path, buf.getvalue())


def _tuned_lines(sizes: Mapping[int, Mapping[str, Any]]) -> list[str]:
    from gan_transfer.benchmark.tuned import FAMILIES, tuned_settings

    lines = []
    for n, s in sizes.items():
        cells = []
        for fam in FAMILIES:
            if f"{fam}_sized" not in s["rows"]:
                continue
            try:
                st = tuned_settings(fam, n, s["budget"], s.get("tuned_record"))
            except ValueError:
                cells.append(f"{fam}: untuned")
                continue
            own = {k: st[k] for k in ("learning_rate", "exploration_fraction", "gamma", "q_init_value", "ucb_bonus")
                   if st.get(k) is not None}
            cells.append(f"{fam}: " + ", ".join(f"{k} {v:g}" for k, v in own.items()))
        if cells:
            lines.append(f"- {n}x{n} at {_k(s['budget'])}: " + "; ".join(cells))
    return lines


def scale_markdown(summary: Mapping[str, Any], plots: Sequence[Path] = ()) -> str:
    """The cross-size report as Markdown.

    :param summary: :func:`summarise_scale`'s figures.
    :param plots: the plots to show (names relative to the report's folder).
    :return: the report.
    """
    sizes = summary["sizes"]
    rows = list(dict.fromkeys(r for s in sizes.values() for r in s["rows"]))
    out = ["# Transfer against map size: the scale benchmark\n",
           "Held-out maps of each size (4x4: the dataset's test split; larger: generator draws from the test seed "
           "range, each checked by content against the priors' training and validation maps). Regret = area "
           "between each map's exact optimum and the exact greedy success curve over 0-budget (success x 1k "
           "timesteps); success at t = exact greedy success / the map's optimum. 95 % bootstrap intervals over maps "
           "x seeds, paired by map and seed for ratios. The best prior-free baseline of a size is the one of "
           f"{', '.join(PRIOR_FREE)} with the lowest mean regret there (chosen on the test maps, which favours "
           "it).\n",
           "## Targets\n", *target_lines(summary["targets"]), "",
           "## How far the learnt prior is from a perfect model of the task family (PSRL)\n",
           *psrl_lines(summary["psrl_gap"]), "",
           "## The sizes\n"]
    cells = []
    for n, s in sizes.items():
        smoke = " (smoke row, no target)" if SCALE_PLAN.get(n) is not None and SCALE_PLAN[n].smoke else ""
        cells.append([f"{n}x{n}{smoke}", _k(s["budget"]), str(s["max_steps"]), f"{s['n_maps']} x {s['plan']['seeds']}",
                      f"{s['optimum_mean']:.3f}", s["best_prior_free"] or "n/a", s["maps"].get("source", "")])
    out += md_table(["size", "budget", "step limit", "maps x seeds", "optimum (mean)", "best prior-free", "maps"],
                    cells)
    tuned = _tuned_lines(sizes)
    if tuned:
        records = sorted({s.get("tuned_record") or "gan_transfer/benchmark/tuned_baselines.json"
                          for s in sizes.values()})
        out += ["", f"Tuned baselines (chosen on validation maps at each size's budget: {', '.join(records)}):",
                *tuned]
    out += ["", "## Regret over 0-budget\n",
            *md_table(["row", *(f"{n}x{n} ({_k(s['budget'])})" for n, s in sizes.items())],
                      [[r, *(_fmt(s["rows"].get(r, {}).get("regret"), ".2f") for s in sizes.values())] for r in rows])]
    for ref in REFERENCE_ROWS:
        cells = [[r, *(_fmt(s["rows"].get(r, {}).get(f"regret_ratio/{ref}"), ".2f") for s in sizes.values())]
                 for r in rows]
        table = md_table(["row", *(f"{n}x{n}" for n in sizes)], [c for c in cells if any(not is_na(x)
                                                                                          for x in c[1:])])
        if not table:
            continue
        what = "the best prior-free baseline of the size" if ref == "best_prior_free" else ref
        out += ["", f"### Regret / regret of {what}\n", *table]
    points = sorted({p for s in sizes.values() for p in s["points"]})
    out += ["", "## Success as a fraction of the optimum at fixed budgets\n"]
    for t in points:
        have = {n: s for n, s in sizes.items() if t in s["points"]}
        out += [f"### at {_k(t)} timesteps\n",
                *md_table(["row", *(f"{n}x{n}" for n in have)],
                          [[r, *(_fmt(s["rows"].get(r, {}).get(f"success@{t}")) for s in have.values())]
                           for r in rows]),
                ""]
    out += ["## Compute\n", "| row | " + " | ".join(f"{n}x{n}" for n in sizes) + " |", "|---|" + "---|" * len(sizes)]
    for r in rows:
        out.append(f"| {r} | " + " | ".join(f"{s['rows'][r]['seconds']:.1f} s" if r in s["rows"] else "-"
                                             for s in sizes.values()) + " |")
    if plots:
        out += ["", "## Plots\n", *[f"![{Path(p).stem}]({Path(p).name})" for p in plots]]
    out += ["", "Each size's own report, curves and raw per-run files are in its `size_<n>/` folder."]
    return "\n".join(out) + "\n"


def write_scale_report(out: str | os.PathLike, n_boot: int = N_BOOT) -> tuple[Path, list[Path], dict[str, Any]]:
    """Write ``report.md``, ``scale_summary.csv``, ``scale_targets.json`` and the plots of a scale results folder.

    :param out: the folder.
    :param n_boot: bootstrap replicates.
    :return: ``(report, plots, summary)``.
    """
    from gan_transfer.benchmark.scale_plots import write_scale_plots

    out = Path(out)
    summary = summarise_scale(out, n_boot)
    plots = write_scale_plots(out, summary)
    write_scale_csv(out / "scale_summary.csv", summary)
    write_text_atomic(out / "scale_targets.json", json.dumps({"targets": summary["targets"],
                                                              "psrl_gap": summary["psrl_gap"]}, indent=1) + "\n")
    report = out / "report.md"
    write_text_atomic(report, scale_markdown(summary, plots))
    return report, plots, summary
