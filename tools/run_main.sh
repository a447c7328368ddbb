#!/usr/bin/env bash
# Set up .venv and run the main job: a headless simulated-participant study (human-only block,
# identification, HVROC synthesis, two assisted blocks, questionnaires, report). Extra arguments
# go to `hvroc study` (`--transport dds` runs the blocks over the DDS graph, one process per node,
# instead of the in-process transport, which records the same bags faster). Its DDS domain and
# discovery are set for `--transport dds`: its own domain, localhost only.
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
bash "$root/tools/setup_venv.sh"
cd "$root"
export ROS_DOMAIN_ID=${ROS_DOMAIN_ID:-$((RANDOM % 100 + 1))}
export ROS_AUTOMATIC_DISCOVERY_RANGE=${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}
out=${HVROC_OUT:-out/study}
.venv/bin/hvroc study --participant P01 --sim-human --out "$out" --transport inprocess "$@"
