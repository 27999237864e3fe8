"""The README runs as written: its Python blocks, in order, in one fresh interpreter and one namespace.

A reader pastes the blocks one after another into one session, so a block may use what an earlier one
defined, and nothing else. They run in an empty temporary folder, so every relative path they write
lands there, and each must finish within a minute (long jobs belong in console blocks). The runner is
shared with tests/test_docs.py (tests/code_blocks.py).
"""

from __future__ import annotations

import re
import textwrap
from pathlib import Path

import pytest
from code_blocks import CodeBlock, group_folder, run_blocks

README = Path(__file__).resolve().parent.parent / "README.md"
# a fence may be indented (inside a list item); its closing fence has the same indent
FENCE = re.compile(r"^(?P<indent>[ ]*)```(?P<lang>[^\n`]*)\n(?P<body>.*?)^(?P=indent)```[ ]*$", re.M | re.S)


def python_blocks(markdown: str) -> list[str]:
    """The bodies of the ```python fences, dedented, in order (other languages and bare fences skipped)."""
    return [textwrap.dedent(m["body"]) for m in FENCE.finditer(markdown) if m["lang"].strip() == "python"]


def tensorboard_runs(code: str) -> list[tuple[str, str]]:
    """``(tensorboard_log, tb_log_name)`` pairs named on the same line of a block."""
    pairs = []
    for line in code.splitlines():
        log = re.search(r"tensorboard_log=[\"']([^\"']+)[\"']", line)
        name = re.search(r"tb_log_name=[\"']([^\"']+)[\"']", line)
        if name:
            assert log, f"tb_log_name without tensorboard_log logs nothing: {line.strip()}"
            pairs.append((log[1], name[1]))
    return pairs


def test_python_blocks_are_found_wherever_they_are_indented() -> None:
    text = ("intro\n```python\nx = 1\n```\n```bash\nmake test\n```\n- item:\n  ```python\n  y = x + 1\n  ```\n"
            "```\nplain\n```\n")
    assert python_blocks(text) == ["x = 1\n", "y = x + 1\n"]


def test_a_tensorboard_run_name_needs_a_log_folder() -> None:
    assert tensorboard_runs('m = A(env, tensorboard_log="runs/tb").learn(10, tb_log_name="a")') == [("runs/tb", "a")]
    with pytest.raises(AssertionError, match="logs nothing"):
        tensorboard_runs('m = A(env).learn(10, tb_log_name="a")')


@pytest.mark.slow
def test_readme_python_blocks_run_in_order_in_a_fresh_folder(tmp_path: Path) -> None:
    blocks = python_blocks(README.read_text())
    assert len(blocks) >= 3, "the README's Python examples were not found"
    runs = [pair for block in blocks for pair in tensorboard_runs(block)]
    run_blocks([CodeBlock("README.md", f"README.md python block {i}", code) for i, code in enumerate(blocks, 1)],
               tmp_path)
    work = group_folder(tmp_path, "README.md")
    # what the README says its examples write is there
    for log_dir, name in runs:
        assert list((work / log_dir).glob(f"{name}_*/events.out.tfevents.*")), f"no TensorBoard run {log_dir}/{name}"
