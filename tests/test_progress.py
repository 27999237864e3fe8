"""Progress of the long commands (issue 28, item 5): lines on stderr, none with ``--quiet``, and the families
benchmark's closing results table on stdout."""

from __future__ import annotations

import io
import json

import pytest

from gan_transfer.progress import ProgressLog, format_elapsed

#: a MiniGrid family and the example family (FrozenLake-based), each at its smallest cheap size
MINIGRID = "LavaCrossingS9N2"
EXAMPLE = "examples/clustered_lake.py:ClusteredLake"


def _lines(text: str, command: str) -> list[str]:
    return [line for line in text.splitlines() if line.startswith(f"gan-transfer {command} [")]


def test_the_log_writes_timed_lines_to_its_stream_and_nothing_when_quiet():
    stream = io.StringIO()
    ProgressLog("x", stream=stream)("step one")
    assert stream.getvalue().startswith("gan-transfer x [0:00] step one")
    quiet = io.StringIO()
    ProgressLog("x", enabled=False, stream=quiet)("step one")
    assert quiet.getvalue() == ""
    assert format_elapsed(59.9) == "0:59" and format_elapsed(3725) == "1:02:05"


@pytest.mark.parametrize("family,size", [(MINIGRID, 9), (EXAMPLE, 6)])
def test_the_families_benchmark_reports_progress_and_ends_with_the_table(tmp_path, capsys, family, size):
    from gan_transfer.cli import main

    args = ["benchmark", "--preset", "families", "--family", family, "--sizes", str(size), "--n-maps", "1",
            "--seeds", "1", "--timesteps", "100", "--methods", "vanilla,model_based"]
    assert main([*args, "--out", str(tmp_path / "a")]) == 0
    cap = capsys.readouterr()
    progress = _lines(cap.err, "benchmark")
    assert any("running 2 row x seed jobs (1 layouts x 100 steps each)" in line for line in progress)
    assert any(" vanilla seed 0: " in line for line in progress)  # a line per job as it finishes
    assert not _lines(cap.out, "benchmark")  # progress never on stdout
    name = family.split(":")[-1]
    assert "results (greedy-success regret" in cap.out and f"{name} {size}x{size}\n" in cap.out
    summary = (tmp_path / "a" / "summary.csv").read_text().splitlines()
    model_based = next(line for line in summary if f",{size},model_based," in line)
    regret = float(model_based.split(",")[6])
    table = next(line for line in cap.out.splitlines() if line.strip().startswith("model_based "))
    assert float(table.split()[1]) == pytest.approx(regret, rel=1e-3) and "1.000 [1.000, 1.000]" in table
    assert main([*args, "--out", str(tmp_path / "b"), "--quiet"]) == 0
    cap = capsys.readouterr()
    assert cap.err == "" and "results (greedy-success regret" in cap.out


def test_the_table_names_a_missing_column(tmp_path):
    from gan_transfer.benchmark.families_table import results_table

    (tmp_path / "summary.csv").write_text("family,size,row\nX,4,vanilla\n")
    with pytest.raises(ValueError, match="lacks the column"):
        results_table(tmp_path / "summary.csv")


def test_train_family_prior_reports_each_stage_and_epoch(tmp_path, capsys):
    from gan_transfer.cli import main

    args = ["train-family-prior", "--family", "LavaGapS5", "--n-train", "3", "--n-validation", "1",
            "--masks-per-layout", "2", "--widths", "4", "--depth", "1", "--epochs", "2"]
    assert main([*args, "--out", str(tmp_path / "a")]) == 0
    cap = capsys.readouterr()
    lines = _lines(cap.err, "train-family-prior")
    assert any("train masks of 3 layouts" in line for line in lines)
    assert any("width 4: epoch 2 of 2" in line for line in lines)
    assert any("candidate 1 (width 4" in line for line in lines)
    assert "family prior" in cap.out
    assert main([*args, "--out", str(tmp_path / "b"), "--quiet"]) == 0
    assert capsys.readouterr().err == ""


def test_train_any_size_prior_reports_the_build_and_is_silent_when_quiet(tmp_path, capsys):
    from gan_transfer.cli import main

    args = ["train-any-size-prior", "--sizes", "5", "--n-maps", "6", "--masks-per-map", "2", "--steps", "2",
            "--batch-size", "3", "--torch-threads", "1"]
    assert main([*args, "--out", str(tmp_path / "a")]) == 0
    cap = capsys.readouterr()
    lines = _lines(cap.err, "train-any-size-prior")
    assert any("training set 5x5 (size 1 of 1)" in line for line in lines)
    assert any("training 2 steps" in line for line in lines) and "prior trained" in cap.out
    assert main([*args, "--out", str(tmp_path / "b"), "--quiet"]) == 0
    assert capsys.readouterr().err == ""


def test_tune_baselines_on_a_family_says_size_and_candidate(tmp_path, capsys):
    from gan_transfer.cli import main

    grid = json.dumps({"vanilla": {"learning_rate": [0.1, 0.5]}, "optimistic": {"q_init_value": [1.0]},
                       "ucb": {"ucb_bonus": [0.01]}})
    args = ["tune-baselines", "--family", MINIGRID, "--budget", "200", "--n-maps", "1", "--seeds", "1", "--grid", grid]
    assert main([*args, "--record", str(tmp_path / "a" / "rec.json")]) == 0
    cap = capsys.readouterr()
    lines = _lines(cap.err, "tune-baselines")
    assert any("(size 1 of 1)" in line for line in lines)
    assert any("vanilla candidate 2 of 2" in line for line in lines) and "record" in cap.out
    assert main([*args, "--record", str(tmp_path / "b" / "rec.json"), "--quiet"]) == 0
    assert capsys.readouterr().err == ""


def test_tune_baselines_on_frozenlake_says_size_k_of_n(tmp_path):
    from gan_transfer.benchmark.tune_q import run_tune_q

    lines: list[str] = []
    grid = {"vanilla": {"learning_rate": [0.5]}, "optimistic": {"q_init_value": [1.0]}, "ucb": {"ucb_bonus": [0.1]}}
    run_tune_q(sizes=(5, 6), budget=300, eval_every=100, n_maps=1, seeds=1, grid=grid, work=tmp_path / "w",
               log=lines.append)
    assert any(line.startswith("6x6 (size 2 of 2)") and "searched in turn" in line for line in lines)
    assert any("ucb candidate 1 of 1" in line for line in lines)
    assert any("done in" in line and "chosen:" in line for line in lines)


def test_the_families_cross_check_says_each_stage_of_a_row():
    from gan_transfer.benchmark import families_crosscheck as fcc
    from gan_transfer.benchmark.families import resolve_family, resolved_rows

    family = resolve_family(EXAMPLE)
    rows = resolved_rows(family, 4, 1000, ["optimistic"])
    lines: list[str] = []
    fcc.cross_check_family(family, 4, rows, 2, 1, ladders={"optimistic": [100, 200, 500, 2000]}, n_boot=100,
                           log=lines.append)
    assert lines[0].startswith("ClusteredLake 4x4 optimistic (row 1 of 1): the engine's budget ladder")
    assert any("ladder: engine at 100 steps" in line for line in lines)
    if any("engine at" in line and "compared seeds" in line for line in lines):  # a budget was found
        assert any("QLearning: layout 2 of 2" in line for line in lines)
