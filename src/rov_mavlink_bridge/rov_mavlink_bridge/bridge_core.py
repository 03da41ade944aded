"""What the vehicle is told: command state, stale timeout, steady-rate sending, depth pursuit.

ROS-free. BridgeCore owns a VehicleLink and a control thread that sends MANUAL_CONTROL at
a steady rate from absolute deadlines (so an executor busy with telemetry cannot stretch
it). Commands come in through set_* (any thread); each new command can also go out at
once. Latency = clock_ns() at the send minus the stamp of the command that caused it.
"""
from collections.abc import Callable
from dataclasses import dataclass, field
import math
import threading
import time

from rov_mavlink_bridge.commands import (
    CommandLong,
    depth_target_fields,
    gripper_binary_command,
    gripper_servo_command,
    GripperConfig,
    ManualControl,
    message_interval_command,
    NEUTRAL,
    require_finite,
    Scaling,
    tilt_command,
    twist_to_manual_control,
)
from rov_mavlink_bridge.link_stats import LatencyStats, Samples
from rov_mavlink_bridge.param_sync import ParamSync
from rov_mavlink_bridge.telemetry import pressure_to_depth
from rov_mavlink_bridge.vehicle_link import VehicleLink

MAV_DATA_STREAM_ALL = 0


@dataclass
class CoreConfig:
    """Tunable behaviour of the core; the node fills it from its parameters."""

    scaling: Scaling = field(default_factory=Scaling)
    gripper: GripperConfig = field(default_factory=GripperConfig)
    control_rate: float = 25.0  # Hz, MANUAL_CONTROL
    # A new command goes out at once when the last send of its kind left at least one
    # control period ago, else with the next steady send: the link never carries more
    # than control_rate of each kind, however fast commands arrive.
    send_immediately: bool = True
    suppress_unchanged: bool = False  # thin links: skip periodic sends of an unchanged command
    keepalive_period: float = 1.0  # s, with suppress_unchanged: re-send at least this often
    stale_timeout: float = 0.5  # s without a command -> neutral
    depth_rate: float = 2.0  # Hz, re-send of the depth target until reached
    depth_tolerance: float = 0.1  # m
    max_depth: float = 100.0  # m
    depth_source: str = 'vfr_hud'  # vfr_hud | scaled_pressure2 | global_position_int
    water_density: float = 1000.0  # kg/m^3 (fresh 997-1000, sea 1025)
    surface_pressure: float = 1013.25  # hPa, for scaled_pressure2
    tilt_method: str = 'mount_control'  # mount_control | gimbal_manager
    max_tilt: float = math.radians(45.0)  # rad
    tilt_min_change: float = math.radians(0.5)  # rad, smaller changes are not re-sent
    gripper_mode: str = 'servo'  # servo | gripper
    gripper_channel: int = 11
    gripper_refresh: float = 1.0  # s, servo PWM re-sent this often while it moves (0: never)
    stream_rates: dict[str, float] = field(default_factory=dict)  # message name -> Hz
    stop_other_streams: bool = False
    pilot_timeout: float = 1.0  # s, FS_PILOT_TIMEOUT set on the vehicle on every connect
    param_attempts: int = 5  # PARAM_SET sends before the setting counts as failed
    param_retry_period: float = 1.0  # s between PARAM_SET re-sends


@dataclass
class _Command:
    value: object = None
    stamp_ns: int = 0
    received: float = 0.0  # time.monotonic()
    sent: bool = True  # whether its latency has been recorded


class BridgeCore:
    """Commands in (SI, REP 103), MAVLink out; telemetry depth tracked for depth pursuit."""

    def __init__(self, link: VehicleLink, config: CoreConfig,
                 clock_ns: Callable[[], int] | None = None,
                 on_latency: Callable[[str, float], None] | None = None,
                 on_event: Callable[[str, str], None] | None = None) -> None:
        self.link = link
        self.config = config
        self.clock_ns = clock_ns or time.time_ns
        self.on_latency = on_latency or (lambda kind, seconds: None)
        self.on_event = on_event or (lambda level, text: None)
        self.latency = LatencyStats()
        # Stamp of the last latency sample per kind: a command republished with the stamp
        # of a frame already measured was not caused by a new frame.
        self._measured_stamp: dict[str, int] = {}
        self.depth: float | None = None  # m, + down, from the configured source
        self.depth_reached = False
        self.manual_sent = 0
        self.period_errors = Samples(2000)  # s, actual minus planned send time
        self.pilot_timeout = ParamSync(link, 'FS_PILOT_TIMEOUT', config.pilot_timeout,
                                       attempts=config.param_attempts,
                                       retry_period=config.param_retry_period,
                                       on_event=self.on_event)
        self._lock = threading.RLock()
        self._vel = _Command(NEUTRAL)
        self._depth = _Command()
        self._tilt = _Command()
        self._grip = _Command(0.0)
        self._last_mc: ManualControl | None = None
        self._last_mc_time = 0.0
        self._stale_reported = False
        self._last_depth_send = 0.0
        self._last_tilt_sent: float | None = None
        self._last_pwm: int | None = None
        self._last_grip_send = 0.0
        self._grip_dir = 0
        # time.monotonic() of the last send per kind, for the immediate-send rate limit.
        self._last_sent: dict[str, float] = {}
        self._immediate_mc = False  # a MANUAL_CONTROL went out at once since the last tick
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        link.on_connect = self.on_vehicle_connect

    # ----- lifecycle -------------------------------------------------------------------
    def start(self) -> None:
        self.link.start()
        self._stop.clear()
        self._thread = threading.Thread(target=self._control_loop, name='mavlink-control',
                                        daemon=True)
        self._thread.start()

    def stop(self) -> None:
        """Tell the vehicle to stop (neutral sticks, gripper stopped), then close."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
        self.send_neutral()
        self.link.stop()

    def send_neutral(self) -> None:
        with self._lock:
            self._vel = _Command(NEUTRAL, received=0.0)
            self._grip = _Command(0.0, received=0.0)
            for _ in range(2):  # twice: a lost packet must not leave the vehicle moving
                self._send_manual(NEUTRAL)
            if self.config.gripper_mode == 'servo':
                self._send_gripper(0.0, force=True)

    # ----- commands in -----------------------------------------------------------------
    def set_velocity(self, vx: float, vy: float, vz: float, wz: float, stamp_ns: int) -> None:
        """Take a new velocity; CommandError for non-finite values (sticks go neutral)."""
        try:
            mc = twist_to_manual_control(vx, vy, vz, wz, self.config.scaling)
        except ValueError:
            with self._lock:
                self._vel = _Command(NEUTRAL, received=0.0)
                self._send_manual(NEUTRAL)  # fail safe: stop now, not a period later
            raise
        with self._lock:
            now = time.monotonic()
            self._vel = _Command(mc, stamp_ns, now, sent=False)
            self._stale_reported = False
            if self._may_send_now('manual', now) and mc != self._last_mc:
                if self._send_manual(mc):
                    self._immediate_mc = True

    def set_depth(self, depth_z: float, stamp_ns: int) -> None:
        fields = depth_target_fields(depth_z, self.config.max_depth)
        with self._lock:
            new = self._depth.value is None or abs(self._depth.value['alt'] - fields['alt']) > 1e-3
            self._depth = _Command(fields, stamp_ns, time.monotonic(), sent=not new and
                                   self._depth.sent)
            if new:
                self.depth_reached = False
                now = time.monotonic()
                if self._may_send_now('depth', now):
                    self._send_depth(now)

    def set_tilt(self, angle: float, stamp_ns: int) -> None:
        command = tilt_command(angle, self.config.tilt_method, self.config.max_tilt)
        with self._lock:
            self._tilt = _Command((angle, command), stamp_ns, time.monotonic(), sent=False)
            if self._may_send_now('tilt', time.monotonic()):
                self._send_tilt()

    def set_gripper(self, velocity: float, stamp_ns: int) -> None:
        require_finite(velocity)
        with self._lock:
            self._grip = _Command(max(-1.0, min(1.0, velocity)), stamp_ns, time.monotonic(),
                                  sent=False)
            if self._may_send_now('gripper', time.monotonic()):
                self._send_gripper(self._grip.value)

    def _may_send_now(self, kind: str, now: float) -> bool:
        """Whether a new command of this kind may leave at once (rate limit of immediates)."""
        if not self.config.send_immediately:
            return False
        return now - self._last_sent.get(kind, -1e9) >= 1.0 / self.config.control_rate

    # ----- telemetry in ----------------------------------------------------------------
    def on_message(self, msg) -> None:
        """Track the depth used for depth pursuit (called on the link thread)."""
        mtype = msg.get_type()
        source = self.config.depth_source
        if mtype == 'VFR_HUD' and source == 'vfr_hud':
            self.depth = -msg.alt
        elif mtype == 'SCALED_PRESSURE2' and source == 'scaled_pressure2':
            self.depth = pressure_to_depth(msg.press_abs, self.config.surface_pressure,
                                           self.config.water_density)
        elif mtype == 'GLOBAL_POSITION_INT' and source == 'global_position_int':
            self.depth = -msg.relative_alt / 1000.0

    def on_vehicle_connect(self) -> None:
        """Ask for the telemetry this profile wants (link thread: send only, no waiting)."""
        cfg = self.config
        link = self.link
        if cfg.stop_other_streams:
            link.send(link.encoder().request_data_stream_encode(
                link.target_system, link.target_component, MAV_DATA_STREAM_ALL, 0, 0))
        for name, rate in cfg.stream_rates.items():
            msg_id = message_id(name)
            if msg_id is None:
                self.on_event('warn', f'stream_rates: unknown message {name!r}')
                continue
            link.command_long(message_interval_command(msg_id, rate))
        # A vehicle that restarted has forgotten tilt and gripper: tell it again.
        with self._lock:
            self._last_tilt_sent = None
            self._last_pwm = None
        # Its pilot-input failsafe is what stops it when we cannot: make sure of it.
        self.pilot_timeout.restart(cfg.pilot_timeout)

    # ----- sending ---------------------------------------------------------------------
    def _record(self, kind: str, command: _Command) -> None:
        if command.sent:
            return
        command.sent = True
        if command.stamp_ns and self._measured_stamp.get(kind) != command.stamp_ns:
            self._measured_stamp[kind] = command.stamp_ns
            seconds = (self.clock_ns() - command.stamp_ns) * 1e-9
            self.latency.add(seconds)
            self.on_latency(kind, seconds)

    def _send_manual(self, mc: ManualControl) -> bool:
        link = self.link
        msg = link.encoder().manual_control_encode(link.target_system, mc.x, mc.y, mc.z,
                                                   mc.r, mc.buttons)
        if link.target_system == 0 or link.send(msg) is None:
            return False
        self._last_mc = mc
        self._last_mc_time = self._last_sent['manual'] = time.monotonic()
        self.manual_sent += 1
        if mc is self._vel.value:
            self._record('velocity', self._vel)
        return True

    def _send_depth(self, now: float) -> None:
        fields = self._depth.value
        link = self.link
        if fields is None or link.target_system == 0:
            return
        msg = link.encoder().set_position_target_global_int_encode(
            0, link.target_system, link.target_component, fields['coordinate_frame'],
            fields['type_mask'], fields['lat_int'], fields['lon_int'], fields['alt'],
            0, 0, 0, 0, 0, 0, 0, 0)
        if link.send(msg) is not None:
            self._last_depth_send = self._last_sent['depth'] = now
            self._record('depth', self._depth)

    def _send_tilt(self) -> None:
        if self._tilt.value is None or self.link.target_system == 0:
            return
        angle, command = self._tilt.value
        if self._last_tilt_sent is not None and \
                abs(angle - self._last_tilt_sent) < self.config.tilt_min_change:
            self._record('tilt', self._tilt)  # already there: counts as delivered
            return
        if self.link.command_long(command) is not None:
            self._last_tilt_sent = angle
            self._last_sent['tilt'] = time.monotonic()
            self._record('tilt', self._tilt)

    def _send_gripper(self, velocity: float, force: bool = False) -> None:
        link = self.link
        if link.target_system == 0:
            return
        now = time.monotonic()
        if self.config.gripper_mode == 'gripper':
            direction = 0 if abs(velocity) < 1e-3 else (1 if velocity > 0 else -1)
            command = gripper_binary_command(velocity)
            if command is None or (direction == self._grip_dir and not force):
                self._grip_dir = direction if command is not None else self._grip_dir
                self._record('gripper', self._grip)
                return
            if link.command_long(command) is not None:
                self._grip_dir = direction
                self._last_sent['gripper'] = now
                self._record('gripper', self._grip)
            return
        command: CommandLong = gripper_servo_command(velocity, self.config.gripper_channel,
                                                     self.config.gripper)
        pwm = int(command.params[1])
        refresh = self.config.gripper_refresh
        due = pwm != self.config.gripper.neutral_pwm and refresh > 0 and \
            now - self._last_grip_send >= refresh
        if pwm == self._last_pwm and not force and not due:
            self._record('gripper', self._grip)
            return
        if link.command_long(command) is not None:
            self._last_pwm = pwm
            self._last_grip_send = self._last_sent['gripper'] = now
            self._record('gripper', self._grip)

    # ----- the steady loop -------------------------------------------------------------
    def _control_loop(self) -> None:
        period = 1.0 / self.config.control_rate
        next_time = time.monotonic()
        while not self._stop.is_set():
            now = time.monotonic()
            if now < next_time:
                self._stop.wait(next_time - now)
                continue
            self.period_errors.add(now - next_time)
            try:
                self._tick(now)
            except Exception as err:  # noqa: BLE001 - the loop must survive anything
                self.on_event('error', f'control loop: {err!r}')
            period = 1.0 / self.config.control_rate
            next_time += period
            if now - next_time > period:  # fell far behind (suspended): do not burst
                next_time = now + period

    def _tick(self, now: float) -> None:
        cfg = self.config
        with self._lock:
            vel_fresh = now - self._vel.received <= cfg.stale_timeout
            mc = self._vel.value if vel_fresh else NEUTRAL
            if not vel_fresh and not self._stale_reported and self._vel.received > 0:
                self._stale_reported = True
                self.on_event('warn', f'no cmd_vel for {cfg.stale_timeout:g} s: neutral')
            unchanged = mc == self._last_mc
            period = 1.0 / cfg.control_rate
            # An immediate send since the last tick took this tick's place: sends stay at
            # least 0.9 periods apart (the slack keeps a late tick from skipping the next).
            just_sent = self._immediate_mc and now - self._last_mc_time < 0.9 * period
            self._immediate_mc = False
            if not just_sent and not (cfg.suppress_unchanged and unchanged and
                                      now - self._last_mc_time < cfg.keepalive_period):
                self._send_manual(mc)
            grip_fresh = now - self._grip.received <= cfg.stale_timeout
            self._send_gripper(self._grip.value if grip_fresh else 0.0)
            self._send_tilt()
            self._pursue_depth(now)
        self.pilot_timeout.tick(now)

    def _pursue_depth(self, now: float) -> None:
        cfg = self.config
        if self._depth.value is None or now - self._depth.received > cfg.stale_timeout:
            return
        target = -self._depth.value['alt']
        if self.depth is not None and abs(self.depth - target) <= cfg.depth_tolerance:
            if not self.depth_reached:
                self.depth_reached = True
                self.on_event('info', f'depth target {target:.2f} m reached')
            return
        self.depth_reached = False
        if cfg.depth_rate > 0 and now - self._last_depth_send >= 1.0 / cfg.depth_rate:
            self._send_depth(now)


def message_id(name: str) -> int | None:
    """MAVLink message id for a name such as 'ATTITUDE' (None when unknown)."""
    from pymavlink.dialects.v20 import ardupilotmega as mavlink
    return getattr(mavlink, f'MAVLINK_MSG_ID_{name.upper()}', None)
