"""Benchmark plots: every curve distinguishable (a control equal to vanilla does not hide it), every figure titled."""

from __future__ import annotations

import json

import matplotlib

matplotlib.use("Agg")

import numpy as np
import pytest
from matplotlib.figure import Figure

from gan_transfer.benchmark import metrics, report
from gan_transfer.benchmark.figures import MIN_FONT_PT, legends_over_data, small_texts
from gan_transfer.benchmark.plotstyle import curve_styles
from gan_transfer.benchmark.specs import GROUPS, METHOD_SPECS
from gan_transfer.envs import all_valid_maps, map_id

MAPS = all_valid_maps(4)[:3]
IDS = [map_id(m) for m in MAPS]
GRID = np.arange(0, 11_000, 1000)


@pytest.fixture
def saved_figures(monkeypatch: pytest.MonkeyPatch) -> list[Figure]:
    """Every figure saved while the test runs (still saved to its file)."""
    figures: list[Figure] = []
    original = Figure.savefig

    def record(self: Figure, *args, **kwargs):
        figures.append(self)
        return original(self, *args, **kwargs)

    monkeypatch.setattr(Figure, "savefig", record)
    return figures


def curve(level: float, seed_shift: float = 0.0) -> np.ndarray:
    """A rising curve [maps, seeds, T] that ends near ``level``."""
    t = np.linspace(0.0, 1.0, len(GRID))
    base = level * (1 - np.exp(-5 * t))
    return np.stack([[base + seed_shift * s for s in range(2)] for _ in MAPS])


def fake_data() -> dict[str, dict[str, np.ndarray]]:
    # disc_pair is exactly vanilla: the case where one curve used to hide the other
    levels = {"vanilla": 0.3, "disc_pair": 0.3, "disc_row": 0.25, "vanilla_tuned": 0.5, "search_gan": 0.2}
    return {n: {"grid": GRID, "success": curve(v, 0.01), "shaped": curve(v / 2), "online": curve(v)}
            for n, v in levels.items()}


def line_key(line) -> tuple:
    return line.get_color(), line.get_linestyle(), line.get_marker()


def method_lines(ax) -> list:
    return [ln for ln in ax.get_lines() if not ln.get_label().startswith(("_", "thesis"))]


def check_figure(fig: Figure) -> None:
    title = fig._suptitle.get_text() if fig._suptitle is not None else ""
    axes = [ax for ax in fig.axes if ax.get_visible()]
    assert title or all(ax.get_title() for ax in axes), "figure without a title"
    for ax in axes:
        lines = method_lines(ax)
        keys = [line_key(ln) for ln in lines]
        assert len(set(keys)) == len(keys), f"two curves share a style in {ax.get_title()!r}: {keys}"
    # readable at the PNG's own resolution, and no legend over the curves
    assert small_texts(fig) == [], f"text under {MIN_FONT_PT} pt: {small_texts(fig)}"
    assert legends_over_data(fig) == [], "a legend covers the data"


def band_extent(ax) -> tuple[float, float]:
    """The lowest and highest point of every band (fill_between) of an axes."""
    ys = [p.vertices[:, 1] for c in ax.collections for p in c.get_paths() if len(p.vertices)]
    ys = np.concatenate(ys) if ys else np.array([0.5])
    ys = ys[np.isfinite(ys)]
    return float(ys.min()), float(ys.max())


def test_bands_are_bootstrap_intervals_of_the_mean_within_the_possible_range(tmp_path,
                                                                             saved_figures: list[Figure]) -> None:
    rng = np.random.default_rng(0)
    # success near 0 and near 1 with a wide spread over runs: a t-interval over seeds left [0, 1]
    low = np.clip(rng.normal(0.02, 0.2, size=(6, 3, len(GRID))), 0, 1)
    high = np.clip(rng.normal(0.98, 0.2, size=(6, 3, len(GRID))), 0, 1)
    data = {"vanilla": {"grid": GRID, "success": low, "shaped": low, "online": low},
            "vanilla_tuned": {"grid": GRID, "success": high, "shaped": high, "online": high}}
    report.write_plots(tmp_path, data, np.ones(6), "tiny", {})
    for fig in saved_figures:
        check_figure(fig)
        for ax in fig.axes:
            if ax.get_visible():
                lo, hi = band_extent(ax)
                assert -1e-9 <= lo and hi <= 1 + 1e-9, (ax.get_title(), lo, hi)
    mean, lo, hi = metrics.bootstrap_band(low, n_boot=200, bounds=(0.0, 1.0))
    assert np.all(lo <= mean) and np.all(mean <= hi) and lo.min() >= 0
    # too few runs for an interval: no band at all, and the title says so
    few = {k: {**v, "success": v["success"][:1, :2], "shaped": v["shaped"][:1, :2], "online": v["online"][:1, :2]}
           for k, v in data.items()}
    saved_figures.clear()
    report.write_plots(tmp_path, few, np.ones(1), "tiny", {})
    assert all(not ax.collections for fig in saved_figures for ax in fig.axes)
    assert "no band: fewer than 5 runs" in saved_figures[0]._suptitle.get_text()


def test_every_method_has_its_own_style() -> None:
    styles = curve_styles(list(METHOD_SPECS), 21)
    keys = [(s["color"], s["linestyle"], s["marker"]) for s in styles.values()]
    assert len(set(keys)) == len(keys) == len(METHOD_SPECS)
    # vanilla is drawn underneath and wider, so a curve lying on it leaves it visible
    others = [s for n, s in styles.items() if n != "vanilla"]
    assert all(styles["vanilla"]["linewidth"] > s["linewidth"] and styles["vanilla"]["zorder"] < s["zorder"]
               for s in others)


def test_benchmark_plots_are_titled_and_vanilla_is_not_hidden(tmp_path, saved_figures: list[Figure]) -> None:
    data = fake_data()
    opt = np.full(len(MAPS), 0.6)
    search = {"search_gan": ([1, 10], np.array([0.1, 0.2]), np.array([0.15, 0.25]))}
    paths = report.write_plots(tmp_path, data, opt, "tiny", search)
    assert sorted(p.name for p in paths) == sorted(
        ["curves_success.png", "curves_fraction_of_optimum.png", "curves_shaped_return.png",
         "curves_online_reward.png", "search_by_n.png"])
    assert all(p.stat().st_size > 0 for p in paths)
    assert len(saved_figures) == 5
    for fig in saved_figures:
        check_figure(fig)
    for fig in saved_figures[:4]:
        assert "tiny preset, 3 maps x 2 seeds" in fig._suptitle.get_text()
    assert "tiny preset" in saved_figures[4].axes[0].get_title()
    panel = next(ax for ax in saved_figures[0].axes if ax.get_title().startswith("discriminator"))
    by_label = {ln.get_label(): ln for ln in method_lines(panel)}
    vanilla, pair = by_label[METHOD_SPECS["vanilla"].label], by_label[METHOD_SPECS["disc_pair"].label]
    np.testing.assert_allclose(vanilla.get_ydata(), pair.get_ydata())  # same curve, still two visible lines
    assert vanilla.get_linewidth() > pair.get_linewidth() and vanilla.get_zorder() < pair.get_zorder()
    assert line_key(vanilla) != line_key(pair)


def test_replot_redraws_a_results_folder_from_its_raw_files(tmp_path, saved_figures: list[Figure]) -> None:
    data = fake_data()
    report.write_csv(tmp_path / "curves.csv", data, IDS)
    (tmp_path / "search.csv").write_text(
        "method,n_samples,rollout_scored_success,lo,hi,rollout_steps_mean,exact_scored_success,lo,hi\n"
        "search_gan,1,0.1,0.05,0.15,10,0.15,0.1,0.2\nsearch_gan,10,0.2,0.1,0.3,100,,,\n")
    (tmp_path / "config.json").write_text(json.dumps({"job": {"max_steps": 100}, "preset": {"name": "tiny"}}))
    paths = report.replot(tmp_path)
    assert len(paths) == 5 and all(p.is_file() for p in paths)
    panel = saved_figures[0].axes[0]
    vanilla = next(ln for ln in panel.get_lines() if ln.get_label() == METHOD_SPECS["vanilla"].label)
    np.testing.assert_allclose(vanilla.get_ydata(), data["vanilla"]["success"].mean(axis=(0, 1)), atol=1e-6)
    rollout, exact = saved_figures[4].axes[0].get_lines()[:2]
    np.testing.assert_allclose(rollout.get_ydata(), [0.1, 0.2])
    assert np.isnan(exact.get_ydata()[1])  # not scored exactly at that N: a gap, not a zero


def test_replot_without_raw_curves_is_a_clear_error(tmp_path) -> None:
    (tmp_path / "config.json").write_text(json.dumps({"job": {"max_steps": 100}, "preset": {"name": "tiny"}}))
    with pytest.raises(ValueError, match="curves.csv"):
        report.replot(tmp_path)


def test_conditional_rows_get_their_panel_and_every_row_is_visible(tmp_path, saved_figures: list[Figure]) -> None:
    rows = ("vanilla_tuned", "vanilla", "model_based", "cond_proposal", "cond_pull")
    # cond_proposal and cond_pull draw the same curve, as they nearly do in the shipped results
    data = {name: {"grid": GRID, "success": curve(0.4 if name.startswith("cond") else 0.2 + 0.1 * i, 0.01),
                   "shaped": curve(0.1), "online": curve(0.2)} for i, name in enumerate(rows)}
    report.write_plots(tmp_path, data, np.full(len(MAPS), 0.6), "conditional", {})
    assert len(saved_figures) == 4  # no search rows: no search plot
    for fig in saved_figures:
        check_figure(fig)
    (panel,) = [ax for ax in saved_figures[1].axes if ax.get_visible()]
    assert panel.get_title() == GROUPS["conditional"]["title"]
    labels = [ln.get_label() for ln in method_lines(panel)]
    assert len(labels) == len(rows) and any(label.endswith("(yardstick, not a competitor)") for label in labels)
