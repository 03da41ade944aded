#!/usr/bin/env bash
# The whole test suite: set up (or reuse) the environment, build, lint, run every test.
# Extra arguments go to pytest, e.g. ./test.sh -k bridge -x
set -eo pipefail
cd "$(dirname "$0")"
. tools/env.sh
echo '[test] ruff check'
ruff check .
echo '[test] pytest'
# ROV_TEST_PARALLEL=1: three xdist workers (about 9 min from a fresh clone instead of 21);
# not the default yet, since under that load the golden comparisons and other timing
# checks were seen to flake (docs/benchmarks.md, "In parallel").
if [ "${ROV_TEST_PARALLEL:-0}" = 1 ]; then
    set -- -n auto --dist loadfile "$@"
fi
python -m pytest "$@"
