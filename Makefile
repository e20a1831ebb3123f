# Quick start: `make demo` (every law, the bound and the agents on the three missions; the
# paper's figures; EPISODES=100 for a quick look) and `make test`.
PYTHON ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
EPISODES ?= 1000
# the torch version the project is tested with: the same pin as pyproject.toml's train extra
# (tests/test_packaging.py checks it), installed first on its own; where the configured package
# index offers a CPU build of it (as on the test machine) that is the build installed
TORCH := torch==2.13.0

.PHONY: demo test test-pythons test-ray lint venv install-demo install-dev clean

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

# Ray, RLlib and rl-baselines3-zoo in their own venv (RLlib pins its own gymnasium): the
# sweep's Ray backend against the serial one, one RLlib PPO iteration, a tiny rl_zoo3.train
# run and rl_zoo3.enjoy on an exported agent (tests/test_ray.py, tests/test_zoo.py)
RAY_VENV ?= .venv-ray
test-ray:
	$(PYTHON) -m venv $(RAY_VENV)
	$(RAY_VENV)/bin/python -m pip install -q --upgrade pip
	$(RAY_VENV)/bin/pip install -q "$(TORCH)"
	$(RAY_VENV)/bin/pip install -q -e ".[ray,rllib,zoo,test]"
	$(RAY_VENV)/bin/python -m pytest -p no:cacheprovider tests/test_ray.py tests/test_zoo.py \
		tests/test_sweep.py

lint: install-dev
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	$(BIN)/mypy

clean:
	rm -rf results .pytest_cache .ruff_cache
