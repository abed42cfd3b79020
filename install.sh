#!/usr/bin/env bash
# Creates ./.venv with Python >= 3.12 and installs pmaf-drake into it (editable).
#   bash install.sh          # the package
#   bash install.sh --test   # the package and the test tools
set -euo pipefail
cd "$(dirname "$0")"

find_python() {
  local c
  for c in python3.13 python3.12 python3; do
    if command -v "$c" >/dev/null 2>&1 && "$c" -c 'import sys; sys.exit(sys.version_info < (3, 12))' 2>/dev/null; then
      command -v "$c"; return 0
    fi
  done
  # pyenv keeps other versions out of PATH unless selected: look there too.
  local root="${PYENV_ROOT:-$HOME/.pyenv}"
  for c in "$root"/versions/3.1[2-9]*/bin/python3; do
    if [ -x "$c" ] && "$c" -c 'import sys; sys.exit(sys.version_info < (3, 12))' 2>/dev/null; then
      echo "$c"; return 0
    fi
  done
  return 1
}

if [ ! -x .venv/bin/python ]; then
  PY="$(find_python)" || { echo "install.sh: Python >= 3.12 not found (drake 1.58 needs it)" >&2; exit 1; }
  echo "install.sh: creating .venv with $PY"
  "$PY" -m venv .venv
fi
.venv/bin/python -m pip install --quiet --upgrade pip
if [ "${1:-}" = "--test" ]; then
  .venv/bin/python -m pip install --quiet -e ".[test]"
else
  .venv/bin/python -m pip install --quiet -e .
fi
# Compile the numba kernels now, into their caches: the first run is then as fast as the later ones.
echo "install.sh: compiling the kernels (about a minute, once)"
.venv/bin/python -m pmaf_drake.warm | sed 's/^/install.sh: /'
echo "install.sh: done (.venv/bin/python)"
