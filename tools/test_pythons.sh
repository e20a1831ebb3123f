#!/usr/bin/env bash
# The core test suite on every supported Python (``make test-pythons``): for each version a
# virtual environment .venv-pyX.Y with a core install (the package and its test extra, no
# plot or train extra, from requirements/core-pyX.Y.txt), then the main suite (not the tests
# marked slow), whose tests of a missing extra are skipped with the reason (tests/extras.py).
# Versions: PYTHON_VERSIONS (default 3.10 3.11 3.12 3.13), each found as a working pythonX.Y
# on PATH or in pyenv's versions; a version not found fails. SHARDED=1 (CI, where the main
# Python runs the whole suite in make test): the K versions share the suite's tests, each test
# on one of them (VG_TEST_SHARD, tests/conftest.py), so every core test runs once.
set -euo pipefail
cd "$(dirname "$0")/.."
versions=${PYTHON_VERSIONS:-"3.10 3.11 3.12 3.13"}
sharded=${SHARDED:-0}
source tools/find_python.sh
read -r -a all_versions <<< "$versions"
count=${#all_versions[@]}
index=0
for v in $versions; do
    py=$(find_python "$v")
    if [ -z "$py" ]; then
        echo "test-pythons: Python $v not found (neither python$v on PATH nor in pyenv)" >&2
        exit 1
    fi
    venv=".venv-py$v"
    [ -x "$venv/bin/python" ] || "$py" -m venv "$venv"
    # the version's lock (make lock; --no-compile as in the Makefile), then the package
    # itself without dependencies
    "$venv/bin/python" -m pip install -q --no-compile -r requirements/pip.txt
    "$venv/bin/pip" install -q --no-compile -r "requirements/core-py$v.txt"
    "$venv/bin/pip" install -q --no-deps --no-build-isolation -e .
    echo "== Python $("$venv/bin/python" -c 'import platform; print(platform.python_version())'): core install"
    start=$SECONDS
    # the main suite (the slow end-to-end tests run once, on the main Python, in make test);
    # sharded, this version's share of the tests (tests/conftest.py: by a hash of each
    # test's id)
    shard=""
    if [ "$sharded" = 1 ]; then
        shard="$index/$count"
        echo "== Python $v: shard $((index + 1)) of $count"
    fi
    VG_TEST_SHARD="$shard" "$venv/bin/python" -m pytest -n 2 --dist worksteal -m "not slow" tests
    echo "== Python $v: suite passed in $((SECONDS - start)) s"
    index=$((index + 1))
done
