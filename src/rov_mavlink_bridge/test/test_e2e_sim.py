# SPDX-License-Identifier: Apache-2.0
"""End to end: rov_sim's sim_server and bridge_node as real processes, real TCP, real DDS.

The test node publishes the mapping node's commands and reads what the bridge reports
from the simulator's telemetry.
"""
import hashlib
import math
import re
import signal
import socket
import subprocess
import time

from diagnostic_msgs.msg import DiagnosticStatus
from geometry_msgs.msg import PointStamped, TwistStamped
from nav_msgs.msg import Odometry
from pymavlink.dialects.v20 import ardupilotmega as mavlink
import pytest
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import qos_profile_sensor_data
from rov_common.qos import LATCHED
from sensor_msgs.msg import Imu, JointState
from std_srvs.srv import SetBool, Trigger

pytestmark = pytest.mark.e2e

KEY_HEX = hashlib.sha256(b'rov teleop').hexdigest()


def yaw(q) -> float:
    return math.atan2(2 * (q.w * q.z + q.x * q.y), 1 - 2 * (q.y * q.y + q.z * q.z))


class Operator:
    """The test's ROS side: publishes commands, keeps the newest telemetry."""

    def __init__(self, node: Node) -> None:
        self.node = node
        self.executor = SingleThreadedExecutor()
        self.executor.add_node(node)
        self.latest: dict[str, object] = {}
        self.counts: dict[str, int] = {}
        self.vel = node.create_publisher(TwistStamped, 'cmd_vel', 10)
        self.depth = node.create_publisher(PointStamped, 'cmd_depth', 10)
        self.tilt = node.create_publisher(JointState, 'cmd_camera_tilt', 10)
        self.grip = node.create_publisher(JointState, 'cmd_gripper', 10)
        # vehicle/state is latched and published on change: subscribe latched too, or a
        # subscriber that matched late never hears the state until it next changes.
        for kind, topic, qos in ((DiagnosticStatus, 'vehicle/state', LATCHED),
                                 (Odometry, 'odom', qos_profile_sensor_data),
                                 (Imu, 'imu/data', qos_profile_sensor_data),
                                 (PointStamped, 'depth', qos_profile_sensor_data),
                                 (JointState, 'joint_states', qos_profile_sensor_data)):
            node.create_subscription(kind, topic, lambda m, t=topic: self._keep(t, m), qos)
        self.arm_client = node.create_client(SetBool, 'mavlink_bridge/arm')
        self.modes = {m: node.create_client(Trigger, f'mavlink_bridge/set_mode/{m}')
                      for m in ('manual', 'alt_hold')}

    def _keep(self, topic: str, msg) -> None:
        self.latest[topic] = msg
        self.counts[topic] = self.counts.get(topic, 0) + 1
        if topic == 'joint_states':
            for name, pos in zip(msg.name, msg.position, strict=True):
                self.latest[f'joint/{name}'] = pos

    def state(self) -> dict[str, str]:
        msg = self.latest.get('vehicle/state')
        return {v.key: v.value for v in msg.values} if msg else {}

    def spin_until(self, predicate, timeout: float, publish=None, rate: float = 20.0) -> bool:
        deadline = time.monotonic() + timeout
        next_pub = 0.0
        while time.monotonic() < deadline:
            if publish is not None and time.monotonic() >= next_pub:
                publish()
                next_pub = time.monotonic() + 1.0 / rate
            self.executor.spin_once(timeout_sec=0.01)
            if predicate():
                return True
        return predicate()

    def drive(self, vx: float = 0.0, wz: float = 0.0) -> None:
        msg = TwistStamped()
        msg.header.stamp = self.node.get_clock().now().to_msg()
        msg.header.frame_id = 'base_link'
        msg.twist.linear.x, msg.twist.angular.z = vx, wz
        self.vel.publish(msg)

    def call(self, client, request, timeout: float = 15.0):
        assert client.wait_for_service(timeout)
        future = client.call_async(request)
        self.executor.spin_until_future_complete(future, timeout)
        assert future.done(), 'service did not answer'
        return future.result()


@pytest.fixture
def procs(ros_process, request):
    """ros_process, plus a stop of everything before its own teardown runs.

    The shared fixture prints the logs of a failed test after closing them, which raises
    and leaves later processes running; stopping them here first keeps none behind.
    """
    started = []

    def start(*args, **kwargs):
        proc = ros_process(*args, **kwargs)
        started.append(proc)
        return proc
    yield start
    for proc in started:
        if proc.alive():
            proc.proc.send_signal(signal.SIGINT)
    for proc in started:
        try:
            proc.proc.wait(10)
        except subprocess.TimeoutExpired:
            proc.proc.kill()
            proc.proc.wait()
        report = getattr(request.node, 'rep_call', None)
        if report is not None and report.failed:
            log = proc.log_path.read_text(errors='replace')
            print(f'----- {proc.name} -----\n{log[-3000:]}')


@pytest.fixture
def operator(rclpy_init):
    node = Node('e2e_operator')
    yield Operator(node)
    node.destroy_node()


def start_sim(start, port: int, *extra: str):
    sim = start('rov_sim', 'sim_server', '--tcp-port', str(port), *extra)
    deadline = time.monotonic() + 30
    while 'sim ready' not in sim.output():
        assert sim.alive() and time.monotonic() < deadline, sim.output()
        time.sleep(0.05)
    return sim


def start_bridge(start, port: int, **params):
    return start('rov_mavlink_bridge', 'bridge_node',
                 params={'connection': f'tcp:127.0.0.1:{port}',
                         'reconnect_period': 0.3, **params})


def connected(op: Operator) -> bool:
    return op.state().get('connected') == 'true'


def test_drive_turn_depth_tilt_grip(procs, free_port, operator):
    op = operator
    port = free_port('tcp')
    start_sim(procs, port)
    bridge = start_bridge(procs, port)
    assert op.spin_until(lambda: connected(op) and 'odom' in op.latest, 40), bridge.output()
    answer = op.call(op.arm_client, SetBool.Request(data=True))
    assert answer.success, answer.message
    assert op.spin_until(lambda: op.state().get('armed') == 'true', 5)

    # forward: 0.5 m/s for 3 s along the heading
    start = op.latest['odom'].pose.pose
    heading = yaw(start.orientation)
    op.spin_until(lambda: False, 3.0, publish=lambda: op.drive(vx=0.5))
    end = op.latest['odom'].pose.pose
    dx, dy = end.position.x - start.position.x, end.position.y - start.position.y
    along = dx * math.cos(heading) + dy * math.sin(heading)
    assert along > 0.8, (dx, dy)
    assert abs(-dx * math.sin(heading) + dy * math.cos(heading)) < 0.3 * along

    # turn left (counter-clockwise, REP 103 +): ENU yaw grows
    before = yaw(op.latest['imu/data'].orientation)
    op.spin_until(lambda: False, 2.0, publish=lambda: op.drive(wz=0.6))
    turned = math.remainder(yaw(op.latest['imu/data'].orientation) - before, 2 * math.pi)
    assert 0.5 < turned < 1.6, turned

    # commands stop: the bridge goes neutral within its 0.5 s timeout and the sim stops
    def stopped() -> bool:
        twist = op.latest['odom'].twist.twist
        return abs(twist.linear.x) < 0.1 and abs(twist.angular.z) < 0.1
    assert op.spin_until(stopped, 2.5), op.latest['odom'].twist.twist

    # depth 1.5 m in ALT_HOLD, the target published as the mapping node does
    answer = op.call(op.modes['alt_hold'], Trigger.Request())
    assert answer.success, answer.message

    def target():
        msg = PointStamped()
        msg.header.stamp = op.node.get_clock().now().to_msg()
        msg.header.frame_id = 'odom'
        msg.point.z = -1.5
        op.depth.publish(msg)
    assert op.spin_until(lambda: 'depth' in op.latest and
                         abs(op.latest['depth'].point.z + 1.5) < 0.15, 25,
                         publish=target, rate=5.0), op.latest.get('depth')
    op.spin_until(lambda: False, 2.0, publish=target, rate=5.0)
    assert abs(op.latest['depth'].point.z + 1.5) < 0.15  # held

    # camera tilt 25 deg up
    tilt = math.radians(25)
    assert op.spin_until(lambda: abs(op.latest.get('joint/camera_tilt', 9) - tilt) < 0.05, 10,
                         publish=lambda: op.tilt.publish(JointState(
                             name=['camera_tilt'], position=[tilt])), rate=5.0)

    # gripper: open at full speed, then close at half speed, then stop
    def grip(v):
        return lambda: op.grip.publish(JointState(name=['gripper'], velocity=[v]))
    assert op.spin_until(lambda: op.latest.get('joint/gripper', 0) > 0.9, 10, publish=grip(1.0))
    assert op.spin_until(lambda: -0.7 < op.latest.get('joint/gripper', 0) < -0.3, 10,
                         publish=grip(-0.5))
    assert op.spin_until(lambda: op.latest.get('joint/gripper', 1) == 0.0, 5)  # stale: stop
    assert bridge.alive()


def test_vehicle_restart_is_survived(procs, free_port, operator):
    op = operator
    port = free_port('tcp')
    sim = start_sim(procs, port)
    bridge = start_bridge(procs, port, heartbeat_timeout=2.0)
    assert op.spin_until(lambda: connected(op), 40), bridge.output()
    sim.stop()
    assert op.spin_until(lambda: op.state().get('connected') == 'false', 10)
    assert op.latest['vehicle/state'].level == DiagnosticStatus.ERROR
    op.spin_until(lambda: False, 1.0, publish=lambda: op.drive(vx=0.3))  # nobody to hear
    start_sim(procs, port)
    assert op.spin_until(lambda: connected(op), 20), bridge.output()
    assert int(op.state()['reconnects']) >= 1
    answer = op.call(op.arm_client, SetBool.Request(data=True))
    assert answer.success, answer.message
    assert bridge.alive()
    assert 'vehicle disconnected' in bridge.output()


def _forge(port: int, key: bytes | None) -> None:
    """Arm the sim from a second client, unsigned or signed with the wrong key."""
    mav = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
    if key is not None:
        mav.signing.secret_key = key
        mav.signing.sign_outgoing = True
        mav.signing.link_id = 7
        mav.signing.timestamp = int((time.time() - 1420070400) * 1e5)
    with socket.create_connection(('127.0.0.1', port), timeout=5) as sock:
        for _ in range(5):
            sock.sendall(mav.command_long_encode(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0).pack(mav))
            sock.sendall(mav.manual_control_encode(1, 1000, 0, 500, 0, 0).pack(mav))
            time.sleep(0.05)


def test_signed_link_ignores_unsigned_and_forged(procs, free_port, operator):
    op = operator
    port = free_port('tcp')
    sim = start_sim(procs, port, '--signing-key', KEY_HEX)
    bridge = start_bridge(procs, port, signing_key=KEY_HEX)
    assert op.spin_until(lambda: connected(op), 40), bridge.output()
    _forge(port, None)
    _forge(port, hashlib.sha256(b'guess').digest())
    op.spin_until(lambda: False, 1.5)
    assert op.state().get('armed') == 'false'  # neither forger got through
    answer = op.call(op.arm_client, SetBool.Request(data=True))
    assert answer.success, answer.message  # the signed bridge does
    sim.stop()
    log = sim.log_path.read_text()  # stop() closed the fixture's handle
    rejects = re.search(r'signature rejects (\d+)', log)
    assert rejects and int(rejects.group(1)) >= 10, log[-2000:]


def test_unsigned_bridge_cannot_command_a_signing_sim(procs, free_port, operator):
    op = operator
    port = free_port('tcp')
    start_sim(procs, port, '--signing-key', KEY_HEX)
    bridge = start_bridge(procs, port, ack_timeout=1.0)
    assert op.spin_until(lambda: connected(op), 40), bridge.output()
    answer = op.call(op.arm_client, SetBool.Request(data=True))
    assert not answer.success and 'no COMMAND_ACK' in answer.message


def test_thin_profile_over_udp_with_a_mavros_url(procs, free_port, operator):
    from ament_index_python.packages import get_package_share_directory
    op = operator
    port = free_port('udp')
    start_sim(procs, port, '--udp-port', str(port))  # same number on TCP and UDP is fine
    thin = f'{get_package_share_directory("rov_mavlink_bridge")}/config/bridge_thin.yaml'
    bridge = procs('rov_mavlink_bridge', 'bridge_node',
                   ros_args=['--params-file', thin],
                   params={'connection': f'udp://@127.0.0.1:{port}'})
    assert op.spin_until(lambda: connected(op) and 'imu/data' in op.latest, 40), \
        bridge.output()
    answer = op.call(op.arm_client, SetBool.Request(data=True))
    assert answer.success, answer.message
    op.spin_until(lambda: False, 1.0)
    before_counts = dict(op.counts)
    before = yaw(op.latest['imu/data'].orientation)
    # The stream rates are counted over the same 3 s as the turn: steering changes what
    # ATTITUDE says, not how often it comes.
    op.spin_until(lambda: False, 3.0, publish=lambda: op.drive(wz=-0.6))  # turn right
    imu_rate = (op.counts['imu/data'] - before_counts['imu/data']) / 3.0
    assert 0.5 <= imu_rate <= 2.0, imu_rate  # ATTITUDE asked for at 1 Hz (default 10)
    assert op.counts.get('odom', 0) == before_counts.get('odom', 0)  # position: stopped
    turned = math.remainder(yaw(op.latest['imu/data'].orientation) - before, 2 * math.pi)
    assert -2.2 < turned < -0.6, turned


def test_bridge_sets_fs_pilot_timeout_on_the_simulator(procs, free_port, operator):
    from rov_sim.gcs import Gcs
    op = operator
    port = free_port('tcp')
    start_sim(procs, port)
    bridge = start_bridge(procs, port, pilot_timeout=0.7)
    assert op.spin_until(lambda: op.state().get('pilot_timeout_state') == 'confirmed', 40), \
        (op.state(), bridge.output())
    assert float(op.state()['pilot_timeout_vehicle']) == pytest.approx(0.7, abs=1e-6)
    assert 'vehicle confirmed FS_PILOT_TIMEOUT=0.7' in bridge.output()
    gcs = Gcs(f'tcp:127.0.0.1:{port}')  # a second GCS reads what the vehicle holds
    try:
        gcs.latest.pop('PARAM_VALUE', None)
        with gcs.lock:
            gcs.conn.mav.param_request_read_send(1, 1, b'FS_PILOT_TIMEOUT', -1)
        assert gcs.wait(lambda: gcs.get('PARAM_VALUE') is not None, 10)
        assert gcs.get('PARAM_VALUE').param_value == pytest.approx(0.7, abs=1e-6)
    finally:
        gcs.close()


def test_killed_bridge_the_vehicle_goes_neutral_and_a_new_bridge_resumes(procs, free_port,
                                                                        operator):
    """Issue 10: the bridge dies mid-session (SIGKILL) while cmd_vel keeps coming."""
    from rov_common.qos import SENSOR
    op = operator
    port = free_port('tcp')
    # FS_PILOT_INPUT 1: the pilot-input failsafe centres the sticks and keeps the vehicle
    # armed; FS_GCS_ENABLE 1: the GCS failsafe only warns.
    sim = procs('rov_sim', 'sim_node', params={'tcp_port': port, 'fs_pilot_input': 1,
                                               'fs_gcs_enable': 1})
    op.node.create_subscription(Odometry, '/sim_node/odom',
                                lambda m: op._keep('truth', m), SENSOR)
    assert op.spin_until(lambda: 'sim ready' in sim.output(), 60), sim.output()

    def surge() -> float:
        truth = op.latest.get('truth')
        return truth.twist.twist.linear.x if truth else math.nan

    def drive() -> None:
        op.drive(vx=0.5)
    bridge = start_bridge(procs, port, pilot_timeout=0.5)
    assert op.spin_until(lambda: connected(op) and op.state().get('pilot_timeout_state')
                         == 'confirmed', 40), bridge.output()
    assert op.call(op.arm_client, SetBool.Request(data=True)).success
    stabilize = op.node.create_client(Trigger, 'mavlink_bridge/set_mode/stabilize')
    assert op.call(stabilize, Trigger.Request()).success
    assert op.spin_until(lambda: surge() > 0.35, 15, publish=drive), surge()

    bridge.proc.kill()  # SIGKILL, as a crash ends it: no neutral, no goodbye
    bridge.proc.wait(10)
    killed = time.monotonic()
    op.latest.pop('vehicle/state', None)
    assert op.spin_until(lambda: abs(surge()) < 0.05, 6, publish=drive), surge()
    neutral_after = time.monotonic() - killed  # pilot timeout 0.5 s + the 0.5 s slow-down
    assert neutral_after < 5.0

    # The respawned bridge: learns armed and mode from the heartbeat, never re-arms.
    second = start_bridge(procs, port, pilot_timeout=0.5)
    assert op.spin_until(lambda: connected(op), 40, publish=drive), second.output()
    assert op.state()['armed'] == 'true' and op.state()['mode'] == 'stabilize', op.state()
    assert op.spin_until(lambda: surge() > 0.35, 15, publish=drive), surge()
    assert 'arm:' not in second.output()  # no arm request was made
    assert sim.alive() and second.alive()
