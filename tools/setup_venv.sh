#!/usr/bin/env bash
# Create (or reuse) .venv with the pinned requirements and the package in editable mode.
# Re-installs only when requirements.txt or setup.py changed since the last run.
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
venv="$root/.venv"
python=${PYTHON:-python3.11}
command -v "$python" >/dev/null 2>&1 || python=python3
stamp="$venv/.hvroc-installed"
want=$(cat "$root/requirements.txt" "$root/setup.py" | sha256sum | cut -d' ' -f1)
if [ -f "$stamp" ] && [ "$(cat "$stamp")" = "$want" ]; then
  exit 0
fi
[ -x "$venv/bin/python" ] || "$python" -m venv "$venv"
"$venv/bin/python" -m pip install --quiet --upgrade pip 2>/dev/null || true
"$venv/bin/python" -m pip install --quiet -r "$root/requirements.txt"
"$venv/bin/python" -m pip install --quiet --no-deps -e "$root"
echo "$want" > "$stamp"
