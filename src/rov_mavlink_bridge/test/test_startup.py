# SPDX-License-Identifier: Apache-2.0
"""bridge_node refuses a bad start: one stderr line naming parameter, value and rule."""
import subprocess

import pytest
from rov_common.processes import executable, program_lines

pytestmark = pytest.mark.e2e

CASES = [
    (['-p', 'control_rate:=-5.0'], 'control_rate=-5.0: must be in [1, 100] Hz'),
    (['-p', 'control_rate:=fast'], "control_rate='fast': must be of type float"),
    (['-p', 'pilot_timeout:=9.0'], 'pilot_timeout=9.0: must be in [0.1, 3] s'),
    (['-p', 'pilot_timeout:=0.3', '-p', 'control_rate:=2.0'],
     'pilot_timeout=0.3 s must exceed 1.5/control_rate=0.75 s'),
    # One keepalive lost on a thin link must not fire the vehicle's failsafe.
    (['-p', 'suppress_unchanged:=true', '-p', 'keepalive_period:=1.4', '-p',
      'control_rate:=5.0', '-p', 'pilot_timeout:=3.0'],
     'pilot_timeout=3 s must exceed 2 x keepalive_period + 1/control_rate=3 s'),
    (['-p', 'connection:=carrier-pigeon:1'], "connection='carrier-pigeon:1'"),
    (['-p', 'depth_source:=sonar'], "depth_source='sonar': must be one of"),
    (['-p', "stream_rates:=['FOO:1']"], 'unknown MAVLink message'),
    (['--params-file', '/nonexistent.yaml'], 'cannot read parameter file /nonexistent.yaml'),
]


@pytest.mark.parametrize(('ros_args', 'expected'), CASES)
def test_bad_start_is_one_line_and_a_non_zero_exit(ros_args, expected):
    run = subprocess.run([executable('rov_mavlink_bridge', 'bridge_node'), '--ros-args',
                          *ros_args], capture_output=True, text=True, timeout=60)
    lines = program_lines(run.stderr)
    assert run.returncode != 0
    assert len(lines) == 1, run.stderr
    assert expected in lines[0]
    assert 'Traceback' not in run.stderr + run.stdout
