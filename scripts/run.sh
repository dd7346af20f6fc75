#!/usr/bin/env bash
# Set everything up and run the main job (`asteroid-gnc demo`): the shipped "aim" policy (the paper's
# stated goal, task mode aim_point) and "compact" (the paper's site-homing experiment) fly the same
# 500 episodes greedily; one table gives both landing criteria for both, each is printed beside the
# paper's Table 8, and the tables and figures go to reports/demo/. Extra arguments go to
# `asteroid-gnc demo` (--episodes, --seed, --act sample, --out DIR).
set -euo pipefail
cd "$(dirname "$0")/.."
./scripts/setup.sh
exec .venv/bin/asteroid-gnc demo "$@"
