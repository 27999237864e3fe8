"""The benchmark's outputs: raw CSV, metric tables, the Markdown report and PNG plots.

The tables mirror the thesis's tables 7.1-7.4 (AuC of the discriminator methods; global search by
number of samples; the hybrid after local search; AuC of the hybrid) with the thesis's own figures
beside ours. The thesis's AuC unit is unknown, so it is compared only as a ratio to vanilla.
Every interval is a 95 % percentile bootstrap over maps x seeds, paired by map where two methods
are compared.
"""

from __future__ import annotations

import csv
import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from gan_transfer.benchmark import metrics as mt
from gan_transfer.benchmark.plotstyle import curve_styles

#: Thesis tables 7.1 and 7.4 (AuC, unit unknown).
THESIS_AUC = {"hybrid": 2028.64, "pair": 1816.29, "row": 1615.63, "vanilla": 1420.80, "whole": 1282.46}
#: Thesis timesteps to reach the 0.32 threshold on its rolling-20 curve.
THESIS_THRESHOLD_TIME = {"vanilla": 250_000, "pair": 190_000, "row": 210_000, "whole": 430_000}
#: Thesis table 7.2 (global search) and 7.3 (hybrid after local search), by number of samples.
THESIS_SEARCH = {1: 0.2123, 10: 0.2738, 1000: 0.2801, 5000: 0.2832, 10_000: 0.2902, 100_000: 0.2932}
THESIS_HYBRID = {1: 0.5223, 10: 0.5238, 1000: 0.5401, 5000: 0.5632, 10_000: 0.5702, 100_000: 0.5712}
THESIS_VANILLA_ASYMPTOTE = 0.36
THRESHOLD = 0.32
#: Which metric direction is better.
BETTER = {"auc": 1, "regret": -1, "final": 1, "jumpstart": 1}
METRIC_NAMES = {"auc": "AuC (success x 1k steps)", "regret": "cumulative regret", "final": "final success",
                "jumpstart": "jumpstart"}


def _fmt(iv: mt.Interval | None, spec: str = ".3f") -> str:
    return "n/a" if iv is None else f"{iv:{spec}}"


def _steps(x: float, censored: bool = False) -> str:
    return (">" if censored else "") + (f"{x / 1000:.1f}k" if x < 10_000 else f"{x / 1000:.0f}k")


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


def summarise(data: dict, opt: dict[str, np.ndarray], n_boot: int) -> dict[str, dict[str, Any]]:
    """Every method's metrics with intervals, differences and ratios against both vanillas."""
    runs = per_run_metrics(data, opt)
    kw = {"n_boot": n_boot, "rng": 0}
    base = runs["vanilla"]
    tuned = runs.get("vanilla_tuned")
    grid = data["vanilla"]["grid"]
    vanilla_asym = float(base["final"].mean())
    rows: dict[str, dict[str, Any]] = {}
    for name, r in runs.items():
        d = data[name]
        row: dict[str, Any] = {k: mt.bootstrap_mean(v, **kw) for k, v in r.items()}
        row["auc_ratio"] = mt.bootstrap_ratio(r["auc"], base["auc"], **kw)
        row["auc_ratio_tuned"] = mt.bootstrap_ratio(r["auc"], tuned["auc"], **kw) if tuned is not None else None
        for k in BETTER:
            row[f"{k}_diff"] = mt.bootstrap_difference(r[k], base[k], **kw)
            row[f"{k}_diff_tuned"] = mt.bootstrap_difference(r[k], tuned[k], **kw) if tuned is not None else None
        row["t_exact"] = mt.bootstrap_threshold_time(grid, d["success"], THRESHOLD, **kw)
        row["t_90"] = mt.bootstrap_threshold_time(grid, d["success"], 0.9 * vanilla_asym, **kw)
        online = d["online"]
        row["t_online"] = None if np.isnan(online).all() else mt.bootstrap_threshold_time(grid, online, THRESHOLD, **kw)
        row["seconds"] = float(np.sum(d["seconds"]))
        rows[name] = row
    rows["_vanilla_asymptote"] = {"value": vanilla_asym}
    return rows


def _verdict(iv: mt.Interval, better: int) -> str:
    if iv.low > 0:
        return "better" if better > 0 else "worse"
    if iv.high < 0:
        return "worse" if better > 0 else "better"
    return "no difference detected"


def write_csv(path: Path, data: dict, ids: Sequence[str]) -> None:
    """Raw curves: one row per method x seed x map x evaluation point."""
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["method", "seed", "map_id", "timestep", "success", "shaped_return", "online_reward"])
        for name, d in data.items():
            grid = d["grid"]
            for s in range(d["success"].shape[1]):
                for m, mid in enumerate(ids):
                    for k, t in enumerate(grid):
                        w.writerow([name, s, mid, int(t), f"{d['success'][m, s, k]:.6g}",
                                    f"{d['shaped'][m, s, k]:.6g}", f"{d['online'][m, s, k]:.6g}"])


def _plot(path: Path, data: dict, specs: dict, key: str, ylabel: str, opt: np.ndarray | None,
          groups: list[tuple[str, list[str]]], title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    # styles follow the method registry's order, so a method looks the same in every panel and plot
    styles = curve_styles(list(specs), max(len(d["grid"]) for d in data.values()))
    cols = 2
    n_rows = (len(groups) + cols - 1) // cols
    # constrained layout leaves room for the figure's title above the panels' own
    fig, axes = plt.subplots(n_rows, cols, figsize=(7.0 * cols, 4.6 * n_rows + 0.4), squeeze=False,
                             layout="constrained")
    for ax in axes.flat[len(groups):]:
        ax.set_visible(False)
    for ax, (panel, names) in zip(axes.flat, groups):
        for name in names:
            if name not in data or np.isnan(data[name][key]).all():
                continue
            y = data[name][key]
            if opt is not None:
                y = y / opt[:, None, None]
            mean, lo, hi = mt.seed_band(y)
            grid = data[name]["grid"] / 1000
            ax.plot(grid, mean, label=specs[name].label, **styles[name])
            ax.fill_between(grid, lo, hi, color=styles[name]["color"], alpha=0.12, linewidth=0)
        if key in ("success", "online") and opt is None:
            ax.axhline(THRESHOLD, color="grey", ls=(0, (1, 3)), lw=1, label="thesis threshold 0.32", zorder=1)
        ax.set_title(panel)
        ax.set_xlabel("timesteps (thousands)")
        ax.set_ylabel(ylabel)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="best", framealpha=0.6)
    fig.suptitle(title)
    fig.savefig(path, dpi=72)
    plt.close(fig)


def _plot_search(path: Path, curves: dict[str, tuple[Sequence[int], np.ndarray, np.ndarray]], title: str) -> None:
    """:param curves: ``{label: (N values, mean success scored by rollouts, mean success scored exactly)}``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.5, 4.8))
    for (lab, (ns, rollout, exact)), colour in zip(curves.items(), ("tab:blue", "tab:orange", "tab:green")):
        ax.plot(ns, rollout, "o-", color=colour, label=f"{lab}, scored by rollouts")
        ax.plot(ns, exact, "s--", color=colour, label=f"{lab}, scored exactly (not counted)")
    ax.plot(list(THESIS_SEARCH), list(THESIS_SEARCH.values()), "k^:", label="thesis table 7.2")
    ax.set_xscale("log")
    ax.set_xlabel("tables sampled (N)")
    ax.set_ylabel("exact success of the chosen table")
    ax.set_title(title, fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


#: the search rows of a benchmark and their legend labels
SEARCH_LABELS = {"search_gan": "generated", "search_uniform": "uniform random", "search_mixture": "mixture samples"}


def _curve_groups(data: dict) -> list[tuple[str, list[str]]]:
    """The panels of the curve plots: a title and the methods drawn in it (vanilla in each, as the reference)."""
    def present(names: Sequence[str]) -> list[str]:
        return [n for n in names if n in data]

    groups = [
        ("baselines: vanilla, tuned vanilla, L2 toward the mean table",
         present(("vanilla", "vanilla_tuned", "l2_whole", "l2_pair", "l2_row"))),
        ("discriminator gradient (trained prior)",
         present(("vanilla", "disc_whole", "disc_pair", "disc_row", "disc_pair_bounded", "disc_pair_k10"))),
        ("controls: untrained discriminator",
         present(("vanilla", "disc_whole_untrained", "disc_pair_untrained", "disc_row_untrained", "disc_pair"))),
        ("generator: global search and hybrid",
         present(("vanilla", "vanilla_tuned", "search_gan", "search_uniform", "hybrid", "hybrid_uniform",
                  "hybrid_exact", "hybrid_exact_uniform"))),
    ]
    mix = present(("vanilla", "disc_pair", "mix_whole", "mix_pair", "mix_row", "search_gan", "search_mixture",
                   "hybrid_exact", "hybrid_exact_mixture"))
    if any(n.startswith(("mix_", "search_mixture", "hybrid_exact_mixture")) for n in mix):
        groups.append(("Gaussian-mixture prior (non-adversarial baseline) beside the GAN", mix))
    return groups


def write_plots(out: Path, data: dict, opt: np.ndarray, preset_name: str,
                search: dict[str, tuple[Sequence[int], np.ndarray, np.ndarray]]) -> list[Path]:
    """Draw the curve plots and the global-search plot of a results folder.

    :param out: the results folder.
    :param data: ``{method: {"grid": [T], "success" | "shaped" | "online": [M, S, T]}}``.
    :param opt: each map's exact optimum under the 0/1 reward, ``[M]``.
    :param preset_name: named in the titles.
    :param search: ``{search method: (N values, mean rollout-scored success, mean exactly scored success)}``.
    :return: the PNG paths written.
    """
    from gan_transfer.benchmark.run import METHOD_SPECS

    n_maps, n_seeds = next(iter(data.values()))["success"].shape[:2]
    setting = (f"{preset_name} preset, {n_maps} maps x {n_seeds} seeds: mean over maps, "
               "band = 95 % interval over seeds")
    groups = _curve_groups(data)
    plots = []
    for key, fname, ylabel, o, what in (
            ("success", "curves_success.png", "exact greedy success", None, "Exact greedy success"),
            ("success", "curves_fraction_of_optimum.png", "success / map's optimum", opt,
             "Exact greedy success as a fraction of each map's optimum"),
            ("shaped", "curves_shaped_return.png", "exact greedy return (inverse-steps reward)", None,
             "Exact greedy return under the shaped inverse-steps reward"),
            ("online", "curves_online_reward.png", "online reward (rolling 20 episodes)", None,
             "Online reward while learning (rolling mean of 20 episodes)")):
        path = out / fname
        _plot(path, data, METHOD_SPECS, key, ylabel, o, groups, f"{what} ({setting})")
        plots.append(path)
    curves = {SEARCH_LABELS[n]: c for n, c in search.items() if n in SEARCH_LABELS}
    if curves:
        path = out / "search_by_n.png"
        _plot_search(path, curves, f"Global search: the best of N sampled tables\n({preset_name} preset, "
                                   f"{n_maps} maps x {n_seeds} seeds, mean)")
        plots.append(path)
    return plots


def replot(folder: str | Path) -> list[Path]:
    """Redraw a results folder's PNG plots from its raw files, without running anything.

    Reads ``curves.csv`` (or ``curves.csv.gz``), ``search.csv`` and ``config.json``, as written by
    :func:`~gan_transfer.benchmark.run_benchmark`.

    :param folder: the results folder.
    :return: the PNG paths written.
    """
    import gzip

    from gan_transfer.envs.model import optimal_value

    out = Path(folder)
    config = json.loads((out / "config.json").read_text())
    raw = out / "curves.csv"
    if not raw.is_file():
        raw = out / "curves.csv.gz"
    if not raw.is_file():
        raise ValueError(f"{out} has no curves.csv or curves.csv.gz to plot from")
    with (gzip.open(raw, "rt", newline="") if raw.suffix == ".gz" else open(raw, newline="")) as fh:
        rows = list(csv.DictReader(fh))
    if not rows:
        raise ValueError(f"{raw} has no rows")
    ids = list(dict.fromkeys(r["map_id"] for r in rows))
    data: dict[str, dict[str, np.ndarray]] = {}
    for name in dict.fromkeys(r["method"] for r in rows):
        mine = [r for r in rows if r["method"] == name]
        grid = np.array(sorted({int(r["timestep"]) for r in mine}))
        seeds = sorted({int(r["seed"]) for r in mine})
        d = {k: np.full((len(ids), len(seeds), len(grid)), np.nan) for k in ("success", "shaped", "online")}
        m_of, s_of, t_of = ({v: i for i, v in enumerate(x)} for x in (ids, seeds, grid.tolist()))
        for r in mine:
            at = (m_of[r["map_id"]], s_of[int(r["seed"])], t_of[int(r["timestep"])])
            for k, col in (("success", "success"), ("shaped", "shaped_return"), ("online", "online_reward")):
                d[k][at] = float(r[col])
        data[name] = {"grid": grid, **d}
    search: dict[str, tuple[list[int], np.ndarray, np.ndarray]] = {}
    if (out / "search.csv").is_file():
        with open(out / "search.csv", newline="") as fh:
            for r in csv.reader(list(fh)[1:]):
                ns, rollout, exact = search.setdefault(r[0], ([], [], []))
                ns.append(int(r[1]))
                rollout.append(float(r[2]))
                exact.append(float(r[6]) if r[6] else np.nan)
        search = {n: (ns, np.array(ro), np.array(ex)) for n, (ns, ro, ex) in search.items()}
    opt = optimal_value(ids, "sparse", int(config["job"]["max_steps"]))
    return write_plots(out, data, opt, str(config["preset"]["name"]), search)


def write_report(result: Any, data: dict, opt: dict[str, np.ndarray], preset: Any, ids: Sequence[str],
                 config: dict) -> None:
    """Write ``curves.csv``, ``summary.csv``, ``search.csv``, ``report.md`` and the PNG plots."""
    from gan_transfer.benchmark.run import METHOD_SPECS

    out = Path(result.out)
    write_csv(out / "curves.csv", data, ids)
    rows = summarise(data, opt, preset.n_boot)
    names = [n for n in preset.methods if n in data]
    with open(out / "summary.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        keys = ["auc", "auc_ratio", "auc_ratio_tuned", "regret", "final", "final_fraction", "final_shaped_fraction",
                "auc_shaped", "jumpstart", "auc_diff", "regret_diff", "final_diff", "jumpstart_diff", "t_exact",
                "t_online", "t_90"]
        w.writerow(["method", "label", "control", "seconds"] + [f"{k}{s}" for k in keys for s in ("", "_lo", "_hi")]
                   + ["t_exact_censored", "t_online_censored", "t_90_censored"])
        for n in names:
            r = rows[n]
            vals = []
            for k in keys:
                iv = r[k]
                if isinstance(iv, tuple):
                    iv = iv[0]
                vals += ["", "", ""] if iv is None else [f"{iv.value:.6g}", f"{iv.low:.6g}", f"{iv.high:.6g}"]
            cens = [(r[k][1] if r[k] is not None else "") for k in ("t_exact", "t_online", "t_90")]
            w.writerow([n, METHOD_SPECS[n].label, METHOD_SPECS[n].control, f"{r['seconds']:.1f}"] + vals + cens)
    search_rows = []
    for n in ("search_gan", "search_uniform", "search_mixture"):
        if n in data:
            d = data[n]
            for j, k in enumerate(preset.search_ns):
                search_rows.append({
                    "method": n, "n": k,
                    "rollout": mt.bootstrap_mean(d["search_success"][:, :, j], n_boot=preset.n_boot, rng=0),
                    "steps": float(d["search_steps"][:, :, j].mean()),
                    "exact": (None if np.isnan(d["search_exact_success"][:, :, j]).any() else
                              mt.bootstrap_mean(d["search_exact_success"][:, :, j], n_boot=preset.n_boot, rng=0)),
                })
    with open(out / "search.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["method", "n_samples", "rollout_scored_success", "lo", "hi", "rollout_steps_mean",
                    "exact_scored_success", "lo", "hi"])
        for sr in search_rows:
            e = sr["exact"]
            w.writerow([sr["method"], sr["n"], f"{sr['rollout'].value:.6g}", f"{sr['rollout'].low:.6g}",
                        f"{sr['rollout'].high:.6g}", f"{sr['steps']:.1f}"]
                       + (["", "", ""] if e is None else [f"{e.value:.6g}", f"{e.low:.6g}", f"{e.high:.6g}"]))

    search = {n: (list(preset.search_ns), data[n]["search_success"].mean(axis=(0, 1)),
                  data[n]["search_exact_success"].mean(axis=(0, 1))) for n in SEARCH_LABELS if n in data}
    plots = write_plots(out, data, opt["sparse"], preset.name, search)
    result.plots = plots
    text = _markdown(rows, names, data, search_rows, preset, opt, config, METHOD_SPECS)
    (out / "report.md").write_text(text)
    result.tables = rows


def _markdown(rows: dict, names: list[str], data: dict, search_rows: list[dict], preset: Any,
              opt: dict[str, np.ndarray], config: dict, specs: dict) -> str:
    n_maps, n_seeds = data["vanilla"]["success"].shape[:2]
    grid = data["vanilla"]["grid"]
    L: list[str] = []
    a = L.append
    a(f"# Transfer benchmark: preset `{preset.name}`\n")
    a(f"{n_maps} held-out test maps of the prior's split x {n_seeds} seeds x {preset.timesteps:,} timesteps, "
      f"exact greedy evaluation every {preset.eval_every:,} timesteps. Intervals: 95 % bootstrap over maps x "
      f"seeds ({preset.n_boot} replicates), paired by map for differences and ratios. Mean optimum over these maps: "
      f"success {opt['sparse'].mean():.3f}, shaped return {opt['inverse_steps'].mean():.3f}. "
      f"Training reward: sparse (0/1, the author's code). Areas are success x 1k timesteps.\n")
    if getattr(preset, "map_size", None) not in (None, 4):
        a(f"**Map size {preset.map_size}x{preset.map_size}** (step limit {config.get('job', {}).get('max_steps')}): "
          "the thesis's figures quoted below are for 4x4 maps and are shown for reference only.\n")
    a("**Tuning:** nothing was tuned. Every method uses the thesis's settings (author's code: learning rate 0.8, "
      "discount 0.95, epsilon 0.1, failure penalty 0.01; discriminator beta 0.3 whole / 0.5 pair and row, "
      "warm-up 1,000 episodes for whole and pair, 5,000 for row, loss (1 - D)^2, unbounded steps; L2 beta 0.5, "
      "no warm-up) except `vanilla_tuned`, which uses `QLearning`'s defaults (learning rate 0.1, discount 0.99, "
      "epsilon 1 -> 0.05 over the first half, no penalty), fixed before any benchmark ran. No test map was used "
      "to choose anything.\n")
    a(f"Global search scores each table by {preset.search_episodes} greedy episodes on the map, and those "
      "episodes count in its timesteps (its curve is the best table found so far); the thesis's accounting "
      "(scored exactly, not counted) is reported beside it and labelled. Hybrid with rollouts counted starts "
      "learning only once its search is paid for.\n")

    a("## Which methods beat vanilla\n")
    a("Paired difference to vanilla (thesis settings) and to the tuned vanilla; *better* / *worse* when the 95 % "
      "interval excludes 0.\n")
    a("| method | AuC diff | regret diff | final success diff | jumpstart diff | vs tuned: AuC diff |")
    a("|---|---|---|---|---|---|")
    for n in names:
        if n == "vanilla":
            continue
        r = rows[n]
        cells = [f"{_fmt(r[f'{k}_diff'])} ({_verdict(r[f'{k}_diff'], b)})" for k, b in BETTER.items()]
        t = r["auc_diff_tuned"]
        cells.append("n/a" if t is None else f"{_fmt(t)} ({_verdict(t, 1)})")
        a(f"| {n} | " + " | ".join(cells) + " |")
    a("")
    better = {k: [n for n in names if n != "vanilla" and _verdict(rows[n][f"{k}_diff"], b) == "better"]
              for k, b in BETTER.items()}
    for k, lst in better.items():
        a(f"- Better than vanilla on {METRIC_NAMES[k]}: {', '.join(lst) if lst else 'none'}.")
    if "vanilla_tuned" in rows:
        bt = [n for n in names if n not in ("vanilla", "vanilla_tuned") and rows[n]["auc_diff_tuned"] is not None
              and rows[n]["auc_diff_tuned"].low > 0]
        a(f"- Better than the tuned vanilla on AuC: {', '.join(bt) if bt else 'none'}.")
    a("")

    a("## Thesis claims\n")
    for line in _claims(rows, data, search_rows, preset, opt):
        a(f"- {line}")
    a("")

    a("## All methods\n")
    a("| method | AuC | AuC / vanilla | AuC / tuned | regret | final success | final / optimum | "
      "shaped final / optimum | t(0.32) online | t(0.32) exact | t(90 % vanilla asymptote) | seconds |")
    a("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for n in names:
        r = rows[n]

        def t(key: str, r: dict = r) -> str:
            v = r[key]
            return "n/a" if v is None else f"{_steps(v[0].value, v[1])} [{_steps(v[0].low)}, {_steps(v[0].high)}]"

        a(f"| {n} | {_fmt(r['auc'], '.1f')} | {_fmt(r['auc_ratio'], '.2f')} | {_fmt(r['auc_ratio_tuned'], '.2f')} | "
          f"{_fmt(r['regret'], '.1f')} | {_fmt(r['final'])} | {_fmt(r['final_fraction'], '.2f')} | "
          f"{_fmt(r['final_shaped_fraction'], '.2f')} | {t('t_online')} | {t('t_exact')} | {t('t_90')} | "
          f"{r['seconds']:.0f} |")
    a(f"\nFinal = mean of the last {max(1, len(grid) // 10)} evaluation points. '>' marks a curve that never "
      f"reached the level within the budget (censored at {preset.timesteps // 1000}k). Vanilla's asymptote here: "
      f"{rows['_vanilla_asymptote']['value']:.3f} (thesis: 0.36 on its rolling-20 curve).\n")
    for n in names:
        a(f"- `{n}`: {specs[n].label}" + (" (control)" if specs[n].control else ""))
    a("")

    a("## Table 7.1: discriminator techniques (AuC)\n")
    a("| approach | AuC (ours) | ours / vanilla | thesis AuC | thesis / vanilla |")
    a("|---|---|---|---|---|")
    for n, key in (("disc_pair", "pair"), ("disc_row", "row"), ("vanilla", "vanilla"), ("disc_whole", "whole")):
        if n in rows:
            a(f"| {n} | {_fmt(rows[n]['auc'], '.1f')} | {_fmt(rows[n]['auc_ratio'], '.2f')} | {THESIS_AUC[key]} | "
              f"{THESIS_AUC[key] / THESIS_AUC['vanilla']:.2f} |")
    a("")
    a("## Table 7.2: global search by number of sampled tables\n")
    a("Exact success of the table chosen; 'steps' = timesteps its rollouts cost (mean per map).\n")
    a("| N | thesis | generated, rollouts | steps | generated, exact (not counted) | uniform, rollouts | "
      "uniform, exact (not counted) |")
    a("|---|---|---|---|---|---|---|")
    by = {(sr["method"], sr["n"]): sr for sr in search_rows}
    for k in preset.search_ns:
        g, u = by.get(("search_gan", k)), by.get(("search_uniform", k))
        a(f"| {k:,} | {THESIS_SEARCH.get(k, 'n/a')} | {_fmt(g and g['rollout'])} | "
          f"{(g['steps'] if g else float('nan')):,.0f} | {_fmt(g and g['exact'])} | {_fmt(u and u['rollout'])} | "
          f"{_fmt(u and u['exact'])} |")
    a("")
    a("## Table 7.3: hybrid after local search (final success)\n")
    a("| method | N | final success | final / optimum | thesis (same N) |")
    a("|---|---|---|---|---|")
    for n in ("hybrid", "hybrid_uniform", "hybrid_exact", "hybrid_exact_uniform"):
        if n in rows:
            k = preset.hybrid_exact_n if "exact" in n else preset.hybrid_n
            a(f"| {n} | {k:,} | {_fmt(rows[n]['final'])} | {_fmt(rows[n]['final_fraction'], '.2f')} | "
              f"{THESIS_HYBRID.get(k, 'n/a')} |")
    a("")
    a("## Table 7.4: hybrid against pair and vanilla (AuC)\n")
    a("| approach | AuC (ours) | ours / vanilla | thesis AuC | thesis / vanilla |")
    a("|---|---|---|---|---|")
    for n, key in (("hybrid_exact", "hybrid"), ("hybrid", "hybrid"), ("disc_pair", "pair"), ("vanilla", "vanilla")):
        if n in rows:
            a(f"| {n} | {_fmt(rows[n]['auc'], '.1f')} | {_fmt(rows[n]['auc_ratio'], '.2f')} | {THESIS_AUC[key]} | "
              f"{THESIS_AUC[key] / THESIS_AUC['vanilla']:.2f} |")
    a("")
    if "disc_pair" in rows and "disc_pair_k10" in rows:
        d = mt.bootstrap_difference(per_run_metrics({"a": data["disc_pair_k10"]}, opt)["a"]["auc"],
                                    per_run_metrics({"b": data["disc_pair"]}, opt)["b"]["auc"],
                                    n_boot=preset.n_boot, rng=0)
        a("## Refreshing the gradient every k steps\n")
        a(f"Pair update with the gradient recomputed every 10 steps instead of every step: AuC difference "
          f"{_fmt(d, '.2f')}, {rows['disc_pair_k10']['seconds']:.0f} s against {rows['disc_pair']['seconds']:.0f} s "
          "for all seeds.\n")
    step_max = {n: float(np.max(data[n]["prior_step_max"])) for n in names if "prior_step_max" in data[n]}
    if step_max:
        a("## Largest single prior step\n")
        a(", ".join(f"`{n}` {v:.3g}" for n, v in step_max.items() if v > 0) + "\n")
    diverged = {n: int(np.sum(data[n]["nonfinite"])) for n in names if "nonfinite" in data[n]}
    if any(diverged.values()):
        a("Runs whose table held NaN or infinite values (the unbounded step diverged): "
          + ", ".join(f"`{n}` {v}" for n, v in diverged.items() if v) + ".\n")
    L.extend(_mixture_section(rows, data, search_rows, preset, opt))
    a("## Plots\n")
    for f, cap in (("curves_success.png", "exact success"), ("curves_fraction_of_optimum.png", "fraction of optimum"),
                   ("curves_shaped_return.png", "shaped return"), ("curves_online_reward.png", "online reward"),
                   ("search_by_n.png", "global search by N")):
        a(f"![{cap}]({f})")
    a("\n## Configuration\n")
    a("```json\n" + json.dumps(config, indent=1, sort_keys=True, default=str)[:4000] + "\n```")
    return "\n".join(L) + "\n"


def _mixture_section(rows: dict, data: dict, search_rows: list[dict], preset: Any, opt: dict) -> list[str]:
    """The Gaussian-mixture prior against the GAN, paired by map and seed (empty without mixture rows)."""
    pairs = [(g, m) for g, m in (("disc_whole", "mix_whole"), ("disc_pair", "mix_pair"), ("disc_row", "mix_row"),
                                 ("hybrid_exact", "hybrid_exact_mixture")) if m in rows]
    mix_search = [sr for sr in search_rows if sr["method"] == "search_mixture"]
    if not pairs and not mix_search:
        return []
    out = ["## Gaussian-mixture prior (non-adversarial baseline)\n",
           "The same updates and searches with a Gaussian mixture over Q-tables in place of the GAN (its score "
           "`sigmoid((log p - c) / T)`, loss `(1 - score)^2`, the discriminator's betas and warm-ups). A GAN claim "
           "holds only where the GAN row beats the mixture row; paired differences GAN - mixture, 95 % intervals.\n",
           "| GAN method | mixture method | AuC (GAN) | AuC (mixture) | AuC diff GAN - mixture | final diff |",
           "|---|---|---|---|---|---|"]
    for g, m in pairs:
        if g not in rows:
            out.append(f"| {g} (not run) | {m} | n/a | {_fmt(rows[m]['auc'], '.1f')} | n/a | n/a |")
            continue
        pm = per_run_metrics({"g": data[g], "m": data[m]}, opt)
        d_auc = mt.bootstrap_difference(pm["g"]["auc"], pm["m"]["auc"], n_boot=preset.n_boot, rng=0)
        d_fin = mt.bootstrap_difference(pm["g"]["final"], pm["m"]["final"], n_boot=preset.n_boot, rng=0)
        out.append(f"| {g} | {m} | {_fmt(rows[g]['auc'], '.1f')} | {_fmt(rows[m]['auc'], '.1f')} | "
                   f"{_fmt(d_auc, '.1f')} ({_verdict(d_auc, 1)}) | {_fmt(d_fin)} ({_verdict(d_fin, 1)}) |")
    out.append("")
    if mix_search:
        by = {(sr["method"], sr["n"]): sr for sr in search_rows}
        out += ["Global search by number of samples, GAN against mixture (exact success of the table chosen):\n",
                "| N | generated, rollouts | mixture, rollouts | generated, exact (not counted) | "
                "mixture, exact (not counted) |", "|---|---|---|---|---|"]
        for k in preset.search_ns:
            g, m = by.get(("search_gan", k)), by.get(("search_mixture", k))
            out.append(f"| {k:,} | {_fmt(g and g['rollout'])} | {_fmt(m and m['rollout'])} | "
                       f"{_fmt(g and g['exact'])} | {_fmt(m and m['exact'])} |")
        if "search_gan" in data:
            d = mt.bootstrap_difference(data["search_gan"]["search_success"][:, :, -1],
                                        data["search_mixture"]["search_success"][:, :, -1], n_boot=preset.n_boot, rng=0)
            out.append(f"\nAt N = {preset.search_ns[-1]:,} (rollouts): GAN - mixture {_fmt(d)} ({_verdict(d, 1)}).")
        out.append("")
    return out


def _claims(rows: dict, data: dict, search_rows: list[dict], preset: Any, opt: dict) -> list[str]:
    out = []

    def ratio_claim(n: str, thesis_key: str, direction: int) -> None:
        if n not in rows:
            return
        iv = rows[n]["auc_ratio"]
        thesis_ratio = THESIS_AUC[thesis_key] / THESIS_AUC["vanilla"]
        if (direction > 0 and iv.low > 1) or (direction < 0 and iv.high < 1):
            verdict = "**reproduces**"
        elif (direction > 0 and iv.high < 1) or (direction < 0 and iv.low > 1):
            verdict = "**does not reproduce** (the opposite holds)"
        else:
            verdict = "**does not reproduce** (no difference detected)"
        word = "above" if direction > 0 else "below"
        out.append(f"AuC of {n} {word} vanilla (thesis ratio {thesis_ratio:.2f}): ours {_fmt(iv, '.2f')}: {verdict}.")

    ratio_claim("disc_pair", "pair", 1)
    ratio_claim("disc_row", "row", 1)
    ratio_claim("disc_whole", "whole", -1)
    ratio_claim("hybrid_exact", "hybrid", 1)
    ratio_claim("hybrid", "hybrid", 1)
    if "hybrid_exact" in rows and "disc_pair" in rows:
        a = per_run_metrics({"h": data["hybrid_exact"], "p": data["disc_pair"]}, opt)
        d = mt.bootstrap_difference(a["h"]["auc"], a["p"]["auc"], n_boot=preset.n_boot, rng=0)
        out.append("Hybrid's AuC above pair's (thesis 2028.64 vs 1816.29): hybrid_exact - disc_pair = "
                   f"{_fmt(d, '.1f')}: " + ("**reproduces**." if d.low > 0 else "**does not reproduce**."))
    if "disc_pair" in rows and "l2_pair" in rows:
        a = per_run_metrics({"g": data["disc_pair"], "l": data["l2_pair"]}, opt)
        d = mt.bootstrap_difference(a["g"]["auc"], a["l"]["auc"], n_boot=preset.n_boot, rng=0)
        out.append(f"The discriminator (pair) beats the L2 pull toward the mean (pair) on AuC: difference "
                   f"{_fmt(d, '.1f')}: " + ("**reproduces**." if d.low > 0 else "**does not reproduce**."))
    for n, key in (("disc_pair", "pair"), ("disc_row", "row"), ("disc_whole", "whole")):
        if n in rows and rows[n]["t_online"] is not None:
            tv, tm = rows["vanilla"]["t_online"], rows[n]["t_online"]
            earlier = THESIS_THRESHOLD_TIME[key] < THESIS_THRESHOLD_TIME["vanilla"]
            ours_earlier = tm[0].high < tv[0].low
            ours_later = tm[0].low > tv[0].high
            if tm[1] and tv[1]:
                verdict = "**not testable here**: neither curve reaches 0.32 within the budget"
            elif earlier:
                verdict = "**reproduces**" if ours_earlier else "**does not reproduce**"
            else:
                verdict = "**reproduces**" if ours_later else "**does not reproduce**"
            out.append(f"{n} reaches 0.32 on the online rolling-20 curve {'before' if earlier else 'after'} vanilla "
                       f"(thesis {THESIS_THRESHOLD_TIME[key] // 1000}k vs 250k): ours "
                       f"{_steps(tm[0].value, tm[1])} [{_steps(tm[0].low)}, {_steps(tm[0].high)}] vs "
                       f"{_steps(tv[0].value, tv[1])} [{_steps(tv[0].low)}, {_steps(tv[0].high)}]: {verdict}"
                       + (f" (budget {preset.timesteps // 1000}k, shorter than the thesis's crossings)"
                          if preset.timesteps < 250_000 else "") + ".")
    gan = [sr for sr in search_rows if sr["method"] == "search_gan"]
    uni = {sr["n"]: sr for sr in search_rows if sr["method"] == "search_uniform"}
    if gan:
        last, first = gan[-1], gan[0]
        found = data["search_gan"]["search_success"]  # [M, S, len(ns)], paired by map with every other method
        van_final = per_run_metrics({"v": data["vanilla"]}, opt)["v"]["final"]
        d = mt.bootstrap_difference(found[:, :, -1], van_final, n_boot=preset.n_boot, rng=0)
        verdict = "**reproduces**" if d.high < 0 else "**does not reproduce**"
        out.append(f"Best of {last['n']:,} generated tables (scored by rollouts) is below vanilla's asymptote "
                   f"(thesis 0.2932 vs 0.36): ours {_fmt(last['rollout'])} vs vanilla final "
                   f"{_fmt(rows['vanilla']['final'])}, paired difference {_fmt(d)}: {verdict}.")
        d = mt.bootstrap_difference(found[:, :, -1], found[:, :, 0], n_boot=preset.n_boot, rng=0)
        verdict = "**reproduces**" if d.low > 0 else "**does not reproduce**"
        out.append(f"Global search improves with N (thesis 0.2123 at 1 to 0.2932 at 100,000): ours "
                   f"{_fmt(first['rollout'])} at {first['n']:,} to {_fmt(last['rollout'])} at {last['n']:,}, "
                   f"paired difference {_fmt(d)}: {verdict}.")
        if last["n"] in uni:
            u = uni[last["n"]]
            rand = data["search_uniform"]["search_success"]
            d = mt.bootstrap_difference(found[:, :, -1], rand[:, :, -1], n_boot=preset.n_boot, rng=0)
            text = (f"(Not a thesis figure.) Generated against uniform random tables at N = {last['n']:,}: "
                    f"{_fmt(last['rollout'])} vs {_fmt(u['rollout'])} by rollouts (paired difference {_fmt(d)})")
            if last["exact"] and u["exact"]:
                ex = mt.bootstrap_difference(data["search_gan"]["search_exact_success"][:, :, -1],
                                             data["search_uniform"]["search_exact_success"][:, :, -1],
                                             n_boot=preset.n_boot, rng=0)
                text += f"; scored exactly {_fmt(last['exact'])} vs {_fmt(u['exact'])} (difference {_fmt(ex)})"
            out.append(text + ".")
    return out



def text_table(rows: dict, names: Sequence[str]) -> str:
    """A plain-text summary of the main metrics, for the terminal."""
    head = f"{'method':<24} {'AuC':>16} {'AuC/vanilla':>18} {'final success':>22} {'final/optimum':>18}"
    lines = [head, "-" * len(head)]
    for n in names:
        r = rows[n]
        cells = (_fmt(r["auc"], ".1f"), _fmt(r["auc_ratio"], ".2f"), _fmt(r["final"]), _fmt(r["final_fraction"], ".2f"))
        lines.append(f"{n:<24} {cells[0]:>16} {cells[1]:>18} {cells[2]:>22} {cells[3]:>18}")
    return "\n".join(lines)
