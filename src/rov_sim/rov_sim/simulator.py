# SPDX-License-Identifier: Apache-2.0
"""The simulated vehicle without any I/O: ArduSub's modes, arming, failsafes and outputs.

`Simulator(config).step(dt)` advances simulated time in fixed sub-steps, so a given
sequence of commands at given simulated times always gives the same trajectory.
Commands use ArduSub's conventions (sticks in MANUAL_CONTROL units, modes by number,
PWM on numbered outputs) and return MAV_RESULT codes, so the MAVLink layer is thin.
"""
from __future__ import annotations

from dataclasses import dataclass, field
import math

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from rov_sim.config import make_config, SimConfig
from rov_sim.gripper import CameraTilt, GripperParams, NewtonGripper, PWM_NEUTRAL, TiltParams
from rov_sim.kinematics import BodyCommand, BodyState, KinematicParams
from rov_sim.kinematics import step as kin_step
from rov_sim.world import DropZone, JawGeometry, World

# MAV_RESULT values, from pymavlink.
ACCEPTED = mavlink.MAV_RESULT_ACCEPTED
TEMPORARILY_REJECTED = mavlink.MAV_RESULT_TEMPORARILY_REJECTED
DENIED = mavlink.MAV_RESULT_DENIED
UNSUPPORTED = mavlink.MAV_RESULT_UNSUPPORTED
FAILED = mavlink.MAV_RESULT_FAILED

# ArduSub custom modes, from pymavlink's SUB_MODE enum (number -> 'ALT_HOLD', ...).
MODE_NAMES = {number: entry.name.removeprefix('SUB_MODE_')
              for number, entry in mavlink.enums['SUB_MODE'].items()
              if not entry.name.endswith('ENUM_END')}
STABILIZE = mavlink.SUB_MODE_STABILIZE
ALT_HOLD = mavlink.SUB_MODE_ALT_HOLD
SURFACE = mavlink.SUB_MODE_SURFACE
MANUAL = mavlink.SUB_MODE_MANUAL
SUPPORTED_MODES = (STABILIZE, ALT_HOLD, SURFACE, MANUAL)

# STATUSTEXT severities.
SEV_CRITICAL, SEV_WARNING, SEV_NOTICE, SEV_INFO = 2, 4, 5, 6

# ArduSub parameters answered over MAVLink, with the config key behind each.
VEHICLE_PARAMS = {'FS_PILOT_TIMEOUT': 'fs_pilot_timeout', 'FS_PILOT_INPUT': 'fs_pilot_input',
                  'FS_GCS_ENABLE': 'fs_gcs_enable', 'FS_GCS_TIMEOUT': 'fs_gcs_timeout',
                  'GRIP_ENABLE': 'grip_enable',
                  'SYSID_MYGCS': 'gcs_sysid', 'GRIP_GRAB': 'grip_grab_pwm',
                  'GRIP_RELEASE': 'grip_release_pwm'}


@dataclass(frozen=True)
class Sticks:
    """Normalised pilot input: x fwd, y right, r yaw right in [-1, 1]; z up in [-1, 1]."""

    x: float = 0.0
    y: float = 0.0
    z: float = 0.0
    r: float = 0.0


@dataclass(frozen=True)
class ObjectState:
    id: str
    x: float
    y: float
    depth: float
    held: bool
    delivered: bool


@dataclass(frozen=True)
class Snapshot:
    """Everything the telemetry and the ROS ground truth need, at one instant."""

    time: float
    body: BodyState
    armed: bool
    mode: int
    held_depth: float
    tilt_deg: float
    gripper_opening: float
    gripper_pwm: int
    servo: tuple[int, ...]
    objects: tuple[ObjectState, ...]
    held_object: str
    battery_voltage: float
    battery_current: float
    battery_remaining: float
    failsafe_pilot: bool
    failsafe_gcs: bool
    sticks: Sticks


@dataclass
class _Pending:
    """A SET_POSITION_TARGET depth request and until when it moves the held depth."""

    depth: float
    until: float


@dataclass
class Counters:
    manual_control: int = 0
    manual_control_rejected: int = 0
    clamped_values: int = 0
    depth_setpoints: int = 0
    events: list[str] = field(default_factory=list)


class Simulator:
    """A BlueROV2 with ArduSub-like control, a camera tilt servo and a Newton gripper."""

    def __init__(self, config: SimConfig | None = None) -> None:
        self.config = config or make_config()
        c = self.config
        self.time = 0.0
        self.dt = 1.0 / float(c.physics_rate)
        self.body = BodyState(x=c.initial_x, y=c.initial_y, depth=c.initial_depth,
                              yaw=c.initial_yaw)
        self.armed = False
        self.mode = MANUAL
        self.sticks = Sticks()
        self.held_depth = self.body.depth
        self._pending: _Pending | None = None
        self.tilt = CameraTilt(TiltParams(c.tilt_limit_deg, c.tilt_rate_deg))
        self.gripper = NewtonGripper(self._gripper_params(), c.gripper_initial_opening)
        self.world = World(c.objects(), DropZone(c.drop_zone_x, c.drop_zone_y,
                                                 c.drop_zone_radius),
                           JawGeometry(c.gripper_offset_x, c.gripper_offset_z, c.grasp_reach),
                           c.sea_floor_depth, c.object_sink_rate)
        self.servo = [0] * 16
        self._last_pilot_input = 0.0
        self._last_gcs_heartbeat: float | None = None
        self._last_gcs_warning: float | None = None
        self.failsafe_pilot = False
        self.failsafe_gcs = False
        self.charge_used_ah = 0.0
        self.current = c.idle_current
        self.counters = Counters()
        self._messages: list[tuple[int, str]] = []
        self.kin_params = self._kin_params()
        self._update_servos()

    # ----- configuration -------------------------------------------------------------
    def _kin_params(self) -> KinematicParams:
        c = self.config
        return KinematicParams(c.max_forward_speed, c.max_lateral_speed, c.max_vertical_speed,
                               c.max_yaw_rate, c.tau_linear, c.tau_vertical, c.tau_yaw,
                               c.sea_floor_depth, c.floor_clearance)

    def _gripper_params(self) -> GripperParams:
        c = self.config
        return GripperParams(c.gripper_stroke_time, c.gripper_deadband_us,
                             c.gripper_max_opening, c.grip_grab_pwm, c.grip_release_pwm)

    def reconfigure(self, key: str, value) -> None:
        """Apply one already validated setting live (physics constants, limits, rates)."""
        self.config.values[key] = value
        self.kin_params = self._kin_params()
        self.gripper.params = self._gripper_params()
        self.tilt.params = TiltParams(self.config.tilt_limit_deg, self.config.tilt_rate_deg)
        self.world.sink_rate = self.config.object_sink_rate
        self.world.jaws = JawGeometry(self.config.gripper_offset_x,
                                      self.config.gripper_offset_z, self.config.grasp_reach)

    # ----- messages for the GCS (STATUSTEXT) -------------------------------------------
    def _say(self, severity: int, text: str) -> None:
        self._messages.append((severity, text))
        self.counters.events.append(f'{self.time:.2f} {text}')

    def drain_messages(self) -> list[tuple[int, str]]:
        out, self._messages = self._messages, []
        return out

    # ----- commands ------------------------------------------------------------------
    def command_manual(self, x: float, y: float, z: float, r: float) -> bool:
        """MANUAL_CONTROL in ArduSub units (x, y, r in [-1000, 1000], z in [0, 1000]).

        Out-of-range values are clamped, non-finite ones taken as neutral (ArduSub's own
        handler constrains the axes). Returns False when nothing usable was given.
        """
        raw = (x, y, z, r)
        if not all(isinstance(v, (int, float)) for v in raw):
            self.counters.manual_control_rejected += 1
            return False
        neutral = (0.0, 0.0, 500.0, 0.0)
        values = []
        for value, lo, hi, mid in zip(raw, (-1000, -1000, 0, -1000), (1000, 1000, 1000, 1000),
                                      neutral, strict=True):
            if not math.isfinite(value):
                value = mid
                self.counters.clamped_values += 1
            elif value < lo or value > hi:
                value = min(hi, max(lo, value))
                self.counters.clamped_values += 1
            values.append(float(value))
        x, y, z, r = values
        vertical = (z - 500.0) / 500.0
        if abs(vertical) <= self.config.throttle_deadzone:
            vertical = 0.0
        self.sticks = Sticks(x / 1000.0, y / 1000.0, vertical, r / 1000.0)
        self._last_pilot_input = self.time
        if self.failsafe_pilot:
            # ArduSub clears this flag silently; the simulator says so, for the GCS log.
            self.failsafe_pilot = False
            self._say(SEV_INFO, 'Pilot input restored')
        self.counters.manual_control += 1
        return True

    @property
    def last_pilot_input(self) -> float | None:
        """Return the simulated time of the last MANUAL_CONTROL taken (None: never)."""
        return self._last_pilot_input if self.counters.manual_control else None

    def gcs_heartbeat(self) -> None:
        """Take a HEARTBEAT (or MANUAL_CONTROL) from SYSID_MYGCS; the failsafe clears on a step."""
        self._last_gcs_heartbeat = self.time

    def arm(self, force: bool = False) -> int:
        if self.armed:
            return ACCEPTED
        self.armed = True
        self.held_depth = self.body.depth
        self._pending = None
        self._say(SEV_INFO, 'Arming motors')
        return ACCEPTED

    def disarm(self, reason: str = 'Disarming motors') -> int:
        if self.armed:
            self.armed = False
            self._say(SEV_INFO, reason)
        self.sticks = Sticks()
        return ACCEPTED

    def set_mode(self, mode: int) -> int:
        if mode not in MODE_NAMES:
            return DENIED
        if mode not in SUPPORTED_MODES:
            return UNSUPPORTED
        if mode != self.mode:
            self.mode = mode
            self.held_depth = self.body.depth
            self._pending = None
        return ACCEPTED

    def set_depth_target(self, depth: float) -> int:
        """Request a depth (m, down +), as SET_POSITION_TARGET_GLOBAL_INT carries it.

        Like ArduSub, one request moves the held depth towards it for a short window only
        (depth_setpoint_window s at the maximum vertical speed); the GCS re-sends it.
        """
        if not math.isfinite(depth):
            return DENIED
        if self.mode != ALT_HOLD:
            return TEMPORARILY_REJECTED
        depth = min(self.kin_params.max_depth, max(0.0, depth))
        self._pending = _Pending(depth, self.time + self.config.depth_setpoint_window)
        self.counters.depth_setpoints += 1
        return ACCEPTED

    def set_camera_tilt(self, pitch_deg: float) -> int:
        if not math.isfinite(pitch_deg):
            return DENIED
        if abs(pitch_deg) > self.config.tilt_limit_deg:
            self.counters.clamped_values += 1
        self.tilt.set_target(pitch_deg)
        return ACCEPTED

    def center_camera(self) -> int:
        self.tilt.set_target(0.0)
        return ACCEPTED

    def set_servo(self, channel: int, pwm: float) -> int:
        """MAV_CMD_DO_SET_SERVO: refused on motor and camera outputs, as ArduSub does."""
        if not (isinstance(channel, (int, float)) and math.isfinite(channel)
                and float(channel).is_integer() and 1 <= channel <= 16):
            return DENIED
        if not math.isfinite(pwm) or pwm < 0 or pwm > 65535:
            return DENIED
        channel = int(channel)
        if channel <= self.config.motor_count or channel == self.config.camera_channel:
            return DENIED
        if channel == self.config.gripper_channel:
            self.gripper.set_pwm(pwm)
        else:
            self.servo[channel - 1] = int(pwm)
        return ACCEPTED

    def gripper_action(self, grab: bool) -> int:
        """MAV_CMD_DO_GRIPPER: hold the grab or release PWM on the gripper output."""
        if not self.config.grip_enable:
            return FAILED
        self.gripper.set_pwm(self.config.grip_grab_pwm if grab else self.config.grip_release_pwm)
        return ACCEPTED

    # ----- parameters ----------------------------------------------------------------
    def get_param(self, name: str) -> float | None:
        key = VEHICLE_PARAMS.get(name)
        return None if key is None else float(self.config.values[key])

    # ----- physics -------------------------------------------------------------------
    def _failsafes(self) -> None:
        """ArduSub's pilot-input and GCS failsafes (ArduSub/failsafe.cpp, docs/rov_sim.md).

        Each acts once per loss and changes no mode unless its action is a mode: the
        pilot-input one neutralises the sticks and disarms (FS_PILOT_INPUT 2), the GCS one
        warns every 30 s and, only while armed, disarms (FS_GCS_ENABLE 2), holds depth (3)
        or surfaces (4). Neither re-arms, nor restores a mode, when the link comes back.
        """
        c = self.config
        if c.fs_pilot_input == 0:
            self.failsafe_pilot = False
        elif (self.time >= self._last_pilot_input + c.fs_pilot_timeout
              and not self.failsafe_pilot):
            self.failsafe_pilot = True
            self._say(SEV_CRITICAL, 'Lost manual control')
            self.sticks = Sticks()
            if c.fs_pilot_input == 2:
                self.disarm()
        self._gcs_failsafe()

    def _gcs_failsafe(self) -> None:
        """Sub::failsafe_gcs_check, step by step, in simulated time."""
        c = self.config
        if c.fs_gcs_enable == 0 or self._last_gcs_heartbeat is None:
            return  # disabled, or never seen a GCS: nothing to lose
        if self.time - self._last_gcs_heartbeat < c.fs_gcs_timeout:
            if self.failsafe_gcs:
                self.failsafe_gcs = False
                # ArduSub SITL's words (ArduPilot 2598e9d4) when heartbeats come back.
                self._say(SEV_INFO, 'GCS Failsafe Cleared')
            return
        if self._last_gcs_warning is None or self.time - self._last_gcs_warning > 30.0:
            self._last_gcs_warning = self.time
            self._say(SEV_WARNING, f'MYGCS: {int(c.gcs_sysid)}, heartbeat lost')
        if self.failsafe_gcs or not self.armed:
            return
        self.failsafe_gcs = True
        if c.fs_gcs_enable == 2:
            self.disarm()
        elif c.fs_gcs_enable == 3:
            self.set_mode(ALT_HOLD)
        elif c.fs_gcs_enable == 4:
            self.set_mode(SURFACE)

    def _body_command(self, dt: float) -> BodyCommand:
        p = self.kin_params
        if not self.armed:
            return BodyCommand(w=-self.config.buoyancy_rise_rate)
        s = self.sticks
        u = s.x * p.max_forward_speed
        v = -s.y * p.max_lateral_speed
        r = -s.r * p.max_yaw_rate
        if self.mode == SURFACE:
            w = -p.max_vertical_speed
            self.held_depth = self.body.depth
        elif self.mode == ALT_HOLD:
            if s.z != 0.0:
                w = -s.z * p.max_vertical_speed
                self.held_depth = self.body.depth
                self._pending = None
            else:
                pending = self._pending
                if pending is not None and self.time < pending.until:
                    step = p.max_vertical_speed * dt
                    error = pending.depth - self.held_depth
                    self.held_depth += max(-step, min(step, error))
                self.held_depth = min(p.max_depth, max(0.0, self.held_depth))
                w = self.config.depth_hold_gain * (self.held_depth - self.body.depth)
        else:
            w = -s.z * p.max_vertical_speed
        return BodyCommand(u=u, v=v, w=w, r=r)

    def _update_servos(self, cmd: BodyCommand | None = None) -> None:
        p = self.kin_params
        servo = self.servo
        n = self.config.motor_count
        if cmd is None or not self.armed:
            thrust = [0.0] * n
        else:
            f, lat = cmd.u / p.max_forward_speed, cmd.v / p.max_lateral_speed
            yaw, heave = cmd.r / p.max_yaw_rate, -cmd.w / p.max_vertical_speed
            # Illustrative vectored-frame mix: four angled horizontal and the rest vertical.
            horizontal = [f - lat - yaw, f + lat + yaw, -f - lat + yaw, -f + lat - yaw]
            thrust = (horizontal + [heave] * (n - 4))[:n]
        for i, t in enumerate(thrust):
            servo[i] = int(round(PWM_NEUTRAL + 400 * max(-1.0, min(1.0, t)))) \
                if self.armed else PWM_NEUTRAL
        servo[self.config.camera_channel - 1] = self.tilt.pwm()
        servo[self.config.gripper_channel - 1] = self.gripper.pwm

    def _battery(self, cmd: BodyCommand, dt: float) -> None:
        c, p = self.config, self.kin_params
        load = 0.0
        if self.armed:
            load = (abs(cmd.u) / p.max_forward_speed + abs(cmd.v) / p.max_lateral_speed
                    + abs(cmd.w) / p.max_vertical_speed + abs(cmd.r) / p.max_yaw_rate) / 4.0
        self.current = c.idle_current + c.full_thrust_current * min(1.0, load)
        self.charge_used_ah += self.current * dt / 3600.0

    def _fixed_step(self, dt: float) -> None:
        self._failsafes()
        cmd = self._body_command(dt)
        self.body = kin_step(self.body, cmd, dt, self.kin_params)
        self.tilt.step(dt)
        for event in self.world.step(dt, self.body, self.gripper):
            self._say(SEV_INFO, f'Gripper: {event}')
        self._battery(cmd, dt)
        self._update_servos(cmd)
        self.time += dt

    def step(self, dt: float | None = None) -> None:
        """Advance dt seconds (default one fixed step) in sub-steps of at most 1/physics_rate."""
        remaining = self.dt if dt is None else float(dt)
        while remaining > 1e-12:
            h = min(self.dt, remaining)
            self._fixed_step(h)
            remaining -= h

    # ----- state ---------------------------------------------------------------------
    @property
    def battery_remaining(self) -> float:
        return max(0.0, 1.0 - self.charge_used_ah / self.config.battery_capacity_ah)

    @property
    def battery_voltage(self) -> float:
        c = self.config
        return c.battery_voltage_empty + (c.battery_voltage_full - c.battery_voltage_empty) * \
            self.battery_remaining - 0.01 * self.current

    def snapshot(self) -> Snapshot:
        held = self.world.held_id
        objects = tuple(ObjectState(o.id, o.x, o.y, o.depth, o.id == held,
                                    o.id in self.world.delivered)
                        for o in self.world.objects)
        return Snapshot(self.time, self.body, self.armed, self.mode, self.held_depth,
                        self.tilt.angle_deg, self.gripper.opening, self.gripper.pwm,
                        tuple(self.servo), objects, held, self.battery_voltage, self.current,
                        self.battery_remaining, self.failsafe_pilot, self.failsafe_gcs,
                        self.sticks)
