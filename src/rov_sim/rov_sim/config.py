# SPDX-License-Identifier: Apache-2.0
"""Every constant of the simulator, with its unit, default and range, in one flat table.

The same keys are ROS parameters of sim_node and keys of the YAML file that
`sim_server --config` reads (either flat, or nested under `<node>: ros__parameters:` as the
installed config/sim.yaml is), so one file configures both.
"""
from __future__ import annotations

from dataclasses import dataclass, field
import math
from pathlib import Path
from typing import Any

import yaml


@dataclass(frozen=True)
class ParamSpec:
    """Description of one setting: default, unit, inclusive range, live-changeable or not."""

    default: Any
    description: str
    low: float | None = None
    high: float | None = None
    read_only: bool = False


# Calibrated against the ArduSub SITL observations in DESIGN.md: x=500 (half stick) for 6 s
# moved about 2.6 m, r=500 for 4 s turned about 150 deg, z=200 for 5 s dived 1.8 m.
SPECS: dict[str, ParamSpec] = {
    # Transport (read only: the sockets are bound once).
    'tcp_port': ParamSpec(5760, 'TCP server port (SITL style); 0 disables', 0, 65535, True),
    'udp_port': ParamSpec(0, 'UDP listen port (udpin style, replies to the last peer); '
                          '0 disables', 0, 65535, True),
    'udp_out': ParamSpec('', 'HOST:PORT the UDP link sends to from the start, like SITL '
                         '--out (a GCS with udpin); replies still go to the last peer heard; '
                         'empty: off', read_only=True),
    'bind_address': ParamSpec('127.0.0.1', 'address the TCP and UDP sockets bind to',
                              read_only=True),
    'speed': ParamSpec(1.0, 'real-time factor (>1 runs faster than the wall clock; 0 runs '
                       'as fast as possible)', 0.0, 1000.0),
    'signing_key': ParamSpec('', 'MAVLink 2 signing secret, 64 hex characters (32 bytes); '
                             'empty disables signing. When set, unsigned or wrongly signed '
                             'messages are ignored', read_only=True),
    'physics_rate': ParamSpec(100.0, 'fixed integration rate (Hz of simulated time)', 10.0,
                              1000.0, True),
    # MAVLink identity and failsafes (ArduSub parameter names in brackets).
    'gcs_sysid': ParamSpec(255, 'the only system id whose MANUAL_CONTROL is obeyed '
                           '[SYSID_MYGCS]', 1, 255),
    'fs_pilot_input': ParamSpec(2, 'pilot input failsafe action: 0 off, 1 warn, 2 disarm '
                                '[FS_PILOT_INPUT]', 0, 2),
    'fs_pilot_timeout': ParamSpec(3.0, 'seconds without MANUAL_CONTROL before the pilot '
                                  'input failsafe [FS_PILOT_TIMEOUT]', 0.1, 3.0),
    'fs_gcs_enable': ParamSpec(2, 'GCS heartbeat failsafe action: 0 off, 1 warn, 2 disarm, '
                               '3 depth hold, 4 surface [FS_GCS_ENABLE]', 0, 4),
    'fs_gcs_timeout': ParamSpec(5.0, 'seconds without a GCS HEARTBEAT before the GCS '
                                'failsafe', 0.5, 60.0),
    'grip_enable': ParamSpec(1, 'MAV_CMD_DO_GRIPPER accepted when 1 [GRIP_ENABLE]', 0, 1),
    'grip_grab_pwm': ParamSpec(1900, 'gripper PWM for grab/close [GRIP_GRAB]', 1000, 2000),
    'grip_release_pwm': ParamSpec(1100, 'gripper PWM for release/open [GRIP_RELEASE]', 1000,
                                  2000),
    'gripper_channel': ParamSpec(11, 'servo output of the gripper (AUX 3 = SERVO11)', 9, 16,
                                 True),
    'camera_channel': ParamSpec(8, 'servo output of the camera tilt servo', 1, 16, True),
    'motor_count': ParamSpec(6, 'thrusters on outputs 1..N (6 vectored, 8 vectored 6DOF)',
                             4, 8, True),
    # Kinematics.
    'max_forward_speed': ParamSpec(0.95, 'surge speed at full stick (m/s)', 0.05, 5.0),
    'max_lateral_speed': ParamSpec(0.7, 'sway speed at full stick (m/s)', 0.05, 5.0),
    'max_vertical_speed': ParamSpec(0.67, 'heave speed at full stick (m/s)', 0.05, 5.0),
    'max_yaw_rate': ParamSpec(1.41, 'yaw rate at full stick (rad/s)', 0.05, 10.0),
    'tau_linear': ParamSpec(0.5, 'first-order time constant of surge and sway (s)', 0.01,
                            10.0),
    'tau_vertical': ParamSpec(0.5, 'first-order time constant of heave (s)', 0.01, 10.0),
    'tau_yaw': ParamSpec(0.3, 'first-order time constant of the yaw rate (s)', 0.01, 10.0),
    'sea_floor_depth': ParamSpec(10.0, 'depth of the flat sea floor (m)', 0.5, 1000.0),
    'floor_clearance': ParamSpec(0.2, 'closest the vehicle centre gets to the floor (m)',
                                 0.0, 2.0),
    'buoyancy_rise_rate': ParamSpec(0.0, 'rise speed when no thrust holds depth (disarmed), '
                                    'positive buoyancy (m/s)', 0.0, 1.0),
    'depth_hold_gain': ParamSpec(1.0, 'ALT_HOLD proportional gain, depth error to heave '
                                 'speed (1/s)', 0.05, 20.0),
    'depth_setpoint_window': ParamSpec(0.6, 'seconds one SET_POSITION_TARGET_GLOBAL_INT '
                                       'keeps moving the held depth towards it', 0.05, 10.0),
    'throttle_deadzone': ParamSpec(0.1, 'fraction of the vertical half-stick around z=500 '
                                   'treated as centre (holds depth in ALT_HOLD)', 0.0, 0.5),
    'initial_x': ParamSpec(0.0, 'start position east (m)'),
    'initial_y': ParamSpec(0.0, 'start position north (m)'),
    'initial_depth': ParamSpec(0.0, 'start depth (m)', 0.0, 1000.0),
    'initial_yaw': ParamSpec(0.0, 'start yaw, ENU, counter-clockwise from east (rad)',
                             -math.pi, math.pi),
    # Camera tilt servo.
    'tilt_limit_deg': ParamSpec(45.0, 'camera tilt range +- (deg)', 1.0, 90.0),
    'tilt_rate_deg': ParamSpec(90.0, 'camera tilt slew limit (deg/s)', 1.0, 1000.0),
    # The ROV camera (rov_sim.camera_stream; docs/rov_sim.md, "The ROV camera").
    'camera_enabled': ParamSpec(False, 'render the ROV camera and publish camera/image_raw, '
                                'camera/image_raw/compressed and camera/camera_info '
                                '(sim_node; off: headless runs pay nothing)'),
    'camera_width': ParamSpec(640, 'ROV camera image width (px)', 16, 3840),
    'camera_height': ParamSpec(480, 'ROV camera image height (px)', 16, 2160),
    'camera_fps': ParamSpec(30.0, 'ROV camera frames per second (wall clock)', 1.0, 60.0),
    'camera_hfov_deg': ParamSpec(80.0, 'ROV camera horizontal field of view in water (deg; '
                                 'square pixels)', 20.0, 150.0),
    'camera_jpeg_quality': ParamSpec(80, 'JPEG quality of camera/image_raw/compressed', 1,
                                     100),
    'camera_mount_x': ParamSpec(0.10, 'camera ahead of the vehicle centre (m)', -1.0, 1.0),
    'camera_mount_z': ParamSpec(0.0, 'camera above (+) the vehicle centre (m)', -1.0, 1.0),
    'video_udp': ParamSpec('', 'HOST:PORT the ROV camera streams to as RTP/H.264 over UDP, '
                           'as a BlueROV2 does (QGroundControl listens on 5600); empty: off',
                           read_only=True),
    # Newton gripper.
    'gripper_stroke_time': ParamSpec(2.0, 'seconds from fully closed to fully open at full '
                                     'PWM', 0.1, 30.0),
    'gripper_deadband_us': ParamSpec(25.0, 'PWM dead band around 1500 (us)', 0.0, 200.0),
    'gripper_max_opening': ParamSpec(0.1, 'jaw opening when fully open (m)', 0.01, 1.0),
    'gripper_initial_opening': ParamSpec(1.0, 'jaw opening at start (0 closed .. 1 open)',
                                         0.0, 1.0),
    'gripper_offset_x': ParamSpec(0.3, 'jaws ahead of the vehicle centre (m)', -2.0, 2.0),
    'gripper_offset_z': ParamSpec(-0.15, 'jaws above (+) or below (-) the centre (m)', -2.0,
                                  2.0),
    'grasp_reach': ParamSpec(0.2, 'an object centre this close to the jaws can be grasped '
                             '(m)', 0.01, 2.0),
    'object_sink_rate': ParamSpec(0.3, 'speed of a released object falling to the floor '
                                  '(m/s)', 0.01, 10.0),
    # World objects (parallel arrays; see docs/rov_sim.md).
    'object_ids': ParamSpec(['sample'], 'ids of the graspable objects', read_only=True),
    'object_x': ParamSpec([4.0], 'object positions east (m)', read_only=True),
    'object_y': ParamSpec([0.0], 'object positions north (m)', read_only=True),
    'object_depth': ParamSpec([-1.0], 'object centre depths (m); negative: resting on the '
                              'sea floor', read_only=True),
    'object_size': ParamSpec([0.05], 'object widths across the jaws (m)', read_only=True),
    'drop_zone_x': ParamSpec(0.0, 'drop zone centre east (m)', read_only=True),
    'drop_zone_y': ParamSpec(4.0, 'drop zone centre north (m)', read_only=True),
    'drop_zone_radius': ParamSpec(0.75, 'drop zone radius (m)', 0.05, 100.0, True),
    # Sensors and battery.
    'water_density': ParamSpec(1025.0, 'water density for the pressure sensor (kg/m^3; '
                               '997 fresh, 1025 sea)', 900.0, 1100.0),
    'surface_pressure_hpa': ParamSpec(1024.0, 'SCALED_PRESSURE2 at the surface (hPa)',
                                      800.0, 1200.0),
    'water_temperature': ParamSpec(15.0, 'water temperature (deg C)', -5.0, 40.0),
    'origin_lat': ParamSpec(47.3977, 'latitude of the odom origin (deg)', -90.0, 90.0),
    'origin_lon': ParamSpec(8.5456, 'longitude of the odom origin (deg)', -180.0, 180.0),
    'origin_alt': ParamSpec(0.0, 'MSL altitude of the water surface (m)', -500.0, 5000.0),
    'battery_voltage_full': ParamSpec(16.4, 'battery voltage when full (V)', 5.0, 60.0),
    'battery_voltage_empty': ParamSpec(13.6, 'battery voltage when empty (V)', 5.0, 60.0),
    'battery_capacity_ah': ParamSpec(18.0, 'battery capacity (Ah)', 0.1, 1000.0),
    'idle_current': ParamSpec(0.8, 'current with the thrusters idle (A)', 0.0, 50.0),
    'full_thrust_current': ParamSpec(20.0, 'added current at full thrust on every axis (A)',
                                     0.0, 500.0),
}


@dataclass
class ObjectSpec:
    """A graspable object of the world, from the parallel object_* arrays."""

    id: str
    x: float
    y: float
    depth: float
    size: float


@dataclass
class SimConfig:
    """All settings, as plain attributes; `values` holds the flat key/value table."""

    values: dict[str, Any] = field(default_factory=lambda: {
        k: s.default for k, s in SPECS.items()})

    def __getattr__(self, name: str) -> Any:
        if name == 'values':
            raise AttributeError(name)
        try:
            return self.values[name]
        except KeyError:
            raise AttributeError(name) from None

    def copy(self) -> SimConfig:
        return SimConfig({k: (list(v) if isinstance(v, list) else v)
                          for k, v in self.values.items()})

    def objects(self) -> list[ObjectSpec]:
        ids = list(self.values['object_ids'])
        arrays = [list(self.values[k]) for k in
                  ('object_x', 'object_y', 'object_depth', 'object_size')]
        if any(len(a) != len(ids) for a in arrays):
            raise ValueError('object_ids, object_x, object_y, object_depth and object_size '
                             'must have the same length')
        return [ObjectSpec(i, float(x), float(y), float(d), float(s))
                for i, x, y, d, s in zip(ids, *arrays, strict=True)]


def check_value(key: str, value: Any) -> tuple[Any, str | None]:
    """Coerce one setting to its default's type and check its range.

    Returns (value, None) when acceptable, or (None, reason) when not.
    """
    if key not in SPECS:
        return None, f'unknown setting {key!r}'
    spec = SPECS[key]
    default = spec.default
    try:
        if isinstance(default, bool):
            value = bool(value)
        elif isinstance(default, int):
            if isinstance(value, float) and not value.is_integer():
                return None, f'{key} must be an integer'
            value = int(value)
        elif isinstance(default, float):
            value = float(value)
        elif isinstance(default, str):
            value = str(value)
        elif isinstance(default, list):
            value = list(value)
            kind = type(default[0]) if default else float
            value = [kind(v) for v in value]
    except (TypeError, ValueError):
        return None, f'{key} must be of type {type(default).__name__}'
    if isinstance(value, float) and not math.isfinite(value):
        return None, f'{key} must be finite'
    if isinstance(value, list) and any(isinstance(v, float) and not math.isfinite(v)
                                       for v in value):
        return None, f'{key} must hold finite numbers'
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        if spec.low is not None and value < spec.low:
            return None, f'{key}={value} is below its minimum {spec.low}'
        if spec.high is not None and value > spec.high:
            return None, f'{key}={value} is above its maximum {spec.high}'
    if key in ('udp_out', 'video_udp') and value:
        host, _, port = value.rpartition(':')
        if not host or not port.isdigit() or not 0 < int(port) < 65536:
            return None, f'{key} must be HOST:PORT'
    if key == 'signing_key' and value:
        try:
            if len(bytes.fromhex(value)) != 32:
                raise ValueError
        except ValueError:
            return None, 'signing_key must be 64 hex characters (32 bytes)'
    return value, None


def make_config(overrides: dict[str, Any] | None = None) -> SimConfig:
    """Build a SimConfig from defaults and overrides; raises ValueError on a bad one."""
    config = SimConfig()
    for key, raw in (overrides or {}).items():
        value, reason = check_value(key, raw)
        if reason:
            raise ValueError(reason)
        config.values[key] = value
    config.objects()  # validates the parallel arrays
    return config


def load_yaml(path: str | Path) -> dict[str, Any]:
    """Read settings from YAML: flat, or the first `<node>: ros__parameters:` block."""
    data = yaml.safe_load(Path(path).read_text()) or {}
    if not isinstance(data, dict):
        raise ValueError(f'{path}: expected a mapping')
    for body in data.values():
        if isinstance(body, dict) and 'ros__parameters' in body:
            return dict(body['ros__parameters'] or {})
    return data


def spec_fields() -> list[str]:
    """Names of every setting, in table order."""
    return list(SPECS)


__all__ = ['SPECS', 'ObjectSpec', 'ParamSpec', 'SimConfig', 'check_value',
           'load_yaml', 'make_config', 'spec_fields']
