# SPDX-License-Identifier: Apache-2.0
"""The mapping node in real rclpy: scripted inputs in, commands out, over Fast DDS."""
import math
from pathlib import Path
import subprocess
import threading
import time

from geometry_msgs.msg import PointStamped, PoseStamped, Twist, TwistStamped
import pytest
from rcl_interfaces.srv import SetParameters
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.qos import qos_profile_sensor_data
from rov_common.qos import LATCHED
from rov_teleop_mapping.mapping_node import MappingNode, TICK_GRACE
from sensor_msgs.msg import JointState, Joy
from std_msgs.msg import Bool
from std_srvs.srv import Trigger

pytestmark = [pytest.mark.node, pytest.mark.timeout(120)]


class Operator:
    """A test node scripting the operator's inputs and recording the node's outputs."""

    def __init__(self, node, twist_type=TwistStamped):
        self.node = node
        self.head = node.create_publisher(PoseStamped, 'head/pose', qos_profile_sensor_data)
        self.hand = node.create_publisher(JointState, 'hand/state', qos_profile_sensor_data)
        self.joy = node.create_publisher(Joy, 'joy', qos_profile_sensor_data)
        self.got = {name: [] for name in ('cmd_vel', 'cmd_camera_tilt', 'cmd_gripper',
                                          'engaged', 'cmd_depth')}
        self.depth = node.create_publisher(PointStamped, 'depth', 10)
        node.create_subscription(PointStamped, 'cmd_depth', self.got['cmd_depth'].append, 10)
        node.create_subscription(twist_type, 'cmd_vel', self.got['cmd_vel'].append, 10)
        node.create_subscription(JointState, 'cmd_camera_tilt',
                                 self.got['cmd_camera_tilt'].append, 10)
        node.create_subscription(JointState, 'cmd_gripper', self.got['cmd_gripper'].append, 10)
        # engaged is latched and published on change: a late subscriber still gets it.
        node.create_subscription(Bool, 'engaged', self.got['engaged'].append, LATCHED)

    def send(self, stamp_sec, pitch=0.0, yaw=0.0, fwd=0.0, enable=1, openness=0.5,
             face=True, recal=0):
        head = PoseStamped()
        head.header.stamp.sec = stamp_sec
        if face:
            head.pose.orientation.y = math.sin(pitch / 2)
            head.pose.orientation.w = math.cos(pitch / 2) * math.cos(yaw / 2)
            head.pose.orientation.z = math.cos(pitch / 2) * math.sin(yaw / 2)
            head.pose.orientation.x = -math.sin(yaw / 2) * math.sin(pitch / 2)
            head.pose.orientation.y *= math.cos(yaw / 2)
        else:
            head.pose.orientation.w = 0.0
        joy = Joy(axes=[0.0, fwd, 0.0, 0.0, 0.0], buttons=[0, 0, 0, recal, enable])
        joy.header.stamp.sec = stamp_sec - 1
        hand = JointState(name=['hand_open', 'hand_openness'], position=[1.0, openness])
        hand.header.stamp.sec = stamp_sec - 2
        self.joy.publish(joy)
        self.hand.publish(hand)
        self.head.publish(head)

    def last(self, name):
        return self.got[name][-1] if self.got[name] else None


@pytest.fixture
def make_rig(rclpy_init):
    import rclpy
    made = []

    def make(**params):
        mapping = MappingNode(parameter_overrides=[Parameter(k, value=v)
                                                   for k, v in params.items()])
        test = rclpy.create_node('operator_script')
        executor = SingleThreadedExecutor()
        executor.add_node(mapping)
        executor.add_node(test)
        made.append((mapping, test, executor))
        return mapping, Operator(test), executor
    yield make
    for mapping, test, executor in made:
        executor.shutdown()
        mapping.destroy_node()
        test.destroy_node()


@pytest.fixture
def rig(make_rig):
    return make_rig()


def drive(executor, operator, seconds, until=None, **inputs):
    """Send the inputs at 25 Hz for seconds, or until until() holds (checked each send).

    until: what the test asserts next, where it only has to come true (a filter that
    converges, a state that is reached): the drive ends when it does, never later than
    the fixed time the assertion once waited for.
    """
    end = time.monotonic() + seconds
    stamp = inputs.pop('stamp', 1000)
    while time.monotonic() < end:
        operator.send(stamp, **inputs)
        pause = time.monotonic() + 0.04
        while time.monotonic() < pause:
            executor.spin_once(timeout_sec=0.01)
        if until is not None and until():
            return


class StallWatch:
    """The longest time this process went unscheduled while in the `with` (s).

    A thread that sleeps 5 ms at a time sees every stall of the process (a loaded CI
    machine can stop it for half a second). A deadline the node must keep is judged
    without that time: it is the machine's, not the node's.
    """

    def __init__(self) -> None:
        self.worst = 0.0
        self.stalls: list[float] = []   # every stall over 10 ms
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def _run(self) -> None:
        while not self._stop.is_set():
            start = time.monotonic()
            time.sleep(0.005)
            stall = time.monotonic() - start - 0.005
            self.worst = max(self.worst, stall)
            if stall > 0.01:
                self.stalls.append(stall)

    def count_over(self, seconds: float) -> int:
        return sum(stall >= seconds for stall in self.stalls)

    def __enter__(self) -> 'StallWatch':
        self._thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self._stop.set()
        self._thread.join(1.0)


def wait(executor, predicate, timeout=10.0):
    end = time.monotonic() + timeout
    while time.monotonic() < end and not predicate():
        executor.spin_once(timeout_sec=0.02)
    return predicate()


@pytest.mark.node
def test_engaged_commands_disengage_and_stale(rig):
    mapping, op, ex = rig
    yaw_rate = (0.4 - 0.08) * 0.6 / 0.52
    pitch_tilt = 0.25 / 0.45 * math.pi / 4

    def converged() -> bool:
        vel, tilt, grip = (op.last(t) for t in ('cmd_vel', 'cmd_camera_tilt', 'cmd_gripper'))
        return vel is not None and tilt is not None and grip is not None and \
            vel.twist.linear.x > 0.25 and \
            vel.twist.angular.z == pytest.approx(yaw_rate, rel=0.05) and \
            tilt.position[0] == pytest.approx(pitch_tilt, rel=0.05) and \
            grip.velocity[0] == pytest.approx(1.0, rel=0.05)
    drive(ex, op, 2.5, until=converged, pitch=-0.3, yaw=0.4, fwd=0.6, openness=1.0)
    assert wait(ex, lambda: op.last('engaged') is not None and op.last('engaged').data)
    assert wait(ex, lambda: op.last('cmd_vel') and op.last('cmd_vel').twist.linear.x > 0.25)
    vel = op.last('cmd_vel')
    assert vel.header.frame_id == 'base_link'
    assert vel.header.stamp.sec == 1000      # the newest input that caused it: head pose
    assert vel.twist.angular.z == pytest.approx(yaw_rate, rel=0.05)
    tilt = op.last('cmd_camera_tilt')
    assert tilt.name == ['camera_tilt']
    assert tilt.position[0] == pytest.approx(pitch_tilt, rel=0.05)   # + up
    grip = op.last('cmd_gripper')
    assert grip.name == ['gripper'] and grip.velocity[0] == pytest.approx(1.0, rel=0.05)
    assert grip.header.stamp.sec == 999      # joy (999) is newer than the hand (998)

    # Deadman released: neutral at once, tilt held.
    drive(ex, op, 0.5, pitch=-0.3, yaw=0.4, fwd=0.6, enable=0, openness=1.0)
    assert wait(ex, lambda: not op.last('engaged').data)
    assert op.last('cmd_vel').twist.linear.x == 0.0
    assert op.last('cmd_vel').twist.angular.z == 0.0
    assert op.last('cmd_gripper').velocity[0] == 0.0
    assert op.last('cmd_camera_tilt').position[0] == pytest.approx(tilt.position[0], abs=0.05)

    # Engaged again, then every input goes silent: neutral within the timeouts.
    drive(ex, op, 1.5, until=lambda: op.last('engaged').data, fwd=0.6)
    assert op.last('engaged').data
    silent_at = time.monotonic()
    with StallWatch() as stalls:
        assert wait(ex, lambda: not op.last('engaged').data, timeout=5.0)
    # joy_timeout plus scheduling slack, beside any time the process was not running
    assert time.monotonic() - silent_at < 0.5 + 0.5 + stalls.worst
    n = len(op.got['cmd_vel'])
    assert wait(ex, lambda: len(op.got['cmd_vel']) > n + 5)   # never silent
    assert op.last('cmd_vel').twist.linear.x == 0.0


@pytest.mark.node
def test_depth_setpoint_waits_for_a_measurement(rig):
    mapping, op, ex = rig
    drive(ex, op, 1.0, enable=0)
    assert op.got['engaged'] and not op.got['cmd_depth']      # no depth seen: withheld
    measured = PointStamped()
    measured.point.z = -1.5
    op.depth.publish(measured)
    assert wait(ex, lambda: op.got['cmd_depth'])
    cmd = op.last('cmd_depth')
    assert cmd.header.frame_id == 'odom' and cmd.point.z == pytest.approx(-1.5)
    joy = Joy(axes=[0.0, 0.0, 0.0, 0.0, -1.0], buttons=[0, 0, 0, 0, 1])   # stick down
    end = time.monotonic() + 2.0
    while time.monotonic() < end and not op.last('cmd_depth').point.z < -1.7:
        op.joy.publish(joy)
        wait(ex, lambda: False, timeout=0.04)
    assert op.last('cmd_depth').point.z < -1.7                # deeper, z up


@pytest.mark.node
def test_nan_and_no_face_stop_yaw(rig):
    mapping, op, ex = rig
    def yawing() -> bool:
        return op.last('cmd_vel') is not None and op.last('cmd_vel').twist.angular.z > 0.3
    # Each drive ends as soon as its state is reached; the bounds are a loaded machine's.
    drive(ex, op, 5.0, until=yawing, yaw=0.5, fwd=0.3)
    assert yawing()
    drive(ex, op, 3.0, until=lambda: op.last('cmd_vel').twist.angular.z == 0.0 and
          op.last('cmd_vel').twist.linear.x > 0.0, face=False, fwd=0.3)
    assert op.last('cmd_vel').twist.angular.z == 0.0
    assert op.last('cmd_vel').twist.linear.x > 0.0
    drive(ex, op, 3.0, until=yawing, yaw=0.5, fwd=0.3)   # yawing again before the NaN
    nan_head = PoseStamped()
    nan_head.pose.orientation.w = math.nan
    op.head.publish(nan_head)
    assert wait(ex, lambda: mapping.last_command.yaw_rate == 0.0, timeout=3.0)


@pytest.mark.node
def test_recalibrate_service_and_button(rig):
    mapping, op, ex = rig
    client = op.node.create_client(Trigger, 'mapping_node/recalibrate')
    assert client.wait_for_service(timeout_sec=10.0)
    future = client.call_async(Trigger.Request())
    assert wait(ex, future.done)
    assert not future.result().success     # no face seen yet
    drive(ex, op, 1.0, yaw=0.4, pitch=-0.2)
    future = client.call_async(Trigger.Request())
    assert wait(ex, future.done)
    assert future.result().success
    drive(ex, op, 2.0, yaw=0.4, pitch=-0.2)
    assert abs(op.last('cmd_vel').twist.angular.z) < 0.01
    # The button does the same on its rising edge: the operator faces the new centre
    # first (pressed in the same step, the joy message may be taken before the head pose
    # on a loaded machine, and the old pose would be the centre).
    drive(ex, op, 0.5, yaw=0.0, pitch=0.0)
    drive(ex, op, 0.5, yaw=0.0, pitch=0.0, recal=1)
    drive(ex, op, 2.0, yaw=0.0, pitch=0.0)
    assert abs(op.last('cmd_vel').twist.angular.z) < 0.01


@pytest.mark.node
def test_parameters_refused_with_reason_old_kept(rig):
    mapping, op, ex = rig
    old_gain = list(mapping.get_parameter('gain').value)
    client = op.node.create_client(SetParameters, 'mapping_node/set_parameters')
    assert client.wait_for_service(timeout_sec=10.0)
    bad = [Parameter('gain', value=[1.0] * 24), Parameter('tau', value=[0.1, 0.0, 0.1, 0.1, 0.1]),
           Parameter('u_min', value=[2.0] * 5), Parameter('gain', value=[math.nan] * 25),
           Parameter('yaw_mode', value='sideways')]
    for param in bad:
        future = client.call_async(SetParameters.Request(parameters=[param.to_parameter_msg()]))
        assert wait(ex, future.done)
        result = future.result().results[0]
        assert not result.successful and result.reason, param.name
    assert list(mapping.get_parameter('gain').value) == old_gain
    assert mapping.core.map.gain[2, 2] == pytest.approx(0.5)
    good = [1.0 if i % 6 == 0 else 0.0 for i in range(25)]
    result = mapping.set_parameters([Parameter('gain', value=good)])[0]
    assert result.successful
    assert mapping.core.map.gain[2, 2] == 1.0


@pytest.mark.e2e
def test_executable_as_process_twist_option(ros_process, rclpy_init):
    from ament_index_python.packages import get_package_prefix
    import rclpy
    exe = Path(get_package_prefix('rov_teleop_mapping')) / 'lib' / 'rov_teleop_mapping'
    out = subprocess.run([str(exe / 'mapping_node'), '--help'], capture_output=True,
                         timeout=60)
    assert out.returncode == 0 and b'cmd_vel' in out.stdout
    proc = ros_process('rov_teleop_mapping', 'mapping_node',
                       params={'twist_stamped': False, 'enable_button': 4})
    node = rclpy.create_node('process_operator')
    op = Operator(node, twist_type=Twist)
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    try:
        assert wait(executor, lambda: op.got['engaged'], timeout=30.0), proc.output()
        drive(executor, op, 2.0, until=lambda: op.last('cmd_vel') is not None and
              op.last('cmd_vel').linear.x > 0.3, fwd=1.0)
        assert wait(executor, lambda: op.last('cmd_vel').linear.x > 0.3, timeout=10.0)
        assert op.last('engaged').data
    finally:
        executor.shutdown()
        node.destroy_node()
    assert proc.alive()
    assert proc.stop() == 0


# The command stream: at the rate, a head pose at once, neutral at once. -------------

def head_pose(stamp_ns, yaw=0.0, face=True):
    msg = PoseStamped()
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp_ns, 1_000_000_000)
    # The all-zero quaternion is the "no face" message (a default one is the identity).
    msg.pose.orientation.z = math.sin(yaw / 2) if face else 0.0
    msg.pose.orientation.w = math.cos(yaw / 2) if face else 0.0
    return msg


def joy(enable, stamp_ns=1):
    msg = Joy(axes=[0.0, 0.5, 0.0, 0.0, 0.0], buttons=[0, 0, 0, 0, enable])
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp_ns, 1_000_000_000)
    return msg


def publishes_during(executor, mapping, predicate, timeout=10.0):
    """Spin one callback at a time until predicate(); return what the last one published.

    One spin_once runs one callback, so the count says whether the very callback that
    took the input in published, rather than a timer tick some time later.
    """
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        before = mapping.published
        executor.spin_once(timeout_sec=0.05)
        if predicate():
            return mapping.published - before
    raise AssertionError('the input never reached the node')


def took(mapping, stamp_ns):
    """Tell whether the node stepped with the head pose stamped stamp_ns (the newest)."""
    cmd = mapping.last_command
    return cmd is not None and cmd.stamps['cmd_camera_tilt'] == stamp_ns


def record_publishes(mapping):
    """Wrap the node's _publish: returns [(time s, topics)] of every publish from now on."""
    log = []
    publish = mapping._publish

    def recorded(cmd, now, topics, by_input=frozenset()):
        log.append((now.nanoseconds * 1e-9, frozenset(topics), frozenset(by_input)))
        publish(cmd, now, topics, by_input)
    mapping._publish = recorded
    return log


def topic_times(log, topic, by_input=False):
    """Publish times of a topic (by_input: only those a new head pose or hand state caused)."""
    return [t for t, topics, inputs in log if topic in (inputs if by_input else topics)]


def assert_within_bucket(times: list[float], interval: float) -> None:
    """One per interval over any 1 s window, 1.5 of slack; none closer than half of it."""
    assert min(b - a for a, b in zip(times, times[1:])) >= interval / 2 - 1e-3, times
    for i, start in enumerate(times):
        inside = sum(1 for t in times[i:] if t - start <= 1.0)
        assert inside <= 1.0 / interval + 1.5, (start, inside)


@pytest.mark.node
def test_stream_at_the_rate_not_once_per_input(make_rig):
    mapping, op, ex = make_rig()
    rate = mapping.params['rate']
    log = record_publishes(mapping)
    # A still head: head, hand and joy at 25 Hz each (75 messages a second) once drove
    # 100 commands a second; now a topic goes out once per frame that feeds it, as its
    # ticks would at the rate.
    drive(ex, op, 3.0, pitch=-0.1, fwd=0.5)
    for topic in ('cmd_vel', 'cmd_camera_tilt', 'cmd_gripper', 'cmd_depth'):
        times = topic_times(log, topic)
        steady = [t for t in times if t >= times[-1] - 2.0]
        assert len(steady) <= 2.0 * rate * 1.1 + 2, (topic, len(steady))
        assert len(steady) >= 2.0 * rate * 0.3, (topic, len(steady))  # a loaded machine
    # A moving head: each new pose goes out at once, but a topic's input-caused publishes
    # stay within its bucket, one per min_interval (a tick does not hold a new pose back,
    # so one may follow a tick closely).
    log.clear()
    end = time.monotonic() + 2.0
    stamp = 2000
    with StallWatch() as stalls:
        while time.monotonic() < end:
            stamp += 1
            op.joy.publish(joy(1, stamp_ns=1))
            op.hand.publish(JointState(name=['hand_openness'], position=[0.5]))
            op.head.publish(head_pose(stamp * 1_000_000, yaw=0.3 * math.sin(stamp / 10)))
            wait(ex, lambda: False, timeout=0.02)   # a 50 Hz camera
    interval = mapping.params['min_interval']
    times = topic_times(log, 'cmd_camera_tilt')
    caused = topic_times(log, 'cmd_camera_tilt', by_input=True)
    assert len(times) <= 2.0 / interval + 3, len(times)
    # The head drives the stream: a tick goes out only where no tilt did for a period.
    ticks = [(t, t - prev) for (prev, t) in zip(times, times[1:]) if t not in caused]
    assert all(gap >= 1.0 / rate - 1e-3 for _, gap in ticks), ticks
    # So ticks are rare: at most 3, and one more for each time this process (node and
    # test, one thread) stood still long enough for a tick to fall due: 1 + TICK_GRACE
    # periods after a head-caused tilt, which the head's own come min_interval apart from.
    due = (1.0 + TICK_GRACE) / rate - interval
    assert len(caused) >= len(times) - 3 - stalls.count_over(due), \
        (len(caused), len(times), stalls.stalls)
    assert_within_bucket(caused, interval)
    # No pause, beside any time the whole process (node and test) was not running.
    assert max(b - a for a, b in zip(times, times[1:])) <= 1.5 / rate + 0.25 + stalls.worst
    # The hand state never changed: still a gripper command per frame, within its bucket.
    grip = topic_times(log, 'cmd_gripper', by_input=True)
    assert len(topic_times(log, 'cmd_gripper')) <= 2.0 / interval + 3
    assert_within_bucket(grip, interval)


@pytest.mark.node
def test_on_simulated_time_an_input_at_every_clock_step_leaves_the_ticks_at_the_rate(
        make_rig):
    """A --rate run: /clock moves in steps and an input comes right after each step.

    Each input once re-armed the timer just past a tick's due moment, so on simulated
    time the ticks came at 3-11 Hz instead of the rate (the composed main job then missed
    its golden). The count is per simulated second, so a slow machine does not change it.
    """
    from rosgraph_msgs.msg import Clock
    mapping, op, ex = make_rig(use_sim_time=True)
    rate = mapping.params['rate']
    clock = op.node.create_publisher(Clock, '/clock', 10)
    log = record_publishes(mapping)
    start_ns, step_ns, steps = 1_000_000_000_000, 10_000_000, 200
    for k in range(steps):
        now_ns = start_ns + k * step_ns
        clock.publish(Clock(clock=head_pose(now_ns).header.stamp))
        op.joy.publish(joy(1, stamp_ns=now_ns))
        wait(ex, lambda: False, timeout=0.01)
    # The last simulated second: the node has heard /clock for a second before it.
    window = (start_ns * 1e-9 + 1.0, (start_ns + (steps - 1) * step_ns) * 1e-9)
    for topic in ('cmd_depth', 'cmd_gripper'):
        ticks = [t for t in topic_times(log, topic) if window[0] <= t <= window[1]]
        per_second = len(ticks) / (window[1] - window[0])
        assert per_second >= 0.8 * rate, (topic, per_second, rate)


@pytest.mark.node
def test_head_pose_at_once_still_waits_too_soon_leaves_when_the_interval_ends(make_rig):
    mapping, op, ex = make_rig(rate=1.0, min_interval=0.4, head_timeout=2.0)
    log = record_publishes(mapping)
    op.head.publish(head_pose(100_000_000, yaw=0.1))
    publishes_during(ex, mapping, lambda: took(mapping, 100_000_000))
    # Quiet for longer than min_interval (the next tick is 1.5 s after a head-caused
    # publish).
    last = mapping._last_publish_ns
    deadline = time.monotonic() + 0.5
    while time.monotonic() < deadline:
        ex.spin_once(timeout_sec=0.02)
    assert mapping._last_publish_ns == last, 'nothing to publish yet'
    op.head.publish(head_pose(101_000_000, yaw=0.2))
    assert publishes_during(ex, mapping, lambda: took(mapping, 101_000_000)) == 1   # at once
    at_once = mapping._last_publish_ns
    assert log[-1][1] == {'cmd_vel', 'cmd_camera_tilt'}       # what the head pose feeds
    op.head.publish(head_pose(102_000_000, yaw=0.2))
    assert publishes_during(ex, mapping, lambda: took(mapping, 102_000_000)) == 0   # still
    op.head.publish(head_pose(103_000_000, yaw=0.3))
    assert publishes_during(ex, mapping, lambda: took(mapping, 103_000_000)) == 0   # too soon
    # The newer pose goes out when min_interval is over, not with the tick 1.5 s later.
    assert wait(ex, lambda: op.got['cmd_camera_tilt'] and
                op.last('cmd_camera_tilt').header.stamp.nanosec == 103_000_000, timeout=3.0)
    held = topic_times(log, 'cmd_camera_tilt')[-1]
    assert held - at_once * 1e-9 < 1.0, held - at_once * 1e-9


@pytest.mark.node
def test_a_frame_early_after_a_late_one_goes_at_once_a_second_one_waits(make_rig):
    """The bucket's slack: a late frame does not hold back the next one, which is early."""
    mapping, op, ex = make_rig(rate=1.0, min_interval=0.4, head_timeout=2.0)
    log = record_publishes(mapping)
    op.head.publish(head_pose(100_000_000, yaw=0.1))
    assert publishes_during(ex, mapping, lambda: took(mapping, 100_000_000)) == 1
    wait(ex, lambda: False, timeout=0.5)       # a late frame: more than min_interval
    op.head.publish(head_pose(101_000_000, yaw=0.2))
    assert publishes_during(ex, mapping, lambda: took(mapping, 101_000_000)) == 1
    wait(ex, lambda: False, timeout=0.2)       # the next one early, within the interval
    op.head.publish(head_pose(102_000_000, yaw=0.3))
    assert publishes_during(ex, mapping, lambda: took(mapping, 102_000_000)) == 1, \
        'an early frame after a late one waited'
    caused = topic_times(log, 'cmd_camera_tilt', by_input=True)
    early = caused[-1] - caused[-2]
    # Early twice in a row beats the rate: that one waits for the bucket.
    op.head.publish(head_pose(103_000_000, yaw=0.4))
    assert publishes_during(ex, mapping, lambda: took(mapping, 103_000_000)) == 0
    assert wait(ex, lambda: op.last('cmd_camera_tilt').header.stamp.nanosec == 103_000_000,
                timeout=3.0)
    caused = topic_times(log, 'cmd_camera_tilt', by_input=True)
    print(f'gaps: early {early:.3f} s, then held {caused[-1] - caused[-2]:.3f} s')
    assert caused[-1] - caused[-2] >= 0.4 / 2 - 1e-3
    assert_within_bucket(caused, 0.4)


@pytest.mark.node
def test_a_new_hand_state_sends_the_gripper_at_once(make_rig):
    # The dead-man is held once, for the whole test: at the default joy_timeout (0.5 s) a
    # loaded machine let it run out before the third hand state (a disengage is no hand
    # command), which is not what this test is about.
    mapping, op, ex = make_rig(rate=1.0, hand_timeout=2.0, joy_timeout=5.0)
    log = record_publishes(mapping)
    end = time.monotonic() + 0.5
    while time.monotonic() < end:       # engaged; the 1 Hz ticks are all that publish
        op.joy.publish(joy(1))
        wait(ex, lambda: False, timeout=0.05)

    def hand(stamp_ns, openness):
        msg = JointState(name=['hand_open', 'hand_openness'], position=[1.0, openness])
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp_ns, 1_000_000_000)
        return msg

    def took_hand(stamp_ns):
        return mapping.last_command is not None and \
            mapping.last_command.stamps['cmd_gripper'] == stamp_ns
    # Every new hand state is a gripper command in that very callback, and only that.
    for k, openness in enumerate((0.9, 0.8, 0.7)):
        stamp = 7_000_000_000 + k * 400_000_000       # frames further apart than 30 ms
        op.hand.publish(hand(stamp, openness))
        assert publishes_during(ex, mapping, lambda s=stamp: took_hand(s)) == 1, k
        # The input caused the gripper command and only it; a tick of another topic that
        # fell due meanwhile (the executor late on a loaded machine) may leave with it.
        assert log[-1][2] == {'cmd_gripper'} and 'cmd_gripper' in log[-1][1]
        assert wait(ex, lambda s=stamp: op.last('cmd_gripper').header.stamp.nanosec ==
                    s % 1_000_000_000, timeout=3.0)
        wait(ex, lambda: False, timeout=0.4)
    # The same state again (a new frame) goes out at once too, not at a tick's phase.
    op.hand.publish(hand(9_000_000_000, 0.7))
    assert publishes_during(ex, mapping, lambda: took_hand(9_000_000_000)) == 1
    assert log[-1][2] == {'cmd_gripper'}


@pytest.mark.node
def test_released_deadman_and_lost_face_go_out_at_once(make_rig):
    mapping, op, ex = make_rig(rate=1.0)
    # Engaged with a still head: a command per frame (every 50 ms), as the ticks would.
    end = time.monotonic() + 1.5
    while time.monotonic() < end:
        op.joy.publish(joy(1))
        op.head.publish(head_pose(5_000_000, yaw=0.4))
        wait(ex, lambda: False, timeout=0.05)
    assert mapping.last_command.engaged
    assert mapping.published <= 1.5 / mapping.params['min_interval'] + 4
    # No face (the message, not silence): yaw and tilt stop in that callback.
    op.head.publish(head_pose(6_000_000, face=False))
    assert publishes_during(ex, mapping, lambda: not mapping.last_command.valid[0]) == 1
    assert mapping.last_command.yaw_rate == 0.0 and mapping.last_command.engaged
    # The dead-man released: neutral in the joy's own callback.
    op.joy.publish(joy(0))
    assert publishes_during(ex, mapping, lambda: not mapping.last_command.engaged) == 1
    assert wait(ex, lambda: not op.last('engaged').data, timeout=2.0)
    # Another topic: it may arrive just before or after engaged does.
    assert wait(ex, lambda: op.last('cmd_vel').twist.linear.x == 0.0, timeout=2.0)


@pytest.mark.node
def test_stale_joy_goes_neutral_when_it_expires_not_at_the_tick(make_rig):
    mapping, op, ex = make_rig(rate=1.0, joy_timeout=0.3)
    end = time.monotonic() + 1.2
    while time.monotonic() < end:
        op.joy.publish(joy(1))
        wait(ex, lambda: False, timeout=0.05)
    assert wait(ex, lambda: op.got['engaged'] and op.last('engaged').data, timeout=3.0)
    silent_at = time.monotonic()
    with StallWatch() as stalls:
        assert wait(ex, lambda: not op.last('engaged').data, timeout=3.0)
    # joy_timeout, plus slack for a loaded machine; the next tick could be a second away.
    assert time.monotonic() - silent_at < 0.3 + 0.35 + stalls.worst
    assert wait(ex, lambda: op.last('cmd_vel').twist.linear.x == 0.0, timeout=2.0)
