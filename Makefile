# The two commands of the README. Both create (or reuse) .venv and install CPU torch first,
# so that pip never pulls a multi-GB CUDA build for the package's torch>=2.3 requirement.
PYTHON ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
TORCH := torch==2.13.0

.PHONY: setup demo test lint clean

$(BIN)/activate:
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --upgrade pip

setup: $(BIN)/activate
	$(BIN)/pip install $(TORCH)
	$(BIN)/pip install -e ".[tests,distributed]"

demo: setup
	$(BIN)/gan-transfer demo

test: setup
	$(BIN)/ruff check .
	$(BIN)/python -m pytest -q

clean:
	rm -rf $(VENV) build *.egg-info
