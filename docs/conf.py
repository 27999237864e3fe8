"""Sphinx configuration of the gan_transfer API reference (built from the docstrings)."""

from __future__ import annotations

import sys
from pathlib import Path

DOCS = Path(__file__).resolve().parent
sys.path.insert(0, str(DOCS.parent))
sys.path.insert(0, str(DOCS / "_ext"))  # cli_help: the gan-transfer-help directive

from gan_transfer.version import __version__  # noqa: E402

project = "gan_transfer"
author = "gan_transfer developers"
copyright = "2026, gan_transfer developers"
release = __version__
version = __version__

extensions = ["sphinx.ext.autodoc", "sphinx.ext.viewcode", "cli_help"]
autodoc_member_order = "bysource"
autodoc_typehints = "description"
# members inherited from Stable-Baselines3 and torch are documented there, not here
autodoc_default_options = {"members": True, "undoc-members": False, "show-inheritance": True,
                           "inherited-members": False}
autodoc_mock_imports = ["ray"]
nitpicky = False
exclude_patterns = ["_build", "_ext"]
html_theme = "alabaster"
autodoc_inherit_docstrings = False
