#!/usr/bin/env bash
# Set everything up and run the main job: a batched Monte Carlo of preset "paper" (default policy),
# printing the paper's results table. Extra arguments go to `asteroid-gnc evaluate`.
set -euo pipefail
cd "$(dirname "$0")/.."
./scripts/setup.sh
exec .venv/bin/asteroid-gnc evaluate "$@"
