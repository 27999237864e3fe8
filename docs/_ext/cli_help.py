"""Sphinx directive ``.. gan-transfer-help::``: the ``gan-transfer`` command's ``--help``, read from its parser.

Without an argument it renders the top-level help and then, for every subcommand in the parser's
order, a section titled ``gan-transfer <name>`` with the subcommand's one-line summary and its full
``--help``; with an argument (a subcommand's name) it renders that one help text alone. The text comes
from :func:`gan_transfer.cli.build_parser` at build time, so the reference cannot drift from the
command: a subcommand added or removed changes the page, and an unknown name fails the build.
"""

from __future__ import annotations

import argparse
import os
from collections.abc import Iterator
from contextlib import contextmanager

from docutils import nodes
from sphinx.application import Sphinx
from sphinx.util.docutils import SphinxDirective

#: the width argparse wraps the help to (it reads COLUMNS), fixed so that the page does not depend on
#: the terminal that built it
HELP_COLUMNS = "100"


@contextmanager
def _columns(columns: str) -> Iterator[None]:
    old = os.environ.get("COLUMNS")
    os.environ["COLUMNS"] = columns
    try:
        yield
    finally:
        if old is None:
            del os.environ["COLUMNS"]
        else:
            os.environ["COLUMNS"] = old


def _subcommands(parser: argparse.ArgumentParser) -> tuple[dict[str, argparse.ArgumentParser], dict[str, str]]:
    """The subcommands' parsers in the parser's order, and their one-line summaries."""
    action = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    summaries = {choice.dest: choice.help or "" for choice in action._choices_actions}
    return dict(action.choices), summaries


class CliHelp(SphinxDirective):
    """The ``gan-transfer`` help texts (see the module docstring)."""

    optional_arguments = 1
    has_content = False

    def _literal(self, parser: argparse.ArgumentParser) -> nodes.literal_block:
        with _columns(HELP_COLUMNS):
            text = parser.format_help().rstrip()
        block = nodes.literal_block(text, text)
        block["language"] = "text"
        return block

    def run(self) -> list[nodes.Node]:
        from gan_transfer.cli import build_parser

        parser = build_parser()
        commands, summaries = _subcommands(parser)
        if self.arguments:
            name = self.arguments[0]
            if name not in commands:
                raise self.error(f"gan-transfer has no subcommand {name!r}; it has {', '.join(commands)}")
            return [self._literal(commands[name])]
        out: list[nodes.Node] = [self._literal(parser)]
        for name, sub in commands.items():
            title = f"gan-transfer {name}"
            section = nodes.section(ids=[nodes.make_id(title)], names=[nodes.fully_normalize_name(title)])
            section += nodes.title(title, "", nodes.literal(title, title))
            if summaries.get(name):
                section += nodes.paragraph(summaries[name], summaries[name][:1].upper() + summaries[name][1:] + ".")
            section += self._literal(sub)
            self.state.document.note_implicit_target(section, section)
            out.append(section)
        return out


def setup(app: Sphinx) -> dict[str, object]:
    app.add_directive("gan-transfer-help", CliHelp)
    return {"version": "1", "parallel_read_safe": True, "parallel_write_safe": True}
