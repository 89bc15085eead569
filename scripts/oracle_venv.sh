#!/usr/bin/env bash
# Creates (or reuses) a Python virtual environment holding test oracles from PyPI: independent
# implementations the tests compare the project against (the arm vendor's SDK, a DDS stack, a
# QP solver). Test oracles only, never part of the product.
#
# usage: oracle_venv.sh VENV_DIR REQUIREMENT...    prints the venv's python on success
set -euo pipefail

venv="${1:?usage: oracle_venv.sh VENV_DIR REQUIREMENT...}"
shift
[ "$#" -gt 0 ] || { echo "oracle_venv.sh: no requirement given" >&2; exit 2; }
python="${PYTHON:-python3}"

mkdir -p "$(dirname "$venv")"
# Parallel test runs share the venv: one installs, the others wait.
exec 9>"$venv.lock"
flock 9

if ! command -v "$python" >/dev/null 2>&1; then
    echo "oracle_venv.sh: no '$python' on PATH: a Python 3 (>= 3.8) is needed for the oracles $*" >&2
    exit 2
fi
stamp="$venv/.installed-$(echo "$*" | tr ' =<>' '_-__')"
if [ ! -f "$stamp" ]; then
    rm -rf "$venv"
    if ! "$python" -m venv "$venv" >&2; then
        echo "oracle_venv.sh: '$python -m venv' failed (Debian: apt-get install python3-venv)" >&2
        exit 2
    fi
    if ! "$venv/bin/python" -m pip install --quiet --disable-pip-version-check "$@" >&2; then
        echo "oracle_venv.sh: pip could not install $* from PyPI" >&2
        exit 2
    fi
    touch "$stamp"
fi
echo "$venv/bin/python"
