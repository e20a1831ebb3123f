# Quick start: `make demo` (the main laws, the oracle bound and one shipped agent per kind on
# the three missions, 200 episodes each; the paper's figures; a report in results/demo) and
# `make test`. `make demo-full`: every law and every shipped agent on 1000 episodes (long).
PYTHON ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
EPISODES ?= 200
# Every install comes from a lock in requirements/ (`make lock` refreshes them: tools/lock.sh):
# pip itself from requirements/pip.txt, every library and tool from the environment's lock
# (torch 2.13.0, the CPU build, among them), then this package with --no-deps, so nothing
# unpinned enters. NO_DEPS installs the package itself into a venv whose lock is in.
NO_DEPS := --no-deps --no-build-isolation -e .
# The locks install with --no-compile: the modules a run imports are byte-compiled on first
# import instead of every installed file at install time (torch's and Ray's thousands; about
# half of a fresh venv's install time).

.PHONY: demo demo-full test test-pythons test-ray lint lock docs results venv install-demo \
	install-dev clean

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --no-compile -r requirements/pip.txt

venv: $(BIN)/python

# the demo scores the shipped PPO agents too: its lock has the plot and train extras
install-demo: venv
	$(BIN)/pip install -q --no-compile -r requirements/demo.txt
	$(BIN)/pip install -q $(NO_DEPS)

install-dev: venv
	$(BIN)/pip install -q --no-compile -r requirements/dev.txt
	$(BIN)/pip install -q $(NO_DEPS)

# refresh every lock from pyproject.toml's extras (LOCKS="dev demo" for some of them), then
# review the diff and commit requirements/
lock:
	bash tools/lock.sh

# the demo replaces its own earlier output (results/demo); the command alone refuses to
demo: install-demo
	$(BIN)/vision-guidance demo --episodes $(EPISODES) --out results/demo --overwrite

demo-full: install-demo
	$(BIN)/vision-guidance demo --full --episodes 1000 --out results/demo-full --overwrite

# the docs' tables: compute the cells whose sources changed (docs/data/cells), render the
# generated blocks of README.md and docs/ (train/results.py); commit both
results: install-demo
	$(BIN)/vision-guidance results

# the docs site (mkdocs.yml, docs/): the mission pages current, then a strict build
docs: install-dev
	$(BIN)/python docs/_scripts/gen_envs.py --check
	NO_MKDOCS_2_WARNING=1 $(BIN)/mkdocs build --strict

# lint, then the whole suite with the slow end-to-end tests (marked slow) in one run on 2
# workers (-m "not slow" for the main suite alone)
test: install-dev
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	$(BIN)/mypy
	$(BIN)/python -m pytest -n 2 --dist worksteal tests

# the core suite on Python 3.10-3.13, each with a core install (tools/test_pythons.sh;
# PYTHON_VERSIONS="3.12" for one)
test-pythons:
	bash tools/test_pythons.sh

# Ray, RLlib and rl-baselines3-zoo in their own venv (RLlib pins its own gymnasium): the
# sweep's Ray backend against the serial one, one RLlib PPO iteration, a tiny rl_zoo3.train
# run and rl_zoo3.enjoy on an exported agent (tests/test_ray.py, tests/test_zoo.py); on 2
# workers, each file on one
RAY_VENV ?= .venv-ray
test-ray:
	$(PYTHON) -m venv $(RAY_VENV)
	$(RAY_VENV)/bin/python -m pip install -q --no-compile -r requirements/pip.txt
	$(RAY_VENV)/bin/pip install -q --no-compile -r requirements/ray.txt
	$(RAY_VENV)/bin/pip install -q $(NO_DEPS)
	$(RAY_VENV)/bin/python -m pytest -p no:cacheprovider -n 2 --dist loadfile tests/test_ray.py \
		tests/test_zoo.py "tests/test_results.py::test_the_ray_backend_stores_the_serial_records"

lint: install-dev
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	$(BIN)/mypy

clean:
	rm -rf results build .pytest_cache .ruff_cache
