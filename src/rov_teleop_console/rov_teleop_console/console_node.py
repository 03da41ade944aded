# SPDX-License-Identifier: Apache-2.0
"""ROS 2 node of the operator console: subscribes to the chain, serves the page.

The node only listens and calls services. Its subscriptions fill the ROS-free
TelemetryModel; the ConsoleServer (aiohttp, its own thread and asyncio loop) serves the
page, the WebSocket and the actions. Actions come back to the ROS thread through a guard
condition and go out as asynchronous service calls: nothing ever waits in a callback.
The console has no publisher of any command: motion stays with the operator's dead-man.

Every subscription is best effort and volatile: that matches every publisher profile
the chain uses (reliable or not, latched or not), and an observer never adds
acknowledgement traffic to the chain. The vehicle's STATUSTEXT arrives on the bridge's
vehicle/status_text (rcl_interfaces/Log, transient local: the recent lines reach a
console started later); /rosout brings the bridge's and the mapping node's warnings.
"""
from __future__ import annotations

import concurrent.futures
import math
import os
from pathlib import Path
import queue
import time
from typing import Any

from ament_index_python.packages import get_package_share_directory, PackageNotFoundError
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import PointStamped, PoseArray, PoseStamped, TwistStamped
from nav_msgs.msg import Odometry
import numpy as np
from rcl_interfaces.msg import Log
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message
from rov_common.angles import euler_from_quaternion, unit_quaternion
from rov_common.entry import node_main
from rov_common.params import NodeParameters, Param, ParameterError
from rov_common.qos import EVENTS, LATCHED, LOG, QUIET_SUBSCRIPTION, SENSOR
from sensor_msgs.msg import BatteryState, CompressedImage, Image, Imu, JointState
from std_msgs.msg import Bool, Float64, String
from std_srvs.srv import SetBool, Trigger

from rov_teleop_console.frames import jpeg_size, RawFrame
from rov_teleop_console.landmarks import LandmarkError, pose_array_xy
from rov_teleop_console.overlay import Overlay
from rov_teleop_console.security import AccessPolicy
from rov_teleop_console.server import ConsoleServer, ServerSettings
from rov_teleop_console.telemetry import FailsafeTracker, TelemetryModel, VehicleEvents

MODES = ('manual', 'stabilize', 'alt_hold', 'surface')
# /rosout as rcl publishes it (reliable, transient local): the lines of the last seconds
# reach a console started later.
ROSOUT = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100,
                    reliability=ReliabilityPolicy.RELIABLE,
                    durability=DurabilityPolicy.TRANSIENT_LOCAL)
SEVERITY = {Log.DEBUG: 'debug', Log.INFO: 'info', Log.WARN: 'warning', Log.ERROR: 'error',
            Log.FATAL: 'fatal'}
LEVEL = {DiagnosticStatus.OK: 'ok', DiagnosticStatus.WARN: 'warn',
         DiagnosticStatus.ERROR: 'error', DiagnosticStatus.STALE: 'stale'}


def _no_spaces(value: Any) -> str | None:
    return None if value and ' ' not in value else 'must be a non-empty name without spaces'


PARAMS = [
    Param('bind_address', '127.0.0.1', 'address the HTTP server listens on; any address '
          'but loopback needs an access token', read_only=True),
    Param('port', 8080, 'TCP port of the HTTP server (0: any free port)', low=0,
          high=65535, read_only=True),
    Param('token', '', 'access token (at least 16 URL-safe characters); empty: taken from '
          'the environment variable ROV_CONSOLE_TOKEN, else none on loopback and a '
          'generated one elsewhere', read_only=True),
    Param('static_dir', '', 'folder the page is served from (empty: share/'
          'rov_teleop_console/static)', read_only=True),
    Param('image_topic', 'image_raw/compressed', 'operator camera shown on the page (the '
          "landmark node's input)", rule=_no_spaces, read_only=True),
    Param('image_transport', 'compressed', 'raw: sensor_msgs/Image; compressed: '
          'sensor_msgs/CompressedImage', choices=('raw', 'compressed'), read_only=True),
    Param('annotate', True, 'draw hand/landmarks, the gesture and head/pose on the camera '
          "(false for an image that is annotated already, such as the landmark node's "
          'debug image)'),
    Param('mirror', True, 'mirror the camera as the landmark node does (its mirror '
          'parameter): the landmarks are pixels of the mirrored image'),
    Param('focal_length_px', 0.0, 'camera focal length for drawing the head axes (0: the '
          'image width, as the landmark node assumes)', 'px', low=0.0, high=100000.0),
    Param('rov_image_topic', 'camera/image_raw/compressed', "the ROV's camera, the main "
          'view (sensor_msgs/CompressedImage, JPEG: sent to the browser as it comes; '
          "'' for none)", rule=lambda v: None if ' ' not in v else 'must have no spaces',
          read_only=True),
    Param('max_fps', 15.0, 'most operator camera frames per second sent to each browser',
          'Hz', low=1.0, high=60.0),
    Param('rov_max_fps', 30.0, 'most ROV camera frames per second sent to each browser',
          'Hz', low=1.0, high=60.0),
    Param('jpeg_quality', 75, 'JPEG quality of the frames sent', low=10, high=95),
    Param('max_width', 0, 'frames wider than this are scaled down (0: never)', 'px',
          low=0, high=4096),
    Param('telemetry_rate', 25.0, 'most telemetry messages per second to each browser',
          'Hz', low=1.0, high=60.0),
    Param('max_clients', 8, 'browsers connected at once', low=1, high=64, read_only=True),
    Param('send_timeout', 2.0, 'a browser that takes longer than this to take one message '
          'is dropped', 's', low=0.1, high=30.0, read_only=True),
    Param('bridge_name', 'mavlink_bridge', "the bridge node's name (its services and log)",
          rule=_no_spaces, read_only=True),
    Param('mapping_name', 'mapping_node', "the mapping node's name (recalibrate)",
          rule=_no_spaces, read_only=True),
    Param('sim_name', 'sim_node', "the simulator node's name (its ground-truth topics)",
          rule=_no_spaces, read_only=True),
    Param('grasp_name', 'grasp_feedback', "the grasp feedback node's name (its state and "
          'events: what the HUD shows of the grasp)', rule=_no_spaces, read_only=True),
]
LIVE = ('max_fps', 'rov_max_fps', 'jpeg_quality', 'max_width', 'telemetry_rate')
# The grasp feedback node's events (grasp_feedback/events: 'kind: what was seen'), as the
# log says them.
GRASP_EVENTS = {'grasp': 'closed on an object', 'slip': 'the held object slipped',
                'release': 'released', 'closed_empty': 'closed on nothing',
                'closed': 'jaws closed (nothing measures whether on an object)'}
# The ROV camera's fps and age go to the page this often (s), not with every frame.
ROV_REPORT_PERIOD = 0.25
# How long an action waits for its service to be matched before it is refused (s), and
# how often it looks. A disarm, the safe direction, waits longer: on a slow, loaded host
# the bridge's service was seen in the graph but not matched within 5 s, and the disarm
# was refused (a whole-suite run, 2026-12-24). An arm or a mode change that arrives many
# seconds after the click would surprise the pilot; a late disarm would not.
ACTION_WAIT = 5.0
DISARM_WAIT = 20.0
ACTION_RETRY_PERIOD = 0.2
# Landmarks and head pose older than this are not drawn on a frame (s).
OVERLAY_MAX_AGE = 0.5


def _stamp(header) -> float:
    return header.stamp.sec + header.stamp.nanosec * 1e-9


def _number(values: dict[str, str], key: str) -> float:
    """Return a diagnostic value as a number (NaN where absent or not a number)."""
    try:
        return float(values.get(key, 'nan'))
    except ValueError:
        return math.nan


def _deg(rad: float) -> float:
    return math.degrees(rad) if math.isfinite(rad) else math.nan


def default_static_dir() -> Path:
    try:
        return Path(get_package_share_directory('rov_teleop_console')) / 'static'
    except PackageNotFoundError:
        return Path(__file__).resolve().parent.parent / 'static'


class ConsoleNode(Node):
    """The operator console: telemetry in, page and actions out, never motion."""

    def __init__(self, **kwargs) -> None:
        super().__init__('console', **kwargs)
        self.params = NodeParameters(self, PARAMS, on_change=self._on_change)
        p = self.params
        token = p['token'] or os.environ.get('ROV_CONSOLE_TOKEN', '')
        try:
            policy = AccessPolicy.create(p['bind_address'], p['port'], token)
        except ValueError as err:
            raise self.params.error('token', '***', str(err)) from None
        static = Path(p['static_dir']) if p['static_dir'] else default_static_dir()
        if not (static / 'index.html').is_file():
            raise self.params.error('static_dir', str(static), 'must hold index.html')
        self.model = TelemetryModel()
        self.failsafes = FailsafeTracker()
        self.vehicle_events = VehicleEvents()
        self._requests: queue.SimpleQueue = queue.SimpleQueue()
        self._wake = self.create_guard_condition(self._serve_actions)
        self._service_specs = {
            'arm': (SetBool, f'{p["bridge_name"]}/arm'),
            'recalibrate': (Trigger, f'{p["mapping_name"]}/recalibrate'),
            **{f'mode:{m}': (Trigger, f'{p["bridge_name"]}/set_mode/{m}') for m in MODES},
        }
        self._service_clients = {key: self.create_client(*spec)
                                 for key, spec in self._service_specs.items()}
        # Actions whose service is not matched yet: (since, wait, key, request, answer).
        self._pending: list[tuple[float, float, str, Any, concurrent.futures.Future]] = []
        self._remade: dict[str, float] = {}   # service key -> when its client was made again
        self.create_timer(ACTION_RETRY_PERIOD, self._retry_pending)
        self._frame_times: dict[str, list[float]] = {'camera': [], 'rov_camera': []}
        self._rov_reported = -math.inf
        # The newest perception results, drawn on the next frames: (arrival s, value).
        self._landmarks: tuple[float, np.ndarray | None] | None = None
        self._head: tuple[float, tuple | None, tuple | None] | None = None
        self._label = ''
        self._subscribe()
        self.server = ConsoleServer(self.model, policy, static, self._request_action,
                                    self._settings())
        try:
            self.server.start()
        except OSError as err:
            raise ParameterError(f'console: cannot listen on {p["bind_address"]}:'
                                 f'{p["port"]}: {err}') from None
        self.get_logger().info(f'console: open {self.server.url()}')
        print(f'console: {self.server.url()}', flush=True)

    def _settings(self) -> ServerSettings:
        p = self.params
        return ServerSettings(max_fps=p['max_fps'], rov_max_fps=p['rov_max_fps'],
                              telemetry_rate=p['telemetry_rate'],
                              jpeg_quality=p['jpeg_quality'], max_width=p['max_width'],
                              max_clients=p['max_clients'], send_timeout=p['send_timeout'],
                              modes=MODES)

    def _on_change(self, changed: dict[str, Any]) -> None:
        if any(name in LIVE for name in changed):
            self.server.settings = self._settings()

    # ----- subscriptions ---------------------------------------------------------------
    def _subscribe(self) -> None:
        p = self.params
        sim, bridge = p['sim_name'], p['bridge_name']
        subs = [
            (JointState, 'hand/state', self._on_hand),
            (PoseStamped, 'head/pose', self._on_head),
            (Bool, 'engaged', lambda m: self._set('engaged', engaged=bool(m.data))),
            (TwistStamped, 'cmd_vel', self._on_cmd_vel),
            (PointStamped, 'cmd_depth', lambda m: self._set('cmd_depth', depth=-m.point.z)),
            (JointState, 'cmd_camera_tilt', self._on_cmd_tilt),
            (JointState, 'cmd_gripper', self._on_cmd_gripper),
            (DiagnosticStatus, 'vehicle/state', self._on_vehicle),
            (PointStamped, 'depth', lambda m: self._set('depth', depth=-m.point.z)),
            (Odometry, 'odom', self._on_odom),
            (Imu, 'imu/data', self._on_imu),
            (BatteryState, 'battery', self._on_battery),
            (JointState, 'joint_states', self._on_joints),
            (DiagnosticArray, '/diagnostics', self._on_diagnostics),
            (Float64, f'{bridge}/command_latency',
             lambda m: self._set('latency', last_ms=m.data * 1e3)),
            (Odometry, f'{sim}/odom', self._on_sim_odom),
            (PoseArray, f'{sim}/objects', self._on_sim_objects),
            (String, f'{sim}/grasped', lambda m: self._set('sim_grasped', held=m.data)),
            (JointState, f'{sim}/joint_states', self._on_sim_joints),
            (DiagnosticStatus, f'{p["grasp_name"]}/state', self._on_grasp_state),
        ]
        subs_by_topic = {topic: callback for _, topic, callback in subs}
        latched = {'engaged': ('engaged', Bool, subs_by_topic['engaged']),
                   'vehicle/state': ('vehicle', DiagnosticStatus,
                                     subs_by_topic['vehicle/state']),
                   f'{sim}/grasped': ('sim_grasped', String, subs_by_topic[f'{sim}/grasped']),
                   f'{sim}/objects': ('sim_objects', PoseArray,
                                      subs_by_topic[f'{sim}/objects'])}
        for kind, topic, callback in subs:
            self._listen(kind, topic, callback, SENSOR)
        # Raw: only the 21 pixels are needed, read from the bytes (landmarks.py).
        self.create_subscription(PoseArray, 'hand/landmarks', self._on_landmarks, SENSOR,
                                 event_callbacks=QUIET_SUBSCRIPTION, raw=True)
        self._latched = latched
        self._latched_subscribed: set[str] = set()
        self.create_timer(1.0, self._check_publishers)
        # Both are published transient local: a console that starts after the bridge
        # still gets the recent lines (the last 50 STATUSTEXTs, the last 10 s of rosout).
        self._listen(Log, '/rosout', self._on_log, ROSOUT)
        self._listen(Log, 'vehicle/status_text', self._on_status_text, LOG)
        self._listen(String, f'{p["grasp_name"]}/events', self._on_grasp_event, EVENTS)
        if p['rov_image_topic']:
            self._listen(CompressedImage, p['rov_image_topic'], self._on_rov_compressed,
                         SENSOR)
        if p['image_transport'] == 'compressed':
            self._listen(CompressedImage, p['image_topic'], self._on_compressed, SENSOR)
        else:
            self._listen(Image, p['image_topic'], self._on_image, SENSOR)

    def _listen(self, kind, topic: str, callback, qos) -> None:
        """Subscribe without rclpy's default QoS-event handlers.

        They only log an incompatible QoS, which the console's profiles never are (best
        effort volatile matches every publisher; LATCHED is taken only where a latched
        publisher is seen), yet the executor adds each of them to its wait set on every
        wake-up: with some twenty subscriptions that was about a third of the node's
        executor time.
        """
        self.create_subscription(kind, topic, callback, qos, event_callbacks=QUIET_SUBSCRIPTION)

    def _check_publishers(self) -> None:
        for topic, (group, kind, callback) in self._latched.items():
            infos = self.get_publishers_info_by_topic(topic)
            self.model.set_alive(group, bool(infos))
            # A latched publisher keeps its value for a late subscriber, but only for a
            # transient-local one, and a transient-local subscription is refused by a
            # volatile publisher (with a warning in its log): subscribe so once one is seen.
            if topic not in self._latched_subscribed and any(
                    i.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL
                    for i in infos):
                self._listen(kind, topic, callback, LATCHED)
                self._latched_subscribed.add(topic)
        # Failsafes come from the bridge's log: known while the bridge is there.
        self.model.set_alive('failsafes', self.count_publishers('vehicle/state') > 0)
        self.server.notify()

    def _set(self, group: str, **values: Any) -> None:
        self.model.set(group, values)
        self.server.notify()

    def _now(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def _on_landmarks(self, cdr: bytes) -> None:
        try:
            points = pose_array_xy(cdr)
        except LandmarkError:
            # Another encoding than rmw_fastrtps' little-endian CDR: the slow, sure way.
            msg = deserialize_message(cdr, PoseArray)
            points = np.array([(p.position.x, p.position.y) for p in msg.poses])
        if len(points) != 21:
            points = None
        self._landmarks = (self._now(), points)

    def _on_hand(self, msg: JointState) -> None:
        named = dict(zip(msg.name, msg.position))
        if not named:
            self._label = ''
            self._set('gesture', hand=False)
            return
        decided = named.get('hand_open')
        probability = named.get('hand_open_probability')
        self._label = ('undecided' if decided is None else 'OPEN' if decided >= 0.5
                       else 'CLOSED') + (f' {probability:.2f}' if probability is not None
                                         else '')
        self._set('gesture', hand=True, hand_open=named.get('hand_open'),
                  probability=named.get('hand_open_probability'),
                  openness=named.get('hand_openness'))

    def _on_head(self, msg: PoseStamped) -> None:
        o = msg.pose.orientation
        q = unit_quaternion((o.x, o.y, o.z, o.w))
        p = msg.pose.position
        position = (p.x, p.y, p.z) if (p.x, p.y, p.z) != (0.0, 0.0, 0.0) else None
        self._head = (self._now(), q, position)
        if q is None:
            self._set('head', face=False)
            return
        roll, pitch, yaw = euler_from_quaternion(*q)
        self._set('head', face=True, roll_deg=_deg(roll), pitch_deg=_deg(pitch),
                  yaw_deg=_deg(yaw))

    def _on_cmd_vel(self, msg: TwistStamped) -> None:
        t = msg.twist
        self._set('cmd_vel', forward=t.linear.x, lateral=t.linear.y, yaw_rate=t.angular.z)

    def _on_cmd_tilt(self, msg: JointState) -> None:
        named = dict(zip(msg.name, msg.position))
        if 'camera_tilt' in named:
            self._set('cmd_tilt', tilt_deg=_deg(named['camera_tilt']))

    def _on_cmd_gripper(self, msg: JointState) -> None:
        named = dict(zip(msg.name, msg.velocity))
        if 'gripper' in named:
            self._set('cmd_gripper', speed=named['gripper'])

    def _on_vehicle(self, msg: DiagnosticStatus) -> None:
        values = {kv.key: kv.value for kv in msg.values}
        for text in self.vehicle_events.state(values.get('connected') == 'true',
                                              values.get('armed') == 'true',
                                              values.get('mode', 'unknown')):
            self.model.add_event(text)
        self._set('vehicle', connected=values.get('connected') == 'true',
                  armed=values.get('armed') == 'true', mode=values.get('mode', 'unknown'),
                  heartbeat_age=_number(values, 'heartbeat_age'),
                  level=LEVEL.get(msg.level, '?'), message=msg.message)

    def _on_odom(self, msg: Odometry) -> None:
        o = msg.pose.pose.orientation
        q = unit_quaternion((o.x, o.y, o.z, o.w))
        yaw = euler_from_quaternion(*q)[2] if q else math.nan
        # ENU yaw (0 east, counter-clockwise) to a compass heading (0 north, clockwise).
        heading = (90.0 - math.degrees(yaw)) % 360.0 if q else math.nan
        self._set('odom', heading_deg=heading, x=msg.pose.pose.position.x,
                  y=msg.pose.pose.position.y)

    def _on_imu(self, msg: Imu) -> None:
        o = msg.orientation
        q = unit_quaternion((o.x, o.y, o.z, o.w))
        if q is None:
            return
        roll, pitch, yaw = euler_from_quaternion(*q)
        self._set('imu', roll_deg=_deg(roll), pitch_deg=_deg(pitch), yaw_deg=_deg(yaw))

    def _on_battery(self, msg: BatteryState) -> None:
        self._set('battery', voltage=msg.voltage, current=msg.current,
                  percentage=msg.percentage * 100.0 if math.isfinite(msg.percentage)
                  else math.nan)

    def _on_joints(self, msg: JointState) -> None:
        named = dict(zip(msg.name, msg.position))
        self._set('joints', camera_tilt_deg=_deg(named.get('camera_tilt', math.nan)),
                  gripper=named.get('gripper', math.nan))

    def _on_diagnostics(self, msg: DiagnosticArray) -> None:
        bridge = self.params['bridge_name']
        for status in msg.status:
            if status.name.lstrip('/').split(':')[0].split('/')[-1] != bridge \
                    or not status.name.endswith(': link'):
                continue
            values = {kv.key: kv.value for kv in status.values}
            self._set('link', heartbeat_age=_number(values, 'heartbeat_age'),
                      bytes_in=_number(values, 'bytes_per_s_in'),
                      bytes_out=_number(values, 'bytes_per_s_out'),
                      loss_percent=_number(values, 'packet_loss_percent'),
                      latency_p50_ms=_number(values, 'command_latency_p50_ms'),
                      latency_p99_ms=_number(values, 'command_latency_p99_ms'),
                      level=LEVEL.get(status.level, '?'), message=status.message)

    def _on_grasp_state(self, msg: DiagnosticStatus) -> None:
        values = {kv.key: kv.value for kv in msg.values}
        self._set('grasp', held={'true': True, 'false': False}.get(values.get('held')),
                  jaw_opening=_number(values, 'jaw_opening'),
                  jaw_source=values.get('jaw_source', '?'),
                  command=_number(values, 'command'), last_event=values.get('last_event', ''),
                  level=LEVEL.get(msg.level, '?'), message=msg.message)

    def _on_grasp_event(self, msg: String) -> None:
        # 'kind: what was seen', e.g. 'grasp: the jaws stopped at 0.48 while closing'.
        kind, _, text = msg.data.partition(':')
        kind, text = kind.strip(), text.strip()
        self._set('grasp_event', kind=kind, text=text or kind, t=self._wall())
        self.model.add_log('info', GRASP_EVENTS.get(kind, kind) + (f' ({text})' if text
                                                                  else ''), 'grasp')
        self.server.notify()

    @staticmethod
    def _wall() -> float:
        return time.time()

    def _on_status_text(self, msg: Log) -> None:
        said = _stamp(msg) if msg.stamp.sec > 0 else None
        self.model.add_log(SEVERITY.get(msg.level, 'warning'), msg.msg, 'vehicle', said)
        if self.failsafes.feed(msg.msg):
            self._set('failsafes', active=sorted(self.failsafes.active))
        if VehicleEvents.failsafe_text(msg.msg):
            self.model.add_event(f'"{msg.msg}"', said)
        self.server.notify()

    def _on_log(self, msg: Log) -> None:
        name = msg.name.split('.')[-1]
        bridge = self.params['bridge_name']
        if name == bridge and msg.msg.startswith('vehicle: '):
            return  # the bridge's copy of a STATUSTEXT: it came on vehicle/status_text
        if msg.level >= Log.WARN and name in (bridge, self.params['mapping_name']):
            self.model.add_log(SEVERITY.get(msg.level, 'warning'), msg.msg, name)
            self.server.notify()

    def _on_sim_odom(self, msg: Odometry) -> None:
        pos = msg.pose.pose.position
        o = msg.pose.pose.orientation
        q = unit_quaternion((o.x, o.y, o.z, o.w))
        yaw = euler_from_quaternion(*q)[2] if q else math.nan
        self.model.add_track_point(pos.x, pos.y)
        self._set('sim_odom', x=pos.x, y=pos.y, depth=-pos.z, yaw_deg=_deg(yaw))

    def _on_sim_objects(self, msg: PoseArray) -> None:
        self._set('sim_objects', objects=[[round(p.position.x, 3), round(p.position.y, 3),
                                           round(-p.position.z, 3)] for p in msg.poses])

    def _on_sim_joints(self, msg: JointState) -> None:
        named = dict(zip(msg.name, msg.position))
        self._set('sim_joints', camera_tilt_deg=_deg(named.get('camera_tilt', math.nan)),
                  gripper_opening=named.get('gripper', math.nan))

    # ----- camera ----------------------------------------------------------------------
    def _count_frame(self, group: str) -> float:
        """Note a frame's arrival; returns the group's fps over the last 2 s."""
        now = self.get_clock().now().nanoseconds * 1e-9
        times = self._frame_times[group]
        times.append(now)
        while times and now - times[0] > 2.0:
            times.pop(0)
        return (len(times) - 1) / (times[-1] - times[0]) if len(times) > 1 and \
            times[-1] > times[0] else math.nan

    def _camera(self, stamp: float, width: int, height: int, encoding: str,
                group: str = 'camera') -> None:
        fps = self._count_frame(group)
        now = self.get_clock().now().nanoseconds * 1e-9
        self._set(group, width=width, height=height, encoding=encoding, fps=fps,
                  frame_age=now - stamp if stamp > 0 else math.nan)

    def _overlay(self) -> Overlay | None:
        """Return what to draw on the next frame: the newest perception results."""
        if not self.params['annotate']:
            return None
        now = self._now()
        landmarks = hand_seen = quaternion = position = face_seen = None
        if self._landmarks and now - self._landmarks[0] < OVERLAY_MAX_AGE:
            landmarks = self._landmarks[1]
            hand_seen = landmarks is not None
        if self._head and now - self._head[0] < OVERLAY_MAX_AGE:
            quaternion, position = self._head[1], self._head[2]
            face_seen = quaternion is not None
        return Overlay(landmarks=landmarks, hand_seen=hand_seen,
                       label=self._label if landmarks is not None else '',
                       head_quaternion=quaternion, head_position=position,
                       face_seen=face_seen, mirror=self.params['mirror'],
                       focal_length_px=self.params['focal_length_px'])

    def _on_image(self, msg: Image) -> None:
        stamp = _stamp(msg.header)
        self._camera(stamp, msg.width, msg.height, msg.encoding)
        if self.server.has_clients:  # no client: no copy, no encoding
            self.server.offer_frame(RawFrame(stamp, memoryview(msg.data), msg.encoding,
                                             msg.width, msg.height, msg.step,
                                             self._overlay(), time.time()))

    def _on_compressed(self, msg: CompressedImage) -> None:
        stamp = _stamp(msg.header)
        kind = 'png' if 'png' in msg.format.lower() else 'jpeg'
        self._camera(stamp, 0, 0, kind)
        if self.server.has_clients:
            self.server.offer_frame(RawFrame(stamp, memoryview(msg.data), kind,
                                             overlay=self._overlay(), arrived=time.time()))

    def _on_rov_compressed(self, msg: CompressedImage) -> None:
        # The main view: the camera's JPEG goes to the page unchanged (no decode, no
        # encode); only its size is read from the JPEG's frame header.
        stamp = _stamp(msg.header)
        kind = 'png' if 'png' in msg.format.lower() else 'jpeg'
        if self.server.has_clients:
            self.server.offer_frame(RawFrame(stamp, memoryview(msg.data), kind,
                                             arrived=time.time()), 'rov')
        # Its fps and age for the HUD, a few times a second: a telemetry update per frame
        # would make the page redraw the instruments 30 times a second for nothing.
        now = time.monotonic()
        if now - self._rov_reported >= ROV_REPORT_PERIOD:
            self._rov_reported = now
            width, height = jpeg_size(msg.data) if kind == 'jpeg' else (0, 0)
            self._camera(stamp, width, height, kind, 'rov_camera')
        else:
            self._count_frame('rov_camera')

    # ----- actions (the server thread asks, the ROS thread calls) ----------------------
    def _request_action(self, action: str, args: dict[str, Any]) -> concurrent.futures.Future:
        answer: concurrent.futures.Future = concurrent.futures.Future()
        self._requests.put((action, args, answer))
        self._wake.trigger()
        return answer

    def _serve_actions(self) -> None:
        while True:
            try:
                action, args, answer = self._requests.get_nowait()
            except queue.Empty:
                return
            if action in ('arm', 'disarm'):
                key, request = 'arm', SetBool.Request(data=action == 'arm')
            elif action == 'mode':
                key, request = f'mode:{args["mode"]}', Trigger.Request()
            else:
                key, request = 'recalibrate', Trigger.Request()
            self.get_logger().info(f'console: {action} {args or ""}'.rstrip())
            wait = DISARM_WAIT if action == 'disarm' else ACTION_WAIT
            self._pending.append((time.monotonic(), wait, key, request, answer))
        self._retry_pending()

    def _retry_pending(self) -> None:
        """Call each pending action's service once it is matched; refuse it after a wait.

        A service seen in the graph is not always matched yet (its request and reply
        topics discover separately): a disarm refused at once was lost where waiting a
        moment sends it. A client still unmatched after half the wait is made again, and
        again every half wait: one remake did not always match within a disarm's 20 s.
        """
        now, waiting = time.monotonic(), []
        for since, wait, key, request, answer in self._pending:
            client = self._service_clients[key]
            if client.service_is_ready():
                future = client.call_async(request)
                future.add_done_callback(lambda f, a=answer: a.set_result(
                    (bool(f.result().success), f.result().message) if f.result() is not None
                    else (False, 'the service call failed')))
            elif now > since + wait:
                answer.set_result((False, f'service {client.srv_name} is not available '
                                          f'(waited {wait:g} s)'))
            else:
                last = max(since, self._remade.get(key, since))
                if now > last + ACTION_WAIT / 2:
                    self.destroy_client(client)
                    self._service_clients[key] = self.create_client(*self._service_specs[key])
                    self._remade[key] = now
                waiting.append((since, wait, key, request, answer))
        self._pending = waiting

    def destroy_node(self) -> None:
        self.server.stop()
        super().destroy_node()


def main(args: list[str] | None = None) -> None:
    node_main(ConsoleNode, args, executor=None, description=(
        'The operator console: a web page served by this node (open the URL it prints). '
        'Parameters go after --ros-args, e.g. console_node --ros-args -p port:=8080 -p '
        'bind_address:=0.0.0.0 --params-file console.yaml. See docs/console.md.'))

