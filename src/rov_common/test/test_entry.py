# SPDX-License-Identifier: Apache-2.0
"""rov_common.entry: one way for a node's process to start, stop and log.

Real processes: a probe node run by node_main, and the mapping and bridge executables.
SIGINT, SIGTERM and SIGHUP each end a node within 2 s with exit code 0; so does the end of
the process that started it; a node whose clean-up hangs is ended anyway within 2 s; a
node stops within 2 s while its peers still publish to it (issue 20: an orphaned
mapping_node ignored SIGTERM for 16 minutes); Python logging reaches /rosout. A bounded
tool run by tool_main stops the same way with its own exit code; one without ROS exits
128 + the signal.
"""
import signal
import subprocess
import sys
import threading
import time

from geometry_msgs.msg import PointStamped, PoseStamped
import pytest
from rcl_interfaces.msg import Log
import rclpy
from rclpy.node import Node
from rov_common.processes import free_port, Process
from rov_common.qos import SENSOR
from sensor_msgs.msg import Joy

pytestmark = [pytest.mark.e2e, pytest.mark.timeout(120)]
STOP_WITHIN = 2.0
PROBE = '''
import logging, sys, time
from rclpy.node import Node
from rov_common.entry import node_main

class Probe(Node):
    def __init__(self):
        super().__init__('entry_probe')
        self.create_timer(0.2, lambda: logging.getLogger(__name__).info(
            'a line from Python logging'))
        print('probe spinning', flush=True)

    def destroy_node(self):
        if '--hang' in sys.argv:
            while True:  # a clean-up that never ends, busy
                pass
        super().destroy_node()

node_main(lambda opts: Probe(), options=lambda p: p.add_argument('--hang',
          action='store_true'), description='probe')
'''
# A parent that starts the probe as a plain child (no PR_SET_PDEATHSIG: the probe's own
# watch on its parent is what is tested) and then waits to be killed.
PARENT = '''
import subprocess, sys, time
child = subprocess.Popen([sys.executable, sys.argv[1]], stdout=open(sys.argv[2], 'w'),
                         stderr=subprocess.STDOUT)
print(child.pid, flush=True)
time.sleep(600)
'''


def wait_for(predicate, timeout: float) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(0.02)
    return bool(predicate())


def stop_time(proc: subprocess.Popen, sig: int) -> tuple[float, int | None]:
    sent = time.monotonic()
    proc.send_signal(sig)
    try:
        code = proc.wait(10)
    except subprocess.TimeoutExpired:
        code = None
    return time.monotonic() - sent, code


@pytest.fixture
def probe(tmp_path):
    script = tmp_path / 'probe.py'
    script.write_text(PROBE)
    started = []

    def start(*args: str) -> Process:
        proc = Process('probe', [sys.executable, str(script), *args],
                       tmp_path / f'probe{len(started)}.log')
        started.append(proc)
        assert wait_for(lambda: 'probe spinning' in proc.output(), 30), proc.output()
        return proc
    yield start
    for proc in started:
        proc.kill()


@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM, signal.SIGHUP],
                         ids=['SIGINT', 'SIGTERM', 'SIGHUP'])
def test_each_stop_signal_ends_a_node_cleanly_and_at_once(probe, sig):
    proc = probe()
    took, code = stop_time(proc.proc, sig)
    assert code == 0 and took < STOP_WITHIN, (took, code, proc.output())
    assert f'stopping: {sig.name}' in proc.output(), proc.output()
    assert 'Traceback' not in proc.output(), proc.output()


# A bounded tool: its own loop, its own exit code (5 after its loop ended on the stop).
TOOL = '''
import sys, time
import rclpy
from rclpy.node import Node
from rov_common.entry import tool_main

def work(tool):
    node = tool.add(Node('tool_probe'))
    tool.on_stop(lambda: print('on_stop ran', flush=True))
    print('tool working', flush=True)
    while rclpy.ok():
        time.sleep(0.02)
    node.get_name()  # not destroyed yet: tool_main does it after the return
    return 5

def idle(tool):
    print('tool working', flush=True)
    time.sleep(60)
    return 0

sys.exit(tool_main(work if sys.argv[1] == 'ros' else idle, sys.argv[:1],
                   ros=sys.argv[1] == 'ros'))
'''


@pytest.mark.parametrize(('kind', 'sig', 'expected'), [('ros', signal.SIGHUP, 5),
                                                       ('plain', signal.SIGTERM, 143)])
def test_a_tool_stops_at_once_with_its_own_exit_code(tmp_path, kind, sig, expected):
    script = tmp_path / 'tool.py'
    script.write_text(TOOL)
    proc = Process('tool', [sys.executable, str(script), kind], tmp_path / 'tool.log')
    try:
        assert wait_for(lambda: 'tool working' in proc.output(), 30), proc.output()
        took, code = stop_time(proc.proc, sig)
        assert code == expected and took < STOP_WITHIN, (took, code, proc.output())
        assert 'Traceback' not in proc.output(), proc.output()
        if kind == 'ros':
            assert 'on_stop ran' in proc.output() and f'stopping: {sig.name}' in proc.output()
    finally:
        proc.kill()


def test_a_node_whose_clean_up_hangs_still_ends_within_two_seconds(probe):
    proc = probe('--hang')
    took, code = stop_time(proc.proc, signal.SIGTERM)
    assert code == 1 and took < STOP_WITHIN, (took, code, proc.output())
    assert 'before the clean-up: exiting now' in proc.output(), proc.output()
    # Where it hung, for the log's reader: the main thread's stack, down to the clean-up.
    dump = proc.output().split('exiting now', 1)[1]
    assert 'Thread' in dump and 'destroy_node' in dump, proc.output()


def test_a_node_stops_when_the_process_that_started_it_dies(tmp_path):
    (tmp_path / 'probe.py').write_text(PROBE)
    (tmp_path / 'parent.py').write_text(PARENT)
    log = tmp_path / 'probe.log'
    parent = subprocess.Popen([sys.executable, str(tmp_path / 'parent.py'),
                               str(tmp_path / 'probe.py'), str(log)], stdout=subprocess.PIPE,
                              text=True, start_new_session=True)
    child = int(parent.stdout.readline())
    try:
        assert wait_for(lambda: 'probe spinning' in log.read_text(), 30), log.read_text()
        parent.kill()
        parent.wait(10)
        killed = time.monotonic()
        assert wait_for(lambda: not alive(child), 5.0), log.read_text()
        assert time.monotonic() - killed < STOP_WITHIN
        assert 'stopping: the parent process ended' in log.read_text()
    finally:
        if alive(child):
            signal_quietly(child)


def alive(pid: int) -> bool:
    try:
        state = open(f'/proc/{pid}/stat').read().rsplit(')', 1)[1].split()[0]
    except OSError:
        return False
    return state != 'Z'


def signal_quietly(pid: int) -> None:
    import os
    try:
        os.kill(pid, signal.SIGKILL)
    except OSError:
        pass


@pytest.mark.node
def test_python_logging_reaches_rosout(probe, rclpy_init):
    lines: list[str] = []
    node = Node('rosout_listener')
    node.create_subscription(Log, '/rosout', lambda m: lines.append(f'{m.name}: {m.msg}'),
                             100)
    proc = probe()
    try:
        deadline = time.monotonic() + 20
        while time.monotonic() < deadline and not any(
                '__main__: a line from Python logging' in line for line in lines):
            rclpy.spin_once(node, timeout_sec=0.1)
        assert any(line.startswith('entry_probe: __main__: a line from Python logging')
                   for line in lines), (lines[-10:], proc.output())
    finally:
        proc.stop()
        node.destroy_node()


class Peers:
    """What the mapping node's peers publish, at their rates, until stopped."""

    def __init__(self) -> None:
        self.node = Node('peers')
        self.joy = self.node.create_publisher(Joy, 'joy', SENSOR)
        self.head = self.node.create_publisher(PoseStamped, 'head/pose', SENSOR)
        self.depth = self.node.create_publisher(PointStamped, 'depth', SENSOR)
        self.running = True
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def _run(self) -> None:
        while self.running:
            stamp = self.node.get_clock().now().to_msg()
            joy = Joy(axes=[0.3] * 8, buttons=[1] * 12)
            joy.header.stamp = stamp
            self.joy.publish(joy)
            head = PoseStamped()
            head.header.stamp = stamp
            head.pose.orientation.w = 1.0
            self.head.publish(head)
            depth = PointStamped()
            depth.header.stamp = stamp
            depth.point.z = -1.0
            self.depth.publish(depth)
            time.sleep(0.01)

    def close(self) -> None:
        self.running = False
        self.thread.join(5)
        self.node.destroy_node()


def test_the_nodes_stop_within_two_seconds_while_their_peers_publish(ros_process, rclpy_init):
    mapping = ros_process('rov_teleop_mapping', 'mapping_node')
    # A bridge whose vehicle never answers: its link keeps trying.
    bridge = ros_process('rov_mavlink_bridge', 'bridge_node',
                         params={'connection': f'tcp:127.0.0.1:{free_port()}'})
    peers = Peers()
    try:
        assert wait_for(lambda: ': engaged' in mapping.output(), 60), mapping.output()
        assert wait_for(lambda: 'mavlink_bridge' in bridge.output(), 60), bridge.output()
        for proc, sig in ((mapping, signal.SIGTERM), (bridge, signal.SIGINT)):
            took, code = stop_time(proc.proc, sig)
            assert code == 0 and took < STOP_WITHIN, (took, code, proc.output())
    finally:
        peers.close()
