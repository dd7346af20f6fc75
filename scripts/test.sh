#!/usr/bin/env bash
# Set everything up, check lint and format (ruff, configured in pyproject.toml), and run the test
# suite on every core (pytest-xdist).
#
#   ./scripts/test.sh          the quick tier: every test not marked long (~8 min on 2 cores)
#   ./scripts/test.sh --all    both tiers, as CI runs it (.ci/run)
#   ./scripts/test.sh --long   the long tier alone (tests/conftest.py LONG says what and why)
#
# --all / --long come first; the other arguments go to pytest (e.g. -n 0, -k name).
#
# The test processes (the xdist workers and the CLI subprocesses some tests start) share one
# persistent XLA compilation cache, so a program that several tests build is compiled once per run:
# a fresh folder for this run, removed at the end, unless ASTEROID_GNC_TEST_CACHE names one to keep
# (a rerun with a kept cache is faster still). See tests/conftest.py.
set -euo pipefail
cd "$(dirname "$0")/.."
tier=(-m "not long")
case "${1:-}" in
  --all) tier=(); shift ;;
  --long) tier=(-m long); shift ;;
esac
./scripts/setup.sh test
.venv/bin/ruff check src tests bench scripts examples
.venv/bin/ruff format --check src tests bench scripts examples
if [ -z "${ASTEROID_GNC_TEST_CACHE:-}" ]; then
  ASTEROID_GNC_TEST_CACHE="$(mktemp -d -t asteroid-gnc-xla-XXXXXX)"
  trap 'rm -rf "$ASTEROID_GNC_TEST_CACHE"' EXIT
fi
export ASTEROID_GNC_TEST_CACHE
.venv/bin/python -m pytest -n "${TEST_WORKERS:-2}" --durations=15 ${tier[@]+"${tier[@]}"} tests "$@"
