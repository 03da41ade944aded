# SPDX-License-Identifier: Apache-2.0
"""grasp_feedback_node with real rclpy: the gripper command and jaw in, rumble and events out.

The test plays the mapping node (cmd_gripper), the bridge (joint_states: the servo
output) and a jaw that stops on an object (a JointState jaw topic, as the simulator's
sim_node/joint_states is), and listens where the joy driver would (joy/set_feedback).
"""
import threading
import time

from diagnostic_msgs.msg import DiagnosticStatus
import pytest
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rov_common.qos import COMMANDS, EVENTS, SENSOR
from rov_teleop_mapping.grasp_feedback_node import FEEDBACK_QOS, GraspFeedbackNode
from sensor_msgs.msg import JointState, JoyFeedback, JoyFeedbackArray
from std_msgs.msg import String

pytestmark = [pytest.mark.node, pytest.mark.timeout(60)]


class Bench:
    """The feedback node and a test node in one executor, spun on a thread."""

    def __init__(self, feedback_type: str = 'array', jaw: bool = True) -> None:
        overrides = [Parameter('feedback_type', value=feedback_type)]
        if jaw:
            overrides.append(Parameter('jaw_topic', value='jaw/joint_states'))
        self.node = GraspFeedbackNode(parameter_overrides=overrides)
        self.test = Node('grasp_test')
        kind = JoyFeedbackArray if feedback_type == 'array' else JoyFeedback
        self.rumble: list[tuple[float, float]] = []
        self.events: list[str] = []
        self.states: list[dict] = []
        self.test.create_subscription(kind, 'joy/set_feedback', self._on_rumble, FEEDBACK_QOS)
        self.test.create_subscription(String, 'grasp_feedback/events',
                                      lambda m: self.events.append(m.data), EVENTS)
        self.test.create_subscription(DiagnosticStatus, 'grasp_feedback/state',
                                      lambda m: self.states.append(
                                          {kv.key: kv.value for kv in m.values}), SENSOR)
        self.cmd = self.test.create_publisher(JointState, 'cmd_gripper', COMMANDS)
        self.servo = self.test.create_publisher(JointState, 'joint_states', SENSOR)
        self.jaw = self.test.create_publisher(JointState, 'jaw/joint_states', SENSOR)
        self.executor = SingleThreadedExecutor()
        self.executor.add_node(self.node)
        self.executor.add_node(self.test)
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._spin, daemon=True)
        self.thread.start()

    def _on_rumble(self, msg) -> None:
        items = msg.array if isinstance(msg, JoyFeedbackArray) else [msg]
        for item in items:
            assert item.type == JoyFeedback.TYPE_RUMBLE and item.id == 0
            assert 0.0 <= item.intensity <= 1.0
            self.rumble.append((time.monotonic(), item.intensity))

    def _spin(self) -> None:
        while not self.stop.is_set():
            self.executor.spin_once(timeout_sec=0.02)

    def wait(self, predicate, timeout: float, what: str) -> None:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if predicate():
                return
            time.sleep(0.02)
        raise AssertionError(f'timed out waiting for {what}: events {self.events}, '
                             f'rumble {self.rumble[-6:]}')

    def close(self) -> None:
        self.stop.set()
        self.thread.join(5)
        self.executor.shutdown()
        self.node.destroy_node()
        self.test.destroy_node()


@pytest.fixture
def bench(request, rclpy_init):
    made = []

    def make(**kwargs) -> Bench:
        made.append(Bench(**kwargs))
        return made[-1]
    yield make
    for b in made:
        b.close()


def command(velocity: float) -> JointState:
    return JointState(name=['gripper'], velocity=[velocity])


def drive_jaws(b: Bench, velocity: float, stop_at: float | None, start: float,
               seconds: float, stop: threading.Event | None = None) -> float:
    """Publish the command at 10 Hz and the jaw at 20 Hz as the jaws move; the end opening."""
    opening, t0, sent = start, time.monotonic(), 0.0
    last = t0
    while time.monotonic() - t0 < seconds and not (stop and stop.is_set()):
        now = time.monotonic()
        opening += velocity / 2.0 * (now - last)   # a 2 s stroke
        floor = stop_at if stop_at is not None and start >= stop_at else 0.0
        opening = min(1.0, max(floor, opening))
        last = now
        b.jaw.publish(JointState(name=['camera_tilt', 'gripper'], position=[0.0, opening]))
        if now - sent >= 0.1:
            b.cmd.publish(command(velocity))
            sent = now
        time.sleep(0.05)
    return opening


def test_closing_on_an_object_rumbles_once_and_opening_releases_it(bench):
    b = bench()
    b.wait(lambda: b.states, 10, 'the first state')
    assert b.states[-1]['held'] == 'false' and b.states[-1]['jaw_source'] == 'estimated'
    end = drive_jaws(b, -1.0, 0.5, 1.0, 2.5)     # closes to 0.5 in 1 s, then stands
    assert end == pytest.approx(0.5)
    b.wait(lambda: any(e.startswith('grasp: ') for e in b.events), 5, 'the grasp event')
    assert [e.split(':')[0] for e in b.events] == ['grasp']
    # The grasp pattern: one firm pulse, then silence.
    b.wait(lambda: len(b.rumble) >= 2 and b.rumble[-1][1] == 0.0, 5, 'the pulse to end')
    assert [i for _, i in b.rumble] == [1.0, 0.0]
    pulse = b.rumble[1][0] - b.rumble[0][0]
    assert 0.2 <= pulse <= 0.8, pulse
    b.wait(lambda: b.states[-1]['held'] == 'true', 5, 'held in the state')
    assert b.states[-1]['jaw_source'] == 'measured'
    assert float(b.states[-1]['jaw_opening']) == pytest.approx(0.5, abs=0.02)
    drive_jaws(b, 1.0, None, 0.5, 1.0)
    b.wait(lambda: any(e.startswith('release: ') for e in b.events), 5, 'the release')
    b.wait(lambda: b.states[-1]['held'] == 'false', 5, 'nothing held in the state')
    assert [e.split(':')[0] for e in b.events] == ['grasp', 'release']


def test_an_object_that_slips_out_is_felt_as_three_pulses(bench):
    b = bench()
    drive_jaws(b, -1.0, 0.5, 1.0, 2.0)
    b.wait(lambda: b.events == [e for e in b.events if e.startswith('grasp')] and b.events,
           5, 'the grasp')
    b.wait(lambda: b.rumble and b.rumble[-1][1] == 0.0, 5, 'the grasp pulse to end')
    before = len(b.rumble)
    drive_jaws(b, -1.0, None, 0.5, 1.5)         # the object is gone: the jaws close on
    b.wait(lambda: any(e.startswith('slip: ') for e in b.events), 5, 'the slip')
    b.wait(lambda: len(b.rumble) - before >= 6, 5, 'the slip pattern')
    assert [i for _, i in b.rumble[before:]] == pytest.approx([0.9, 0.0, 0.9, 0.0, 0.9, 0.0])
    assert [e.split(':')[0] for e in b.events] == ['grasp', 'slip']   # no closed_empty


def test_without_a_jaw_sensor_the_servo_output_alone_gives_closed_and_release(bench):
    # A ground station drives the gripper: no cmd_gripper, only the servo output the
    # vehicle reports (the bridge's joint_states at about 2 Hz), and no jaw sensor.
    b = bench(feedback_type='single', jaw=False)
    t0 = time.monotonic()
    while time.monotonic() - t0 < 3.0 and not b.events:
        b.servo.publish(JointState(name=['camera_tilt', 'gripper'], position=[0.1, -1.0]))
        time.sleep(0.5)
    b.wait(lambda: b.events, 3, 'the closed event')
    assert b.events[0].startswith('closed: ') and 'not measured' in b.events[0]
    assert time.monotonic() - t0 >= 1.9          # a full stroke of the command first
    b.wait(lambda: b.states and b.states[-1]['held'] == 'unknown', 5, 'held unknown')
    b.servo.publish(JointState(name=['camera_tilt', 'gripper'], position=[0.1, 1.0]))
    b.wait(lambda: len(b.events) == 2, 5, 'the release')
    assert b.events[1].startswith('release: ')
    b.wait(lambda: b.rumble and b.rumble[-1][1] == 0.0, 5, 'the release pattern to end')
    assert [i for _, i in b.rumble][-3:] == pytest.approx([0.5, 0.25, 0.0])  # JoyFeedback


def test_bad_input_is_ignored_and_bad_parameters_are_refused(bench):
    b = bench()
    b.cmd.publish(JointState(name=['gripper'], velocity=[float('nan')]))
    b.jaw.publish(JointState(name=['gripper'], position=[float('inf')]))
    b.cmd.publish(JointState(name=['camera_tilt'], velocity=[1.0]))
    time.sleep(0.5)
    assert b.events == [] and b.node.detector.velocity == 0.0
    result = b.node.set_parameters([Parameter('stall_time', value=-1.0)])[0]
    assert not result.successful
    result = b.node.set_parameters([Parameter('slip_motion', value=0.1)])[0]
    assert result.successful and b.node.detector.config.slip_motion == 0.1
