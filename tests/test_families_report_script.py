"""benchmarks/families_report.py rebuilds the published cross-family report exactly, and refuses what it should."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
PUBLISHED = REPO / "benchmarks" / "results" / "families"
SCRIPT = REPO / "benchmarks" / "families_report.py"


def _run(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, str(SCRIPT), *args], capture_output=True, text=True, timeout=300, cwd=REPO)


@pytest.mark.slow
def test_the_published_report_is_rebuilt_identically(tmp_path: Path) -> None:
    # the folder as the README gives it (the report names it as given)
    done = _run("benchmarks/results/families", "--family", "examples/clustered_lake.py:ClusteredLake",
                "--out", str(tmp_path))
    assert done.returncode == 0, done.stderr
    for name in ("report.md", "summary.csv"):
        assert (tmp_path / name).read_text() == (PUBLISHED / name).read_text(), name


def test_an_unnamed_user_family_is_not_loaded_from_the_folder(tmp_path: Path) -> None:
    done = _run(str(PUBLISHED), "--out", str(tmp_path / "out"))
    assert done.returncode == 2 and "unknown task family 'ClusteredLake'" in done.stderr
    assert not (tmp_path / "out").exists()


def test_writing_into_the_published_results_needs_publish() -> None:
    before = (PUBLISHED / "report.md").read_bytes()
    done = _run(str(PUBLISHED), "--out", str(PUBLISHED))
    assert done.returncode == 2 and "--publish" in done.stderr
    assert (PUBLISHED / "report.md").read_bytes() == before
