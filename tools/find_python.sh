# find_python VERSION: print a working interpreter of that version (pythonX.Y on PATH, else
# the newest pyenv build of it), or nothing. Sourced by tools/test_pythons.sh and tools/lock.sh.
find_python() {
    local v=$1 py full
    if py=$(command -v "python$v") && "$py" -c "" 2>/dev/null; then
        echo "$py"
        return
    fi
    if command -v pyenv >/dev/null 2>&1; then
        full=$(pyenv versions --bare 2>/dev/null | grep -E "^${v//./\\.}\.[0-9]+$" | sort -V | tail -1)
        if [ -n "$full" ] && [ -x "$(pyenv root)/versions/$full/bin/python" ]; then
            echo "$(pyenv root)/versions/$full/bin/python"
        fi
    fi
}
