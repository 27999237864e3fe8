# The two commands of the README, and `make docs`. Each creates (or reuses) .venv and installs CPU torch
# first, so that pip never pulls a multi-GB CUDA build for the package's torch>=2.3 requirement; each skips
# the install when nothing it depends on changed.
PYTHON ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
TORCH := torch==2.13.0
# The exact versions the suite was run with, one file per supported Python (make constraints refreshes it);
# the package's own requirements (setup.py) stay ranges for users who install it into their own projects.
PYVER := $(shell $(PYTHON) -c 'import sys; print("%d.%d" % sys.version_info[:2])')
CONSTRAINTS := requirements/constraints-py$(PYVER).txt
PIP := $(BIN)/pip install -c $(CONSTRAINTS)
# Written after a successful install: make reinstalls only when the packaging files, the constraints or this
# Makefile are newer, or on a fresh clone where the stamp does not exist. The package is installed editable,
# so source edits need no reinstall. The demo needs only the package (BASE_STAMP); tests and docs need extras.
BASE_STAMP := $(VENV)/.installed-base
STAMP := $(VENV)/.installed
# The kernel settings under which the CPU-sensitive tests (exact solves, torch training) run again in CI:
# OpenBLAS's kernels chosen by hand, and torch's CPU code path. SkylakeX needs AVX-512 (an illegal instruction
# elsewhere), so it joins only on a CPU that has it.
KERNEL_TESTS := tests/test_family_rows_identity.py tests/test_trainer.py
KERNELS := OPENBLAS_CORETYPE=Sandybridge OPENBLAS_CORETYPE=Nehalem ATEN_CPU_CAPABILITY=default \
	ATEN_CPU_CAPABILITY=avx2 $(if $(shell grep -m1 -o avx512f /proc/cpuinfo 2>/dev/null),OPENBLAS_CORETYPE=SkylakeX)
# The docs (guide and API reference) built with warnings as errors; -E rereads every page, since Sphinx
# does not notice a changed docstring.
DOCS_OUT := build/docs
SPHINX := $(BIN)/sphinx-build -E -q -W --keep-going -b html docs $(DOCS_OUT)

.PHONY: setup demo test test-kernels docs lint clean constraints

$(CONSTRAINTS):
	@echo "no pinned versions for Python $(PYVER) ($(CONSTRAINTS)); the suite is run on: $(notdir \
	$(wildcard requirements/constraints-py*.txt)). Use PYTHON=python3.11, or make constraints." >&2; exit 1

$(BIN)/activate:
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --upgrade pip

$(BASE_STAMP): $(CONSTRAINTS) $(BIN)/activate setup.py pyproject.toml Makefile
	$(PIP) $(TORCH)
	$(PIP) -e .
	touch $@

$(STAMP): $(BASE_STAMP)
	$(PIP) -e ".[tests,docs,distributed]"
	touch $@

setup: $(STAMP)

demo: $(BASE_STAMP)
	$(BIN)/gan-transfer demo

# The suite on TEST_WORKERS processes (pytest-xdist; 2: the 2-core machine CI runs on): the tests are independent
# (each writes under its own tmp_path), and their results do not depend on the order they run in.
TEST_WORKERS ?= 2

test: setup
	$(BIN)/ruff check .
	$(SPHINX)
	$(BIN)/python -m pytest -q -n $(TEST_WORKERS)

# The identity and trainer tests again under other BLAS and torch kernels (each must give the same decisions and
# floats within the tests' tolerances): what .ci/run adds to make test.
test-kernels: setup
	@for k in $(KERNELS); do echo "== $$k"; env $$k $(BIN)/python -m pytest -q -p no:cacheprovider \
		$(KERNEL_TESTS) || exit 1; done

# Re-resolve the package's ranges in a fresh venv (torch's CPU build first) and rewrite this Python's
# constraints; then run make test on them before committing the file.
constraints:
	rm -rf build/constraints-venv
	$(PYTHON) -m venv build/constraints-venv
	build/constraints-venv/bin/pip install --upgrade pip
	build/constraints-venv/bin/pip install $(TORCH)
	build/constraints-venv/bin/pip install ".[tests,docs,distributed]"
	{ sed -n '/^#/p' $(CONSTRAINTS) 2>/dev/null; build/constraints-venv/bin/pip freeze --exclude-editable \
		| grep -v '^gan-transfer' | sed 's/^torch==\([0-9.]*\)+cpu$$/torch==\1/'; } > $(CONSTRAINTS).new
	mv $(CONSTRAINTS).new $(CONSTRAINTS)
	rm -rf build/constraints-venv
	@echo "wrote $(CONSTRAINTS): now run make clean test"

docs: setup
	$(SPHINX)
	@echo "docs built: $(DOCS_OUT)/index.html"

clean:
	rm -rf $(VENV) build *.egg-info
