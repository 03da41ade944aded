#!/usr/bin/env bash
# The whole test suite: set up (or reuse) the environment, build, lint, run every test.
# Extra arguments go to pytest, e.g. ./test.sh -k bridge -x
set -eo pipefail
cd "$(dirname "$0")"
. tools/env.sh
echo '[test] ruff check'
ruff check .
echo '[test] pytest'
python -m pytest -n auto --dist loadfile "$@"
