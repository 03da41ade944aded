# SPDX-License-Identifier: Apache-2.0
"""ROS 2 node around GraspDetector: the gripper command and jaw in, rumble and events out.

In: `cmd_gripper` (what the mapping node tells the bridge to send: velocity -1 close ..
+1 open), the bridge's `joint_states` (its `gripper` is the servo output the vehicle
reports, SERVO_OUTPUT_RAW, normalised the same way: used as the command while no
cmd_gripper comes, e.g. when a ground station drives the gripper), and, where one
exists, a jaw opening (`jaw_topic`, a JointState whose `gripper` position is 0 closed ..
1 open: a jaw sensor, or the simulator's `sim_node/joint_states`). A real Newton gripper
has no jaw sensor: leave `jaw_topic` empty and the jaw is estimated from the command.

Out: `joy/set_feedback` (rumble for the operator's gamepad: sensor_msgs/JoyFeedbackArray
for joy_linux_node, or sensor_msgs/JoyFeedback for the SDL joy_node: `feedback_type`),
`~/events` (std_msgs/String 'kind: what was seen', one per event) and `~/state`
(diagnostic_msgs/DiagnosticStatus: held, jaw opening and where it comes from, command;
on change and at 2 Hz), which the console's HUD shows.
"""
from __future__ import annotations

import math
from typing import Any

from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from rov_common.entry import node_main
from rov_common.params import NodeParameters, Param
from rov_common.qos import EVENTS, QUIET_PUBLISHER, QUIET_SUBSCRIPTION, SENSOR
from sensor_msgs.msg import JointState, JoyFeedback, JoyFeedbackArray
from std_msgs.msg import String

from rov_teleop_mapping.grasp_feedback import GraspConfig, GraspDetector, RumblePlayer

_D = GraspConfig()
# joy_node and joy_linux_node subscribe to joy/set_feedback with rclcpp::QoS(10):
# reliable, volatile, keep last 10.
FEEDBACK_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                          reliability=ReliabilityPolicy.RELIABLE)
# cmd_gripper older than this no longer says what the gripper does: the servo output
# (joint_states) is taken instead, where it comes.
COMMAND_STALE = 1.0
CONFIG_PARAMS = ('stroke_time', 'dead_band', 'closed_end', 'stall_time', 'stall_fraction',
                 'slip_motion', 'jaw_timeout')


def _topic(value: Any) -> str | None:
    return None if ' ' not in value else 'must have no spaces'


PARAMS = [
    Param('jaw_topic', '', 'JointState whose gripper position is the jaw opening (0 closed '
          '.. 1 open), from a jaw sensor or the simulator (sim_node/joint_states); empty: '
          'none, the jaw is estimated from the command (a real Newton gripper)',
          rule=_topic, read_only=True),
    Param('feedback_topic', 'joy/set_feedback', 'where the rumble goes (the joy driver '
          'listens here)', rule=lambda v: None if v and ' ' not in v else
          'must be a topic name', read_only=True),
    Param('feedback_type', 'array', 'array: sensor_msgs/JoyFeedbackArray (joy_linux_node); '
          'single: sensor_msgs/JoyFeedback (the SDL joy_node of package joy)',
          choices=('array', 'single'), read_only=True),
    Param('rumble', True, 'send rumble at all (the events and state go out either way)'),
    Param('intensity', 1.0, 'scale of every pulse (1: the patterns as they are)',
          low=0.0, high=1.0),
    Param('stroke_time', _D.stroke_time, 'time the jaws take from closed to fully open at '
          'full command', 's', low=0.1, high=30.0),
    Param('dead_band', _D.dead_band, 'commands smaller than this leave the motor standing',
          low=0.0, high=0.9),
    Param('closed_end', _D.closed_end, 'jaw openings at or below this are the closed end '
          'stop', low=0.0, high=0.9),
    Param('stall_time', _D.stall_time, 'how long a closing jaw must stand still to have '
          'stopped', 's', low=0.05, high=5.0),
    Param('stall_fraction', _D.stall_fraction, 'standing still: closing less than this '
          'share of what the command would close it by, over stall_time', low=0.01,
          high=0.99),
    Param('slip_motion', _D.slip_motion, 'a held jaw that moves this far (share of the '
          'stroke) has let go', low=0.005, high=0.9),
    Param('jaw_timeout', _D.jaw_timeout, 'a jaw sample older than this is not judged by '
          '(the estimate takes over)', 's', low=0.05, high=10.0),
    Param('rate', 20.0, 'how often the node looks at the state and plays the pulses', 'Hz',
          low=5.0, high=200.0, read_only=True),
]


class GraspFeedbackNode(Node):
    """Grasp events from the gripper command and jaw, felt on the operator's gamepad."""

    def __init__(self, **kwargs) -> None:
        super().__init__('grasp_feedback', **kwargs)
        self.params = NodeParameters(self, PARAMS, check=self._check,
                                     on_change=self._on_change)
        p = self.params
        self.detector = GraspDetector(self._config())
        self.player = RumblePlayer(scale=p['intensity'])
        self._cmd_at = -math.inf
        self._last_state: tuple | None = None
        self._last_event = ''
        kind = JoyFeedbackArray if p['feedback_type'] == 'array' else JoyFeedback
        self.pub_feedback = self.create_publisher(kind, p['feedback_topic'], FEEDBACK_QOS,
                                                  event_callbacks=QUIET_PUBLISHER)
        self.pub_events = self.create_publisher(String, '~/events', EVENTS,
                                                event_callbacks=QUIET_PUBLISHER)
        self.pub_state = self.create_publisher(DiagnosticStatus, '~/state', SENSOR,
                                               event_callbacks=QUIET_PUBLISHER)
        sub = self.create_subscription
        sub(JointState, 'cmd_gripper', self._on_command, SENSOR,
            event_callbacks=QUIET_SUBSCRIPTION)
        sub(JointState, 'joint_states', self._on_servo, SENSOR,
            event_callbacks=QUIET_SUBSCRIPTION)
        if p['jaw_topic']:
            sub(JointState, p['jaw_topic'], self._on_jaw, SENSOR,
                event_callbacks=QUIET_SUBSCRIPTION)
        self.create_timer(1.0 / p['rate'], self._tick)
        self.create_timer(0.5, lambda: self._publish_state(force=True))
        source = f'jaw from {p["jaw_topic"]}' if p['jaw_topic'] else \
            'no jaw sensor: jaw estimated from the command'
        self.get_logger().info(f'grasp feedback: {source}; rumble on {p["feedback_topic"]} '
                               f'({kind.__name__})')

    # ----- parameters ------------------------------------------------------------------
    def _config(self, values: dict[str, Any] | None = None) -> GraspConfig:
        values = values or self.params.values
        return GraspConfig(**{name: float(values[name]) for name in CONFIG_PARAMS})

    @staticmethod
    def _check(values: dict[str, Any]) -> str | None:
        return GraspConfig(**{name: float(values[name]) for name in CONFIG_PARAMS}).problem()

    def _on_change(self, changed: dict[str, Any]) -> None:
        if any(name in CONFIG_PARAMS for name in changed):
            self.detector.config = self._config()
        if 'intensity' in changed:
            self.player.scale = changed['intensity']

    # ----- inputs ----------------------------------------------------------------------
    def _now(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    @staticmethod
    def _gripper(msg: JointState, field: str) -> float | None:
        values = getattr(msg, field)
        for name, value in zip(msg.name, values):
            if name == 'gripper':
                return float(value)
        return None

    def _on_command(self, msg: JointState) -> None:
        velocity = self._gripper(msg, 'velocity')
        if velocity is None or not math.isfinite(velocity):
            self._warn_bad('cmd_gripper without a finite gripper velocity')
            return
        self._cmd_at = self._now()
        self._handle(self.detector.command(self._cmd_at, velocity))

    def _on_servo(self, msg: JointState) -> None:
        servo = self._gripper(msg, 'position')
        now = self._now()
        if servo is None or not math.isfinite(servo) or now - self._cmd_at <= COMMAND_STALE:
            return   # no gripper there (camera tilt only), or cmd_gripper says it already
        self._handle(self.detector.command(now, servo))

    def _on_jaw(self, msg: JointState) -> None:
        opening = self._gripper(msg, 'position')
        if opening is None or not math.isfinite(opening):
            self._warn_bad(f'{self.params["jaw_topic"]} without a finite gripper position')
            return
        self._handle(self.detector.jaw(self._now(), opening))

    def _warn_bad(self, what: str) -> None:
        self.get_logger().warning(f'grasp feedback: ignored {what}',
                                  throttle_duration_sec=5.0)

    # ----- outputs ---------------------------------------------------------------------
    def _tick(self) -> None:
        now = self._now()
        self._handle(self.detector.update(now))
        intensity = self.player.due(now)
        if intensity is not None and self.params['rumble']:
            self._rumble(intensity)

    def _handle(self, events) -> None:
        for event in events:
            self._last_event = event.kind
            self.get_logger().info(f'grasp feedback: {event.message()}')
            self.pub_events.publish(String(data=event.message()))
            self.player.play(event.kind, event.t)
        if events:
            intensity = self.player.due(self._now())  # the first pulse now, not next tick
            if intensity is not None and self.params['rumble']:
                self._rumble(intensity)
        self._publish_state()

    def _rumble(self, intensity: float) -> None:
        one = JoyFeedback(type=JoyFeedback.TYPE_RUMBLE, id=0, intensity=float(intensity))
        if self.params['feedback_type'] == 'array':
            self.pub_feedback.publish(JoyFeedbackArray(array=[one]))
        else:
            self.pub_feedback.publish(one)

    def _publish_state(self, force: bool = False) -> None:
        d = self.detector
        now = self._now()
        measured = d.measured(now)
        opening = d.opening(now)
        held = {True: 'true', False: 'false', None: 'unknown'}[d.held]
        key = (held, round(opening, 2), measured, round(d.velocity, 2), self._last_event)
        if not force and key == self._last_state:
            return
        self._last_state = key
        status = DiagnosticStatus(name=self.get_fully_qualified_name(),
                                  hardware_id='newton_gripper')
        status.level = DiagnosticStatus.OK
        status.message = {'true': 'holding an object (inferred: the jaws stopped on it)',
                          'false': 'nothing held',
                          'unknown': 'jaws closed; whether on an object is not measured'}[held]
        values = {'held': held, 'jaw_opening': f'{opening:.3f}',
                  'jaw_source': 'measured' if measured else 'estimated',
                  'command': f'{d.velocity:.3f}', 'last_event': self._last_event}
        status.values = [KeyValue(key=k, value=v) for k, v in values.items()]
        self.pub_state.publish(status)


def main(args: list[str] | None = None) -> None:
    node_main(GraspFeedbackNode, args, executor=None, description=(
        'Grasp feedback: the gripper command and jaw in; rumble on joy/set_feedback and '
        'grasp events out (see docs/console.md). Parameters go after --ros-args -p '
        'name:=value.'))


if __name__ == '__main__':
    main()
