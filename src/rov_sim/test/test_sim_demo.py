# SPDX-License-Identifier: Apache-2.0
"""sim_demo end to end: the scripted GCS delivers the object and writes its figures."""
import json
import subprocess

import pytest
from rov_common.processes import executable

pytestmark = pytest.mark.e2e


def test_sim_demo_delivers_the_object_and_writes_plot_and_summary(tmp_path):
    exe = executable('rov_sim', 'sim_demo')
    out = subprocess.run([exe, '--speed', '10', '--out', str(tmp_path)], capture_output=True,
                         text=True, timeout=180)
    assert out.returncode == 0, out.stdout + out.stderr
    assert 'grasped True, delivered True' in out.stdout
    summary = json.loads((tmp_path / 'summary.json').read_text())
    assert summary['completed'] and summary['object_grasped'] and summary['object_delivered']
    assert summary['max_depth_m'] > 9.5 and summary['distance_m'] > 8.0
    zone = (0.0, 4.0)
    final = summary['object_final']
    assert ((final[0] - zone[0]) ** 2 + (final[1] - zone[1]) ** 2) ** 0.5 < 0.75
    png = (tmp_path / 'sim_demo.png').read_bytes()
    assert png[:8] == b'\x89PNG\r\n\x1a\n' and len(png) > 20000
