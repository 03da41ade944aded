# SPDX-License-Identifier: Apache-2.0
"""sim_demo --speed 0 ("as fast as possible"): paced to the pilot, it still delivers."""
import json
import subprocess

import pytest
from rov_common.processes import executable

pytestmark = pytest.mark.e2e


def test_sim_demo_as_fast_as_possible_delivers_the_object(tmp_path):
    exe = executable('rov_sim', 'sim_demo')
    out = subprocess.run([exe, '--speed', '0', '--out', str(tmp_path)], capture_output=True,
                         text=True, timeout=180)
    assert out.returncode == 0, out.stdout + out.stderr
    assert 'grasped True, delivered True' in out.stdout
    summary = json.loads((tmp_path / 'summary.json').read_text())
    assert summary['completed'] and summary['object_delivered']
    paced = summary['paced_speed']
    assert 1.0 <= paced['min'] <= paced['max'] <= 40.0
    # Faster than the wall clock (the point of --speed 0), however loaded the machine.
    assert summary['sim_duration_s'] > summary['wall_s']


def test_sim_demo_refuses_a_negative_speed(tmp_path):
    out = subprocess.run([executable('rov_sim', 'sim_demo'), '--speed', '-1', '--out',
                          str(tmp_path)], capture_output=True, text=True, timeout=60)
    assert out.returncode == 2 and '--speed must be 0' in out.stderr
    assert 'Traceback' not in out.stderr
