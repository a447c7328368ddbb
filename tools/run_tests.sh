#!/usr/bin/env bash
# Set up .venv and run the whole test suite (lint first). Extra arguments go to pytest.
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
bash "$root/tools/setup_venv.sh"
cd "$root"
.venv/bin/ruff check .
.venv/bin/python -m pytest "$@"
