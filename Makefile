# Quick start: `make demo` (EO vs OSA table and the paper's figures) and `make test`.
PYTHON ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
EPISODES ?= 1000

.PHONY: demo test lint venv install-demo install-dev clean

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip

venv: $(BIN)/python

# the demo scores the shipped PPO agents too, so it needs the train extra (torch pinned first)
install-demo: venv
	$(BIN)/pip install -q "torch==2.13.0"
	$(BIN)/pip install -q -e ".[plot,train]"

# torch is pinned first to 2.13.0, the CPU build the project is tested with, so that the
# train extra's unpinned torch does not resolve to another (CUDA) build
install-dev: venv
	$(BIN)/pip install -q "torch==2.13.0"
	$(BIN)/pip install -q -e ".[dev]"

demo: install-demo
	$(BIN)/vision-guidance demo --episodes $(EPISODES) --out results

test: install-dev
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	$(BIN)/mypy
	$(BIN)/python -m pytest -n 2 tests

lint: install-dev
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	$(BIN)/mypy

clean:
	rm -rf results .pytest_cache .ruff_cache
