#!/usr/bin/env bash
# Set everything up, check lint and format (ruff, configured in pyproject.toml), and run the test
# suite on every core (pytest-xdist; ASTEROID_GNC_TEST_CACHE=DIR adds a persistent XLA cache, see
# tests/conftest.py). Extra arguments go to pytest (e.g. -n 0, -k name).
set -euo pipefail
cd "$(dirname "$0")/.."
./scripts/setup.sh test
.venv/bin/ruff check src tests bench scripts
.venv/bin/ruff format --check src tests bench scripts
# a 256 MB main-thread stack: the largest test (a two-stage recipe run with validation) has ended its
# process with SIGSEGV inside XLA, twice in many runs, on the default 8 MB; XLA's compiler passes recurse
# over deep expression graphs (the exact hull-contact test makes them deeper), so the stack is the first
# suspect. Not proven: if a crash recurs, it is not this.
ulimit -s 262144 2>/dev/null || true
exec .venv/bin/python -m pytest -n "${TEST_WORKERS:-2}" --durations=15 tests "$@"
