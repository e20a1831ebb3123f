# Quick start: `make demo` (EO vs OSA table and the paper's figures) and `make test`.
PYTHON ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
EPISODES ?= 1000
# the torch version the project is tested with: the same pin as pyproject.toml's train extra
# (tests/test_packaging.py checks it), installed first on its own; where the configured package
# index offers a CPU build of it (as on the test machine) that is the build installed
TORCH := torch==2.13.0

.PHONY: demo test test-pythons lint venv install-demo install-dev clean

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip

venv: $(BIN)/python

# the demo scores the shipped PPO agents too, so it needs the train extra (torch pinned first)
install-demo: venv
	$(BIN)/pip install -q "$(TORCH)"
	$(BIN)/pip install -q -e ".[plot,train]"

install-dev: venv
	$(BIN)/pip install -q "$(TORCH)"
	$(BIN)/pip install -q -e ".[dev]"

demo: install-demo
	$(BIN)/vision-guidance demo --episodes $(EPISODES) --out results

test: install-dev
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	$(BIN)/mypy
	$(BIN)/python -m pytest -n 2 tests

# the core suite on Python 3.10-3.13, each with a core install (tools/test_pythons.sh;
# PYTHON_VERSIONS="3.12" for one)
test-pythons:
	bash tools/test_pythons.sh

lint: install-dev
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	$(BIN)/mypy

clean:
	rm -rf results .pytest_cache .ruff_cache
