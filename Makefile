# The two commands of the README. Both create (or reuse) .venv and install CPU torch first, so that
# pip never pulls a multi-GB CUDA build for the package's torch>=2.3 requirement; both skip the install
# when nothing it depends on changed.
PYTHON ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
TORCH := torch==2.13.0
# Written after a successful install: make reinstalls only when the packaging files (or this Makefile's
# pins) are newer, or on a fresh clone where the stamp does not exist. The package is installed editable,
# so source edits need no reinstall.
STAMP := $(VENV)/.installed

.PHONY: setup demo test lint clean

$(BIN)/activate:
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --upgrade pip

$(STAMP): $(BIN)/activate setup.py pyproject.toml Makefile
	$(BIN)/pip install $(TORCH)
	$(BIN)/pip install -e ".[tests,distributed]"
	touch $@

setup: $(STAMP)

demo: setup
	$(BIN)/gan-transfer demo

test: setup
	$(BIN)/ruff check .
	$(BIN)/python -m pytest -q

clean:
	rm -rf $(VENV) build *.egg-info
