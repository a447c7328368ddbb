#!/usr/bin/env bash
# Set up .venv and run the main job. Extra arguments go to the main job.
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
bash "$root/tools/setup_venv.sh"
cd "$root"
out=${HVROC_OUT:-out}
mkdir -p "$out"
.venv/bin/hvroc simulate --json "$out/simulate_human.json" "$@"
.venv/bin/hvroc simulate "$@"
