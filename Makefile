# Quick start: `make demo` (every law, the bound and the agents on the three missions; the
# paper's figures; EPISODES=100 for a quick look) and `make test`.
PYTHON ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
EPISODES ?= 1000
# Every install comes from a lock in requirements/ (`make lock` refreshes them: tools/lock.sh):
# pip itself from requirements/pip.txt, every library and tool from the environment's lock
# (torch 2.13.0, the CPU build, among them), then this package with --no-deps, so nothing
# unpinned enters. NO_DEPS installs the package itself into a venv whose lock is in.
NO_DEPS := --no-deps --no-build-isolation -e .

.PHONY: demo test test-fast test-slow test-pythons test-ray lint lock venv install-demo \
	install-dev clean

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q -r requirements/pip.txt

venv: $(BIN)/python

# the demo scores the shipped PPO agents too, so it needs the train extra (torch pinned first)
install-demo: venv
	$(BIN)/pip install -q -r requirements/demo.txt
	$(BIN)/pip install -q $(NO_DEPS)

install-dev: venv
	$(BIN)/pip install -q -r requirements/dev.txt
	$(BIN)/pip install -q $(NO_DEPS)

# refresh every lock from pyproject.toml's extras (LOCKS="dev demo" for some of them), then
# review the diff and commit requirements/
lock:
	bash tools/lock.sh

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
	$(RAY_VENV)/bin/python -m pip install -q -r requirements/pip.txt
	$(RAY_VENV)/bin/pip install -q -r requirements/ray.txt
	$(RAY_VENV)/bin/pip install -q $(NO_DEPS)
	$(RAY_VENV)/bin/python -m pytest -p no:cacheprovider tests/test_ray.py tests/test_zoo.py \
		tests/test_sweep.py

lint: install-dev
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	$(BIN)/mypy

clean:
	rm -rf results .pytest_cache .ruff_cache
