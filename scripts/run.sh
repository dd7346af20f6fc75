#!/usr/bin/env bash
# Set everything up and run the main job: the shipped "paper" policy flies a 500-episode Monte Carlo
# of preset "paper"; its results table is printed beside the paper's and figures go to reports/demo/.
# Extra arguments go to `asteroid-gnc demo`.
set -euo pipefail
cd "$(dirname "$0")/.."
./scripts/setup.sh
exec .venv/bin/asteroid-gnc demo "$@"
