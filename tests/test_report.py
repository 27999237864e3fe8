"""The benchmark's reports on small runs: no ``nan`` anywhere, an interval that cannot be computed says why, no
column that holds nothing, and every row's settings paragraph made from its own spec."""

from __future__ import annotations

import csv
import re

import numpy as np
import pytest

from gan_transfer.benchmark import metrics as mt
from gan_transfer.benchmark import run_benchmark
from gan_transfer.benchmark.report import text_table
from gan_transfer.benchmark.specs import METHOD_SPECS, Preset
from gan_transfer.benchmark.tables import is_na, md_table, text_columns
from gan_transfer.envs import all_valid_maps, map_id, split_maps

NAN = re.compile(r"\bnan\b", re.IGNORECASE)
ROWS = ("vanilla", "vanilla_tuned", "search_gan", "hybrid_exact", "model_based")


@pytest.fixture(scope="module")
def prior():
    from gan_transfer.prior import PolicyGAN

    train, test = split_maps(all_valid_maps(4), 0.2, 0)
    p = PolicyGAN(size=4, seed=0)  # untrained weights: the report's plumbing is under test
    p.train_map_ids = [map_id(m) for m in train]
    p.test_map_ids = [map_id(m) for m in test]
    p.mean_table = np.full((16, 4), 0.1)
    return p


def _tables(markdown: str) -> list[list[list[str]]]:
    """Every Markdown table of a report, as rows of cells (header first, rule left out)."""
    tables, current = [], []
    for line in markdown.splitlines() + [""]:
        if line.startswith("|"):
            if not set(line) <= set("|-"):
                current.append([c.strip() for c in line.strip("|").split("|")])
        elif current:
            tables.append(current)
            current = []
    return tables


@pytest.mark.slow
@pytest.mark.parametrize("n_maps, seeds", [(1, 1), (2, 2)])
def test_a_small_benchmark_prints_no_nan_and_no_empty_column(prior, tmp_path, n_maps, seeds):
    preset = Preset("tiny", n_maps=n_maps, seeds=seeds, timesteps=1000, eval_every=500, methods=ROWS,
                    search_ns=(1, 4), search_episodes=2, search_exact_max=4, hybrid_n=2, hybrid_exact_n=4, n_boot=50,
                    success_at=500)
    res = run_benchmark(preset, out=tmp_path, prior=prior, progress=False)
    runs = n_maps * seeds
    text = res.report.read_text()
    console = text_table(res.tables, [n for n in ROWS])
    for name, content in (("report.md", text), ("console", console),
                          *((f.name, f.read_text()) for f in tmp_path.glob("*.csv"))):
        assert not NAN.search(content), f"nan in {name}"
    assert f"n/a ({runs} run" in text and f"n/a ({runs} run" in console  # the interval says why it is missing
    for table in _tables(text):
        for j, title in enumerate(table[0]):
            assert any(not is_na(row[j]) for row in table[1:]), f"column {title!r} holds nothing"
    with open(res.summary, newline="") as fh:
        rows = {r["method"]: r for r in csv.DictReader(fh)}
    assert rows["vanilla"]["auc_lo"] == "" and f"no interval ({runs} run" in rows["vanilla"]["notes"]
    assert "| AuC / - |" not in text  # no column headed by a reference that did not run


def test_intervals_say_why_they_are_missing():
    x = np.ones((2, 1))
    assert format(mt.bootstrap_mean(x, min_runs=5), ".2f") == "1.00 [n/a (2 runs)]"
    ratio = mt.bootstrap_ratio(x, np.zeros((2, 1)))
    assert not ratio.computed and format(ratio) == "n/a (the reference's mean is 0)"
    # a reference that is 0 in some resamples only: the point exists, its interval does not (never nan)
    ref = np.zeros((20, 1))
    ref[0] = 1.0
    partial = mt.bootstrap_ratio(np.ones((20, 1)), ref, n_boot=200)
    assert np.isfinite(partial.value) and not partial.computed and "reference 0 in" in format(partial)
    assert not mt.bootstrap_mean(np.random.default_rng(0).random((5, 2)), min_runs=5).reason


def test_tables_leave_out_the_columns_that_hold_nothing():
    rows = [["a", "1.0", "n/a", "-"], ["b", "n/a (2 runs)", "n/a", "2.0 [n/a (2 runs)]"]]
    assert md_table(["row", "x", "empty", "y"], rows) == ["| row | x | y |", "|---|---|---|", "| a | 1.0 | - |",
                                                        "| b | n/a (2 runs) | 2.0 [n/a (2 runs)] |"]
    assert "empty" not in text_columns(["row", "x", "empty", "y"], rows)
    assert md_table(["row", "x"], [["a", "n/a"]]) == []


def test_each_conditional_rows_paragraph_is_made_from_its_own_spec(prior, tmp_path, monkeypatch):
    from gan_transfer.benchmark import report

    class Ctx:  # what _tuning reads
        names = ["vanilla_tuned", "cond_pull", "cond_any"]
        specs = {n: METHOD_SPECS[n] for n in names}
        config: dict = {}

    text = report._tuning(Ctx())
    any_part = text.split("With the `any_size` prior, ", 1)[1]
    pull_part = text.split("With the `conditional` prior, ", 1)[1]
    assert any_part.startswith("`cond_any`: ") and "only once something new is known" in any_part.split(".")[0]
    assert "only once something new is known" not in pull_part.split(".")[0]
    # cond_any's exploration is its own constant epsilon, not QLearning's decaying default
    assert "`cond_any`: the tuned settings with its own overrides: learning rate 0.1, discount 0.99, constant " \
           "epsilon 0.05" in text
    assert "conditional_any_size_selection.json" in any_part and "conditional_4x4_selection.json" in pull_part
