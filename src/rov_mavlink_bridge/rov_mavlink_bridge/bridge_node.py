# SPDX-License-Identifier: Apache-2.0
"""ROS 2 node around BridgeCore: command topics in, vehicle state and telemetry out."""
import collections
import functools
import math
import threading
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PointStamped, Twist, TwistStamped
from nav_msgs.msg import Odometry
from rcl_interfaces.msg import Log
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup, ReentrantCallbackGroup
from rclpy.node import Node
from rclpy.task import Future
from rov_common.command_cdr import (
    CdrError,
    float64_bytes,
    parse_joint_state,
    parse_point_stamped,
    parse_twist_stamped,
)
from rov_common.entry import node_main
from rov_common.params import NodeParameters, Param
from rov_common.qos import (
    COMMANDS_SUBSCRIBER,
    EVENTS,
    LATCHED,
    LOG,
    QUIET_PUBLISHER,
    QUIET_SUBSCRIPTION,
    SENSOR,
)
from rov_common.sim_clock import ClockPace
from rov_common.spin import SideNode
from sensor_msgs.msg import BatteryState, Imu, JointState
from std_msgs.msg import Float64
from std_srvs.srv import SetBool, Trigger

from rov_mavlink_bridge.bridge_core import (
    BridgeCore,
    CoreConfig,
    KEEPALIVE_GRACE,
    message_id,
)
from rov_mavlink_bridge.commands import (
    arm_command,
    CommandError,
    GripperConfig,
    pwm_to_gripper,
    Scaling,
    set_mode_command,
)
from rov_mavlink_bridge.connection import DEFAULT_URL, parse_connection
from rov_mavlink_bridge.link_stats import percentile
from rov_mavlink_bridge.param_sync import FAILED
from rov_mavlink_bridge.telemetry import (
    camtilt_to_angle,
    frd_to_flu,
    LocalOrigin,
    log_level,
    mode_name,
    MODES,
    ned_frd_to_enu_flu,
    ned_to_enu,
    pressure_to_depth,
    result_name,
    rotate_inverse,
    severity_name,
    statustext_text,
)
from rov_mavlink_bridge.vehicle_link import VehicleLink

SERVICE_MODES = ('manual', 'stabilize', 'alt_hold', 'surface')
DEPTH_SOURCES = ('vfr_hud', 'scaled_pressure2', 'global_position_int')
TILT_METHODS = ('mount_control', 'gimbal_manager')
GRIPPER_MODES = ('servo', 'gripper')
LATENCY_KINDS = ('velocity', 'depth', 'tilt', 'gripper')
CAMTILT_ENCODINGS = ('normalized', 'degrees', 'radians')


def parse_stream_rates(entries: list[str]) -> dict[str, float]:
    """['ATTITUDE:10', 'VFR_HUD:4'] -> {'ATTITUDE': 10.0, ...}; ValueError with reason."""
    rates: dict[str, float] = {}
    for entry in entries:
        if not entry.strip():
            continue
        name, sep, rate = entry.replace('=', ':').partition(':')
        name = name.strip().upper()
        try:
            value = float(rate)
        except ValueError:
            value = math.nan
        if not sep or not math.isfinite(value) or value < 0:
            raise ValueError(f'entry {entry!r}: expected MESSAGE:Hz, Hz >= 0')
        if message_id(name) is None:
            raise ValueError(f'entry {entry!r}: unknown MAVLink message')
        rates[name] = value
    return rates


def parse_signing_key(text: str) -> bytes | None:
    text = text.strip()
    if not text:
        return None
    try:
        key = bytes.fromhex(text)
    except ValueError as err:
        raise ValueError('must be hexadecimal') from err
    if len(key) != 32:
        raise ValueError(f'must be 64 hex digits (32 bytes), not {len(text)}')
    return key


def _raises(parse):
    """Rule from a parser: its ValueError message is what is wrong."""
    def rule(value) -> str | None:
        try:
            parse(value)
        except ValueError as err:
            return str(err)
        return None
    return rule


def _ro(name, default, description, unit='', low=None, high=None, **kw) -> Param:
    return Param(name, default, description, unit, low, high, read_only=True, **kw)


PARAMS: tuple[Param, ...] = (
    _ro('connection', DEFAULT_URL,
        'vehicle link: tcp:host:port, udpin:host:port, udpout:host:port, /dev/ttyX[:baud], '
        'or mavros URLs tcp://, udp://bind@remote, serial:///dev/ttyX:baud',
        rule=_raises(parse_connection), rule_text='a connection string'),
    _ro('baud', 115200, 'serial baud rate when the connection names none', 'bit/s',
        1200, 4000000),
    _ro('system_id', 255, 'our MAVLink system id (ArduSub accepts sticks from its '
        'SYSID_MYGCS, default 255)', '', 1, 255),
    _ro('component_id', 190, 'our MAVLink component id (190: MAV_COMP_ID_MISSIONPLANNER)',
        '', 1, 255),
    _ro('target_system', 0, 'vehicle system id; 0 learns it from the first vehicle '
        'heartbeat (and again after a disconnect)', '', 0, 255),
    _ro('heartbeat_rate', 1.0, 'GCS HEARTBEAT rate', 'Hz', 0.2, 10.0),
    Param('heartbeat_timeout', 3.0, 'vehicle heartbeat age after which the link counts '
          'as lost (vehicle/state link=lost, connected=false)', 's', 0.5, 60.0),
    _ro('reconnect_period', 1.0, 'time between attempts to reopen a lost link', 's',
        0.1, 30.0),
    _ro('signing_key', '', 'MAVLink 2 signing secret, 64 hex digits (32 bytes); empty: '
        'no signing', rule=_raises(parse_signing_key), rule_text='64 hex digits or empty'),
    _ro('signing_link_id', 1, 'MAVLink 2 signing link id', '', 0, 255),
    _ro('signing_accept_unsigned', False, 'with a signing key, still accept unsigned '
        'telemetry from the vehicle'),
    _ro('cmd_vel_stamped', True, 'cmd_vel is geometry_msgs/TwistStamped (true) or Twist '
        '(false, as teleop_twist_joy publishes_stamped false)'),
    Param('control_rate', 30.0, 'most MANUAL_CONTROL (and of each other command kind) '
          'per second on the link, immediate sends included; the keepalive rate when '
          'commands stop', 'Hz', 1.0, 100.0),
    Param('send_immediately', True, 'send a new command at once while its kind stays '
          'within control_rate (two sends at least half a period apart), else the moment '
          'it does; false: only the steady sends at control_rate'),
    Param('suppress_unchanged', False, 'skip steady-rate sends of an unchanged '
          'MANUAL_CONTROL (thin links)'),
    Param('keepalive_period', 1.0, 'with suppress_unchanged: re-send an unchanged '
          'command at least this often; 2 x keepalive_period + 1/control_rate must stay '
          'below pilot_timeout', 's', 0.1, 2.5),
    Param('stale_timeout', 0.5, 'time without a command before the bridge sends neutral '
          '(sticks centred, gripper stopped)', 's', 0.05, 2.5),
    Param('pilot_timeout', 1.0, "FS_PILOT_TIMEOUT set on the vehicle on every connect: "
          "the vehicle's own failsafe goes neutral when MANUAL_CONTROL stops this long",
          's', 0.1, 3.0),
    Param('param_attempts', 5, 'PARAM_SET sends before an unconfirmed vehicle parameter '
          'is reported failed', '', 1, 20),
    Param('param_retry_period', 1.0, 'time between PARAM_SET re-sends while the vehicle '
          'has not confirmed the value', 's', 0.1, 10.0),
    Param('max_forward_speed', 0.95, 'forward speed that gives full stick x=1000', 'm/s',
          0.01, 10.0),
    Param('max_lateral_speed', 0.7, 'lateral speed that gives full stick |y|=1000', 'm/s',
          0.01, 10.0),
    Param('max_vertical_speed', 0.67, 'vertical speed that gives z=1000 (up) or 0', 'm/s',
          0.01, 10.0),
    Param('max_yaw_rate', 1.41, 'yaw rate that gives full stick |r|=1000', 'rad/s',
          0.01, 10.0),
    Param('depth_rate', 2.0, 're-send rate of the depth target until reached; 0 sends '
          'it once', 'Hz', 0.0, 20.0),
    Param('depth_tolerance', 0.1, 'depth error at which the target counts as reached',
          'm', 0.01, 5.0),
    Param('max_depth', 100.0, 'deepest depth target accepted; deeper is clamped', 'm',
          0.1, 1000.0),
    Param('depth_source', 'vfr_hud', 'telemetry for the depth topic and depth pursuit',
          choices=DEPTH_SOURCES),
    Param('water_density', 1000.0, 'water density for scaled_pressure2 depth', 'kg/m^3',
          900.0, 1100.0),
    Param('surface_pressure', 1013.25, 'absolute pressure at the surface for '
          'scaled_pressure2 depth', 'hPa', 800.0, 1200.0),
    Param('tilt_method', 'mount_control', 'camera tilt command: mount_control '
          '(MAV_CMD_DO_MOUNT_CONTROL) or gimbal_manager (MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW)',
          choices=TILT_METHODS),
    Param('max_tilt', math.radians(45.0), 'camera tilt limit either way', 'rad', 0.01,
          math.pi / 2),
    Param('camtilt_encoding', 'normalized', 'NAMED_VALUE_FLOAT CamTilt unit: normalized '
          '(ArduSub, 0 up .. 0.5 level .. 1 down), degrees or radians',
          choices=CAMTILT_ENCODINGS),
    Param('gripper_mode', 'servo', 'servo (MAV_CMD_DO_SET_SERVO, proportional) or gripper '
          '(MAV_CMD_DO_GRIPPER, open/close only)', choices=GRIPPER_MODES),
    Param('gripper_channel', 11, 'servo output of the gripper (BlueROV2: AUX 3 = SERVO11)',
          '', 1, 16),
    Param('gripper_neutral_pwm', 1500, 'PWM that stops the gripper motor', 'us', 1000,
          2000),
    Param('gripper_span_pwm', 400, 'PWM offset from neutral at full gripper speed', 'us',
          50, 500),
    Param('gripper_dead_band_pwm', 25, 'PWM offset the motor ignores; non-zero speeds '
          'start beyond it', 'us', 0, 200),
    Param('gripper_open_sign', -1, '-1: PWM below neutral opens (ArduPilot GRIP_RELEASE '
          '1100, GRIP_GRAB 1900); +1: above neutral opens', '', -1, 1,
          rule=lambda v: None if v in (-1, 1) else 'must be -1 or +1',
          rule_text='-1 or +1'),
    Param('gripper_refresh', 1.0, 're-send a moving gripper PWM this often (0: on change '
          'only)', 's', 0.0, 10.0),
    _ro('stream_rates', [''], 'telemetry to request on connect, "MESSAGE:Hz" (e.g. '
        'ATTITUDE:10) via SET_MESSAGE_INTERVAL; Hz 0 stops it; empty entries are ignored',
        rule=_raises(parse_stream_rates), rule_text='MESSAGE:Hz entries'),
    _ro('stop_other_streams', False, 'on connect, stop all vehicle streams first '
        '(REQUEST_DATA_STREAM all, 0) so only stream_rates flow'),
    _ro('stream_check_window', 5.0, "window over which the vehicle's streams are "
        'compared with stream_rates / stop_other_streams; a stream off by more than 2x is '
        're-requested', 's', 1.0, 60.0),
    Param('command_budget', 0.0, 'bytes/s for all that the control loop sends (thin '
          'links); with it, at most one message per tick: changed sticks first, depth / '
          'tilt / gripper when the sticks are unchanged or after aux_max_wait; 0: no budget',
          'B/s', 0.0, 100000.0),
    Param('aux_max_wait', 1.0, 'with command_budget: longest a depth, tilt or gripper '
          'command waits behind changing sticks', 's', 0.1, 10.0),
    Param('tilt_min_change', math.radians(0.5), 'camera tilt changes smaller than this '
          'are not sent', 'rad', 0.0, 0.5),
    _ro('state_rate', 1.0, '/diagnostics publishing rate (vehicle/state is latched and '
        'published on change)', 'Hz', 0.1, 10.0),
    Param('ack_timeout', 3.0, 'time an arm or mode request waits for its COMMAND_ACK, '
          'and again for the HEARTBEAT that confirms it', 's', 0.2, 30.0),
    Param('command_retry_period', 0.5, 'an unacknowledged arm or mode COMMAND_LONG is '
          're-sent this often until ack_timeout', 's', 0.05, 5.0),
)


def check_parameters(p) -> str | None:
    """Rules across parameters (also applied to every live change)."""
    if not 0 <= p['gripper_dead_band_pwm'] < p['gripper_span_pwm']:
        return (f'gripper_dead_band_pwm={p["gripper_dead_band_pwm"]} must be below '
                f'gripper_span_pwm={p["gripper_span_pwm"]}')
    # The vehicle's failsafe must not fire while the bridge is working normally. With
    # immediate sends the keepalive follows the last new command by 1.5 periods.
    periods = 1.0 + KEEPALIVE_GRACE if p['send_immediately'] else 1.0
    # On a thin link (suppress_unchanged) that includes one keepalive lost on the way:
    # two keepalive gaps plus a tick of lateness must stay under FS_PILOT_TIMEOUT.
    if p['suppress_unchanged']:
        gap = max(p['keepalive_period'], periods / p['control_rate'])
        worst = 2.0 * gap + 1.0 / p['control_rate']
        if worst >= p['pilot_timeout']:
            return (f'pilot_timeout={p["pilot_timeout"]:g} s must exceed 2 x '
                    f'keepalive_period + 1/control_rate={worst:g} s, the gap between '
                    'MANUAL_CONTROL at the vehicle when one keepalive is lost')
        return None
    gap = periods / p['control_rate']
    if gap >= p['pilot_timeout']:
        what = f'{periods:g}/control_rate'
        return (f'pilot_timeout={p["pilot_timeout"]:g} s must exceed {what}={gap:g} s, '
                'the longest gap between MANUAL_CONTROL sends')
    return None


def make_config(p) -> CoreConfig:
    """CoreConfig from validated parameter values."""
    return CoreConfig(
        scaling=Scaling(p['max_forward_speed'], p['max_lateral_speed'],
                        p['max_vertical_speed'], p['max_yaw_rate']),
        gripper=GripperConfig(p['gripper_neutral_pwm'], p['gripper_span_pwm'],
                              p['gripper_dead_band_pwm'], p['gripper_open_sign']),
        control_rate=p['control_rate'], send_immediately=p['send_immediately'],
        suppress_unchanged=p['suppress_unchanged'], keepalive_period=p['keepalive_period'],
        stale_timeout=p['stale_timeout'], depth_rate=p['depth_rate'],
        depth_tolerance=p['depth_tolerance'], max_depth=p['max_depth'],
        depth_source=p['depth_source'], water_density=p['water_density'],
        surface_pressure=p['surface_pressure'], tilt_method=p['tilt_method'],
        max_tilt=p['max_tilt'], gripper_mode=p['gripper_mode'],
        gripper_channel=p['gripper_channel'], gripper_refresh=p['gripper_refresh'],
        stream_rates=parse_stream_rates(p['stream_rates']),
        stop_other_streams=p['stop_other_streams'], pilot_timeout=p['pilot_timeout'],
        param_attempts=p['param_attempts'], param_retry_period=p['param_retry_period'],
        stream_check_window=p['stream_check_window'], command_budget=p['command_budget'],
        aux_max_wait=p['aux_max_wait'], tilt_min_change=p['tilt_min_change'])


class BridgeNode(Node):
    """The single owner of what the vehicle is told."""

    def __init__(self, **kwargs) -> None:
        super().__init__('mavlink_bridge', **kwargs)
        self.params = NodeParameters(self, PARAMS, check=check_parameters,
                                     on_change=self._on_params_changed)
        p = self.params
        spec = parse_connection(p['connection'], p['baud'])
        key = parse_signing_key(p['signing_key'])
        config = make_config(p.values)
        self._reject_log: dict[str, float] = {}
        self._reject_lock = threading.Lock()
        self._tilt_angle: float | None = None
        self._gripper_pos: float | None = None
        self._attitude: tuple = ((0.0, 0.0, 0.0, 1.0), (0.0, 0.0, 0.0))
        self._local_seen = -1e9
        self._origin = LocalOrigin()
        self._last_state: tuple | None = None

        # Under use_sim_time (a --rate run) the control loop, the stale-command timeout, the
        # heartbeat and the latencies run on the simulator's clock, as the vehicle's own
        # timers do: at rate R the link carries R times the messages per wall second.
        self.sim_time = bool(self.get_parameter('use_sim_time').value)
        pace = ClockPace(self.get_clock()) if self.sim_time else None
        self.link = VehicleLink(
            spec, source_system=p['system_id'], source_component=p['component_id'],
            clock=pace.now if pace else None,
            target_system=p['target_system'], heartbeat_rate=p['heartbeat_rate'],
            heartbeat_timeout=p['heartbeat_timeout'], reconnect_period=p['reconnect_period'],
            signing_key=key, signing_link_id=p['signing_link_id'],
            accept_unsigned=p['signing_accept_unsigned'],
            on_message=self._on_mavlink, on_event=self._on_event, on_reject=self._on_reject)
        self.core = BridgeCore(self.link, config,
                               clock_ns=lambda: self.get_clock().now().nanoseconds,
                               on_latency=self._on_latency, on_event=self._on_event,
                               monotonic=pace.now if pace else None,
                               wait=pace.wait if pace else None)

        # vehicle/state is state a late subscriber needs: latched, published on change.
        self.pub_state = self.create_publisher(DiagnosticStatus, 'vehicle/state', LATCHED,
                                               event_callbacks=QUIET_PUBLISHER)
        # /diagnostics: reliable (diagnostic_aggregator subscribes reliable), periodic.
        self.pub_diag = self.create_publisher(DiagnosticArray, '/diagnostics', EVENTS,
                                              event_callbacks=QUIET_PUBLISHER)
        self.pub_imu = self.create_publisher(Imu, 'imu/data', SENSOR,
                                             event_callbacks=QUIET_PUBLISHER)
        self.pub_depth = self.create_publisher(PointStamped, 'depth', SENSOR,
                                               event_callbacks=QUIET_PUBLISHER)
        self.pub_odom = self.create_publisher(Odometry, 'odom', SENSOR,
                                              event_callbacks=QUIET_PUBLISHER)
        self.pub_battery = self.create_publisher(BatteryState, 'battery', SENSOR,
                                                 event_callbacks=QUIET_PUBLISHER)
        self.pub_joints = self.create_publisher(JointState, 'joint_states', SENSOR,
                                                event_callbacks=QUIET_PUBLISHER)
        # The vehicle's STATUSTEXT, one Log per line: every line is for the pilot, and a
        # console started later wants the recent ones (failsafes raised before it came).
        self.pub_status_text = self.create_publisher(Log, 'vehicle/status_text', LOG,
                                                     event_callbacks=QUIET_PUBLISHER)
        # Each latency sample is a record for the statistics: reliable, room for a burst.
        self.pub_latency = self.create_publisher(Float64, '~/command_latency', EVENTS,
                                                 event_callbacks=QUIET_PUBLISHER)
        # Per kind too: velocity, tilt and gripper commands carry the camera frame's stamp,
        # a depth setpoint the stamp of the depth telemetry it follows.
        self.pub_latency_kind = {
            kind: self.create_publisher(Float64, f'~/command_latency/{kind}', EVENTS,
                                        event_callbacks=QUIET_PUBLISHER)
            for kind in LATENCY_KINDS}
        # The samples go out after the commands waiting beside them, as a task the
        # executor queues behind the events it has (EventsExecutor): two publishes a
        # sample, 0.1-0.2 ms each on a slow host, between a frame's velocity and its tilt
        # and gripper commands, delayed those (py-spy: 12 % of the bridge's CPU).
        self._latency_samples: collections.deque[tuple[str, float]] = collections.deque()
        self._latency_lock = threading.Lock()
        self._latency_queued = False

        commands = MutuallyExclusiveCallbackGroup()
        # Best effort on our side: it matches the mapping node's reliable COMMANDS
        # publishers, and across a DDS tether a lost command is replaced by the next one
        # instead of waiting for a repair (rov_common.qos, docs/tether.md).
        qos = COMMANDS_SUBSCRIBER
        # The stamped commands arrive raw and are read in place (rov_common.command_cdr):
        # rclpy building each one as Python objects cost 0.1-0.2 ms on the frame's path.
        if p['cmd_vel_stamped']:
            self.create_subscription(TwistStamped, 'cmd_vel', self._on_twist_stamped, qos,
                                     callback_group=commands, event_callbacks=QUIET_SUBSCRIPTION,
                                     raw=True)
        else:
            self.create_subscription(Twist, 'cmd_vel', self._on_twist, qos,
                                     callback_group=commands, event_callbacks=QUIET_SUBSCRIPTION)
        self.create_subscription(PointStamped, 'cmd_depth', self._on_depth, qos,
                                 callback_group=commands, event_callbacks=QUIET_SUBSCRIPTION,
                                 raw=True)
        self.create_subscription(JointState, 'cmd_camera_tilt', self._on_tilt, qos,
                                 callback_group=commands, event_callbacks=QUIET_SUBSCRIPTION,
                                 raw=True)
        self.create_subscription(JointState, 'cmd_gripper', self._on_gripper, qos,
                                 callback_group=commands, event_callbacks=QUIET_SUBSCRIPTION,
                                 raw=True)
        # Services wait for the vehicle's answer in a worker thread and await it (async
        # callbacks in a reentrant group): commands keep flowing meanwhile. They live on a
        # side node with an executor of its own, under this node's names: the node itself
        # spins on the EventsExecutor, which cannot run coroutines.
        self._side = SideNode(self, '_services')
        services = ReentrantCallbackGroup()
        self._side.node.create_service(SetBool, self.resolve_service_name('~/arm'),
                                       self._on_arm, callback_group=services)
        for mode in SERVICE_MODES:
            self._side.node.create_service(
                Trigger, self.resolve_service_name(f'~/set_mode/{mode}'),
                functools.partial(self._on_set_mode, mode), callback_group=services)
        self.create_timer(1.0 / p['state_rate'], self._publish_diagnostics)
        self.create_timer(0.1, self._publish_state_on_change)
        self._publish_state()
        if pace is None:
            self.core.start()
        else:  # a simulated clock is 0 until its first /clock: start on it
            self._pace = pace
            self._start_timer = self.create_timer(0.01, self._start_on_clock)
        self.get_logger().info(
            f'bridge: {spec.describe()}, system {p["system_id"]}, '
            f'{"signed" if key else "unsigned"}, MANUAL_CONTROL {p["control_rate"]:g} Hz, '
            f'FS_PILOT_TIMEOUT {p["pilot_timeout"]:g} s')

    def _start_on_clock(self) -> None:
        if self._pace.started():
            self.destroy_timer(self._start_timer)
            self.core.start()

    # ----- parameters ------------------------------------------------------------------
    def _on_params_changed(self, changed: dict) -> None:
        """Apply a live change rclpy has accepted (validated in NodeParameters)."""
        self.core.config = make_config(self.params.values)
        self.link.heartbeat_timeout = self.params['heartbeat_timeout']
        if changed.keys() & {'pilot_timeout', 'param_attempts', 'param_retry_period'}:
            sync = self.core.pilot_timeout
            sync.max_attempts = self.params['param_attempts']
            sync.retry_period = self.params['param_retry_period']
            if self.link.state.connected:
                sync.restart(self.params['pilot_timeout'])
            else:
                sync.value = self.params['pilot_timeout']

    # ----- commands in -----------------------------------------------------------------
    def _velocity(self, linear, angular_z: float, stamp_ns: int) -> None:
        try:
            self.core.set_velocity(linear[0], linear[1], linear[2], angular_z, stamp_ns)
        except (CommandError, ValueError) as err:
            self._on_reject('bad command', f'cmd_vel rejected ({err}); sticks neutral')

    def _on_twist_stamped(self, data: bytes) -> None:
        try:
            cmd = parse_twist_stamped(data)
        except CdrError as err:
            # Unreadable is as bad as NaN: the sticks go neutral, not stay where they were.
            self.core.drop_velocity()
            self._on_reject('bad command', f'cmd_vel unreadable ({err}); sticks neutral')
            return
        self._velocity(cmd.linear, cmd.angular[2], cmd.stamp.ns)

    def _on_twist(self, msg: Twist) -> None:
        self._velocity((msg.linear.x, msg.linear.y, msg.linear.z), msg.angular.z,
                       self.get_clock().now().nanoseconds)

    def _on_depth(self, data: bytes) -> None:
        try:
            cmd = parse_point_stamped(data)
            self.core.set_depth(cmd.point[2], cmd.stamp.ns)
        except (CdrError, CommandError, ValueError) as err:
            self._on_reject('bad command', f'cmd_depth rejected ({err})')

    @staticmethod
    def _joint(data: bytes, name: str, field: str) -> tuple[float, int]:
        """Return a JointState's value of one joint and its stamp (ns)."""
        msg = parse_joint_state(data)
        values = getattr(msg, field)
        if name in msg.name:
            index = msg.name.index(name)
        elif not msg.name and len(values) == 1:
            index = 0
        else:
            raise CommandError(f'no {name!r} in name {list(msg.name)}')
        if index >= len(values):
            raise CommandError(f'{name!r} has no {field}')
        return float(values[index]), msg.stamp.ns

    def _on_tilt(self, data: bytes) -> None:
        try:
            self.core.set_tilt(*self._joint(data, 'camera_tilt', 'position'))
        except (CdrError, CommandError, ValueError) as err:
            self._on_reject('bad command', f'cmd_camera_tilt rejected ({err})')

    def _on_gripper(self, data: bytes) -> None:
        try:
            self.core.set_gripper(*self._joint(data, 'gripper', 'velocity'))
        except (CdrError, CommandError, ValueError) as err:
            self._on_reject('bad command', f'cmd_gripper rejected ({err}); gripper holds')

    # ----- services --------------------------------------------------------------------
    async def _in_worker(self, work, *args):
        """Run a blocking exchange with the vehicle off the executor and await its result.

        The executor keeps serving commands meanwhile (async service pattern), with a
        single-threaded executor too.
        """
        future = Future(executor=self._side.executor)

        def run() -> None:
            try:
                future.set_result(work(*args))
            except Exception as err:  # noqa: BLE001 - handed to the awaiting callback
                future.set_exception(err)
        threading.Thread(target=run, name='mavlink-service', daemon=True).start()
        return await future

    async def _on_arm(self, request: SetBool.Request, response: SetBool.Response
                      ) -> SetBool.Response:
        response.success, response.message = await self._in_worker(self._arm, request.data)
        return response

    async def _on_set_mode(self, mode: str, request: Trigger.Request,
                           response: Trigger.Response) -> Trigger.Response:
        response.success, response.message = await self._in_worker(self._set_mode, mode)
        return response

    def _arm(self, want: bool) -> tuple[bool, str]:
        verb = 'arm' if want else 'disarm'
        state = self.link.snapshot()
        if not state.connected:
            return False, f'{verb}: vehicle not connected'
        if state.armed == want:
            # Idempotent: nothing is sent, so nothing can be applied twice.
            return True, f'{verb}: heartbeat already says {"armed" if want else "disarmed"}'
        if want:
            # Never an arm without fresh pilot input: armed on an old pilot-input timer, the
            # vehicle's failsafe would disarm it again at once.
            self.core.send_pilot_input()
        return self._exchange(verb, arm_command(want), lambda s: s.armed == want,
                              lambda s: 'armed' if s.armed else 'disarmed')

    def _set_mode(self, mode: str) -> tuple[bool, str]:
        state = self.link.snapshot()
        if not state.connected:
            return False, f'{mode}: vehicle not connected'
        number = MODES[mode]
        if state.custom_mode == number:
            return True, f'{mode}: heartbeat already says {mode}'
        return self._exchange(mode, set_mode_command(number),
                              lambda s: s.custom_mode == number,
                              lambda s: f'mode {mode_name(s.custom_mode)}')

    def _exchange(self, verb: str, command, confirmed, describe) -> tuple[bool, str]:
        """Send until COMMAND_ACK, then wait for the HEARTBEAT that shows the result.

        Bounded: at most ack_timeout for the ACK and ack_timeout for the heartbeat. An ACK
        lost on the way still succeeds when the heartbeat shows the change; a refusal
        (any result but ACCEPTED) fails at once with the vehicle's reason.
        """
        p = self.params
        timeout = p['ack_timeout']
        outcome = self.link.request(command, timeout, p['command_retry_period'])
        tries = f'{outcome.attempts} send{"s" if outcome.attempts != 1 else ""}'
        if outcome.result not in (None, 0):
            return False, (f'{verb}: refused, COMMAND_ACK {result_name(outcome.result)} '
                           f'({tries}); heartbeat says {describe(self.link.snapshot())}')
        state = self.link.wait_heartbeat(confirmed, timeout)
        ack = 'no COMMAND_ACK' if outcome.result is None else 'COMMAND_ACK ACCEPTED'
        if state is None:
            return False, (f'{verb}: failed, {ack} in {timeout:g} s ({tries}); heartbeat '
                           f'says {describe(self.link.snapshot())}')
        return True, f'{verb}: {ack} ({tries}); heartbeat says {describe(state)}'

    # ----- events, rejections, latency -------------------------------------------------
    def _on_event(self, level: str, text: str) -> None:
        if not self.context.ok():
            return  # shutting down: rosout is gone
        # rclpy ties a severity to the call site: one call per level.
        log = self.get_logger()
        if level == 'error':
            log.error(text)
        elif level == 'warn':
            log.warning(text)
        else:
            log.info(text)

    def _on_reject(self, category: str, detail: str) -> None:
        # Called from the link thread and from command callbacks.
        now = time.monotonic()
        with self._reject_lock:
            due = now - self._reject_log.get(category, -1e9) >= 2.0
            if due:
                self._reject_log[category] = now
        if due:
            self.get_logger().warning(f'rejected ({category}): {detail}')

    def _on_latency(self, kind: str, seconds: float) -> None:
        self._latency_samples.append((kind, seconds))  # any thread: a deque is thread-safe
        with self._latency_lock:
            if self._latency_queued:
                return      # the task queued already takes this one too
            executor = self.executor
            self._latency_queued = executor is not None
        if executor is not None:
            executor.create_task(self._publish_latency)

    def _publish_latency(self) -> None:
        with self._latency_lock:
            self._latency_queued = False
        while self._latency_samples:
            kind, seconds = self._latency_samples.popleft()
            data = float64_bytes(seconds)
            self.pub_latency.publish(data)
            if kind in self.pub_latency_kind:
                self.pub_latency_kind[kind].publish(data)

    # ----- telemetry out (called on the link thread) -----------------------------------
    def _header(self, msg, frame: str) -> None:
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.header.frame_id = frame

    def _on_mavlink(self, msg) -> None:
        self.core.on_message(msg)
        handler = getattr(self, f'_tm_{msg.get_type().lower()}', None)
        if handler is not None:
            handler(msg)

    def _tm_attitude(self, m) -> None:
        q = ned_frd_to_enu_flu(m.roll, m.pitch, m.yaw)
        rates = frd_to_flu(m.rollspeed, m.pitchspeed, m.yawspeed)
        self._attitude = (q, rates)
        imu = Imu()
        self._header(imu, 'base_link')
        imu.orientation.x, imu.orientation.y, imu.orientation.z, imu.orientation.w = q
        imu.angular_velocity.x, imu.angular_velocity.y, imu.angular_velocity.z = rates
        imu.linear_acceleration_covariance[0] = -1.0  # ATTITUDE carries no acceleration
        self.pub_imu.publish(imu)

    def _publish_depth(self, depth: float) -> None:
        point = PointStamped()
        self._header(point, 'odom')
        point.point.z = -depth
        self.pub_depth.publish(point)

    def _tm_vfr_hud(self, m) -> None:
        if self.core.config.depth_source == 'vfr_hud':
            self._publish_depth(-m.alt)

    def _tm_scaled_pressure2(self, m) -> None:
        cfg = self.core.config
        if cfg.depth_source == 'scaled_pressure2':
            self._publish_depth(pressure_to_depth(m.press_abs, cfg.surface_pressure,
                                                  cfg.water_density))

    def _odom(self, east: float, north: float, up: float,
              vel_enu: tuple[float, float, float]) -> None:
        q, rates = self._attitude
        odom = Odometry()
        self._header(odom, 'odom')
        odom.child_frame_id = 'base_link'
        pose = odom.pose.pose
        pose.position.x, pose.position.y, pose.position.z = east, north, up
        pose.orientation.x, pose.orientation.y, pose.orientation.z, pose.orientation.w = q
        body = rotate_inverse(q, vel_enu)
        odom.twist.twist.linear.x, odom.twist.twist.linear.y, odom.twist.twist.linear.z = body
        odom.twist.twist.angular.x, odom.twist.twist.angular.y, \
            odom.twist.twist.angular.z = rates
        self.pub_odom.publish(odom)

    def _tm_local_position_ned(self, m) -> None:
        self._local_seen = time.monotonic()
        self._odom(*ned_to_enu(m.x, m.y, m.z), ned_to_enu(m.vx, m.vy, m.vz))

    def _tm_global_position_int(self, m) -> None:
        if self.core.config.depth_source == 'global_position_int':
            self._publish_depth(-m.relative_alt / 1000.0)
        if time.monotonic() - self._local_seen < 2.0:
            return  # LOCAL_POSITION_NED is the better source while it flows
        east, north = self._origin.to_enu(m.lat, m.lon)
        velocity = ned_to_enu(m.vx / 100.0, m.vy / 100.0, m.vz / 100.0)
        self._odom(east, north, m.relative_alt / 1000.0, velocity)

    def _tm_sys_status(self, m) -> None:
        battery = BatteryState()
        self._header(battery, 'base_link')
        battery.voltage = m.voltage_battery / 1000.0 if m.voltage_battery != 65535 else math.nan
        battery.current = -m.current_battery / 100.0 if m.current_battery >= 0 else math.nan
        battery.percentage = m.battery_remaining / 100.0 if m.battery_remaining >= 0 \
            else math.nan
        battery.charge = battery.capacity = battery.design_capacity = math.nan
        battery.power_supply_status = BatteryState.POWER_SUPPLY_STATUS_DISCHARGING
        battery.present = True
        self.pub_battery.publish(battery)

    def _tm_named_value_float(self, m) -> None:
        name = m.name.rstrip('\x00') if isinstance(m.name, str) else m.name
        if name == 'CamTilt' and math.isfinite(m.value):
            self._tilt_angle = camtilt_to_angle(m.value, self.params['camtilt_encoding'],
                                                self.core.config.max_tilt)
            self._publish_joints()

    def _tm_mount_orientation(self, m) -> None:
        self._tilt_angle = math.radians(m.pitch)
        self._publish_joints()

    def _tm_servo_output_raw(self, m) -> None:
        if self.core.config.gripper_mode != 'servo':
            return
        pwm = getattr(m, f'servo{self.core.config.gripper_channel}_raw', 0)
        if pwm:
            self._gripper_pos = pwm_to_gripper(pwm, self.core.config.gripper)
            self._publish_joints()

    def _publish_joints(self) -> None:
        joints = JointState()
        self._header(joints, 'base_link')
        for name, value in (('camera_tilt', self._tilt_angle), ('gripper', self._gripper_pos)):
            if value is not None:
                joints.name.append(name)
                joints.position.append(value)
        self.pub_joints.publish(joints)

    def _tm_statustext(self, m) -> None:
        text = statustext_text(m.text)
        line = Log(level=log_level(m.severity), name=f'{self.get_name()}.vehicle', msg=text,
                   file='STATUSTEXT', function=f'MAV_SEVERITY_{severity_name(m.severity)}',
                   line=int(m.severity))
        line.stamp = self.get_clock().now().to_msg()
        self.pub_status_text.publish(line)
        log = self.get_logger()
        if m.severity <= 3:
            log.error(f'vehicle: {text}')
        elif m.severity == 4:
            log.warning(f'vehicle: {text}')
        elif m.severity <= 6:
            log.info(f'vehicle: {text}')
        else:
            log.debug(f'vehicle: {text}')

    # ----- state and diagnostics -------------------------------------------------------
    def _link_status(self, s, age: float) -> str:
        """'ok', 'late' (heartbeat older than half the timeout), 'lost' or 'never'."""
        if not s.connected:
            return 'lost' if s.last_heartbeat else 'never'
        return 'late' if age > self.link.heartbeat_timeout / 2 else 'ok'

    def _state(self) -> tuple[DiagnosticStatus, tuple]:
        s = self.link.snapshot()
        age = self.link.clock() - s.last_heartbeat if s.last_heartbeat else math.inf
        link = self._link_status(s, age)
        sync = self.core.pilot_timeout.status()
        mode = mode_name(s.custom_mode) if s.custom_mode >= 0 else 'unknown'
        status = DiagnosticStatus(name='vehicle', hardware_id=f'mavlink sysid {s.system_id}')
        notes = []
        if link == 'ok':
            status.level = DiagnosticStatus.OK
        elif link == 'late':
            status.level = DiagnosticStatus.WARN
            notes.append(f'link late: heartbeat {age:.1f} s old')
        else:
            status.level = DiagnosticStatus.ERROR
        if sync.state == FAILED:
            status.level = max(status.level, DiagnosticStatus.WARN)
            notes.append(f'failsafe not confirmed: {sync.detail}')
        if s.connected:
            status.message = f'{"armed" if s.armed else "disarmed"} {mode}'
        elif link == 'lost':
            status.message = (f'link lost: no vehicle heartbeat for over '
                              f'{self.link.heartbeat_timeout:g} s')
        else:
            status.message = 'vehicle not connected'
        status.message = '; '.join([status.message, *notes])
        values = {'connected': str(s.connected).lower(), 'armed': str(s.armed).lower(),
                  'mode': mode, 'system_id': str(s.system_id), 'link': link,
                  'heartbeat_age': f'{age:.3f}', 'reconnects': str(self.link.reconnects),
                  'pilot_timeout': f'{sync.wanted:g}', 'pilot_timeout_state': sync.state,
                  'pilot_timeout_vehicle': 'unknown' if sync.vehicle_value is None
                  else f'{sync.vehicle_value:g}'}
        status.values = [KeyValue(key=k, value=v) for k, v in values.items()]
        key = (s.connected, s.armed, s.custom_mode, s.system_id, link, sync.state,
               sync.wanted, self.link.reconnects)
        return status, key

    def _publish_state_on_change(self) -> None:
        status, key = self._state()
        if key != self._last_state:
            self._last_state = key
            self.pub_state.publish(status)

    def _publish_state(self) -> None:
        status, self._last_state = self._state()
        self.pub_state.publish(status)

    def _publish_diagnostics(self) -> None:
        state, _ = self._state()
        now = time.monotonic()
        link = self.link
        lat = self.core.latency
        received, lost, loss = link.loss.counts()
        snap = link.snapshot()
        age = self.link.clock() - snap.last_heartbeat if snap.last_heartbeat else math.inf
        # how late the steady-rate sends were against their schedule
        jitter = percentile(self.core.period_errors.values()[-500:], 99)
        link_status = DiagnosticStatus(name=f'{self.get_name()}: link',
                                       hardware_id=link.spec.describe())
        link_status.level = DiagnosticStatus.OK if snap.connected and loss < 10 else \
            DiagnosticStatus.WARN
        link_status.message = f'loss {loss:.1f} %, heartbeat age {age:.2f} s'
        sync = self.core.pilot_timeout.status()
        values = {
            'heartbeat_age': f'{age:.3f}', 'packet_loss_percent': f'{loss:.2f}',
            'packets_received': str(received), 'packets_lost': str(lost),
            'bytes_per_s_in': f'{link.rx_rate.rate(now):.1f}',
            'bytes_per_s_out': f'{link.tx_rate.rate(now):.1f}',
            'command_latency_p50_ms': f'{lat.p(50) * 1e3:.3f}',
            'command_latency_p99_ms': f'{lat.p(99) * 1e3:.3f}',
            'command_latency_samples': str(lat.count),
            'manual_control_sent': str(self.core.manual_sent),
            'manual_control_period_error_p99_ms': f'{jitter * 1e3:.3f}',
            'reconnects': str(link.reconnects),
            'pilot_timeout_state': sync.state, 'pilot_timeout_detail': sync.detail,
        }
        for category, count in sorted(link.rejected.items()):
            values[f'rejected_{category.replace(" ", "_")}'] = str(count)
        for name, count in sorted(link.counts.items()):
            values[name.replace(' ', '_')] = str(count)
        link_status.values = [KeyValue(key=k, value=v) for k, v in values.items()]
        array = DiagnosticArray()
        array.header.stamp = self.get_clock().now().to_msg()
        state.name = f'{self.get_name()}: vehicle'
        array.status = [state, link_status]
        self.pub_diag.publish(array)

    def destroy_node(self) -> None:
        self.core.stop()  # neutral goes out before the link closes
        self._side.destroy()
        super().destroy_node()


def main(args: list[str] | None = None) -> None:
    node_main(BridgeNode, args, description=(
        'ROS 2 <-> ArduSub MAVLink bridge. Parameters go after --ros-args, e.g. bridge_node '
        '--ros-args -p connection:=udpin:0.0.0.0:14550 --params-file bridge.yaml. See '
        'docs/rov_mavlink_bridge.md.'))

