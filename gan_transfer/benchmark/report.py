"""The benchmark's outputs: raw CSV, metric tables, the Markdown report (plots: :mod:`~gan_transfer.benchmark.plots`).

Everything is built from the rows' specs (:mod:`gan_transfer.benchmark.specs`): the comparisons are
against the reference rows that ran (:data:`~gan_transfer.benchmark.specs.REFERENCES`), the thesis's
tables 7.1-7.4 (AuC of the discriminator methods; global search by number of samples; the hybrid
after local search; AuC of the hybrid) list the rows that reproduce a thesis row (``thesis``), with
the thesis's own figures beside ours, and each group's paired comparisons list the rows that name
another (``versus``). The thesis's AuC unit is unknown, so it is compared only as a ratio to vanilla.
Every interval is a 95 % percentile bootstrap over maps x seeds, paired by map where two rows are
compared.
"""

from __future__ import annotations

import csv
import io
import json
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from gan_transfer import presets
from gan_transfer.benchmark import metrics as mt
from gan_transfer.benchmark.plots import THESIS_SEARCH, THRESHOLD, replot, specs_of, write_plots
from gan_transfer.benchmark.specs import GROUPS, REFERENCES, MethodSpec
from gan_transfer.benchmark.tables import md_table, text_columns
from gan_transfer.outputs import write_text_atomic

__all__ = ["per_run_metrics", "replot", "summarise", "text_table", "write_csv", "write_plots", "write_report"]

#: Thesis tables 7.1 and 7.4 (AuC, unit unknown).
THESIS_AUC = {"hybrid": 2028.64, "pair": 1816.29, "row": 1615.63, "vanilla": 1420.80, "whole": 1282.46}
#: Thesis timesteps to reach the 0.32 threshold on its rolling-20 curve.
THESIS_THRESHOLD_TIME = {"vanilla": 250_000, "pair": 190_000, "row": 210_000, "whole": 430_000}
#: Thesis table 7.3 (hybrid after local search), by number of samples.
THESIS_HYBRID = {1: 0.5223, 10: 0.5238, 1000: 0.5401, 5000: 0.5632, 10_000: 0.5702, 100_000: 0.5712}
THESIS_VANILLA_ASYMPTOTE = 0.36
#: Which metric direction is better.
BETTER = {"auc": 1, "regret": -1, "final": 1, "jumpstart": 1}
METRIC_NAMES = {"auc": "AuC (success x 1k steps)", "regret": "cumulative regret", "final": "final success",
                "jumpstart": "jumpstart"}


#: every interval of the report: 95 % percentile bootstrap, none below :data:`~metrics.MIN_INTERVAL_RUNS` runs
def _kw(n_boot: int) -> dict[str, Any]:
    return {"n_boot": int(n_boot), "rng": 0, "min_runs": mt.MIN_INTERVAL_RUNS}


def _fmt(iv: mt.Interval | None, spec: str = ".3f") -> str:
    return "n/a" if iv is None else f"{iv:{spec}}"


def _steps(x: float, censored: bool = False) -> str:
    return (">" if censored else "") + (f"{x / 1000:.1f}k" if x < 10_000 else f"{x / 1000:.0f}k")


def _time(v: tuple[mt.Interval, bool] | None) -> str:
    """A time to a threshold (``>`` when censored) with its interval, or why it has none."""
    if v is None:
        return "n/a"
    iv, censored = v
    if not np.isfinite(iv.value):
        return f"n/a ({iv.reason or 'undefined'})"
    if not iv.computed:
        return f"{_steps(iv.value, censored)} [n/a ({iv.reason or 'undefined'})]"
    return f"{_steps(iv.value, censored)} [{_steps(iv.low)}, {_steps(iv.high)}]"


def _num(x: float, spec: str = ".6g") -> str:
    """A CSV number: empty where it is not a finite number (never ``nan``)."""
    return f"{x:{spec}}" if np.isfinite(x) else ""


def suffix(reference: str) -> str:
    """The column suffix of comparisons against a reference row: none for the first, ``_<last word>`` after."""
    return "" if reference == REFERENCES[0] else "_" + reference.rsplit("_", 1)[-1]


def per_run_metrics(data: dict, opt: dict[str, np.ndarray]) -> dict[str, dict[str, np.ndarray]]:
    """Per (map, seed) metrics of every method: ``{method: {metric: [M, S]}}``."""
    out = {}
    for name, d in data.items():
        grid = d["grid"]
        succ = d["success"]
        tail = max(1, len(grid) // 10)
        final = mt.asymptotic_performance(succ, tail)
        final_shaped = mt.asymptotic_performance(d["shaped"], tail)
        out[name] = {
            "auc": mt.area_under_curve(grid, succ),
            "auc_shaped": mt.area_under_curve(grid, d["shaped"]),
            "regret": mt.cumulative_regret(grid, succ, opt["sparse"]),
            "final": final,
            "final_fraction": mt.fraction_of_optimum(final, opt["sparse"]),
            "final_shaped_fraction": mt.fraction_of_optimum(final_shaped, opt["inverse_steps"]),
            "jumpstart": mt.initial_performance(succ),
        }
    return out


def _comparisons(r: dict, runs: dict, name: str, kw: dict) -> dict[str, Any]:
    """Ratios and paired differences of one row against every reference row (``None`` where it did not run)."""
    row: dict[str, Any] = {}
    for ref in REFERENCES:
        base, sfx = runs.get(ref), suffix(ref)
        row[f"auc_ratio{sfx}"] = (None if base is None else mt.Interval(1.0, 1.0, 1.0) if ref == name  # itself
                                  else mt.bootstrap_ratio(r["auc"], base["auc"], **kw))
        row[f"regret_ratio{sfx}"] = (None if base is None or ref == name else
                                     mt.bootstrap_ratio(r["regret"], base["regret"], **kw))
        for k in BETTER:
            row[f"{k}_diff{sfx}"] = None if base is None else mt.bootstrap_difference(r[k], base[k], **kw)
    return row


def summarise(data: dict, opt: dict[str, np.ndarray], n_boot: int, success_at: int | None = None
              ) -> dict[str, dict[str, Any]]:
    """Every row's metrics with intervals, differences and ratios against the reference rows that ran.

    :param data: ``{method: {"grid", "success", "shaped", "online": [M, S, T], ...}}``.
    :param opt: each map's exact optimum, ``{"sparse": [M], "inverse_steps": [M]}``.
    :param n_boot: bootstrap replicates.
    :param success_at: also the success at this timestep (a grid point) as a fraction of the optimum.
    :return: ``{method: {metric: Interval | (Interval, censored) | None}}`` and ``_vanilla_asymptote``.
    """
    runs = per_run_metrics(data, opt)
    kw = _kw(n_boot)
    primary = next(n for n in REFERENCES if n in runs)
    asymptote = float(runs[primary]["final"].mean())
    rows: dict[str, dict[str, Any]] = {}
    for name, r in runs.items():
        d, grid = data[name], data[name]["grid"]
        row: dict[str, Any] = {k: mt.bootstrap_mean(v, **kw) for k, v in r.items()}
        row.update(_comparisons(r, runs, name, kw))
        row["t_exact"] = mt.bootstrap_threshold_time(grid, d["success"], THRESHOLD, **kw)
        row["t_90"] = mt.bootstrap_threshold_time(grid, d["success"], 0.9 * asymptote, **kw)
        online = d["online"]
        row["t_online"] = None if np.isnan(online).all() else mt.bootstrap_threshold_time(grid, online, THRESHOLD, **kw)
        row["success_end"] = mt.bootstrap_mean(mt.fraction_of_optimum(d["success"][:, :, -1], opt["sparse"]), **kw)
        row["success_at"] = None
        if success_at is not None:
            k = int(np.flatnonzero(grid == success_at)[0])
            row["success_at"] = mt.bootstrap_mean(mt.fraction_of_optimum(d["success"][:, :, k], opt["sparse"]), **kw)
        row["seconds"] = float(np.sum(d["seconds"]))
        rows[name] = row
    rows["_vanilla_asymptote"] = {"value": asymptote, "reference": primary}
    return rows


def _verdict(iv: mt.Interval, better: int) -> str:
    if not iv.computed:
        return "no verdict"
    if iv.low > 0:
        return "better" if better > 0 else "worse"
    if iv.high < 0:
        return "worse" if better > 0 else "better"
    return "no difference detected"


def _write_rows(path: Path, header: Sequence[str], rows: Any) -> None:
    """A CSV written atomically (a failed write leaves the previous file or none)."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(header)
    w.writerows(rows)
    write_text_atomic(path, buf.getvalue())


def write_csv(path: Path, data: dict, ids: Sequence[str]) -> None:
    """Raw curves: one row per method x seed x map x evaluation point (an empty cell where a row has no such
    value, e.g. global search's online reward), written atomically."""
    def rows() -> Any:
        for name, d in data.items():
            grid = d["grid"]
            for s in range(d["success"].shape[1]):
                for m, mid in enumerate(ids):
                    for k, t in enumerate(grid):
                        yield [name, s, mid, int(t), _num(d["success"][m, s, k]), _num(d["shaped"][m, s, k]),
                               _num(d["online"][m, s, k])]

    _write_rows(path, ["method", "seed", "map_id", "timestep", "success", "shaped_return", "online_reward"], rows())


_SUMMARY_KEYS = ["auc", "auc_ratio", "auc_ratio_tuned", "regret", "final", "final_fraction", "final_shaped_fraction",
                 "auc_shaped", "jumpstart", "auc_diff", "regret_diff", "final_diff", "jumpstart_diff", "t_exact",
                 "t_online", "t_90", "regret_ratio", "regret_ratio_tuned", "success_at", "success_end"]


def _write_summary_csv(path: Path, rows: dict, names: Sequence[str], specs: Mapping[str, MethodSpec],
                       prior_ids: Mapping[str, str]) -> None:
    """Every row's figures with their intervals; an empty cell where one could not be computed, the reason in
    ``notes`` (``key: reason; ...``)."""
    header = (["method", "label", "control", "seconds"] + [f"{k}{s}" for k in _SUMMARY_KEYS for s in ("", "_lo", "_hi")]
              + ["t_exact_censored", "t_online_censored", "t_90_censored", "prior", "prior_id", "notes"])
    lines = []
    for n in names:
        r = rows[n]
        vals, notes = [], {}
        for k in _SUMMARY_KEYS:
            iv = r.get(k)
            if isinstance(iv, tuple):
                iv = iv[0]
            vals += ["", "", ""] if iv is None else [_num(iv.value), _num(iv.low), _num(iv.high)]
            if iv is not None and not iv.computed:
                notes.setdefault(iv.reason or "undefined", []).append(k)
        cens = [(r[k][1] if r[k] is not None else "") for k in ("t_exact", "t_online", "t_90")]
        slot = specs[n].prior
        lines.append([n, specs[n].label, specs[n].control, f"{r['seconds']:.1f}"] + vals + cens
                     + [slot or "", prior_ids.get(slot, "") if slot else "",
                        "; ".join(f"{', '.join(ks)}: no interval ({why})" for why, ks in notes.items())])
    _write_rows(path, header, lines)


def _search_rows(data: dict, names: Sequence[str], specs: Mapping[str, MethodSpec], preset: Any) -> list[dict]:
    out = []
    for n in names:
        if specs[n].kind != "search":
            continue
        d = data[n]
        for j, k in enumerate(preset.search_ns):
            out.append({
                "method": n, "n": k,
                "rollout": mt.bootstrap_mean(d["search_success"][:, :, j], **_kw(preset.n_boot)),
                "steps": float(d["search_steps"][:, :, j].mean()),
                "exact": (None if np.isnan(d["search_exact_success"][:, :, j]).any() else
                          mt.bootstrap_mean(d["search_exact_success"][:, :, j], **_kw(preset.n_boot))),
            })
    return out


def _write_search_csv(path: Path, search_rows: list[dict]) -> None:
    lines = []
    for sr in search_rows:
        e, r = sr["exact"], sr["rollout"]
        lines.append([sr["method"], sr["n"], _num(r.value), _num(r.low), _num(r.high), f"{sr['steps']:.1f}"]
                     + (["", "", ""] if e is None else [_num(e.value), _num(e.low), _num(e.high)]))
    _write_rows(path, ["method", "n_samples", "rollout_scored_success", "lo", "hi", "rollout_steps_mean",
                       "exact_scored_success", "lo", "hi"], lines)


def write_report(result: Any, data: dict, opt: dict[str, np.ndarray], preset: Any, ids: Sequence[str],
                 config: dict) -> None:
    """Write ``curves.csv``, ``summary.csv``, ``search.csv``, ``report.md`` and the PNG plots.

    :param result: the :class:`~gan_transfer.benchmark.runner.BenchmarkResult` (its ``specs``; its
        ``plots`` and ``tables`` are filled in).
    :param data: :func:`~gan_transfer.benchmark.results.load_results`'s arrays.
    :param opt: each map's exact optimum, ``{"sparse": [M], "inverse_steps": [M]}``.
    :param preset: the preset run.
    :param ids: the maps.
    :param config: what config.json records.
    """
    out = Path(result.out)
    names = [n for n in preset.methods if n in data]
    specs = specs_of(names, getattr(result, "specs", None))
    write_csv(out / "curves.csv", data, ids)
    rows = summarise(data, opt, preset.n_boot, getattr(preset, "success_at", None))
    _write_summary_csv(out / "summary.csv", rows, names, specs, getattr(result, "prior_ids", {}))
    search_rows = _search_rows(data, names, specs, preset)
    _write_search_csv(out / "search.csv", search_rows)
    search = {n: (list(preset.search_ns), data[n]["search_success"].mean(axis=(0, 1)),
                  data[n]["search_exact_success"].mean(axis=(0, 1))) for n in names if specs[n].kind == "search"}
    result.plots = write_plots(out, data, opt["sparse"], preset.name, search, specs)
    ctx = _Context(rows, names, data, search_rows, preset, opt, config, specs)
    write_text_atomic(out / "report.md", _markdown(ctx))
    result.tables = rows


class _Context:
    """What every section of the Markdown report reads."""

    def __init__(self, rows: dict, names: list[str], data: dict, search_rows: list[dict], preset: Any,
                 opt: dict[str, np.ndarray], config: dict, specs: Mapping[str, MethodSpec]) -> None:
        self.rows, self.names, self.data, self.search_rows = rows, names, data, search_rows
        self.preset, self.opt, self.config, self.specs = preset, opt, config, specs
        self.refs = [n for n in REFERENCES if n in names]
        self.primary = self.refs[0]

    def ran(self, name: str | None) -> bool:
        return name is not None and name in self.names

    def thesis_rows(self, key: str, hybrid: bool | None = None) -> list[str]:
        """The rows that reproduce the thesis's row ``key`` (``hybrid``: only rows with / without a search)."""
        return [n for n in self.names if self.specs[n].thesis == key
                and (hybrid is None or (self.specs[n].source is not None) == hybrid)]

    def diff(self, a: str, b: str, metric: str = "auc") -> mt.Interval:
        """Paired difference ``a - b`` of a per-run metric."""
        m = per_run_metrics({"a": self.data[a], "b": self.data[b]}, self.opt)
        return mt.bootstrap_difference(m["a"][metric], m["b"][metric], **_kw(self.preset.n_boot))


def _markdown(ctx: _Context) -> str:
    lines: list[str] = []
    for section in (_header, _beats_references, _claims_section, _all_methods, _thesis_tables, _refresh_section,
                    _step_section, _paired_sections, _regret_section, _plots_and_config):
        lines += section(ctx)
    return "\n".join(lines) + "\n"


def _q_text(q: Mapping[str, Any], ucb: bool = False) -> str:
    """A row's Q-learning settings in words."""
    e0, e1 = q.get("exploration_initial_eps"), q.get("exploration_final_eps")
    parts = []
    if "learning_rate" in q and not ucb:
        parts.append(f"learning rate {q['learning_rate']:g}")
    if "gamma" in q:
        parts.append(f"discount {q['gamma']:g}")
    if ucb:
        parts.append(f"greedy on UCB bonuses of scale {q.get('ucb_bonus', presets.UCB_EXPLORATION['ucb_bonus']):g} "
                     "with count-based steps")
    elif e0 is not None and e0 == e1:
        parts.append(f"constant epsilon {e0:g}")
    elif e0 is not None:
        parts.append(f"epsilon {e0:g} -> {e1:g} over the first {q['exploration_fraction']:.0%} of the budget")
    if q.get("failure_penalty"):
        parts.append(f"failure penalty {q['failure_penalty']:g}")
    if q.get("q_init_value") is not None:
        parts.append(f"every entry starting at {q['q_init_value']:g}")
    return ", ".join(parts)


def _row_settings(ctx: _Context, name: str) -> dict[str, Any]:
    """A row's resolved Q-learning settings, as config.json records them (else from its spec)."""
    from gan_transfer.benchmark.specs import SIZED, q_settings

    stored = ((ctx.config.get("rows") or {}).get(name) or {}).get("settings", {}).get("q_settings")
    if isinstance(stored, Mapping) and "resolved" not in stored:
        return dict(stored)
    spec = ctx.specs[name]
    return {} if spec.q == SIZED else q_settings(spec)


def _proposal_text(spec: MethodSpec) -> str:
    """What a conditional row does with its prior, in words, from its spec."""
    text = (f"query the prior under the run's knowledge every {spec.requery_every} episodes (the best of "
            f"{spec.requery_samples} samples)" + (", only once something new is known" if spec.requery_on_change
                                                  else ""))
    if not spec.td:
        return text + "; the table is the latest proposal (no TD)"
    if spec.proposal_init:
        text += ", start the table from the first proposal"
    if spec.proposal_beta > 0:
        text += f", pull the {spec.proposal_mode} table toward it at {spec.proposal_beta:g}"
    if spec.term == "grad":
        text += (f"; the conditional discriminator's gradient ({spec.mode}, {spec.beta:g}"
                 + (f", bounded {spec.max_step:g}" if spec.max_step is not None else "") + ")")
    return text


#: where the settings of a conditional slot's rows were chosen, when they are that slot's preset
_PROVENANCE = {
    "conditional": (presets.CONDITIONAL, "the pull's step and the shipped 4x4 prior's l1_weight were chosen on "
                    "validation maps by `gan-transfer tune` (gan_transfer/prior/pretrained/conditional_4x4_selection"
                    ".json); the re-query interval, the number of samples and the gradient's settings were not "
                    "searched"),
    "any_size": (presets.CONDITIONAL_ANY_SIZE, "the pull's step, the exploration and the re-query rule were chosen "
                 "on 4x4, 6x6 and 8x8 validation maps (gan_transfer/prior/pretrained/conditional_any_size_selection"
                 ".json)"),
}


def _tuning(ctx: _Context) -> str:
    """The settings paragraph: every row's settings said from its own spec (and its resolved settings)."""
    from gan_transfer.benchmark.specs import SIZED

    beta, warm = presets.THESIS_PRIOR_BETA, presets.THESIS_PRIOR_WARMUP
    groups: dict[str, list[str]] = {}
    for n in ctx.names:
        spec = ctx.specs[n]
        if spec.kind == "model_based":
            what = ("plans on " + ("a posterior draw of the task family" if spec.planner == "posterior" else
                                   "the discovered map") + ", " + _q_text(_row_settings(ctx, n)))
        elif spec.q == SIZED:
            what = ("tuned for this size and budget on validation maps (gan_transfer.benchmark.tuned): "
                    + _q_text(_row_settings(ctx, n), spec.exploration == "ucb"))
        elif spec.q == "thesis" and not spec.q_overrides:
            what = "the thesis's settings (author's code): " + _q_text(_row_settings(ctx, n))
        elif spec.q == "tuned" and not spec.q_overrides:
            what = ("`QLearning`'s defaults, fixed before any benchmark ran: " + _q_text(_row_settings(ctx, n)))
        else:
            what = f"the {spec.q} settings with its own overrides: " + _q_text(_row_settings(ctx, n),
                                                                               spec.exploration == "ucb")
        groups.setdefault(what, []).append(n)
    text = "**Settings** (no test map was used to choose anything): " + "; ".join(
        f"{', '.join(f'`{n}`' for n in names)}: {what}" for what, names in groups.items()) + "."
    gan = [n for n in ctx.names if ctx.specs[n].prior in ("gan", "mixture") and ctx.specs[n].term == "grad"]
    if gan:
        text += (f" The discriminator rows ({', '.join(f'`{n}`' for n in gan)}) use the thesis's step sizes "
                 f"{beta['whole']} whole / {beta['pair']} pair and row, warm-up {warm['pair']:,} episodes for whole "
                 f"and pair and {warm['row']:,} for row, loss (1 - D)^2, unbounded steps unless their label says "
                 "otherwise.")
    if any(ctx.specs[n].term == "l2" for n in ctx.names):
        text += f" The L2 rows pull at beta {presets.THESIS_L2_BETA}, with no warm-up."
    for slot in dict.fromkeys(ctx.specs[n].prior for n in ctx.names if ctx.specs[n].proposal):
        rows = [n for n in ctx.names if ctx.specs[n].proposal and ctx.specs[n].prior == slot]
        by: dict[str, list[str]] = {}
        for n in rows:
            by.setdefault(_proposal_text(ctx.specs[n]), []).append(n)
        text += f" With the `{slot}` prior, " + "; ".join(f"{', '.join(f'`{n}`' for n in names)}: {what}"
                                                        for what, names in by.items()) + "."
        preset, source = _PROVENANCE.get(slot, (None, ""))
        chosen = [n for n in rows if preset is not None and all(getattr(ctx.specs[n], k) == v
                                                                for k, v in preset.items())]
        if chosen:
            text += f" For {', '.join(f'`{n}`' for n in chosen)}, {source}."
    return text + "\n"


def _header(ctx: _Context) -> list[str]:
    p, opt = ctx.preset, ctx.opt
    n_maps, n_seeds = ctx.data[ctx.primary]["success"].shape[:2]
    out = [f"# Transfer benchmark: preset `{p.name}`\n",
           f"{n_maps} held-out test maps of the prior's split x {n_seeds} seeds x {p.timesteps:,} timesteps, "
           f"exact greedy evaluation every {p.eval_every:,} timesteps. Intervals: 95 % bootstrap over maps x "
           f"seeds ({p.n_boot} replicates), paired by map for differences and ratios. Mean optimum over these maps: "
           f"success {opt['sparse'].mean():.3f}, shaped return {opt['inverse_steps'].mean():.3f}. "
           "Training reward: sparse (0/1, the author's code). Areas are success x 1k timesteps.\n"]
    if getattr(p, "map_size", None) not in (None, 4):
        out.append(f"**Map size {p.map_size}x{p.map_size}** (step limit {ctx.config.get('job', {}).get('max_steps')}):"
                   " the thesis's figures quoted below are for 4x4 maps and are shown for reference only.\n")
    out.append(_tuning(ctx))
    if any(ctx.specs[n].source is not None for n in ctx.names):
        out.append(f"Global search scores each table by {p.search_episodes} greedy episodes on the map, and those "
                   "episodes count in its timesteps (its curve is the best table found so far); the thesis's "
                   "accounting (scored exactly, not counted) is reported beside it and labelled. Hybrid with rollouts "
                   "counted starts learning only once its search is paid for.\n")
    return out


def _beats_references(ctx: _Context) -> list[str]:
    ref, sfx = ctx.primary, suffix(ctx.primary)
    others = [r for r in ctx.refs if r != ref]
    out = [f"## Which methods beat {ref}\n",
           f"Paired difference to `{ref}`" + "".join(f" and to `{o}`" for o in others)
           + "; *better* / *worse* when the 95 % interval excludes 0.\n"]
    cells_of = []
    for n in ctx.names:
        if n == ref:
            continue
        r = ctx.rows[n]
        cells = [n, *(f"{_fmt(r[f'{k}_diff{sfx}'])} ({_verdict(r[f'{k}_diff{sfx}'], b)})" for k, b in BETTER.items())]
        for o in others:
            t = r[f"auc_diff{suffix(o)}"]
            cells.append("n/a" if t is None or n == o else f"{_fmt(t)} ({_verdict(t, 1)})")
        cells_of.append(cells)
    out += md_table(["method", "AuC diff", "regret diff", "final success diff", "jumpstart diff",
                     *(f"vs {o}: AuC diff" for o in others)], cells_of)
    out.append("")
    for k, b in BETTER.items():
        lst = [n for n in ctx.names if n != ref and _verdict(ctx.rows[n][f"{k}_diff{sfx}"], b) == "better"]
        out.append(f"- Better than {ref} on {METRIC_NAMES[k]}: {', '.join(lst) if lst else 'none'}.")
    for o in others:
        bt = [n for n in ctx.names
              if n not in ctx.refs and _verdict(ctx.rows[n][f"auc_diff{suffix(o)}"], 1) == "better"]
        out.append(f"- Better than {o} on AuC: {', '.join(bt) if bt else 'none'}.")
    return out + [""]


def _untestable(*ivs: mt.Interval) -> str | None:
    """The verdict of a claim whose interval could not be computed (``None``: every interval was)."""
    for iv in ivs:
        if not iv.computed:
            return f"**not testable here** (no interval: {iv.reason or 'undefined'})"
    return None


def _claim(iv: mt.Interval, holds: bool) -> str:
    return (_untestable(iv) or ("**reproduces**" if holds else "**does not reproduce**")) + "."


def _ratio_claims(ctx: _Context) -> list[str]:
    out = []
    if REFERENCES[0] not in ctx.names:  # the thesis's ratios are to its vanilla
        return out
    for n in ctx.names:
        key = ctx.specs[n].thesis
        if key not in THESIS_AUC or key == "vanilla":
            continue
        iv = ctx.rows[n]["auc_ratio"]
        thesis_ratio = THESIS_AUC[key] / THESIS_AUC["vanilla"]
        direction = 1 if thesis_ratio > 1 else -1
        if _untestable(iv):
            verdict = _untestable(iv)
        elif (direction > 0 and iv.low > 1) or (direction < 0 and iv.high < 1):
            verdict = "**reproduces**"
        elif (direction > 0 and iv.high < 1) or (direction < 0 and iv.low > 1):
            verdict = "**does not reproduce** (the opposite holds)"
        else:
            verdict = "**does not reproduce** (no difference detected)"
        word = "above" if direction > 0 else "below"
        out.append(f"AuC of {n} {word} vanilla (thesis ratio {thesis_ratio:.2f}): ours {_fmt(iv, '.2f')}: {verdict}.")
    for n in ctx.names:
        for other, claim in ctx.specs[n].beats:
            if ctx.ran(other):
                d = ctx.diff(n, other)
                out.append(f"{claim}: {n} - {other} = {_fmt(d, '.1f')}: " + _claim(d, d.low > 0))
    return out


def _threshold_claims(ctx: _Context) -> list[str]:
    out = []
    vanilla = ctx.thesis_rows("vanilla")
    if not vanilla or ctx.rows[vanilla[0]]["t_online"] is None:
        return out
    tv = ctx.rows[vanilla[0]]["t_online"]
    for n in ctx.names:
        key = ctx.specs[n].thesis
        if key not in THESIS_THRESHOLD_TIME or key == "vanilla" or ctx.specs[n].source is not None:
            continue
        tm = ctx.rows[n]["t_online"]
        if tm is None:
            continue
        earlier = THESIS_THRESHOLD_TIME[key] < THESIS_THRESHOLD_TIME["vanilla"]
        if tm[1] and tv[1]:
            verdict = "**not testable here**: neither curve reaches 0.32 within the budget"
        elif _untestable(tm[0], tv[0]):
            verdict = _untestable(tm[0], tv[0])
        elif earlier:
            verdict = "**reproduces**" if tm[0].high < tv[0].low else "**does not reproduce**"
        else:
            verdict = "**reproduces**" if tm[0].low > tv[0].high else "**does not reproduce**"
        out.append(f"{n} reaches 0.32 on the online rolling-20 curve {'before' if earlier else 'after'} vanilla "
                   f"(thesis {THESIS_THRESHOLD_TIME[key] // 1000}k vs 250k): ours {_time(tm)} vs {_time(tv)}: {verdict}"
                   + (f" (budget {ctx.preset.timesteps // 1000}k, shorter than the thesis's crossings)"
                      if ctx.preset.timesteps < 250_000 else "") + ".")
    return out


def _search_claims(ctx: _Context) -> list[str]:
    out, nb = [], ctx.preset.n_boot
    vanilla = ctx.thesis_rows("vanilla")
    for n in ctx.thesis_rows("search"):
        mine = [sr for sr in ctx.search_rows if sr["method"] == n]
        first, last = mine[0], mine[-1]
        found = ctx.data[n]["search_success"]  # [M, S, len(ns)], paired by map with every other row
        if vanilla:
            van_final = per_run_metrics({"v": ctx.data[vanilla[0]]}, ctx.opt)["v"]["final"]
            d = mt.bootstrap_difference(found[:, :, -1], van_final, **_kw(nb))
            out.append(f"Best of {last['n']:,} generated tables (scored by rollouts) is below vanilla's asymptote "
                       f"(thesis 0.2932 vs 0.36): ours {_fmt(last['rollout'])} vs vanilla final "
                       f"{_fmt(ctx.rows[vanilla[0]]['final'])}, paired difference {_fmt(d)}: " + _claim(d, d.high < 0))
        d = mt.bootstrap_difference(found[:, :, -1], found[:, :, 0], **_kw(nb))
        out.append(f"Global search improves with N (thesis 0.2123 at 1 to 0.2932 at 100,000): ours "
                   f"{_fmt(first['rollout'])} at {first['n']:,} to {_fmt(last['rollout'])} at {last['n']:,}, "
                   f"paired difference {_fmt(d)}: " + _claim(d, d.low > 0))
        for c in ctx.names:
            if ctx.specs[c].versus != n or ctx.specs[c].kind != "search" or not ctx.specs[c].control:
                continue
            u = [sr for sr in ctx.search_rows if sr["method"] == c][-1]
            other = ctx.data[c]["search_success"]
            d = mt.bootstrap_difference(found[:, :, -1], other[:, :, -1], **_kw(nb))
            text = (f"(Not a thesis figure.) {ctx.specs[n].short or n} against {ctx.specs[c].short or c} tables at "
                    f"N = {last['n']:,}: {_fmt(last['rollout'])} vs {_fmt(u['rollout'])} by rollouts (paired "
                    f"difference {_fmt(d)})")
            if last["exact"] and u["exact"]:
                ex = mt.bootstrap_difference(ctx.data[n]["search_exact_success"][:, :, -1],
                                             ctx.data[c]["search_exact_success"][:, :, -1], **_kw(nb))
                text += f"; scored exactly {_fmt(last['exact'])} vs {_fmt(u['exact'])} (difference {_fmt(ex)})"
            out.append(text + ".")
    return out


def _claims_section(ctx: _Context) -> list[str]:
    claims = _ratio_claims(ctx) + _threshold_claims(ctx) + _search_claims(ctx)
    return ["## Thesis claims\n", *[f"- {c}" for c in claims], ""] if claims else []


def _all_methods(ctx: _Context) -> list[str]:
    sfx = suffix(ctx.primary)
    second = ctx.refs[1] if len(ctx.refs) > 1 else None
    header = ["method", "AuC", f"AuC / {ctx.primary}", *([f"AuC / {second}"] if second else []), "regret",
              "final success", "final / optimum", "shaped final / optimum", "t(0.32) online", "t(0.32) exact",
              "t(90 % reference asymptote)", "seconds"]
    cells_of = []
    for n in ctx.names:
        r = ctx.rows[n]
        ratio2 = [_fmt(r[f"auc_ratio{suffix(second)}"], ".2f")] if second else []
        cells_of.append([n, _fmt(r["auc"], ".1f"), _fmt(r[f"auc_ratio{sfx}"], ".2f"), *ratio2, _fmt(r["regret"], ".1f"),
                         _fmt(r["final"]), _fmt(r["final_fraction"], ".2f"), _fmt(r["final_shaped_fraction"], ".2f"),
                         _time(r["t_online"]), _time(r["t_exact"]), _time(r["t_90"]), f"{r['seconds']:.0f}"])
    out = ["## All methods\n", *md_table(header, cells_of)]
    grid = ctx.data[ctx.primary]["grid"]
    out.append(f"\nFinal = mean of the last {max(1, len(grid) // 10)} evaluation points. '>' marks a curve that never "
               f"reached the level within the budget (censored at {ctx.preset.timesteps // 1000}k). The asymptote of "
               f"`{ctx.primary}` here: {ctx.rows['_vanilla_asymptote']['value']:.3f} (thesis vanilla: "
               f"{THESIS_VANILLA_ASYMPTOTE} on its rolling-20 curve). A column with no figure for any row is left "
               f"out; an interval needs at least {mt.MIN_INTERVAL_RUNS} runs (maps x seeds).\n")
    ids = {r["prior"]: r["prior_id"] for r in (ctx.config.get("rows") or {}).values()}
    for n in ctx.names:
        s = ctx.specs[n]
        tags = " (control)" if s.control else " (yardstick, not a competitor)" if s.yardstick else ""
        prior = f"; prior `{s.prior}` ({ids.get(s.prior)})" if s.prior else ""
        out.append(f"- `{n}`: {s.label}{tags}{prior}")
    return out + [""]


def _auc_table(ctx: _Context, title: str, keys: Sequence[str]) -> list[str]:
    listed = [(n, key) for key in keys for n in ctx.thesis_rows(key, hybrid=None if key == "hybrid" else False)]
    if not listed or REFERENCES[0] not in ctx.names:
        return []
    cells = [[n, _fmt(ctx.rows[n]["auc"], ".1f"), _fmt(ctx.rows[n]["auc_ratio"], ".2f"), f"{THESIS_AUC[key]}",
              f"{THESIS_AUC[key] / THESIS_AUC['vanilla']:.2f}"] for n, key in listed]
    return [f"## {title}\n", *md_table(["approach", "AuC (ours)", "ours / vanilla", "thesis AuC", "thesis / vanilla"],
                                        cells), ""]


def _search_table(ctx: _Context) -> list[str]:
    searched = list(dict.fromkeys(sr["method"] for sr in ctx.search_rows))
    if not searched:
        return []
    short = {n: ctx.specs[n].short or n for n in searched}
    header = ["N", "thesis", *(h for n in searched for h in (f"{short[n]}, rollouts", "steps",
                                                             f"{short[n]}, exact (not counted)"))]
    by = {(sr["method"], sr["n"]): sr for sr in ctx.search_rows}
    rows = []
    for k in ctx.preset.search_ns:
        cells = [f"{k:,}", str(THESIS_SEARCH.get(k, "n/a"))]
        for n in searched:
            sr = by[(n, k)]
            cells += [_fmt(sr["rollout"]), f"{sr['steps']:,.0f}", _fmt(sr["exact"])]
        rows.append(cells)
    return ["## Table 7.2: global search by number of sampled tables\n",
            "Exact success of the table chosen; 'steps' = timesteps its rollouts cost (mean per map).\n",
            *md_table(header, rows), ""]


def _hybrid_table(ctx: _Context) -> list[str]:
    hybrids = [n for n in ctx.names if ctx.specs[n].kind == "learn" and ctx.specs[n].source is not None]
    if not hybrids:
        return []
    rows = []
    for n in hybrids:
        k = ctx.preset.hybrid_exact_n if ctx.specs[n].scoring == "exact" else ctx.preset.hybrid_n
        rows.append([n, f"{k:,}", _fmt(ctx.rows[n]["final"]), _fmt(ctx.rows[n]["final_fraction"], ".2f"),
                     str(THESIS_HYBRID.get(k, "n/a"))])
    return ["## Table 7.3: hybrid after local search (final success)\n",
            *md_table(["method", "N", "final success", "final / optimum", "thesis (same N)"], rows), ""]


def _thesis_tables(ctx: _Context) -> list[str]:
    return (_auc_table(ctx, "Table 7.1: discriminator techniques (AuC)", ("pair", "row", "vanilla", "whole"))
            + _search_table(ctx) + _hybrid_table(ctx)
            + _auc_table(ctx, "Table 7.4: hybrid against pair and vanilla (AuC)", ("hybrid", "pair", "vanilla")))


def _refresh_section(ctx: _Context) -> list[str]:
    out = []
    for n in ctx.names:
        s = ctx.specs[n]
        if s.refresh_every > 1 and ctx.ran(s.versus):
            d = ctx.diff(n, s.versus)
            out += [f"## Refreshing the gradient every {s.refresh_every} steps\n",
                    f"`{n}` against `{s.versus}` (the gradient recomputed every {s.refresh_every} steps instead of "
                    f"every step): AuC difference {_fmt(d, '.2f')}, {ctx.rows[n]['seconds']:.0f} s against "
                    f"{ctx.rows[s.versus]['seconds']:.0f} s for all seeds.\n"]
    return out


def _step_section(ctx: _Context) -> list[str]:
    out = []
    step_max = {n: float(np.max(ctx.data[n]["prior_step_max"])) for n in ctx.names if "prior_step_max" in ctx.data[n]}
    if any(v > 0 for v in step_max.values()):
        out += ["## Largest single prior step\n", ", ".join(f"`{n}` {v:.3g}" for n, v in step_max.items() if v > 0)
                + "\n"]
    diverged = {n: int(np.sum(ctx.data[n]["nonfinite"])) for n in ctx.names if "nonfinite" in ctx.data[n]}
    if any(diverged.values()):
        out.append("Runs whose table held NaN or infinite values (the unbounded step diverged): "
                   + ", ".join(f"`{n}` {v}" for n, v in diverged.items() if v) + ".\n")
    return out


def _paired_sections(ctx: _Context) -> list[str]:
    """A section per group with an ``intro``: each of its rows against the row it names (``versus``)."""
    out = []
    for group, info in GROUPS.items():
        members = [n for n in ctx.names if ctx.specs[n].group == group and ctx.ran(ctx.specs[n].versus)]
        if "intro" not in info or not members:
            continue
        out += [f"## {info['title']}\n", info["intro"] + "\n"]
        rows = []
        for n in (n for n in members if ctx.specs[n].kind != "search"):
            v = ctx.specs[n].versus
            d_auc, d_fin = ctx.diff(v, n), ctx.diff(v, n, "final")
            rows.append([v, n, _fmt(ctx.rows[v]["auc"], ".1f"), _fmt(ctx.rows[n]["auc"], ".1f"),
                         f"{_fmt(d_auc, '.1f')} ({_verdict(d_auc, 1)})", f"{_fmt(d_fin)} ({_verdict(d_fin, 1)})"])
        out += [*md_table(["method", "compared with", "AuC (method)", "AuC (compared)", "AuC diff method - compared",
                           "final diff"], rows, keep=2), ""]
        for n in members:
            v = ctx.specs[n].versus
            if ctx.specs[n].kind == "search" and ctx.specs[v].kind == "search":
                d = mt.bootstrap_difference(ctx.data[v]["search_success"][:, :, -1],
                                            ctx.data[n]["search_success"][:, :, -1], **_kw(ctx.preset.n_boot))
                out.append(f"Global search at N = {ctx.preset.search_ns[-1]:,} (rollouts): {v} - {n} {_fmt(d)} "
                           f"({_verdict(d, 1)}).\n")
    return out


def _regret_section(ctx: _Context) -> list[str]:
    at = getattr(ctx.preset, "success_at", None)
    if at is None:
        return []
    header = ["method", "regret", *(f"regret / {r}" for r in ctx.refs), f"success@{at // 1000}k / optimum",
              "success@end / optimum", "zero-shot success"]
    cells_of = []
    for n in ctx.names:
        r = ctx.rows[n]
        ratios = [_fmt(r[f"regret_ratio{suffix(ref)}"]) if ref != n else "-" for ref in ctx.refs]
        label = f"{n} (yardstick, not a competitor)" if ctx.specs[n].yardstick else n
        cells_of.append([label, _fmt(r["regret"]), *ratios, _fmt(r["success_at"]), _fmt(r["success_end"]),
                         _fmt(r["jumpstart"])])
    return ["## Regret and success against each map's optimum\n",
            "Regret = area between each map's optimum and the exact success curve (success x 1k steps); ratios of "
            "mean regrets, paired by map.\n", *md_table(header, cells_of), ""]


def _plots_and_config(ctx: _Context) -> list[str]:
    out = ["## Plots\n"]
    for f, cap in (("curves_success.png", "exact success"), ("curves_fraction_of_optimum.png", "fraction of optimum"),
                   ("curves_shaped_return.png", "shaped return"), ("curves_online_reward.png", "online reward")):
        out.append(f"![{cap}]({f})")
    if ctx.search_rows:
        out.append("![global search by N](search_by_n.png)")
    out += ["\n## Configuration\n",
            "```json\n" + json.dumps({k: v for k, v in ctx.config.items() if k != "rows"}, indent=1, sort_keys=True,
                                     default=str)[:4000] + "\n```"]
    return out


def text_table(rows: dict, names: Sequence[str]) -> str:
    """A plain-text summary of the main metrics, for the terminal (AuC as a ratio to the first reference row);
    ``n/a (why)`` where a figure could not be computed, no column without a figure."""
    ref = rows.get("_vanilla_asymptote", {}).get("reference", REFERENCES[0])
    cells = [[n, _fmt(rows[n]["auc"], ".1f"), _fmt(rows[n][f"auc_ratio{suffix(ref)}"], ".2f"), _fmt(rows[n]["final"]),
              _fmt(rows[n]["final_fraction"], ".2f")] for n in names]
    return text_columns(["method", "AuC", f"AuC/{ref}", "final success", "final/optimum"], cells)
