"""``gan-transfer check-family`` (issue 28, item 6): a PASS/FAIL line, a seed honoured on FrozenLake-based
families (the same seed, the same summary.json), and errors as one line, never a traceback."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from gan_transfer.cli import main

EXAMPLE = f"{Path(__file__).resolve().parent.parent / 'examples' / 'clustered_lake.py'}:ClusteredLake"


@pytest.mark.parametrize("family,size", [(EXAMPLE, "4"), ("LavaGapS5", "5")])
def test_the_same_seed_writes_the_same_summary_and_passes(tmp_path, capsys, family, size):
    args = ["check-family", "--family", family, "--size", size, "--n", "5"]
    for name, seed in (("a", "3"), ("b", "3"), ("c", "4")):
        assert main([*args, "--seed", seed, "--out", str(tmp_path / name)]) == 0
        last = capsys.readouterr().out.strip().splitlines()[-1]
        assert last.startswith("PASS: task family ") and f"seed {seed}" in last
    same = [(tmp_path / n / "summary.json").read_bytes() for n in "ab"]
    assert same[0] == same[1]
    if family == EXAMPLE:  # FrozenLake slips: another seed, other episodes (it was another every run)
        other = json.loads((tmp_path / "c" / "summary.json").read_text())
        assert other["crosscheck_endings"] != json.loads(same[0])["crosscheck_endings"]


def test_a_broken_family_fails_in_one_line(tmp_path, capsys):
    source = tmp_path / "broken.py"
    source.write_text("from gan_transfer.families.frozen_lake import FrozenLakeFamily\n\n\n"
                      "class Broken(FrozenLakeFamily):\n    name = 'Broken'\n\n"
                      "    def generate(self, size, seed):\n        raise RuntimeError('not written yet')\n")
    assert main(["check-family", "--family", f"{source}:Broken", "--size", "4", "--out", str(tmp_path / "o")]) == 1
    cap = capsys.readouterr()
    assert cap.out.strip() == "FAIL: task family Broken at 4x4: RuntimeError: not written yet"
    assert "Traceback" not in cap.err


@pytest.mark.parametrize("argv,message", [
    (["--family", "LavaGapS5", "--size", "7"], "supports sizes [5]"),
    (["--family", "missing.py:X"], "not a Python file"),
    (["--family", "NoSuchFamily"], "NoSuchFamily"),
    (["--family", "LavaGapS5", "--n", "0"], "--n"),
])
def test_bad_arguments_are_usage_errors(tmp_path, capsys, argv, message):
    assert main(["check-family", *argv, "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "gan-transfer check-family: error:" in err and message in err and "Traceback" not in err
