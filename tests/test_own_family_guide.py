"""The task-family guide's own-family sequence runs as written (issue 28, item 6): the family file of the guide,
then its console commands in order (check-family, train-family-prior, the families benchmark with --sizes and
--methods), each printing what the guide says."""

from __future__ import annotations

import re
import shlex
import textwrap
from pathlib import Path

GUIDE = Path(__file__).resolve().parent.parent / "docs" / "guide" / "task_families.rst"
FAMILY_FILE = "gapped_wall.py"


def _block_after(lines: list[str], start: int) -> str:
    """The indented body of the block whose directive is at ``start`` (options skipped)."""
    indent = len(lines[start]) - len(lines[start].lstrip())
    j = start + 1
    while j < len(lines) and lines[j].strip().startswith(":"):
        j += 1
    body = []
    while j < len(lines) and (not lines[j].strip() or len(lines[j]) - len(lines[j].lstrip()) > indent):
        body.append(lines[j])
        j += 1
    return textwrap.dedent("\n".join(body)).strip("\n") + "\n"


def guide_sequence() -> tuple[str, list[list[str]]]:
    """The guide's family file and its console commands (argv after ``gan-transfer``), in order."""
    lines = GUIDE.read_text().splitlines()
    caption = next(i for i, line in enumerate(lines) if line.strip() == f":caption: {FAMILY_FILE}")
    source = _block_after(lines, caption - 1)
    commands = []
    for i, line in enumerate(lines):
        if re.fullmatch(r"\s*\.\. code-block:: console", line) and f"{FAMILY_FILE}:" in _block_after(lines, i):
            commands = [shlex.split(c.strip()[2:])[1:] for c in _block_after(lines, i).splitlines()
                        if c.strip().startswith("$ gan-transfer")]
    return source, commands


def test_the_own_family_sequence_runs_as_written(tmp_path, monkeypatch, capsys):
    from gan_transfer.cli import main

    source, commands = guide_sequence()
    assert [c[0] for c in commands] == ["check-family", "train-family-prior", "benchmark"]
    assert "--sizes" in commands[2] and "--methods" in commands[2]
    monkeypatch.chdir(tmp_path)
    (tmp_path / FAMILY_FILE).write_text(source)
    assert main(commands[0]) == 0
    assert capsys.readouterr().out.strip().splitlines()[-1].startswith("PASS: task family GappedWall at 6x6: ")
    assert main(commands[1]) == 0
    assert "family prior" in capsys.readouterr().out
    assert (tmp_path / "family_GappedWall.safetensors").is_file() and (tmp_path / "family_GappedWall.json").is_file()
    assert main(commands[2]) == 0
    out = capsys.readouterr().out
    table = out[out.index("results (greedy-success regret"):]
    assert "GappedWall 6x6\n" in table
    assert all(re.search(rf"^  {row}\s", table, re.M) for row in ("vanilla", "model_based", "prior"))
    assert "runs/benchmark/gapped_wall/report.md" in out


def test_benchmark_help_lists_the_families_rows_and_says_sizes_applies_to_them(capsys):
    from gan_transfer.benchmark.families import FAMILY_ROWS
    from gan_transfer.cli import FAMILIES_ROWS, main

    assert FAMILIES_ROWS == tuple(FAMILY_ROWS)  # --help lists them without importing the engine
    assert main(["benchmark", "--help"]) == 0
    text = " ".join(capsys.readouterr().out.split())
    assert f"--preset families takes its own rows: {', '.join(FAMILY_ROWS)}" in text
    assert "--preset families: only these layout sides" in text
