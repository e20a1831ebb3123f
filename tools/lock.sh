#!/usr/bin/env bash
# `make lock`: refresh the lock files in requirements/, one per environment the Makefile builds.
# Each is the `pip freeze --all` of a fresh venv into which pip (requirements/pip.txt), a
# setuptools for the editable build, torch (where the environment trains) and the package with
# its pyproject extras were installed unpinned, so the lock is what the resolver picks today
# from pyproject.toml. The Makefile installs with `pip install -r LOCK` and then the package
# itself with `--no-deps --no-build-isolation`, so nothing unpinned enters.
#   dev.txt          make test / make lint (.[dev], Python 3.11, torch 2.13.0 CPU)
#   demo.txt         make demo (.[plot,train]); resolved under dev.txt's versions, a subset
#   ray.txt          make test-ray (.[ray,rllib,zoo,test])
#   core-py3.X.txt   make test-pythons (.[test], no torch), one per Python version
# LOCKS="dev demo" limits the refresh to those names.
set -euo pipefail
cd "$(dirname "$0")/.."
root=$PWD
torch="torch==2.13.0"  # the CPU build (tests/test_packaging.py checks the pin)
setuptools="setuptools>=77"
locks=${LOCKS:-"dev demo ray core-py3.10 core-py3.11 core-py3.12 core-py3.13"}
main_python=${PYTHON:-python3}

source tools/find_python.sh

python_of() {  # the interpreter of version $1, or fail naming it
    local py
    py=$(find_python "$1")
    if [ -z "$py" ]; then echo "lock: Python $1 not found" >&2; exit 1; fi
    echo "$py"
}

lock_env() {  # lock_env NAME PYTHON EXTRAS WITH_TORCH [CONSTRAINTS]
    local name=$1 py=$2 extras=$3 with_torch=$4 constraints=${5:-} tmp out
    tmp=$(mktemp -d)
    out="requirements/$name.txt"
    echo "lock: $name ($("$py" -c 'import platform; print(platform.python_version())'), .[$extras])"
    "$py" -m venv "$tmp/venv"
    local pip="$tmp/venv/bin/pip"
    "$pip" install -q -r requirements/pip.txt
    local c=()
    if [ -n "$constraints" ]; then c=(-c "$constraints"); fi
    "$pip" install -q "${c[@]}" "$setuptools"
    if [ "$with_torch" = 1 ]; then "$pip" install -q "${c[@]}" "$torch"; fi
    "$pip" install -q "${c[@]}" -e "$root[$extras]"
    {
        echo "# $name: made by \`make lock\` (tools/lock.sh) on Python" \
            "$("$py" -c 'import platform; print(platform.python_version())'), from pyproject's .[$extras]"
        echo "# install: pip install -r requirements/pip.txt; pip install -r $out;"
        echo "#          pip install --no-deps --no-build-isolation -e ."
        "$tmp/venv/bin/pip" freeze --all --exclude-editable | grep -v -E '^pip==' | LC_ALL=C sort -f
    } >"$out.tmp"
    mv "$out.tmp" "$out"
    rm -rf "$tmp"
}

for name in $locks; do
    case $name in
        dev) lock_env dev "$main_python" dev 1 ;;
        demo) lock_env demo "$main_python" plot,train 1 requirements/dev.txt ;;
        ray) lock_env ray "$main_python" ray,rllib,zoo,test 1 ;;
        core-py*) lock_env "$name" "$(python_of "${name#core-py}")" test 0 ;;
        *) echo "lock: unknown lock $name" >&2; exit 1 ;;
    esac
done
