# SPDX-License-Identifier: Apache-2.0
"""ROS 2 node around MappingCore: head pose, hand state and joy in; vehicle commands out.

Each of the four command topics goes out at least at `rate`. A head pose or hand state
(a camera frame, a new value or the same again) sends at once the topics it
feeds under G (head: cmd_vel and cmd_camera_tilt; hand: cmd_gripper), but a topic's
input-caused publishes come at most one per `min_interval`, through a token bucket with
half an interval of slack: a frame that comes early after a late one leaves at once, and
one that would beat the rate leaves when the bucket allows, not at the next tick. Joy is
taken in at every message and goes out with the next command. A command that turns an
output neutral (the dead-man released, an input lost or stale) goes out at once on every
topic, whatever the schedule.
"""
from __future__ import annotations

from dataclasses import fields
import math
from typing import Any

from geometry_msgs.msg import PointStamped, PoseStamped, Twist, TwistStamped
from nav_msgs.msg import Odometry
from rclpy.node import Node
from rov_common.angles import yaw_from_quaternion
from rov_common.command_cdr import (
    CdrError,
    joint_state_bytes,
    parse_joint_state,
    parse_odometry_pose,
    parse_point_stamped,
    parse_pose_stamped,
    point_stamped_bytes,
    Stamp,
    twist_stamped_bytes,
)
from rov_common.entry import node_main
from rov_common.params import NodeParameters, Param, Rule
from rov_common.qos import COMMANDS, LATCHED, QUIET_PUBLISHER, QUIET_SUBSCRIPTION, SENSOR
from rov_common.send_limit import SendLimit
from sensor_msgs.msg import JointState, Joy
from std_msgs.msg import Bool
from std_srvs.srv import Trigger

from rov_teleop_mapping.action_map import DIM
from rov_teleop_mapping.mapping_core import (
    CAMERA_SOURCES,
    Command,
    HAND,
    HEAD,
    MappingConfig,
    MappingCore,
    TOPICS,
    YAW_MODES,
)

_DEFAULTS = MappingConfig()
_ORDER = '(tilt, yaw, forward, vertical, gripper)'
# After a publish a camera frame caused, that topic's tick waits this many periods more
# than one: a frame a little late (processing time varies) still goes out at once instead
# of finding a tick just sent.
TICK_GRACE = 0.5


def _vector(count: int, sign: str = '') -> Rule:
    """Rule: a list of `count` finite numbers, each > 0 (sign '>0') or >= 0 ('>=0')."""
    def rule(value: Any) -> str | None:
        if len(value) != count:
            return f'must hold {count} numbers, not {len(value)}'
        if not all(isinstance(v, (int, float)) and not isinstance(v, bool)
                   and math.isfinite(v) for v in value):
            return 'must hold finite numbers only'
        if sign == '>0' and any(v <= 0.0 for v in value):
            return 'must hold numbers > 0 only'
        if sign == '>=0' and any(v < 0.0 for v in value):
            return 'must hold numbers >= 0 only'
        return None
    return rule


def _param(name: str, description: str, unit: str = '', **kw: Any) -> Param:
    """Declare a field of MappingConfig as a parameter, its default taken from there."""
    value = getattr(_DEFAULTS, name)
    return Param(name, list(value) if isinstance(value, list) else value, description, unit,
                 **kw)


_TIMEOUT = {'low': 0.01, 'high': 10.0}
# Every field of MappingConfig, and the node's own; units as in docs/mapping.md.
PARAMS: tuple[Param, ...] = (
    _param('gain', 'G, row-major: rows u (tilt, yaw, v_r, u_z, gripper), columns a '
           '(pitch, yaw, v_o, a_z, hand)', 'u per a', rule=_vector(DIM * DIM),
           rule_text=f'{DIM}x{DIM} = {DIM * DIM} finite numbers'),
    _param('a_min', 'operator box minimum: head pitch (+ up), head yaw (+ left), forward '
           'stick, depth stick, hand openness - 0.5', 'rad, rad, -, -, -', rule=_vector(DIM),
           rule_text=f'{DIM} finite numbers, each below a_max'),
    _param('a_max', 'operator box maximum', 'rad, rad, -, -, -', rule=_vector(DIM),
           rule_text=f'{DIM} finite numbers, each above a_min'),
    _param('u_min', 'robot box minimum: camera tilt (+ up), yaw rate (+ left), forward, '
           'vertical rate (+ up), gripper', 'rad, rad/s, m/s, m/s, -', rule=_vector(DIM),
           rule_text=f'{DIM} finite numbers, each below u_max'),
    _param('u_max', 'robot box maximum', 'rad, rad/s, m/s, m/s, -', rule=_vector(DIM),
           rule_text=f'{DIM} finite numbers, each above u_min'),
    _param('dead_band', 'dead band per operator action', 'units of a',
           rule=_vector(DIM, '>=0'), rule_text=f'{DIM} numbers >= 0, inside the box'),
    _param('tau', f'low-pass time constant per robot action {_ORDER}', 's',
           rule=_vector(DIM, '>0'), rule_text=f'{DIM} numbers > 0'),
    _param('rate_limit', f'rate limit per robot action {_ORDER}', 'u per s',
           rule=_vector(DIM, '>0'), rule_text=f'{DIM} numbers > 0'),
    _param('head_timeout', 'head pose older than this counts as no face', 's', **_TIMEOUT),
    _param('hand_timeout', 'hand state older than this: the gripper stops', 's', **_TIMEOUT),
    _param('joy_timeout', 'joy older than this: disengaged', 's', **_TIMEOUT),
    _param('odom_timeout', 'odom older than this: no heading control', 's', **_TIMEOUT),
    _param('depth_timeout', 'measured depth older than this is ignored', 's', **_TIMEOUT),
    _param('axis_forward', 'joy axis index for forward velocity', 'index', low=0, high=63),
    _param('axis_depth', 'joy axis index for vertical rate (+ rises)', 'index', low=0,
           high=63),
    _param('scale_forward', 'forward axis scale and sign', low=-10.0, high=10.0),
    _param('scale_depth', 'depth axis scale and sign', low=-10.0, high=10.0),
    _param('enable_button', 'dead-man button index: commands flow while it is held',
           'index', low=0, high=63),
    _param('recalibrate_button', 'button taking the head pose as neutral (-1: none)',
           'index', low=-1, high=63),
    _param('mode_button', 'button toggling yaw_mode rate/heading (-1: none)', 'index',
           low=-1, high=63),
    _param('yaw_mode', "'rate': head yaw drives the yaw rate; 'heading': head yaw offsets "
           'a heading setpoint held by a P-controller on odom', choices=YAW_MODES),
    _param('heading_kp', 'heading P gain', '1/s', low=0.01, high=20.0),
    _param('heading_scale', 'heading offset (rad) per unit of u_yaw (rad/s)', 's',
           low=0.01, high=20.0),
    _param('max_depth', 'depth setpoint upper clamp', 'm', low=0.1, high=1000.0),
    _param('initial_depth', 'depth setpoint before any depth measurement', 'm', low=0.0,
           high=1000.0, rule_text='at most max_depth'),
    _param('wait_for_depth', 'publish cmd_depth only once a depth measurement has been '
           'seen (false: start the setpoint at initial_depth)'),
    _param('quaternion_tolerance', 'a head quaternion whose norm is off 1 by more than '
           'this is "no face"', low=0.001, high=0.5),
    _param('max_dt', 'longest filter step', 's', low=0.001, high=1.0),
    Param('rate', 25.0, 'steady command rate', 'Hz', low=1.0, high=200.0, read_only=True),
    Param('min_interval', 0.03, 'publishes of a topic caused by new head poses or hand '
          'states come at most one per this on average (a token bucket, 1.5 at most: two '
          'at least half of it apart); 0: no limit; a neutral command never waits', 's',
          low=0.0, high=1.0),
    Param('twist_stamped', True, 'cmd_vel as TwistStamped (true) or Twist (false)',
          read_only=True),
    Param('base_frame', 'base_link', 'frame_id of cmd_vel', read_only=True,
          rule=lambda v: None if v else 'must not be empty'),
    Param('depth_frame', 'odom', 'frame_id of cmd_depth', read_only=True,
          rule=lambda v: None if v else 'must not be empty'),
)
_CONFIG_FIELDS = tuple(f.name for f in fields(MappingConfig))
_FLOAT_LISTS = tuple(p.name for p in PARAMS if isinstance(p.default, list))
# head/pose's quaternion for "no face" (docs/interfaces.md)
NO_FACE = (0.0, 0.0, 0.0, 0.0)


def config_of(values: dict[str, Any]) -> MappingConfig:
    """Return the core's configuration for the node's parameter values."""
    return MappingConfig(**{name: list(values[name]) if name in _FLOAT_LISTS
                            else values[name] for name in _CONFIG_FIELDS})


def config_problem(values: dict[str, Any]) -> str | None:
    """Cross-parameter rule: what MappingConfig.validate() refuses, naming the parameters."""
    return config_of(values).validate()


class MappingNode(Node):
    """Mapping node: u = G a with engagement, dead bands, filters and fail-safes."""

    def __init__(self, **kwargs) -> None:
        super().__init__('mapping_node', **kwargs)
        self.params = NodeParameters(self, PARAMS, check=config_problem,
                                     on_change=self._apply_parameters)
        p = self.params
        self.core = MappingCore(config_of(p.values))
        self._warn_unreachable()

        self._base_frame = p['base_frame']
        self._depth_frame = p['depth_frame']
        self._stamped = bool(p['twist_stamped'])
        self._pub_vel = self.create_publisher(TwistStamped if self._stamped else Twist,
                                              'cmd_vel', COMMANDS, event_callbacks=QUIET_PUBLISHER)
        self._pub_depth = self.create_publisher(PointStamped, 'cmd_depth', COMMANDS,
                                                event_callbacks=QUIET_PUBLISHER)
        self._pub_tilt = self.create_publisher(JointState, 'cmd_camera_tilt', COMMANDS,
                                               event_callbacks=QUIET_PUBLISHER)
        self._pub_grip = self.create_publisher(JointState, 'cmd_gripper', COMMANDS,
                                               event_callbacks=QUIET_PUBLISHER)
        # Published on change only: a late subscriber gets the current value from the latch.
        self._pub_engaged = self.create_publisher(Bool, 'engaged', LATCHED,
                                                  event_callbacks=QUIET_PUBLISHER)
        # Raw, read in place (rov_common.command_cdr): rclpy building the head pose, the
        # hand state and the vehicle's odometry as Python objects cost more than using them.
        self.create_subscription(PoseStamped, 'head/pose', self._on_head, SENSOR,
                                 event_callbacks=QUIET_SUBSCRIPTION, raw=True)
        self.create_subscription(JointState, 'hand/state', self._on_hand, SENSOR,
                                 event_callbacks=QUIET_SUBSCRIPTION, raw=True)
        self.create_subscription(Joy, 'joy', self._on_joy, SENSOR,
                                 event_callbacks=QUIET_SUBSCRIPTION)
        self.create_subscription(Odometry, 'odom', self._on_odom, SENSOR,
                                 event_callbacks=QUIET_SUBSCRIPTION, raw=True)
        self.create_subscription(PointStamped, 'depth', self._on_depth, SENSOR,
                                 event_callbacks=QUIET_SUBSCRIPTION, raw=True)
        self.create_service(Trigger, '~/recalibrate', self._on_recalibrate)
        # One timer, re-armed after every step for the earliest of: a topic's tick (no
        # publish for a period), the bucket letting a held camera input go, and the
        # moment the first fresh input goes stale (a lost input turns neutral then, not
        # up to a period later).
        self._timer = self.create_timer(1.0 / p['rate'], self._on_timer)
        self._last_engaged: bool | None = None
        self._last_face: bool | None = None
        self._last_valid: tuple[bool, ...] = (False,) * DIM
        self._last_publish_ns: int | None = None
        # Per topic: last publish (any), the bucket of its input-caused publishes, whether
        # the last one was input-caused, and the topics whose new camera input waits for
        # the bucket.
        self._topic_pub_ns: dict[str, int | None] = dict.fromkeys(TOPICS)
        self._input_limits: dict[str, SendLimit | None] = dict.fromkeys(TOPICS)
        self._topic_by_input: dict[str, bool] = dict.fromkeys(TOPICS, False)
        self._held: set[str] = set()
        self.last_command: Command | None = None
        self.published = 0
        self.get_logger().info(
            f'mapping ready: yaw_mode {self.core.yaw_mode}, dead-man button '
            f'{p["enable_button"]}, commands at {p["rate"]:g} Hz, a new head pose or hand '
            f'state at once (each topic at most one per {p["min_interval"] * 1e3:.0f} ms)')

    # Parameters ---------------------------------------------------------------------

    def _apply_parameters(self, changed: dict[str, Any]) -> None:
        """Post-set: the change was validated and accepted; adopt it."""
        if not set(changed) & set(_CONFIG_FIELDS):
            return
        config = config_of(self.params.values)
        reason = self.core.reconfigure(config)
        if reason:   # validated before, so this would be a bug: say so, keep the old one
            self.get_logger().error(f'accepted parameters not adopted: {reason}')
            return
        if 'yaw_mode' in changed:
            self.core.yaw_mode = config.yaw_mode
        self._warn_unreachable()

    def _warn_unreachable(self) -> None:
        corner = self.core.map.unreachable_corner()
        if corner is not None:
            self.get_logger().warn(f'G does not reach all of U (e.g. corner {corner.tolist()}): '
                                   'Hauser reachability is lost with these parameters')

    # Inputs -------------------------------------------------------------------------

    def _now(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    @staticmethod
    def _ns(header) -> int:
        return header.stamp.sec * 1_000_000_000 + header.stamp.nanosec

    def _on_head(self, data: bytes) -> None:
        try:
            msg = parse_pose_stamped(data)
            q, stamp_ns = msg.orientation, msg.stamp.ns
        except CdrError as err:
            self.get_logger().error(f'head/pose unreadable ({err}): no face',
                                    throttle_duration_sec=2.0)
            q, stamp_ns = NO_FACE, self.get_clock().now().nanoseconds
        if not all(map(math.isfinite, q)):
            self.get_logger().error(f'head/pose with a non-finite quaternion {q}: no face',
                                    throttle_duration_sec=2.0)
        face = self.core.set_head(q, stamp_ns, self._now())
        if face != self._last_face:
            self.get_logger().info('face found' if face else 'no face: yaw stops, tilt holds')
            self._last_face = face
        self._update(source=HEAD)

    def _on_hand(self, data: bytes) -> None:
        try:
            msg = parse_joint_state(data)
        except CdrError as err:
            # As a state without a hand_open value: the gripper stops.
            self.get_logger().error(f'hand/state unreadable ({err}): gripper stops',
                                    throttle_duration_sec=2.0)
            self.core.set_hand(['unreadable'], [math.nan], self.get_clock().now().nanoseconds,
                               self._now())
        else:
            error = self.core.set_hand(list(msg.name), list(msg.position), msg.stamp.ns,
                                       self._now())
            if error:
                self.get_logger().error(f'{error}: gripper stops', throttle_duration_sec=2.0)
        self._update(source=HAND)

    def _on_joy(self, msg: Joy) -> None:
        error, events = self.core.set_joy(list(msg.axes), list(msg.buttons),
                                          self._ns(msg.header), self._now())
        if error:
            self.get_logger().error(f'{error}: disengaged', throttle_duration_sec=2.0)
        for event in events:
            if event == 'recalibrate':
                ok, text = self.core.recalibrate()
                (self.get_logger().info if ok else self.get_logger().warn)(text)
            elif event == 'mode':
                self.get_logger().info(f'yaw mode: {self.core.toggle_yaw_mode()}')
        self._update()

    def _on_odom(self, data: bytes) -> None:
        try:
            msg = parse_odometry_pose(data)
        except CdrError as err:
            self.get_logger().error(f'odom unreadable ({err})', throttle_duration_sec=2.0)
            return
        q = msg.orientation
        yaw = yaw_from_quaternion(*q) if all(map(math.isfinite, q)) else math.nan
        self.core.set_odom_yaw(yaw, msg.stamp.ns, self._now())

    def _on_depth(self, data: bytes) -> None:
        try:
            msg = parse_point_stamped(data)
        except CdrError as err:
            self.get_logger().error(f'depth unreadable ({err})', throttle_duration_sec=2.0)
            return
        self.core.set_measured_depth(-msg.point[2], msg.stamp.ns, self._now())

    def _on_recalibrate(self, _request, response):
        response.success, response.message = self.core.recalibrate()
        return response

    # Output -------------------------------------------------------------------------

    def _on_timer(self) -> None:
        self._update()

    def _update(self, source: str | None = None) -> None:
        """Step the core at every input (its filters see every sample); publish per schedule.

        Stepping at every message keeps the filters' history independent of the publish
        schedule, so the commands are those of a node that published every step.
        """
        now = self.get_clock().now()
        ns = now.nanoseconds
        cmd = self.core.step(ns * 1e-9)
        self.last_command = cmd
        # An output that was live and is neutral now (dead-man released, input lost or
        # stale) must reach the vehicle at once: a safety change never waits.
        went_neutral = (self._last_engaged is not False and not cmd.engaged) or any(
            was and not now_valid for was, now_valid in zip(self._last_valid, cmd.valid))
        self._last_valid = cmd.valid
        if source in CAMERA_SOURCES:
            # Every frame, a still head or no hand too: its topics' steady publish goes out
            # with it rather than at a tick's phase, which would carry the frame's stamp
            # up to a frame late (and once the gamepad's, up to a period late).
            self._held.update(self.core.topics_fed_by(source))
        if went_neutral:
            self._publish(cmd, now, set(TOPICS))
        else:
            ready = {t for t in self._held if self._input_wait_ns(t, ns) <= 500_000}
            # A tick that is due goes out with this step, whatever woke it: on simulated
            # time an input that arrives with the clock step would otherwise re-arm the
            # timer past its due moment at every step, and the tick never fired.
            due = {t for t in TOPICS if ns >= self._tick_due(t) - 1_000_000}
            if ready or due:
                self._publish(cmd, now, ready | due, by_input=ready)
        self._reschedule(ns)

    def _tick_due(self, topic: str) -> int:
        """Return when (node clock, ns) a topic is due for its steady publish."""
        last = self._topic_pub_ns[topic]
        if last is None:
            return 0
        periods = 1.0 + TICK_GRACE if self._topic_by_input[topic] else 1.0
        return last + int(periods * 1e9 / self.params['rate'])

    def _input_limit(self, topic: str) -> SendLimit | None:
        """Return the bucket of a topic's input-caused publishes (None: min_interval 0)."""
        interval = self.params['min_interval']
        limit = self._input_limits[topic]
        if interval <= 0.0:
            return None
        if limit is None:
            limit = self._input_limits[topic] = SendLimit(1.0 / interval)
        elif limit.rate != 1.0 / interval:     # a live parameter change
            limit.set_rate(1.0 / interval)
        return limit

    def _input_wait_ns(self, topic: str, ns: int) -> int:
        """Return how long a new camera input of a topic waits for its bucket (0: none)."""
        limit = self._input_limit(topic)
        return 0 if limit is None else int(limit.wait(ns * 1e-9) * 1e9)

    def _reschedule(self, ns: int) -> None:
        moments = [self._tick_due(t) for t in TOPICS]
        moments += [ns + self._input_wait_ns(t, ns) for t in self._held]
        expiry = self.core.next_expiry(ns * 1e-9)
        if expiry is not None:
            # 1 ms past the deadline: at the deadline itself the input still counts as fresh.
            moments.append(int(expiry * 1e9) + 1_000_000)
        self._timer.timer_period_ns = max(min(moments) - ns, 100_000)
        self._timer.reset()

    def _publish(self, cmd: Command, now, topics: set[str],
                 by_input: set[str] = frozenset()) -> None:
        """Publish the command on these topics (by_input: the ones a new input caused)."""
        ns = now.nanoseconds
        self._last_publish_ns = ns
        self.published += 1
        for topic in topics:
            self._topic_pub_ns[topic] = ns
            self._topic_by_input[topic] = topic in by_input
            limit = self._input_limit(topic) if topic in by_input else None
            if limit is not None:
                limit.take(ns * 1e-9)
        self._held -= topics   # what they waited for goes out now
        engaged_changed = cmd.engaged != self._last_engaged
        if engaged_changed:
            self.get_logger().info('engaged' if cmd.engaged else 'disengaged: neutral')

        def stamp(topic: str) -> Stamp:
            ns = cmd.stamps[topic]
            return Stamp.from_ns(now.nanoseconds if ns is None else ns)

        # As CDR bytes (rov_common.command_cdr): rclpy's message building and conversion
        # cost 0.1-0.2 ms a message on the frame's path when the node wakes from idle.
        if 'cmd_vel' in topics:
            if self._stamped:
                self._pub_vel.publish(twist_stamped_bytes(
                    stamp('cmd_vel'), self._base_frame, (cmd.forward, 0.0, 0.0),
                    (0.0, 0.0, cmd.yaw_rate)))
            else:
                twist = Twist()
                twist.linear.x = cmd.forward
                twist.angular.z = cmd.yaw_rate
                self._pub_vel.publish(twist)
        if 'cmd_depth' in topics and cmd.depth_known:
            self._pub_depth.publish(point_stamped_bytes(
                stamp('cmd_depth'), self._depth_frame, (0.0, 0.0, -cmd.depth)))
        elif 'cmd_depth' in topics and cmd.engaged:
            self.get_logger().warn('no depth measurement on depth yet: cmd_depth withheld',
                                   throttle_duration_sec=5.0)
        if 'cmd_camera_tilt' in topics:
            self._pub_tilt.publish(joint_state_bytes(
                stamp('cmd_camera_tilt'), '', ('camera_tilt',), position=(cmd.camera_tilt,)))
        if 'cmd_gripper' in topics:
            self._pub_grip.publish(joint_state_bytes(
                stamp('cmd_gripper'), '', ('gripper',), velocity=(cmd.gripper,)))
        if engaged_changed:
            self._pub_engaged.publish(Bool(data=cmd.engaged))
            self._last_engaged = cmd.engaged


def main(args: list[str] | None = None) -> None:
    node_main(MappingNode, args, description=(
        'Mapping node: head pose, hand state and joy to cmd_vel, cmd_depth, cmd_camera_tilt, '
        'cmd_gripper and engaged by u = G a (see docs/mapping.md). Parameters go after '
        '--ros-args -p name:=value; an invalid one stops the node with one line naming it.'))


if __name__ == '__main__':
    main()
