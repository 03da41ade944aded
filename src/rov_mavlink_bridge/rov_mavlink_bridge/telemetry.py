# SPDX-License-Identifier: Apache-2.0
"""MAVLink telemetry (NED world, FRD body) to REP 103 values (ENU world, FLU body)."""
import math

from pymavlink.dialects.v20 import ardupilotmega as mavlink
from rov_common.angles import (
    Quaternion,
    quaternion_from_euler,
    quaternion_multiply,
    wrap_angle,
    yaw_from_quaternion,
)

# ArduSub custom_mode numbers (HEARTBEAT.custom_mode, MAV_CMD_DO_SET_MODE param2), from
# pymavlink's own SUB_MODE enum (SUB_MODE_ALT_HOLD -> 'alt_hold').
MODES: dict[str, int] = {
    entry.name.removeprefix('SUB_MODE_').lower(): number
    for number, entry in mavlink.enums['SUB_MODE'].items()
    if not entry.name.endswith('ENUM_END')}
MODE_NAMES: dict[int, str] = {number: name for name, number in MODES.items()}
# MAV_RESULT codes by number, names without the prefix ('ACCEPTED', 'DENIED', ...).
MAV_RESULT: dict[int, str] = {
    number: entry.name.removeprefix('MAV_RESULT_')
    for number, entry in mavlink.enums['MAV_RESULT'].items()
    if not entry.name.endswith('ENUM_END')}
# MAV_SEVERITY by number, names without the prefix ('CRITICAL', 'INFO', ...).
MAV_SEVERITY: dict[int, str] = {
    number: entry.name.removeprefix('MAV_SEVERITY_')
    for number, entry in mavlink.enums['MAV_SEVERITY'].items()
    if not entry.name.endswith('ENUM_END')}
# rcl_interfaces/msg/Log levels (the numbers, so that this module stays ROS-free).
LOG_DEBUG, LOG_INFO, LOG_WARN, LOG_ERROR, LOG_FATAL = 10, 20, 30, 40, 50
MAV_MODE_FLAG_SAFETY_ARMED = mavlink.MAV_MODE_FLAG_SAFETY_ARMED
MAV_TYPE_GCS = mavlink.MAV_TYPE_GCS
MAV_AUTOPILOT_INVALID = mavlink.MAV_AUTOPILOT_INVALID
GRAVITY = 9.80665


def mode_name(custom_mode: int) -> str:
    return MODE_NAMES.get(custom_mode, f'mode_{custom_mode}')


def result_name(result: int | None) -> str:
    return 'none' if result is None else MAV_RESULT.get(result, str(result))


def severity_name(severity: int) -> str:
    return MAV_SEVERITY.get(severity, 'UNKNOWN')


def log_level(severity: int) -> int:
    """MAV_SEVERITY (0 EMERGENCY .. 7 DEBUG) to an rcl_interfaces/Log level.

    EMERGENCY and ALERT are FATAL; CRITICAL (ArduSub's failsafes, "Lost manual control")
    and ERROR are ERROR; WARNING is WARN; NOTICE and INFO are INFO; DEBUG is DEBUG. An
    unknown severity counts as a warning: the pilot should read it.
    """
    if severity in (0, 1):
        return LOG_FATAL
    if severity in (2, 3):
        return LOG_ERROR
    if severity in (5, 6):
        return LOG_INFO
    if severity == 7:
        return LOG_DEBUG
    return LOG_WARN


def statustext_text(text: str | bytes) -> str:
    """Return the text of a STATUSTEXT without its NUL padding (bad UTF-8 replaced)."""
    if isinstance(text, bytes):
        text = text.decode('utf-8', errors='replace')
    return text.split('\x00', 1)[0]


euler_to_quaternion = quaternion_from_euler


def ned_frd_to_enu_flu(roll: float, pitch: float, yaw: float) -> Quaternion:
    """ATTITUDE (roll, pitch, yaw of FRD in NED) to the FLU-in-ENU orientation.

    Flipping both frames keeps roll, negates pitch and turns yaw into pi/2 - yaw (north,
    yaw 0 in NED, is +90 deg from east in ENU).
    """
    return quaternion_from_euler(roll, -pitch, wrap_angle(math.pi / 2 - yaw))


def frd_to_flu(x: float, y: float, z: float) -> tuple[float, float, float]:
    """Body vector (or rate) from forward-right-down to forward-left-up."""
    return x, -y, -z


def ned_to_enu(north: float, east: float, down: float) -> tuple[float, float, float]:
    return east, north, -down


def quaternion_yaw(q: Quaternion) -> float:
    return yaw_from_quaternion(*q)


def _rotate(q: Quaternion, v: tuple[float, float, float]) -> tuple[float, float, float]:
    """Rotate v by the unit quaternion q: q v q*."""
    x, y, z, w = q
    rotated = quaternion_multiply(quaternion_multiply(q, (*v, 0.0)), (-x, -y, -z, w))
    return rotated[0], rotated[1], rotated[2]


def rotate_inverse(q: Quaternion, v: tuple[float, float, float]) -> tuple[float, float, float]:
    """Express world vector v in the body frame whose orientation is q: q* v q."""
    x, y, z, w = q
    return _rotate((-x, -y, -z, w), v)


def pressure_to_depth(press_abs_hpa: float, surface_hpa: float, density: float) -> float:
    """Depth (m, + down) under a water column from absolute pressure (hPa)."""
    if density <= 0:
        raise ValueError('water density must be positive')
    return (press_abs_hpa - surface_hpa) * 100.0 / (density * GRAVITY)


def camtilt_to_angle(value: float, encoding: str, max_tilt: float) -> float:
    """NAMED_VALUE_FLOAT CamTilt to a camera tilt angle (rad, + up).

    encodings: 'normalized' (ArduSub: 1 - (servo_norm / 2 + 0.5), 0..1 with 0.5 level,
    0 all the way up to +max_tilt), 'degrees', 'radians'.
    """
    if encoding == 'degrees':
        return math.radians(value)
    if encoding == 'radians':
        return value
    if encoding == 'normalized':
        return (1.0 - 2.0 * value) * max_tilt
    raise ValueError(f'unknown CamTilt encoding {encoding!r}')


class LocalOrigin:
    """Equirectangular ENU metres around the first GLOBAL_POSITION_INT fix."""

    EARTH_RADIUS = 6378137.0

    def __init__(self) -> None:
        self.origin: tuple[float, float] | None = None

    def to_enu(self, lat_e7: int, lon_e7: int) -> tuple[float, float]:
        lat, lon = math.radians(lat_e7 * 1e-7), math.radians(lon_e7 * 1e-7)
        if self.origin is None:
            self.origin = (lat, lon)
        lat0, lon0 = self.origin
        east = (lon - lon0) * math.cos(lat0) * self.EARTH_RADIUS
        north = (lat - lat0) * self.EARTH_RADIUS
        return east, north
