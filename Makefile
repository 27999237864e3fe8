# The two commands of the README, and `make docs`. Each creates (or reuses) .venv and installs CPU torch
# first, so that pip never pulls a multi-GB CUDA build for the package's torch>=2.3 requirement; each skips
# the install when nothing it depends on changed.
PYTHON ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
TORCH := torch==2.13.0
# Written after a successful install: make reinstalls only when the packaging files (or this Makefile's
# pins) are newer, or on a fresh clone where the stamp does not exist. The package is installed editable,
# so source edits need no reinstall.
STAMP := $(VENV)/.installed
# The docs (guide and API reference) built with warnings as errors; -E rereads every page, since Sphinx
# does not notice a changed docstring.
DOCS_OUT := build/docs
SPHINX := $(BIN)/sphinx-build -E -q -W --keep-going -b html docs $(DOCS_OUT)

.PHONY: setup demo test docs lint clean

$(BIN)/activate:
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --upgrade pip

$(STAMP): $(BIN)/activate setup.py pyproject.toml Makefile
	$(BIN)/pip install $(TORCH)
	$(BIN)/pip install -e ".[tests,docs,distributed]"
	touch $@

setup: $(STAMP)

demo: setup
	$(BIN)/gan-transfer demo

test: setup
	$(BIN)/ruff check .
	$(SPHINX)
	$(BIN)/python -m pytest -q

docs: setup
	$(SPHINX)
	@echo "docs built: $(DOCS_OUT)/index.html"

clean:
	rm -rf $(VENV) build *.egg-info
