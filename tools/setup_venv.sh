#!/usr/bin/env bash
# Create (or reuse) .venv with the pinned requirements and the package in editable mode.
# Re-installs only when requirements.txt or setup.py changed since the last run.
# The ROS 2 Jazzy wheels on PyPI exist for Python 3.11 to 3.13 (Ubuntu 24.04 ships 3.12): a new
# .venv is made with $PYTHON if set, else the first of python3.12, python3.11, python3.13 and
# python3 that runs and is one of those versions.
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
venv="$root/.venv"
stamp="$venv/.hvroc-installed"
UV_VERSION=0.13.15

supported() {  # a name runs (pyenv shims exist for versions not installed) and is 3.11 .. 3.13
  "$1" -c 'import sys; sys.exit(not (3, 11) <= sys.version_info[:2] <= (3, 13))' >/dev/null 2>&1
}

if [ -x "$venv/bin/python" ]; then
  if ! supported "$venv/bin/python"; then
    echo "setup_venv: $venv has Python $("$venv/bin/python" -c 'import platform; print(platform.python_version())'), not 3.11 to 3.13: remove it to make a new one" >&2
    exit 1
  fi
else
  if [ -n "${PYTHON:-}" ]; then
    candidates=("$PYTHON")
  else
    candidates=(python3.12 python3.11 python3.13 python3)
  fi
  python=
  for candidate in "${candidates[@]}"; do
    if supported "$candidate"; then
      python=$candidate
      break
    fi
  done
  if [ -z "$python" ]; then
    echo "setup_venv: no Python 3.11 to 3.13 found (tried ${candidates[*]}); set PYTHON to one" >&2
    exit 1
  fi
fi

want=$(cat "$root/requirements.txt" "$root/setup.py" | sha256sum | cut -d' ' -f1)
if [ ! -f "$stamp" ] || [ "$(cat "$stamp")" != "$want" ]; then
  [ -x "$venv/bin/python" ] || "$python" -m venv "$venv"
  # uv installs the same pinned versions as pip, several times faster (it downloads and unpacks
  # in parallel), with the bytecode compiled as pip does. It reads the index from pypi.org or
  # UV_INDEX_URL, not from pip's configuration: where it cannot install, pip does.
  if "$venv/bin/python" -m pip install --quiet "uv==$UV_VERSION" 2>/dev/null \
      && "$venv/bin/uv" pip install --quiet --python "$venv/bin/python" --compile-bytecode \
        -r "$root/requirements.txt" \
      && "$venv/bin/uv" pip install --quiet --python "$venv/bin/python" --no-deps -e "$root"; then
    :
  else
    echo "setup_venv: uv could not install the requirements; installing them with pip" >&2
    "$venv/bin/python" -m pip install --quiet --upgrade pip 2>/dev/null || true
    "$venv/bin/python" -m pip install --quiet -r "$root/requirements.txt"
    "$venv/bin/python" -m pip install --quiet --no-deps -e "$root"
  fi
  echo "$want" > "$stamp"
fi
# The package's bytecode, compiled once (only changed files): with PYTHONDONTWRITEBYTECODE set,
# as on our CI machines, every node process would otherwise compile the modules it imports again.
"$venv/bin/python" -m compileall -q "$root/hvroc_ros" >/dev/null
