"""The documentation builds without a warning, documents every module, and its Python examples run as written.

Every ``.. code-block:: python`` of a page in ``docs/`` runs (``console`` blocks, for commands and long
jobs, do not): the pages in name order in one fresh interpreter, each page's blocks in order in one
namespace and an empty folder of that page's own, each block under a minute (tests/code_blocks.py, the
runner tests/test_readme.py uses for the README).
"""

from __future__ import annotations

import argparse
import re
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
from code_blocks import CodeBlock, run_blocks

ROOT = Path(__file__).resolve().parent.parent
DOCS = ROOT / "docs"
PACKAGE = ROOT / "gan_transfer"
DIRECTIVE = re.compile(r"(?P<indent>[ ]*)\.\. (?:code-block|code|sourcecode):: *(?P<lang>\S*) *")
AUTOMODULE = re.compile(r"^\.\. automodule:: +(\S+)", re.M)
# modules with no API of their own: the package's version string
UNDOCUMENTED = {"gan_transfer.version"}


def _indent(line: str) -> int:
    return len(line) - len(line.lstrip(" "))


def rst_python_blocks(text: str) -> list[tuple[int, str]]:
    """The ``.. code-block:: python`` blocks of a reST page, in order.

    :param text: the page.
    :return: ``(line number of the directive, dedented code)`` per block.
    """
    lines = text.splitlines()
    blocks = []
    for i, line in enumerate(lines):
        match = DIRECTIVE.fullmatch(line)
        if not match or match["lang"] != "python":
            continue
        j = i + 1
        while j < len(lines) and lines[j].strip().startswith(":"):  # the directive's options
            j += 1
        body = []
        while j < len(lines) and (not lines[j].strip() or _indent(lines[j]) > len(match["indent"])):
            body.append(lines[j])
            j += 1
        code = textwrap.dedent("\n".join(body)).strip("\n")
        if code:
            blocks.append((i + 1, code + "\n"))
    return blocks


def docs_pages() -> list[Path]:
    return sorted(p for p in DOCS.rglob("*.rst") if "_build" not in p.parts)


def package_modules() -> set[str]:
    """Every module of the package but the ``__init__`` files, as dotted names."""
    names = set()
    for path in PACKAGE.rglob("*.py"):
        if path.name == "__init__.py" or "__pycache__" in path.parts:
            continue
        names.add(".".join(path.relative_to(ROOT).with_suffix("").parts))
    return names - UNDOCUMENTED


def test_python_blocks_are_found_with_options_and_indentation() -> None:
    text = """Title
=====

.. code-block:: python

   x = 1

   y = x + 1

.. code-block:: console

   make test

- a list item:

  .. code-block:: python
     :caption: indented, with an option

     z = y * 2

After.
"""
    assert rst_python_blocks(text) == [(4, "x = 1\n\ny = x + 1\n"), (16, "z = y * 2\n")]


def test_every_module_has_an_api_page() -> None:
    documented = set()
    for page in (DOCS / "api").glob("*.rst"):
        documented |= set(AUTOMODULE.findall(page.read_text()))
    missing = sorted(package_modules() - documented)
    assert not missing, f"add an '.. automodule::' line for these modules to a page of docs/api/: {missing}"
    assert not documented - package_modules() - UNDOCUMENTED, "docs/api/ names modules that do not exist"


@pytest.mark.slow
def test_docs_python_blocks_run_in_order_in_a_fresh_folder(tmp_path: Path) -> None:
    blocks = []
    for page in docs_pages():
        rel = page.relative_to(ROOT).as_posix()
        blocks += [CodeBlock(rel, f"{rel} line {line}", code) for line, code in rst_python_blocks(page.read_text())]
    assert len({b.group for b in blocks}) >= 3, "the docs' Python examples were not found"
    run_blocks(blocks, tmp_path)


@pytest.mark.slow
def test_docs_build_without_warnings(tmp_path: Path) -> None:
    pytest.importorskip("sphinx", reason="the docs extra is not installed (pip install -e '.[docs]')")
    out = tmp_path / "html"
    result = subprocess.run([sys.executable, "-m", "sphinx", "-E", "-q", "-W", "--keep-going", "-b", "html",
                             str(DOCS), str(out)], cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert result.returncode == 0, (result.stdout + result.stderr)[-4000:]
    assert not result.stderr.strip(), result.stderr[-4000:]
    agents = (out / "api" / "agents.html").read_text()
    # the agents' own API is there, what they inherit from Stable-Baselines3 is not
    for name in ("QLearning", "QLearning.learn", "QLearning.predict", "GANQLearning"):
        assert f'id="gan_transfer.agents.{"gan_" if name.startswith("GAN") else ""}q_learning.{name}"' in agents
    assert "QLearning.get_env" not in agents and "QLearning.set_logger" not in agents
    # the CLI page is made from the parser: every subcommand has its section
    from gan_transfer.cli import build_parser

    parser = build_parser()
    commands = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction)).choices
    cli = (out / "guide" / "cli.html").read_text()
    assert all(f"gan-transfer {name}" in cli and f"usage: gan-transfer {name}" in cli for name in commands)
