# SPDX-License-Identifier: Apache-2.0
"""BridgeNode in-process with real rclpy, a test node on the other side and a raw peer."""
import contextlib
import math
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import PointStamped, TwistStamped
from pymavlink.dialects.v20 import ardupilotmega as mavlink
import pytest
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import qos_profile_sensor_data
from rov_common.params import ParameterError
from rov_common.qos import LATCHED
from rov_common.spin import make_executor, spinning_in_background
from rov_mavlink_bridge.bridge_node import BridgeNode
from sensor_msgs.msg import Imu, JointState
from std_msgs.msg import Float64
from std_srvs.srv import SetBool, Trigger

pytestmark = pytest.mark.node


@pytest.fixture
def running(request, rclpy_init, fake_vehicle):
    """Start a fake vehicle, a BridgeNode on it and a test node, spun in the background.

    Both on one SingleThreadedExecutor (as in the composed process, the harder case for
    blocking services), or (parameter 'events') the bridge on the EventsExecutor of its
    own program and the test node on its own executor.
    """
    vehicle = fake_vehicle()
    bridge = BridgeNode(parameter_overrides=[
        Parameter('connection', value=f'tcp:127.0.0.1:{vehicle.port}'),
        Parameter('reconnect_period', value=0.2),
        Parameter('stale_timeout', value=1.0),
    ])
    tester = Node('bridge_tester')
    executors = [make_executor('single')]
    executors[0].add_node(tester)
    if getattr(request, 'param', 'single') == 'events':
        executors.append(make_executor('events'))
    executors[-1].add_node(bridge)
    with contextlib.ExitStack() as spinning:
        for executor in executors:
            spinning.enter_context(spinning_in_background(executor))
        yield vehicle, bridge, tester
    for executor in executors:
        executor.shutdown()
    bridge.destroy_node()
    tester.destroy_node()


BOTH_EXECUTORS = pytest.mark.parametrize('running', ['single', 'events'], indirect=True)


def collect(tester: Node, kind, topic: str, qos=10) -> list:
    got: list = []
    tester.create_subscription(kind, topic, got.append, qos)
    return got


@BOTH_EXECUTORS
def test_commands_reach_the_vehicle_with_latency_reported(running, wait):
    vehicle, bridge, tester = running
    latencies = collect(tester, Float64, '/mavlink_bridge/command_latency')
    velocity_latencies = collect(tester, Float64, '/mavlink_bridge/command_latency/velocity')
    pub = tester.create_publisher(TwistStamped, 'cmd_vel', 10)
    tilt = tester.create_publisher(JointState, 'cmd_camera_tilt', 10)
    grip = tester.create_publisher(JointState, 'cmd_gripper', 10)
    assert wait(lambda: bridge.link.state.connected and pub.get_subscription_count() > 0, 10)
    t0 = time.monotonic()

    def send():
        msg = TwistStamped()
        msg.header.stamp = tester.get_clock().now().to_msg()
        msg.header.frame_id = 'base_link'
        msg.twist.linear.x = 0.475
        msg.twist.angular.z = -0.705  # turning right: MAVLink r +
        pub.publish(msg)
        tilt.publish(JointState(name=['camera_tilt'], position=[math.radians(-20)]))
        grip.publish(JointState(name=['gripper'], velocity=[-0.5]))
    send()
    assert wait(lambda: any(m.x == 500 for m in vehicle.messages('MANUAL_CONTROL', t0)), 10)
    mc = next(m for m in vehicle.messages('MANUAL_CONTROL', t0) if m.x == 500)
    assert mc.r == 500 and mc.y == 0 and mc.get_srcSystem() == 255
    assert wait(lambda: latencies and velocity_latencies, 5)
    assert 0.0 <= latencies[0].data < 1.0
    assert 0.0 <= velocity_latencies[0].data < 1.0  # the stamped cmd_vel, per kind

    def commands(cmd):
        return [m for m in vehicle.messages('COMMAND_LONG', t0) if m.command == cmd]
    assert wait(lambda: commands(mavlink.MAV_CMD_DO_MOUNT_CONTROL), 5)
    assert commands(mavlink.MAV_CMD_DO_MOUNT_CONTROL)[0].param1 == pytest.approx(-20)
    assert wait(lambda: any(m.param2 > 1500 + 25 for m in  # closing: above neutral
                            commands(mavlink.MAV_CMD_DO_SET_SERVO)), 5)


def test_nan_and_malformed_commands_are_rejected(running, wait):
    vehicle, bridge, tester = running
    pub = tester.create_publisher(TwistStamped, 'cmd_vel', 10)
    grip = tester.create_publisher(JointState, 'cmd_gripper', 10)
    assert wait(lambda: bridge.link.state.connected and pub.get_subscription_count() > 0, 10)
    t0 = time.monotonic()
    msg = TwistStamped()
    msg.twist.linear.x = float('nan')
    pub.publish(msg)
    grip.publish(JointState(name=['wrong'], velocity=[1.0]))
    grip.publish(JointState(name=['gripper'], velocity=[float('inf')]))
    time.sleep(0.5)
    assert all((m.x, m.y, m.r) == (0, 0, 0) for m in vehicle.messages('MANUAL_CONTROL', t0))
    servos = [m for m in vehicle.messages('COMMAND_LONG', t0)
              if m.command == mavlink.MAV_CMD_DO_SET_SERVO]
    assert all(m.param2 == 1500 for m in servos)
    assert bridge.link.state.connected



def test_bytes_that_are_no_command_stop_the_sticks_and_move_nothing(running, wait):
    """The commands are read raw: bytes that are not the message never become a command."""
    vehicle, bridge, tester = running
    pub = tester.create_publisher(TwistStamped, 'cmd_vel', 10)
    tilt = tester.create_publisher(JointState, 'cmd_camera_tilt', 10)
    grip = tester.create_publisher(JointState, 'cmd_gripper', 10)
    depth = tester.create_publisher(PointStamped, 'cmd_depth', 10)
    assert wait(lambda: bridge.link.state.connected and pub.get_subscription_count() > 0, 10)
    forward = TwistStamped()
    forward.header.stamp = tester.get_clock().now().to_msg()
    forward.twist.linear.x = 0.5
    pub.publish(forward)
    assert wait(lambda: any(m.x > 0 for m in vehicle.messages('MANUAL_CONTROL')), 10)
    t0 = time.monotonic()
    garbage = b'\x00\x01\x00\x00' + b'\xff' * 9   # CDR's header, then too few bytes
    for publisher in (pub, tilt, grip, depth):
        publisher.publish(garbage)
    # The sticks go neutral then, not once the command goes stale (stale_timeout 1 s).
    def neutral_since() -> list[float]:
        return [t for t, m in list(vehicle.received)
                if t >= t0 and m.get_type() == 'MANUAL_CONTROL' and m.x == 0]
    assert wait(neutral_since, 5)
    first = neutral_since()[0]
    assert first - t0 < 0.8, f'neutral {first - t0:.2f} s after the unreadable cmd_vel'
    time.sleep(0.3)
    assert all(m.x == 0 for m in vehicle.messages('MANUAL_CONTROL', first))
    sent = vehicle.messages('COMMAND_LONG', t0)
    tilts = [m.param1 for m in sent if m.command == mavlink.MAV_CMD_DO_MOUNT_CONTROL]
    servos = [m.param2 for m in sent if m.command == mavlink.MAV_CMD_DO_SET_SERVO]
    assert all(t == 0 for t in tilts) and all(pwm == 1500 for pwm in servos), (tilts, servos)
    assert not vehicle.messages('SET_POSITION_TARGET_GLOBAL_INT', t0)
    # And the bridge goes on: the next real command is taken.
    tilt.publish(JointState(name=['camera_tilt'], position=[math.radians(10)]))
    assert wait(lambda: any(m.command == mavlink.MAV_CMD_DO_MOUNT_CONTROL and
                            m.param1 == pytest.approx(10)
                            for m in vehicle.messages('COMMAND_LONG', t0)), 5)

def test_state_telemetry_and_diagnostics(running, wait):
    vehicle, bridge, tester = running
    states = collect(tester, DiagnosticStatus, 'vehicle/state', LATCHED)
    diags = collect(tester, DiagnosticArray, '/diagnostics')
    imus = collect(tester, Imu, 'imu/data', qos_profile_sensor_data)
    depths = collect(tester, PointStamped, 'depth', qos_profile_sensor_data)
    joints = collect(tester, JointState, 'joint_states', qos_profile_sensor_data)
    vehicle.alt = -1.5
    assert wait(lambda: states and dict((v.key, v.value) for v in states[-1].values).get(
        'connected') == 'true', 10)
    values = dict((v.key, v.value) for v in states[-1].values)
    assert values['mode'] == 'manual' and values['system_id'] == '1'
    assert float(values['heartbeat_age']) < 2.0
    vehicle.send(vehicle._mav.attitude_encode(0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.1))
    vehicle.send(vehicle._mav.named_value_float_encode(0, b'CamTilt', 0.25))
    assert wait(lambda: imus and depths and joints, 10)
    q = imus[-1].orientation
    assert 2 * math.atan2(q.z, q.w) == pytest.approx(math.pi / 2)  # facing north
    assert imus[-1].angular_velocity.z == pytest.approx(-0.1)  # NED yaw rate + is right
    assert wait(lambda: depths[-1].point.z == pytest.approx(-1.5), 5)  # VFR_HUD alt
    assert joints[-1].name == ['camera_tilt']
    assert joints[-1].position[0] == pytest.approx(math.radians(22.5))
    assert wait(lambda: len(diags) >= 2, 5)
    link = next(s for s in diags[-1].status if s.name.endswith('link'))
    keys = {v.key for v in link.values}
    assert {'heartbeat_age', 'packet_loss_percent', 'bytes_per_s_in', 'bytes_per_s_out',
            'command_latency_p99_ms', 'manual_control_period_error_p99_ms'} <= keys
    assert float(next(v.value for v in link.values if v.key == 'bytes_per_s_out')) > 100


@BOTH_EXECUTORS
def test_arm_and_mode_services_answer_with_the_ack(running, wait):
    vehicle, bridge, tester = running
    arm = tester.create_client(SetBool, '/mavlink_bridge/arm')
    alt_hold = tester.create_client(Trigger, '/mavlink_bridge/set_mode/alt_hold')
    assert arm.wait_for_service(10) and alt_hold.wait_for_service(10)
    assert wait(lambda: bridge.link.state.connected, 10)
    result = arm.call_async(SetBool.Request(data=True))
    assert wait(result.done, 10)
    assert result.result().success, result.result().message
    assert 'ACCEPTED' in result.result().message and vehicle.armed
    result = alt_hold.call_async(Trigger.Request())
    assert wait(result.done, 10)
    assert result.result().success and vehicle.custom_mode == 2
    assert 'alt_hold' in result.result().message
    vehicle.ack_result = 4  # FAILED
    result = arm.call_async(SetBool.Request(data=False))
    assert wait(result.done, 10)
    assert not result.result().success and 'FAILED' in result.result().message


@BOTH_EXECUTORS
def test_commands_flow_while_a_service_waits(running, wait):
    vehicle, bridge, tester = running
    arm = tester.create_client(SetBool, '/mavlink_bridge/arm')
    pub = tester.create_publisher(TwistStamped, 'cmd_vel', 10)
    assert arm.wait_for_service(10)
    assert wait(lambda: bridge.link.state.connected and pub.get_subscription_count() > 0, 10)
    # The service must still be waiting when the command has gone through (0.3 s plus at
    # most the 2 s wait below): it waits ack_timeout for the ACK, then as long for the
    # heartbeat, so 1.5 s (3 s in all) is enough; the default 3 s (6 s) only took longer.
    assert bridge.set_parameters([Parameter('ack_timeout', value=1.5)])[0].successful
    vehicle.ack_result = None  # never answers: the service waits its full ack_timeout
    result = arm.call_async(SetBool.Request(data=True))
    time.sleep(0.3)
    t0 = time.monotonic()
    msg = TwistStamped()
    msg.twist.linear.x = 0.95
    pub.publish(msg)
    assert wait(lambda: any(m.x == 1000 for m in vehicle.messages('MANUAL_CONTROL', t0)), 2)
    assert not result.done()  # still waiting, yet the command went through
    assert wait(result.done, 10)
    assert not result.result().success and 'no COMMAND_ACK' in result.result().message


def test_live_parameters_are_validated(running):
    _, bridge, _ = running
    bad = bridge.set_parameters([Parameter('depth_source', value='sonar')])[0]
    assert not bad.successful and 'depth_source' in bad.reason
    assert bridge.get_parameter('depth_source').value == 'vfr_hud'
    out_of_range = bridge.set_parameters([Parameter('control_rate', value=1000.0)])[0]
    assert not out_of_range.successful
    fixed = bridge.set_parameters([Parameter('connection', value='tcp:1.2.3.4:5')])[0]
    assert not fixed.successful
    good = bridge.set_parameters([Parameter('control_rate', value=10.0)])[0]
    assert good.successful and bridge.core.config.control_rate == 10.0


def test_bad_connection_string_fails_at_start(rclpy_init):
    with pytest.raises(ParameterError, match='connection'):
        BridgeNode(parameter_overrides=[Parameter('connection', value='carrier-pigeon')])
    with pytest.raises(ParameterError, match='signing_key'):
        BridgeNode(parameter_overrides=[Parameter('signing_key', value='abc')])


def test_every_parameter_has_a_descriptor(running):
    _, bridge, _ = running
    for name in ('control_rate', 'pilot_timeout', 'stale_timeout', 'ack_timeout'):
        descriptor = bridge.describe_parameter(name)
        assert descriptor.description and descriptor.floating_point_range, name
    assert bridge.describe_parameter('connection').read_only
    assert '[s]' in bridge.describe_parameter('pilot_timeout').description


def test_vehicle_state_is_latched_and_shows_a_link_outage(running, wait):
    vehicle, bridge, tester = running
    assert wait(lambda: bridge.link.state.connected, 10)
    assert bridge.set_parameters([Parameter('heartbeat_timeout', value=1.0)])[0].successful
    time.sleep(0.5)
    # A late subscriber gets the current state at once, with nothing republished.
    states = collect(tester, DiagnosticStatus, 'vehicle/state', LATCHED)
    assert wait(lambda: states, 5)
    assert {v.key: v.value for v in states[-1].values}['link'] == 'ok'
    count = len(states)
    time.sleep(1.5)
    assert len(states) == count  # no timer republish of an unchanged state

    def link() -> str:
        return {v.key: v.value for v in states[-1].values}.get('link', '')
    vehicle.dark = True
    assert wait(lambda: link() == 'lost', 5)
    assert states[-1].message.startswith('link lost')
    assert states[-1].level == DiagnosticStatus.ERROR
    vehicle.dark = False
    assert wait(lambda: link() == 'ok', 5)
    assert {v.key: v.value for v in states[-1].values}['connected'] == 'true'


def test_command_subscriptions_are_best_effort_and_take_reliable_publishers(running, wait):
    # The mapping node publishes with COMMANDS (reliable); the bridge subscribes best
    # effort (COMMANDS_SUBSCRIBER), which DDS matches, and a command still arrives.
    from rclpy.qos import ReliabilityPolicy
    from rov_common.qos import COMMANDS
    vehicle, bridge, tester = running
    pubs = {topic: tester.create_publisher(kind, topic, COMMANDS)
            for topic, kind in (('cmd_vel', TwistStamped), ('cmd_depth', PointStamped),
                                ('cmd_camera_tilt', JointState), ('cmd_gripper', JointState))}
    assert wait(lambda: bridge.link.state.connected and
                all(p.get_subscription_count() > 0 for p in pubs.values()), 10)
    for topic in pubs:
        infos = [i for i in tester.get_subscriptions_info_by_topic(f'/{topic}')
                 if i.node_name == 'mavlink_bridge']
        assert infos and infos[0].qos_profile.reliability == ReliabilityPolicy.BEST_EFFORT
    t0 = time.monotonic()
    msg = TwistStamped()
    msg.header.frame_id = 'base_link'
    msg.twist.linear.x = 0.475

    def drive() -> bool:
        msg.header.stamp = tester.get_clock().now().to_msg()
        pubs['cmd_vel'].publish(msg)
        return any(m.x == 500 for m in vehicle.messages('MANUAL_CONTROL', t0))
    assert wait(drive, 10)


def test_statustext_is_a_log_line_on_a_latched_topic(running, wait):
    vehicle, bridge, tester = running
    from rcl_interfaces.msg import Log
    from rov_common.qos import LOG
    lines = collect(tester, Log, '/vehicle/status_text', LOG)
    assert wait(lambda: bridge.link.state.connected, 10)
    vehicle.send(mavlink.MAVLink_statustext_message(2, b'Lost manual control'))
    vehicle.send(mavlink.MAVLink_statustext_message(6, b'Arming motors'))
    vehicle.send(mavlink.MAVLink_statustext_message(4, b'Leak detected\x00\x00'))
    assert wait(lambda: len(lines) >= 3, 10), lines
    got = [(m.level, m.msg, m.function, m.line) for m in lines]
    assert got == [(Log.ERROR, 'Lost manual control', 'MAV_SEVERITY_CRITICAL', 2),
                   (Log.INFO, 'Arming motors', 'MAV_SEVERITY_INFO', 6),
                   (Log.WARN, 'Leak detected', 'MAV_SEVERITY_WARNING', 4)]
    assert all(m.name == 'mavlink_bridge.vehicle' and m.file == 'STATUSTEXT' for m in lines)
    assert all(m.stamp.sec > 0 for m in lines)
    # A subscriber that comes later still gets the lines (transient local, like /rosout).
    late = collect(tester, Log, '/vehicle/status_text', LOG)
    assert wait(lambda: len(late) >= 3, 10), late
    assert [m.msg for m in late] == [m.msg for m in lines]
