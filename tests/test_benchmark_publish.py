"""Reproducing never writes the published files: --publish is the one way into benchmarks/results/ or the
package; --compare prints fresh figures beside published ones; --tuned-record runs the *_sized rows from a
user's record."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest

from gan_transfer.benchmark import run_benchmark, tuned
from gan_transfer.benchmark.compare import compare_results
from gan_transfer.benchmark.specs import METHOD_SPECS, Preset
from gan_transfer.cli import main
from gan_transfer.publishing import PUBLISH_FLAG, check_publish, published_root, published_roots

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "benchmarks" / "results"
PACKAGE = ROOT / "gan_transfer"
TINY = Preset("tiny", n_maps=2, seeds=1, timesteps=1000, eval_every=500, methods=("vanilla_tuned", "model_based"),
              n_boot=50)


def test_the_published_places_are_the_results_and_the_package():
    assert PACKAGE in published_roots() and (not RESULTS.is_dir() or RESULTS in published_roots())
    assert published_root(RESULTS / "scale" / "x") == RESULTS
    assert published_root(PACKAGE / "benchmark" / "tuned_baselines.json") == PACKAGE
    assert published_root(ROOT / "runs" / "benchmark" / "scale") is None
    check_publish(RESULTS / "scale", True, "--out")  # a maintainer's explicit choice
    with pytest.raises(ValueError, match=f"writing there is publishing.*{PUBLISH_FLAG}"):
        check_publish(RESULTS / "scale", False, "--out")


@pytest.mark.parametrize("argv", [
    ["benchmark", "--preset", "quick", "--out", str(RESULTS / "quick_copy"), "--quiet"],
    ["benchmark", "--preset", "scale", "--sizes", "6", "--out", str(RESULTS / "scale"), "--quiet"],
    ["demo", "--out", str(RESULTS / "demo"), "--quiet"],
    ["tune-baselines", "--sizes", "6", "--record", str(PACKAGE / "benchmark" / "tuned_baselines.json"), "--quiet"],
    ["tune-baselines", "--sizes", "6", "--work", str(RESULTS / "tune_baselines"), "--quiet"],
])
def test_every_command_refuses_to_write_published_files_without_publish(argv, capsys):
    before = {p: p.stat().st_mtime_ns for p in RESULTS.rglob("*") if p.is_file()} if RESULTS.is_dir() else {}
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "writing there is publishing" in err and PUBLISH_FLAG in err
    after = {p: p.stat().st_mtime_ns for p in RESULTS.rglob("*") if p.is_file()} if RESULTS.is_dir() else {}
    assert after == before and not (RESULTS / "quick_copy").exists() and not (RESULTS / "demo").exists()


def test_tune_baselines_writes_its_record_under_runs_by_default():
    from gan_transfer.benchmark.tune_q import DEFAULT_WORK

    assert DEFAULT_WORK == Path("runs") / "tune_baselines" and tuned.RECORD.parent == PACKAGE / "benchmark"


def _summary(folder: Path) -> dict[str, dict[str, str]]:
    with open(folder / "summary.csv", newline="") as fh:
        return {r["method"]: r for r in csv.DictReader(fh)}


@pytest.mark.slow
def test_compare_prints_this_runs_figures_beside_the_published_ones(tmp_path, capsys):
    published = tmp_path / "published"
    run_benchmark(TINY, out=published, progress=False)
    rows = _summary(published)
    rows["vanilla_tuned"]["auc"] = str(float(rows["vanilla_tuned"]["auc"]) + 0.25)  # the published figure differs
    with open(published / "summary.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows["vanilla_tuned"]))
        w.writeheader()
        w.writerows(rows.values())
    argv = ["benchmark", "--preset", "quick", "--methods", "vanilla_tuned,model_based", "--n-maps", "2", "--seeds", "1",
            "--timesteps", "1000", "--eval-every", "500", "--out", str(tmp_path / "fresh"), "--quiet", "--compare",
            str(published)]
    assert main(argv) == 0
    out = capsys.readouterr().out
    line = next(ln for ln in out.splitlines() if ln.startswith("vanilla_tuned") and " auc " in f" {ln} ")
    assert "-0.250" in line  # this run - published
    assert (tmp_path / "fresh" / "compare.txt").read_text().strip() in out
    with pytest.raises(ValueError, match="like with like"):
        (tmp_path / "scale_like").mkdir()
        (tmp_path / "scale_like" / "scale_summary.csv").write_text("size,row,figure,value,low,high,budget\n")
        compare_results(tmp_path / "fresh", tmp_path / "scale_like")


def test_the_sized_rows_run_from_a_users_tuned_record(tmp_path):
    record = json.loads(tuned.RECORD.read_text())
    search = next(s for s in record["searches"] if int(s["size"]) == 4)
    mine = {**record, "searches": [{**search, "budget": 1000}]}
    mine["searches"][0]["families"]["vanilla"]["chosen"]["settings"]["learning_rate"] = 0.77
    path = tmp_path / "runs" / "tuned_baselines.json"
    path.parent.mkdir()
    path.write_text(json.dumps(mine))
    res = run_benchmark(TINY, out=tmp_path / "out", methods=("vanilla_sized",), progress=False, report=False,
                        tuned_record=path)
    config = json.loads((tmp_path / "out" / "config.json").read_text())
    assert config["rows"]["vanilla_sized"]["settings"]["q_settings"]["learning_rate"] == 0.77
    assert config["rows"]["vanilla_sized"]["settings"]["tuned_record"] == str(path) and res.computed
    with pytest.raises(ValueError, match="not tuned for 4x4 maps at 1,000"):  # the shipped record has no such run
        run_benchmark(TINY, out=tmp_path / "other", methods=("vanilla_sized",), progress=False, report=False)
    bad = tmp_path / "bad.json"
    bad.write_text("{}")
    with pytest.raises(ValueError, match="format"):
        run_benchmark(TINY, out=tmp_path / "third", methods=("vanilla_sized",), progress=False, tuned_record=bad)
    assert not (tmp_path / "third" / "runs").exists()


def test_cond_any_uses_the_any_size_prior_in_every_preset(tmp_path):
    """config.json names the any-size prior's content hash for cond_any, outside --preset scale too."""
    from gan_transfer.benchmark.priors import load_slot, prior_id
    from gan_transfer.prior.grid_conditional import fit_size

    res = run_benchmark(TINY, out=tmp_path, methods=("vanilla_tuned", "cond_any", "cond_pull"), progress=False,
                        report=False, timesteps=500, eval_every=500)
    config = json.loads((tmp_path / "config.json").read_text())
    any_size = prior_id(fit_size(load_slot("conditional", "any_size", "conditional"), 16))
    assert config["rows"]["cond_any"]["prior_id"] == any_size == res.prior_ids["any_size"]
    assert config["rows"]["cond_pull"]["prior_id"] == prior_id(load_slot("conditional_4x4", "conditional"))
    assert METHOD_SPECS["cond_any"].prior == "any_size"


def test_no_command_in_the_readme_or_the_docs_writes_published_files_without_publish():
    import re

    writes = re.compile(r"--(out|record|work)[ =](benchmarks/results|gan_transfer/)")
    pages = [ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.rst"))]
    offending = []
    for page in pages:
        for n, line in enumerate(page.read_text().splitlines(), 1):
            if "gan-transfer " in line and writes.search(line) and PUBLISH_FLAG not in line:
                offending.append(f"{page.relative_to(ROOT)}:{n}: {line.strip()}")
    assert offending == []
