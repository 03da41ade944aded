#!/usr/bin/env bash
# SPDX-License-Identifier: Apache-2.0
# The whole test suite: set up (or reuse) the environment, build, lint, type-check the
# ROS-free cores, run every test.
# Extra arguments go to pytest, e.g. ./test.sh -k bridge -x
set -eo pipefail
cd "$(dirname "$0")"
. tools/env.sh
echo '[test] ruff check'
ruff check .
echo '[test] mypy (the ROS-free cores that mypy.ini lists)'
python -m mypy
# Shared-memory files that Fast DDS participants left when they were killed (the suite
# kills main jobs on purpose; so does a crash): Fast DDS's own cleaner removes only those
# no live process holds, so a run starts as on a fresh machine.
if command -v fastdds >/dev/null; then
    echo "[test] fastdds shm clean: $(fastdds shm clean 2>&1 | tr '\n' ' ')"
fi
echo '[test] pytest'
# The root conftest.py gives `-n auto` its workers: four for the whole suite (one process
# with ROV_TEST_PARALLEL=0), two for `-m unit`, none for other narrowed runs.
set -- -n auto --dist loadfile "$@"
python -m pytest "$@"
