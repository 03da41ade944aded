#!/usr/bin/env bash
# SPDX-License-Identifier: Apache-2.0
# The main job: set up (or reuse) the environment, build, and run the teleoperation demo on
# its embedded default. Arguments go to the demo (./run.sh --help lists them).
set -eo pipefail
cd "$(dirname "$0")"
. tools/env.sh
exec tools/ros2run rov_teleop_bringup teleop_demo "$@"
