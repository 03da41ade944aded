# SPDX-License-Identifier: Apache-2.0
"""ROS commands (SI units, REP 103) to ArduSub MAVLink fields.

MANUAL_CONTROL axes: x forward, y right, r clockwise (seen from above), all in
[-1000, 1000]; z vertical thrust in [0, 1000] with 500 neutral (above 500 goes up).
REP 103 has y left and yaw counter-clockwise positive, so y and r change sign.
"""
from dataclasses import dataclass
import math

MAV_CMD_DO_SET_SERVO = 183
MAV_CMD_DO_MOUNT_CONTROL = 205
MAV_CMD_DO_GRIPPER = 211
MAV_CMD_DO_SET_MODE = 176
MAV_CMD_COMPONENT_ARM_DISARM = 400
MAV_CMD_SET_MESSAGE_INTERVAL = 511
MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW = 1000
MAV_FRAME_GLOBAL_INT = 5
MAV_MOUNT_MODE_MAVLINK_TARGETING = 2
# Only the altitude of SET_POSITION_TARGET_GLOBAL_INT is used: every other bit ignores a field.
DEPTH_TYPE_MASK = 0b110111111011
GIMBAL_MANAGER_FLAGS_PITCH_LOCK = 32


class CommandError(ValueError):
    """A command value that must not reach the vehicle (NaN, infinite, wrong shape)."""


@dataclass(frozen=True)
class Scaling:
    """Speeds that map to full stick (1000, or z 0/1000); commands beyond are saturated."""

    # Defaults: a BlueROV2 (vectored) in ArduSub SITL at full stick.
    max_forward_speed: float = 0.95  # m/s at x = 1000
    max_lateral_speed: float = 0.7  # m/s at |y| = 1000
    max_vertical_speed: float = 0.67  # m/s at z = 1000 (up) or 0 (down)
    max_yaw_rate: float = 1.41  # rad/s at |r| = 1000

    def __post_init__(self) -> None:
        for name in ('max_forward_speed', 'max_lateral_speed', 'max_vertical_speed',
                     'max_yaw_rate'):
            value = getattr(self, name)
            if not math.isfinite(value) or value <= 0.0:
                raise ValueError(f'{name} must be a positive finite number, got {value}')


@dataclass(frozen=True)
class ManualControl:
    """MANUAL_CONTROL fields."""

    x: int = 0
    y: int = 0
    z: int = 500
    r: int = 0
    buttons: int = 0

    @property
    def is_neutral(self) -> bool:
        return self.x == 0 and self.y == 0 and self.z == 500 and self.r == 0


NEUTRAL = ManualControl()


def require_finite(*values: float) -> None:
    """Raise CommandError unless every value is a finite number."""
    for value in values:
        if not isinstance(value, (int, float)) or not math.isfinite(value):
            raise CommandError(f'non-finite command value {value!r}')


def _stick(value: float, full: float, limit: int = 1000) -> int:
    return int(round(max(-limit, min(limit, value / full * limit))))


def twist_to_manual_control(vx: float, vy: float, vz: float, wz: float,
                            scaling: Scaling) -> ManualControl:
    """REP 103 body velocities (m/s, rad/s, FLU) to MANUAL_CONTROL sticks, saturated."""
    require_finite(vx, vy, vz, wz)
    return ManualControl(
        x=_stick(vx, scaling.max_forward_speed),
        y=_stick(-vy, scaling.max_lateral_speed),  # y left + (REP 103) -> y right + (MAVLink)
        z=500 + _stick(vz, scaling.max_vertical_speed, 500),
        r=_stick(-wz, scaling.max_yaw_rate),  # counter-clockwise + -> clockwise +
    )


def manual_control_to_twist(mc: ManualControl, scaling: Scaling) -> tuple[float, float,
                                                                          float, float]:
    """Inverse of twist_to_manual_control (up to rounding): (vx, vy, vz, wz)."""
    return (mc.x / 1000 * scaling.max_forward_speed,
            -mc.y / 1000 * scaling.max_lateral_speed,
            (mc.z - 500) / 500 * scaling.max_vertical_speed,
            -mc.r / 1000 * scaling.max_yaw_rate)


def depth_target_fields(depth_z: float, max_depth: float) -> dict[str, float | int]:
    """SET_POSITION_TARGET_GLOBAL_INT fields for a cmd_depth point.z (= -depth, m).

    Targets above the surface become the surface, targets below max_depth become max_depth.
    """
    require_finite(depth_z)
    alt = max(-max_depth, min(0.0, depth_z))
    return {'coordinate_frame': MAV_FRAME_GLOBAL_INT, 'type_mask': DEPTH_TYPE_MASK,
            'lat_int': 0, 'lon_int': 0, 'alt': alt}


@dataclass(frozen=True)
class CommandLong:
    command: int
    params: tuple[float, float, float, float, float, float, float]


def tilt_command(angle_rad: float, method: str, max_tilt: float) -> CommandLong:
    """Camera tilt (rad, + up, the sign of MAVLink mount pitch), saturated to +-max_tilt."""
    require_finite(angle_rad)
    pitch_deg = math.degrees(max(-max_tilt, min(max_tilt, angle_rad)))
    if method == 'mount_control':
        return CommandLong(MAV_CMD_DO_MOUNT_CONTROL,
                           (pitch_deg, 0.0, 0.0, 0.0, 0.0, 0.0,
                            float(MAV_MOUNT_MODE_MAVLINK_TARGETING)))
    if method == 'gimbal_manager':
        # param1 pitch deg, param2 yaw deg (NaN: keep), 3/4 rates (NaN: none), 5 flags,
        # 7 gimbal device id (0: all)
        nan = float('nan')
        return CommandLong(MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW,
                           (pitch_deg, nan, nan, nan, 0.0, 0.0, 0.0))
    raise CommandError(f'unknown tilt method {method!r}')


@dataclass(frozen=True)
class GripperConfig:
    """Servo-mode gripper output: a motor where 1500 us stops and the sign picks the way."""

    neutral_pwm: int = 1500
    span_pwm: int = 400  # |pwm - neutral| at full speed
    dead_band_pwm: int = 25  # the Newton's dead band: smaller offsets do not move it
    # -1: below neutral opens, as ArduPilot's defaults wire it (GRIP_GRAB 1900 closes,
    # GRIP_RELEASE 1100 opens); +1 for a gripper wired the other way round.
    open_sign: int = -1

    def __post_init__(self) -> None:
        if self.open_sign not in (-1, 1):
            raise ValueError('open_sign must be +1 or -1')
        if not 0 <= self.dead_band_pwm < self.span_pwm <= 1000:
            raise ValueError('need 0 <= dead_band_pwm < span_pwm <= 1000')


def gripper_pwm(velocity: float, config: GripperConfig) -> int:
    """Normalised gripper speed (-1 close .. +1 open, 0 stop) to servo PWM (us).

    Any non-zero speed starts past the dead band so that a small command still moves the
    motor; |velocity| 1 gives neutral +- span.
    """
    require_finite(velocity)
    v = max(-1.0, min(1.0, velocity))
    if abs(v) < 1e-3:
        return config.neutral_pwm
    offset = config.dead_band_pwm + abs(v) * (config.span_pwm - config.dead_band_pwm)
    return int(round(config.neutral_pwm + math.copysign(offset, v) * config.open_sign))


def pwm_to_gripper(pwm: int, config: GripperConfig) -> float:
    """Servo PWM back to the normalised gripper command (-1 close .. +1 open)."""
    offset = (pwm - config.neutral_pwm) * config.open_sign
    if abs(offset) <= config.dead_band_pwm:
        return 0.0
    return max(-1.0, min(1.0, offset / config.span_pwm))


def gripper_servo_command(velocity: float, channel: int, config: GripperConfig) -> CommandLong:
    """MAV_CMD_DO_SET_SERVO: param1 servo number (1-based output), param2 PWM (us)."""
    return CommandLong(MAV_CMD_DO_SET_SERVO,
                       (float(channel), float(gripper_pwm(velocity, config)),
                        0.0, 0.0, 0.0, 0.0, 0.0))


def gripper_binary_command(velocity: float) -> CommandLong | None:
    """MAV_CMD_DO_GRIPPER: param2 0 release (open), 1 grab (close); None for 'stop'.

    DO_GRIPPER is binary: it cannot go slowly or stop midway, so 0 sends nothing.
    """
    require_finite(velocity)
    if abs(velocity) < 1e-3:
        return None
    return CommandLong(MAV_CMD_DO_GRIPPER,
                       (1.0, 0.0 if velocity > 0 else 1.0, 0.0, 0.0, 0.0, 0.0, 0.0))


def set_mode_command(custom_mode: int) -> CommandLong:
    """MAV_CMD_DO_SET_MODE with MAV_MODE_FLAG_CUSTOM_MODE_ENABLED."""
    return CommandLong(MAV_CMD_DO_SET_MODE,
                       (1.0, float(custom_mode), 0.0, 0.0, 0.0, 0.0, 0.0))


def arm_command(arm: bool) -> CommandLong:
    return CommandLong(MAV_CMD_COMPONENT_ARM_DISARM,
                       (1.0 if arm else 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0))


def message_interval_command(message_id: int, rate_hz: float) -> CommandLong:
    """MAV_CMD_SET_MESSAGE_INTERVAL: interval in us, -1 stops the message."""
    require_finite(rate_hz)
    interval = -1.0 if rate_hz <= 0 else 1e6 / rate_hz
    return CommandLong(MAV_CMD_SET_MESSAGE_INTERVAL,
                       (float(message_id), interval, 0.0, 0.0, 0.0, 0.0, 0.0))
