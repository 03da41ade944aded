# SPDX-License-Identifier: Apache-2.0
"""MAVProxy, a real ground station, connects to sim_server, sees a submarine and arms it."""
import shutil
import subprocess
import sys
import threading
import time

import pytest
from rov_sim.gcs import Gcs, mavutil

pytestmark = pytest.mark.e2e


def test_mavproxy_sees_a_submarine_and_arms_it(ros_process, free_port, tmp_path):
    port = free_port('tcp')
    # MAVProxy sends no MANUAL_CONTROL: without it the pilot input failsafe would disarm
    # the vehicle 3 s after boot, as it does on a real ArduSub (SITL compiles it out).
    settings = tmp_path / 'sim.yaml'
    settings.write_text('fs_pilot_input: 0\n')
    sim = ros_process('rov_sim', 'sim_server', '--tcp-port', str(port), '--speed', '1',
                      '--config', str(settings))
    deadline = time.monotonic() + 30
    while 'sim ready' not in sim.output():
        assert sim.alive() and time.monotonic() < deadline, sim.output()
        time.sleep(0.05)
    exe = shutil.which('mavproxy.py') or str(sys.prefix) + '/bin/mavproxy.py'
    proc = subprocess.Popen(
        [exe, '--master', f'tcp:127.0.0.1:{port}', '--source-system', '255',
         '--state-basedir', str(tmp_path), '--logfile', str(tmp_path / 'mav.tlog')],
        cwd=tmp_path, stdin=subprocess.PIPE, stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT, text=True)
    lines: list[str] = []
    reader = threading.Thread(target=lambda: lines.extend(iter(proc.stdout.readline, '')),
                              daemon=True)
    reader.start()

    def wait_for(text, timeout=60.0):
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if any(text in line for line in list(lines)):
                return True
            time.sleep(0.05)
        return False

    def say(command):
        proc.stdin.write(command + '\n')
        proc.stdin.flush()

    observer = None
    try:
        assert wait_for('Detected vehicle 1:1'), ''.join(lines)
        assert wait_for('Mode MANUAL'), ''.join(lines)  # ArduSub mode names: a submarine
        say('arm throttle')
        assert wait_for('COMPONENT_ARM_DISARM: ACCEPTED'), ''.join(lines)
        assert wait_for('ARMED'), ''.join(lines)
        say('mode ALT_HOLD')
        assert wait_for('Mode ALT_HOLD'), ''.join(lines)
        # A second client on the same port sees the vehicle MAVProxy armed.
        observer = Gcs(f'tcp:127.0.0.1:{port}')
        assert observer.wait(lambda: observer.armed()
                             and observer.get('HEARTBEAT').custom_mode == 2, 20), \
            (str(observer.get('HEARTBEAT')), observer.texts, ''.join(lines)[-3000:], sim.output())
        assert observer.get('HEARTBEAT').type == mavutil.mavlink.MAV_TYPE_SUBMARINE
    finally:
        if observer is not None:
            observer.close()
        if proc.poll() is None:
            # 'exit' alone (MAVProxy's requireexit setting is off) left it running until
            # the kill 10 s later. SIGTERM sets its stop event (quit_handler) and the
            # closed input frees the input loop blocked on it: it ends in about 0.5 s.
            say('exit')
            proc.stdin.close()
            proc.terminate()
            try:
                proc.wait(10)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
