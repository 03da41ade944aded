# SPDX-License-Identifier: Apache-2.0
"""What the vehicle is told: command state, stale timeout, steady-rate sending, depth pursuit.

ROS-free. BridgeCore owns a VehicleLink and a control thread (so an executor busy with
telemetry cannot stretch the schedule). Commands come in through set_* (any thread).

With send_immediately, a new command leaves at once, inside set_*, when its kind's
SendLimit allows (at most control_rate per second over any window, two sends at least
half a period apart); otherwise the control thread sends the newest one the moment the
limit allows, never a period later. When no new command comes, MANUAL_CONTROL is repeated
as a keepalive: 1.5 periods after the last new command (a camera frame that is a little
late is not beaten by a keepalive), then every period. Without send_immediately (thin
links) everything goes out on the steady ticks, as before. Latency = clock_ns() at the
send minus the stamp of the command that caused it.
"""
from collections.abc import Callable
from dataclasses import dataclass, field
import math
import threading
import time

from rov_common.send_limit import SendLimit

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
from rov_mavlink_bridge.stream_check import StreamCheck
from rov_mavlink_bridge.telemetry import pressure_to_depth
from rov_mavlink_bridge.vehicle_link import VehicleLink

MAV_DATA_STREAM_ALL = 0
KINDS = ('manual', 'depth', 'tilt', 'gripper')
# After a new command the keepalive waits this many periods more than one: a new command
# a little late (camera frames jitter by their processing time) must not find the slot
# taken by a repeat of the old one.
KEEPALIVE_GRACE = 0.5
# The largest message the budgeted tick sends besides MANUAL_CONTROL, in bytes on the wire
# (SET_POSITION_TARGET_GLOBAL_INT, 53 B payload; a COMMAND_LONG is at most 45 B), and the
# MANUAL_CONTROL assumed before the first one is measured.
AUX_MAX_BYTES = 65.0
MANUAL_BYTES = 23.0


def _direction(velocity: float) -> int:
    """Return the binary gripper's direction for a velocity: 0 stop, 1 open, -1 close."""
    return 0 if abs(velocity) < 1e-3 else (1 if velocity > 0 else -1)


@dataclass
class CoreConfig:
    """Tunable behaviour of the core; the node fills it from its parameters."""

    scaling: Scaling = field(default_factory=Scaling)
    gripper: GripperConfig = field(default_factory=GripperConfig)
    control_rate: float = 30.0  # Hz, MANUAL_CONTROL (and each other kind) at most
    # A new command goes out at once when its kind's SendLimit allows, else as soon as it
    # does: the link never carries more than control_rate of each kind over a window,
    # however fast commands arrive (send_limit.py).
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
    stream_check_window: float = 5.0  # s, window over which the vehicle's streams are checked
    stream_attempts: int = 5  # re-sends of the stream requests per connect
    # B/s for everything the control loop sends (0: no budget). With a budget each tick
    # sends at most one message: changed sticks first, a depth/tilt/gripper command when
    # the sticks are unchanged or it has waited aux_max_wait, else the keepalive.
    command_budget: float = 0.0
    aux_max_wait: float = 1.0  # s


@dataclass
class _Command:
    value: object = None
    stamp_ns: int = 0
    received: float = 0.0  # time.monotonic()
    sent: bool = True  # whether its latency has been recorded


def budget_burst(cfg: CoreConfig) -> float:
    """Return the bytes the command budget may save up, beyond its steady command_budget.

    A burst of one COMMAND_LONG (45 B) on top of a tick's share; no more. So over any
    window of T s the budgeted commands stay within command_budget * T + this, plus one
    keepalive sent on credit (_tick_budgeted).
    """
    return 48.0 + cfg.command_budget / cfg.control_rate


class BridgeCore:
    """Commands in (SI, REP 103), MAVLink out; telemetry depth tracked for depth pursuit."""

    def __init__(self, link: VehicleLink, config: CoreConfig,
                 clock_ns: Callable[[], int] | None = None,
                 on_latency: Callable[[str, float], None] | None = None,
                 on_event: Callable[[str, str], None] | None = None,
                 monotonic: Callable[[], float] | None = None,
                 wait: Callable[[threading.Event, float], bool] | None = None) -> None:
        self.link = link
        # The core's schedule clock (seconds); tests of the steady ticks give a synthetic one,
        # a --rate run the node's simulated time. `wait(event, seconds)` waits that many of
        # its seconds (rov_common.sim_clock.ClockPace for simulated time).
        self.monotonic = monotonic or time.monotonic
        self._wait = wait or (lambda event, seconds: event.wait(seconds))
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
        self._depth_arrival_said = False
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
        # The immediate-send rate limit per kind, and the kinds whose newest command waits
        # for it (sent by the control thread the moment the limit allows).
        self._limits = {kind: SendLimit(config.control_rate) for kind in KINDS}
        self._pending: set[str] = set()
        self._wake = threading.Event()  # set: the control thread recomputes its schedule
        self._manual_new = False  # the last MANUAL_CONTROL sent carried a new command
        self._keepalive_at: float | None = None  # when the last repeat was planned
        self._last_mc_attempt = 0.0  # time.monotonic() of the last send tried (link down too)
        self._tokens = 0.0  # bytes the budget allows now
        self._tokens_time = 0.0
        self._manual_bytes = MANUAL_BYTES  # size of the last MANUAL_CONTROL sent
        self.keepalive_overdraws = 0  # keepalives the budget could not pay (sent anyway)
        self._aux_since: float | None = None  # when a depth/tilt/gripper command began waiting
        self._aux_next = 0  # round robin over depth / tilt / gripper
        self.streams = StreamCheck(config.stream_rates, config.stop_other_streams,
                                   send_stop=self._send_stream_stop,
                                   send_interval=self._send_stream_interval,
                                   window=config.stream_check_window,
                                   attempts=config.stream_attempts, on_event=self.on_event)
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
        self._wake.set()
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
            self.drop_velocity()
            raise
        with self._lock:
            now = self.monotonic()
            self._vel = _Command(mc, stamp_ns, now, sent=False)
            self._stale_reported = False
            if not self.config.send_immediately:
                return  # the next steady send carries it
            changed = mc != self._last_mc
            if self.config.suppress_unchanged and not changed:
                self._record('velocity', self._vel)  # the vehicle holds it already
            elif self._may_send_now('manual', now):
                self._send_manual(mc, new=True)
            elif changed:
                self._defer('manual')
            else:
                self._pending.discard('manual')  # what waited is superseded by this
                self._record('velocity', self._vel)  # the vehicle holds it already

    def drop_velocity(self) -> None:
        """Forget the velocity after a command that was not a velocity: sticks neutral now."""
        with self._lock:
            self._vel = _Command(NEUTRAL, received=0.0)
            self._send_manual(NEUTRAL)  # fail safe: stop now, not a period later

    def set_depth(self, depth_z: float, stamp_ns: int) -> None:
        fields = depth_target_fields(depth_z, self.config.max_depth)
        with self._lock:
            new = self._depth.value is None or abs(self._depth.value['alt'] - fields['alt']) > 1e-3
            self._depth = _Command(fields, stamp_ns, self.monotonic(), sent=not new and
                                   self._depth.sent)
            if new:
                self.depth_reached = False
                now = self.monotonic()
                if self._may_send_now('depth', now):
                    self._send_depth(now)
                else:
                    self._defer('depth')

    def set_tilt(self, angle: float, stamp_ns: int) -> None:
        command = tilt_command(angle, self.config.tilt_method, self.config.max_tilt)
        with self._lock:
            now = self.monotonic()
            self._tilt = _Command((angle, command), stamp_ns, now, sent=False)
            self._take_new('tilt', self._tilt, self._tilt_held(angle), self._send_tilt, now)

    def set_gripper(self, velocity: float, stamp_ns: int) -> None:
        require_finite(velocity)
        with self._lock:
            now = self.monotonic()
            self._grip = _Command(max(-1.0, min(1.0, velocity)), stamp_ns, now, sent=False)
            held = self._gripper_command(self._grip.value, now) is None
            self._take_new('gripper', self._grip, held,
                           lambda: self._send_gripper(self._grip.value), now)

    def _take_new(self, kind: str, command: _Command, held: bool,
                  send: Callable[[], None], now: float) -> None:
        """Send a new tilt or gripper command now, or as soon as its kind's limit allows.

        One the vehicle holds already (`held`: nothing would go out) is delivered as it
        is: it waits for no limit, its latency counts now, and it supersedes one waiting.
        """
        if held and self.link.target_system != 0:
            self._pending.discard(kind)
            self._record(kind, command)
        elif self._may_send_now(kind, now):
            send()
        else:
            self._defer(kind)

    def _limit(self, kind: str) -> SendLimit:
        limit = self._limits[kind]
        if limit.rate != self.config.control_rate:  # a live parameter change
            limit.set_rate(self.config.control_rate)
        return limit

    def _may_send_now(self, kind: str, now: float) -> bool:
        """Whether a new command of this kind may leave at once (rate limit of immediates)."""
        if not self.config.send_immediately:
            return False
        return self._limit(kind).wait(now) <= 0.0

    def _defer(self, kind: str) -> None:
        """Send the newest command of this kind as soon as its limit allows."""
        if self.config.send_immediately:
            self._pending.add(kind)
            self._wake.set()

    def _sent(self, kind: str, now: float) -> None:
        self._limit(kind).take(now)

    # ----- telemetry in ----------------------------------------------------------------
    def on_message(self, msg) -> None:
        """Track the depth used for depth pursuit (called on the link thread)."""
        mtype = msg.get_type()
        self.streams.on_message(mtype, self.monotonic())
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
        for name in cfg.stream_rates:
            if message_id(name) is None:
                self.on_event('warn', f'stream_rates: unknown message {name!r}')
        # Sent now and checked on the vehicle's stream from the control loop.
        self.streams.restart(self.monotonic())
        # A vehicle that restarted has forgotten tilt and gripper: tell it again.
        with self._lock:
            self._last_tilt_sent = None
            self._last_pwm = None
        # Fresh pilot input before the lowered timeout: the vehicle's pilot-input timer
        # runs from its boot, and a vehicle that has heard no MANUAL_CONTROL for longer
        # than the new FS_PILOT_TIMEOUT would trip its failsafe the moment the PARAM_SET
        # lands (one CI run in nine: an arm in the same moment was disarmed at once).
        self.send_pilot_input()
        # Its pilot-input failsafe is what stops it when we cannot: make sure of it.
        self.pilot_timeout.restart(cfg.pilot_timeout)

    def send_pilot_input(self) -> bool:
        """Send the current MANUAL_CONTROL now (neutral once stale); whether it left.

        For what must find fresh pilot input at the vehicle: a lowered FS_PILOT_TIMEOUT
        on connect, an arm request. On a thin link the bytes come out of the command
        budget (overdrawn if need be: the ticks after it stay silent until it is repaid).
        """
        with self._lock:
            mc = self._current_manual(self.monotonic())
            if self.config.command_budget > 0:
                before = self.manual_sent
                self._send_budgeted_manual(mc)
                return self.manual_sent > before
            return self._send_manual(mc)

    def _send_stream_stop(self) -> None:
        link = self.link
        link.send(link.encoder().request_data_stream_encode(
            link.target_system, link.target_component, MAV_DATA_STREAM_ALL, 0, 0))

    def _send_stream_interval(self, name: str, rate: float) -> None:
        msg_id = message_id(name)
        if msg_id is not None:
            self.link.command_long(message_interval_command(msg_id, rate))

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

    def _send_manual(self, mc: ManualControl, new: bool = False) -> bool:
        link = self.link
        self._last_mc_attempt = self.monotonic()
        msg = link.encoder().manual_control_encode(link.target_system, mc.x, mc.y, mc.z,
                                                   mc.r, mc.buttons)
        if link.target_system == 0 or link.send(msg) is None:
            return False
        self._last_mc = mc
        self._last_mc_time = self.monotonic()
        self._sent('manual', self._last_mc_time)
        self._manual_new = new
        if new:
            self._keepalive_at = None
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
            self._last_depth_send = now
            self._sent('depth', now)
            self._record('depth', self._depth)

    def _tilt_held(self, angle: float) -> bool:
        """Whether the camera is at this tilt already (within tilt_min_change)."""
        return self._last_tilt_sent is not None and \
            abs(angle - self._last_tilt_sent) < self.config.tilt_min_change

    def _send_tilt(self) -> None:
        if self._tilt.value is None or self.link.target_system == 0:
            return
        angle, command = self._tilt.value
        if self._tilt_held(angle):
            self._record('tilt', self._tilt)  # already there: counts as delivered
            return
        if self.link.command_long(command) is not None:
            self._last_tilt_sent = angle
            self._sent('tilt', self.monotonic())
            self._record('tilt', self._tilt)

    def _gripper_command(self, velocity: float, now: float, force: bool = False
                         ) -> CommandLong | None:
        """Return the COMMAND_LONG that gives the gripper this velocity, or None.

        None: the vehicle holds it already (the same direction or PWM, no refresh due).
        """
        if self.config.gripper_mode == 'gripper':
            command = gripper_binary_command(velocity)
            if command is None or (_direction(velocity) == self._grip_dir and not force):
                return None
            return command
        command = gripper_servo_command(velocity, self.config.gripper_channel,
                                        self.config.gripper)
        pwm = int(command.params[1])
        refresh = self.config.gripper_refresh
        due = pwm != self.config.gripper.neutral_pwm and refresh > 0 and \
            now - self._last_grip_send >= refresh
        return None if pwm == self._last_pwm and not force and not due else command

    def _send_gripper(self, velocity: float, force: bool = False) -> None:
        link = self.link
        if link.target_system == 0:
            return
        now = self.monotonic()
        command = self._gripper_command(velocity, now, force)
        if command is None:
            self._record('gripper', self._grip)
            return
        if link.command_long(command) is not None:
            if self.config.gripper_mode == 'gripper':
                self._grip_dir = _direction(velocity)
            else:
                self._last_pwm = int(command.params[1])
                self._last_grip_send = now
            self._sent('gripper', now)
            self._record('gripper', self._grip)

    # ----- the steady loop -------------------------------------------------------------
    def _control_loop(self) -> None:
        period = 1.0 / self.config.control_rate
        next_tick = self.monotonic()
        while not self._stop.is_set():
            self._wake.clear()  # before the schedule: a later set() is never missed
            now = self.monotonic()
            wake_at = min(next_tick, self._next_send(now))
            if now < wake_at:
                self._wait(self._wake, wake_at - now)
                continue
            try:
                if now >= next_tick:
                    self.period_errors.add(now - next_tick)
                    self._tick(now)
                    period = 1.0 / self.config.control_rate
                    next_tick += period
                    if now - next_tick > period:  # fell far behind (suspended): no burst
                        next_tick = now + period
                self._send_due(now)
            except Exception as err:  # noqa: BLE001 - the loop must survive anything
                self.on_event('error', f'control loop: {err!r}')

    def _immediate_mode(self) -> bool:
        return self.config.send_immediately and self.config.command_budget <= 0

    def _current_manual(self, now: float) -> ManualControl:
        """Return the MANUAL_CONTROL to send now: the newest, neutral once stale."""
        if now - self._vel.received <= self.config.stale_timeout:
            return self._vel.value
        if not self._stale_reported and self._vel.received > 0:
            self._stale_reported = True
            self.on_event('warn', f'no cmd_vel for {self.config.stale_timeout:g} s: neutral')
        return NEUTRAL

    def _keepalive_due(self, now: float) -> float:
        """When MANUAL_CONTROL must be repeated (immediate mode), as time.monotonic()."""
        cfg = self.config
        period = 1.0 / cfg.control_rate
        gap = period * (1.0 + KEEPALIVE_GRACE) if self._manual_new else period
        fresh = now - self._vel.received <= cfg.stale_timeout
        current = self._vel.value if fresh else NEUTRAL
        if cfg.suppress_unchanged and current == self._last_mc:
            gap = max(gap, cfg.keepalive_period)
        due = max(self._last_mc_time, self._last_mc_attempt) + gap
        if self._keepalive_at is not None and not self._manual_new and gap == period:
            # Repeats follow their own plan, so a late wake-up does not slow the rate;
            # after a long stall the plan restarts instead of catching up in a burst.
            due = self._keepalive_at + period if self._keepalive_at + period >= now - period \
                else now
        if cfg.suppress_unchanged and fresh and self._vel.received > 0:
            # A long keepalive gap must not hold back the neutral of a command gone stale.
            due = min(due, self._vel.received + cfg.stale_timeout + 1e-3)
        return max(due, now + self._limit('manual').wait(now))

    def _next_send(self, now: float) -> float:
        """Return when the control thread next has a command to send (immediate mode)."""
        if not self._immediate_mode():
            return math.inf
        with self._lock:
            times = [now + self._limit(kind).wait(now) for kind in self._pending]
            times.append(self._keepalive_due(now))
            return min(times)

    def _send_due(self, now: float) -> None:
        """Send what waited for its limit, and a due MANUAL_CONTROL keepalive."""
        if not self._immediate_mode():
            return
        with self._lock:
            for kind in sorted(self._pending):
                if self._limit(kind).wait(now) > 0.0:
                    continue
                self._pending.discard(kind)
                if kind == 'manual':
                    self._send_manual(self._current_manual(now), new=True)
                elif kind == 'depth':
                    self._send_depth(now)
                elif kind == 'tilt':
                    self._send_tilt()
                else:
                    self._send_gripper(self._gripper_now(now))
            due = self._keepalive_due(now)
            if now >= due:
                mc = self._current_manual(now)
                if not (self.config.suppress_unchanged and mc == self._last_mc and
                        now - self._last_mc_time < self.config.keepalive_period):
                    self._send_manual(mc)
                    self._keepalive_at = due
                else:
                    self._last_mc_attempt = now  # the stale check was all it was woken for

    def _gripper_now(self, now: float) -> float:
        return self._grip.value if now - self._grip.received <= self.config.stale_timeout \
            else 0.0

    def _tick(self, now: float) -> None:
        cfg = self.config
        if self.link.state.connected:
            self.streams.tick(now)
        else:
            self.streams.disconnect()
        if cfg.command_budget > 0:
            with self._lock:
                self._tick_budgeted(now)
            self.pilot_timeout.tick(now)
            return
        with self._lock:
            if not cfg.send_immediately:
                # The steady sends carry every command (thin links).
                mc = self._current_manual(now)
                if not (cfg.suppress_unchanged and mc == self._last_mc and
                        not self._steady_keepalive_due(now)):
                    self._send_manual(mc)
                self._send_gripper(self._gripper_now(now))
                self._send_tilt()
                self._pursue_depth(now)
            else:
                # MANUAL_CONTROL has its own schedule (_send_due); the steady tick keeps
                # the gripper's refresh and stale stop, the tilt and the depth pursuit,
                # each within its kind's limit.
                for kind, send in (('gripper', lambda: self._send_gripper(
                        self._gripper_now(now))), ('tilt', self._send_tilt)):
                    if self._limit(kind).wait(now) <= 0.0:
                        send()
                    else:
                        self._defer(kind)
                if self._limit('depth').wait(now) <= 0.0:
                    self._pursue_depth(now)
        self.pilot_timeout.tick(now)

    def _steady_keepalive_due(self, now: float) -> bool:
        """Whether an unchanged MANUAL_CONTROL is due on this steady tick (thin links).

        Due on the tick nearest keepalive_period after the last send, never on the one
        after it: half a tick early costs a few bytes, a tick late (with tick jitter a
        1.0 s period at 5 Hz often became 1.2 s) eats into FS_PILOT_TIMEOUT.
        """
        half_tick = 0.5 / self.config.control_rate
        return now - self._last_mc_time >= self.config.keepalive_period - half_tick

    def _aux_leaves_keepalive_paid(self, now: float) -> bool:
        """Whether an aux message now still leaves the tokens for the next keepalive.

        The budget is reserved for the keepalive: what the ticks until it is due earn,
        minus the largest aux message, must pay one MANUAL_CONTROL.
        """
        cfg = self.config
        if not cfg.suppress_unchanged:
            return True
        period = 1.0 / cfg.control_rate
        due = self._last_mc_time + cfg.keepalive_period - 0.5 * period
        ticks = max(0, math.ceil((due - now) / period - 1e-6))
        earned = ticks * cfg.command_budget * period
        return self._tokens - AUX_MAX_BYTES + earned >= self._manual_bytes

    def _tick_budgeted(self, now: float) -> None:
        """One message per tick at most, and no more bytes than command_budget allows.

        With suppress_unchanged the keepalive is never late: no aux message may leave the
        tokens unable to pay it, and a due keepalive goes even on an overdrawn budget
        (the debt is paid back by the silent ticks after it).
        """
        cfg = self.config
        dt = now - self._tokens_time if self._tokens_time else 0.0
        self._tokens_time = now
        self._tokens = min(budget_burst(cfg), self._tokens + cfg.command_budget * dt)
        vel_fresh = now - self._vel.received <= cfg.stale_timeout
        mc = self._vel.value if vel_fresh else NEUTRAL
        if not vel_fresh and not self._stale_reported and self._vel.received > 0:
            self._stale_reported = True
            self.on_event('warn', f'no cmd_vel for {cfg.stale_timeout:g} s: neutral')
        if cfg.suppress_unchanged:
            keepalive_due = self._steady_keepalive_due(now)
        else:
            keepalive_due = now - self._last_mc_time >= 1.0 / cfg.control_rate
        # A due keepalive beats everything, an overdrawn budget included: without
        # MANUAL_CONTROL for FS_PILOT_TIMEOUT the vehicle's failsafe fires (and disarms,
        # on ArduSub's defaults), however busy the head-tracked tilt keeps the other ticks.
        if keepalive_due and cfg.suppress_unchanged:
            if self._tokens < 0:
                self.keepalive_overdraws += 1
            self._send_budgeted_manual(mc)
            return
        if self._tokens < 0:  # the last send overdrew: this tick stays silent
            return
        changed = mc != self._last_mc
        pending = not (self._tilt.sent and self._grip.sent and self._depth.sent)
        if pending and self._aux_since is None:
            self._aux_since = now
        elif not pending:
            self._aux_since = None
        aux_turn = not changed or (self._aux_since is not None and
                                   now - self._aux_since >= cfg.aux_max_wait)
        before = self.link.tx_rate.total
        if aux_turn and self._aux_leaves_keepalive_paid(now) and self._send_one_aux(now):
            self._aux_since = None
            self._tokens -= self.link.tx_rate.total - before
        elif changed or keepalive_due:
            self._send_budgeted_manual(mc)

    def _send_budgeted_manual(self, mc: ManualControl) -> None:
        before = self.link.tx_rate.total
        self._send_manual(mc)
        sent = self.link.tx_rate.total - before
        if sent > 0:
            self._manual_bytes = float(sent)
        self._tokens -= sent

    def _send_one_aux(self, now: float) -> bool:
        """Send one depth/tilt/gripper command that is due; whether one went out.

        Round robin from the kind after the last one sent, so a tilt that changes with
        every head movement cannot starve the gripper or the depth target.
        """
        link = self.link
        sends = (lambda: self._send_gripper(self._gripper_now(now)),
                 self._send_tilt, lambda: self._pursue_depth(now))
        for k in range(len(sends)):
            index = (self._aux_next + k) % len(sends)
            before = link.tx_rate.total
            sends[index]()
            if link.tx_rate.total != before:
                self._aux_next = index + 1
                return True
        return False

    def _pursue_depth(self, now: float) -> None:
        cfg = self.config
        if self._depth.value is None or now - self._depth.received > cfg.stale_timeout:
            return
        target = -self._depth.value['alt']
        error = abs(self.depth - target) if self.depth is not None else None
        if error is not None and error <= cfg.depth_tolerance:
            if not self.depth_reached:
                self.depth_reached = True
                # Said once per arrival: a target that moves with the stick, the vehicle
                # following within tolerance, is not a new arrival at every command.
                if not self._depth_arrival_said:
                    self._depth_arrival_said = True
                    self.on_event('info', f'depth target {target:.2f} m reached')
            return
        if error is not None and error > 2 * cfg.depth_tolerance:
            self._depth_arrival_said = False  # away from the target: the next arrival is news
        self.depth_reached = False
        if cfg.depth_rate > 0 and now - self._last_depth_send >= 1.0 / cfg.depth_rate:
            self._send_depth(now)


def message_id(name: str) -> int | None:
    """MAVLink message id for a name such as 'ATTITUDE' (None when unknown)."""
    from pymavlink.dialects.v20 import ardupilotmega as mavlink
    return getattr(mavlink, f'MAVLINK_MSG_ID_{name.upper()}', None)
