# SPDX-License-Identifier: Apache-2.0
"""The simulator's MAVLink 2 face: ArduSub's answers to this project's subset of messages.

One `Link` per peer (each TCP client, the UDP peer) holds its own parser, signing state
and stream rates, as ArduPilot keeps per channel. `VehicleEndpoint` turns received
messages into `Simulator` calls and the simulator's state into telemetry. No sockets
here: bytes in, bytes out, so the protocol can be driven in-process too.
"""
from __future__ import annotations

from collections.abc import Callable
import logging
import math
import time

from pymavlink.dialects.v20 import ardupilotmega as mavlink
from rov_common.angles import wrap_angle

from rov_sim.config import check_value
from rov_sim.simulator import (
    ACCEPTED,
    DENIED,
    MODE_NAMES,
    Simulator,
    Snapshot,
    UNSUPPORTED,
    VEHICLE_PARAMS,
)

LOG = logging.getLogger('rov_sim.mavlink')
SYSTEM_ID = 1
COMPONENT_ID = 1
EARTH_RADIUS = 6378137.0
GRAVITY = 9.80665
MAVLINK_EPOCH = 1420070400  # 2015-01-01, the signing timestamp's origin

M = mavlink
# Default stream intervals (s of simulated time), as ArduSub streams to a fresh GCS.
DEFAULT_INTERVALS: dict[int, float] = {
    M.MAVLINK_MSG_ID_HEARTBEAT: 1.0,
    M.MAVLINK_MSG_ID_ATTITUDE: 0.1,
    M.MAVLINK_MSG_ID_VFR_HUD: 0.1,
    M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 1.0 / 3.0,
    M.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 1.0 / 3.0,
    M.MAVLINK_MSG_ID_SYS_STATUS: 0.5,
    M.MAVLINK_MSG_ID_SCALED_PRESSURE2: 0.2,
    M.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW: 0.5,
    M.MAVLINK_MSG_ID_NAMED_VALUE_FLOAT: 0.5,
    M.MAVLINK_MSG_ID_SYSTEM_TIME: 1.0,
}
# REQUEST_DATA_STREAM groups, as ArduPilot assigns these messages to them.
STREAM_GROUPS: dict[int, tuple[int, ...]] = {
    M.MAV_DATA_STREAM_RAW_SENSORS: (M.MAVLINK_MSG_ID_SCALED_PRESSURE2,),
    M.MAV_DATA_STREAM_EXTENDED_STATUS: (M.MAVLINK_MSG_ID_SYS_STATUS,
                                        M.MAVLINK_MSG_ID_SYSTEM_TIME),
    M.MAV_DATA_STREAM_RC_CHANNELS: (M.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW,),
    M.MAV_DATA_STREAM_POSITION: (M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT,
                                 M.MAVLINK_MSG_ID_LOCAL_POSITION_NED),
    M.MAV_DATA_STREAM_EXTRA1: (M.MAVLINK_MSG_ID_ATTITUDE,),
    M.MAV_DATA_STREAM_EXTRA2: (M.MAVLINK_MSG_ID_VFR_HUD,),
    M.MAV_DATA_STREAM_EXTRA3: (M.MAVLINK_MSG_ID_NAMED_VALUE_FLOAT,),
}
STREAM_GROUPS[M.MAV_DATA_STREAM_ALL] = tuple(
    m for group in STREAM_GROUPS.values() for m in group)
# The storage type ArduSub reports for each parameter answered (PARAM_VALUE.param_type).
# The value itself always travels as a float, as ArduPilot sends it (PARAM_FLOAT).
PARAM_TYPES: dict[str, int] = {
    'FS_PILOT_TIMEOUT': M.MAV_PARAM_TYPE_REAL32, 'FS_PILOT_INPUT': M.MAV_PARAM_TYPE_INT8,
    'FS_GCS_ENABLE': M.MAV_PARAM_TYPE_INT8, 'FS_GCS_TIMEOUT': M.MAV_PARAM_TYPE_REAL32,
    'GRIP_ENABLE': M.MAV_PARAM_TYPE_INT8,
    'SYSID_MYGCS': M.MAV_PARAM_TYPE_INT16, 'GRIP_GRAB': M.MAV_PARAM_TYPE_INT16,
    'GRIP_RELEASE': M.MAV_PARAM_TYPE_INT16,
}


class RateLimitedLog:
    """Log a warning per key at most once per `period` wall seconds, counting the rest."""

    def __init__(self, logger: logging.Logger, period: float = 2.0) -> None:
        self.logger = logger
        self.period = period
        self._last: dict[str, float] = {}
        self._suppressed: dict[str, int] = {}

    def warn(self, key: str, text: str) -> None:
        now = time.monotonic()
        if now - self._last.get(key, -math.inf) >= self.period:
            extra = self._suppressed.pop(key, 0)
            suffix = f' ({extra} more since last report)' if extra else ''
            self.logger.warning('%s%s', text, suffix)
            self._last[key] = now
        else:
            self._suppressed[key] = self._suppressed.get(key, 0) + 1


class _Outbox:
    """File-like sink for pymavlink's send(): collects the encoded bytes."""

    def __init__(self) -> None:
        self.data = bytearray()

    def write(self, buf: bytes) -> None:
        self.data += buf


class Link:
    """One peer: parser, signer and per-message stream schedule."""

    def __init__(self, name: str, signing_key: bytes | None = None) -> None:
        self.name = name
        self.out = _Outbox()
        self.mav = mavlink.MAVLink(self.out, srcSystem=SYSTEM_ID, srcComponent=COMPONENT_ID)
        self.mav.robust_parsing = True
        if signing_key is not None:
            self.mav.signing.secret_key = signing_key
            self.mav.signing.sign_outgoing = True
            self.mav.signing.link_id = 0
            self.mav.signing.timestamp = int((time.time() - MAVLINK_EPOCH) * 100_000)
            self.mav.signing.allow_unsigned_callback = lambda _mav, _msgid: False
        self.intervals: dict[int, float] = dict(DEFAULT_INTERVALS)
        self.next_due: dict[int, float] = {}
        self.signature_rejects = 0
        self.bad_data = 0
        self.received = 0

    def feed(self, data: bytes) -> list:
        """Parse bytes; returns the good messages (bad ones are counted, never raised).

        pymavlink drops a whole would-be frame when its CRC fails, so a stray start byte
        in garbage would swallow the real messages after it. Like a firmware parser we
        resynchronise instead: the bytes after the false start are parsed again.
        """
        mav = self.mav
        good: list = []
        chunk: bytes = data
        for _ in range(len(data) + len(mav.buf) + 64):  # a resync drops one byte or more
            try:
                msg = mav.parse_char(chunk)
            except Exception as exc:  # noqa: BLE001 - a parser bug must not kill the vehicle
                LOG.debug('parser error on %s: %s', self.name, exc)
                self.bad_data += 1
                mav.buf, mav.buf_index = bytearray(), 0
                return good
            chunk = b''
            if msg is None:
                return good
            if msg.get_type() != 'BAD_DATA':
                self.received += 1
                good.append(msg)
                continue
            reason = str(getattr(msg, 'reason', ''))
            if 'signature' in reason.lower():
                self.signature_rejects += 1
                continue
            self.bad_data += 1
            if reason == 'Bad prefix' or 'unknown MAVLink message' in reason:
                continue
            # A false start: re-scan what followed its first byte, then the rest.
            chunk = bytes(msg.data[1:]) + bytes(mav.buf[mav.buf_index:])
            mav.buf, mav.buf_index = bytearray(), 0
            mav.expected_length = mavlink.HEADER_LEN_V1 + 2
        return good

    def send(self, msg) -> None:
        self.mav.send(msg)

    def take_output(self) -> bytes:
        data = bytes(self.out.data)
        self.out.data.clear()
        return data


class VehicleEndpoint:
    """ArduSub's MAVLink behaviour for this subset, over any number of links."""

    def __init__(self, sim: Simulator, signing_key: bytes | None = None,
                 on_change: Callable[[str, object], str | None] | None = None) -> None:
        self.sim = sim
        self.signing_key = signing_key
        self.links: list[Link] = []
        self.log = RateLimitedLog(LOG)
        self.on_change = on_change
        self.wrong_sysid = 0
        self.ignored = 0
        self.signature_rejects = 0
        self.bad_data = 0
        self._boot_wall = time.time()

    # ----- links ---------------------------------------------------------------------
    def add_link(self, name: str) -> Link:
        link = Link(name, self.signing_key)
        # Streams start with the next step, heartbeat first, as a vehicle greets a GCS.
        for msg_id in link.intervals:
            link.next_due[msg_id] = self.sim.time
        self.links.append(link)
        LOG.info('link %s connected', name)
        return link

    def remove_link(self, link: Link) -> None:
        if link in self.links:
            self.links.remove(link)
            LOG.info('link %s closed', link.name)

    # ----- receive -------------------------------------------------------------------
    def receive(self, link: Link, data: bytes) -> None:
        before, bad_before = link.signature_rejects, link.bad_data
        for msg in link.feed(data):
            try:
                self._handle(link, msg)
            except Exception as exc:  # noqa: BLE001 - bad input is logged, never fatal
                self.log.warn(f'handler-{msg.get_type()}',
                              f'ignored {msg.get_type()} from {link.name}: {exc!r}')
        if link.signature_rejects > before:
            self.signature_rejects += link.signature_rejects - before
            self.log.warn('signature', f'ignored {link.signature_rejects - before} unsigned '
                          f'or wrongly signed message(s) on {link.name} '
                          f'(total {self.signature_rejects})')
        if link.bad_data > bad_before:
            self.bad_data += link.bad_data - bad_before
            self.log.warn('bad-data', f'dropped undecodable bytes on {link.name} '
                          f'(total {self.bad_data})')

    def _for_us(self, target_system: int, target_component: int | None = None) -> bool:
        if target_system not in (0, SYSTEM_ID):
            return False
        return target_component is None or target_component in (0, COMPONENT_ID)

    def _handle(self, link: Link, msg) -> None:
        kind = msg.get_type()
        handler = getattr(self, f'_on_{kind.lower()}', None)
        if handler is None:
            self.ignored += 1
            return
        handler(link, msg)

    def _on_heartbeat(self, link: Link, msg) -> None:
        if msg.get_srcSystem() == self.sim.config.gcs_sysid:
            self.sim.gcs_heartbeat()

    def _on_manual_control(self, link: Link, msg) -> None:
        if msg.target not in (0, SYSTEM_ID):
            return
        if msg.get_srcSystem() != self.sim.config.gcs_sysid:
            self.wrong_sysid += 1
            self.log.warn('manual-sysid', f'ignored MANUAL_CONTROL from system '
                          f'{msg.get_srcSystem()} (GCS is {self.sim.config.gcs_sysid})')
            return
        clamped = self.sim.counters.clamped_values
        # ArduSub counts MANUAL_CONTROL from its GCS as GCS presence for the GCS failsafe
        # (ArduSub/GCS_Mavlink.cpp sets failsafe.last_heartbeat_ms there too): a thin link
        # may send its HEARTBEAT rarely while sticks flow.
        self.sim.gcs_heartbeat()
        self.sim.command_manual(msg.x, msg.y, msg.z, msg.r)
        if self.sim.counters.clamped_values > clamped:
            self.log.warn('manual-range', f'clamped out-of-range MANUAL_CONTROL x={msg.x} '
                          f'y={msg.y} z={msg.z} r={msg.r}')

    def _on_set_mode(self, link: Link, msg) -> None:
        if not self._for_us(msg.target_system):
            return
        result = self._set_mode(msg.base_mode, msg.custom_mode)
        self._ack(link, msg, M.MAVLINK_MSG_ID_SET_MODE, result)

    def _on_set_position_target_global_int(self, link: Link, msg) -> None:
        if not self._for_us(msg.target_system, msg.target_component):
            return
        if msg.type_mask & M.POSITION_TARGET_TYPEMASK_Z_IGNORE:
            return  # nothing for depth hold in it
        frames = (M.MAV_FRAME_GLOBAL_INT, M.MAV_FRAME_GLOBAL, M.MAV_FRAME_GLOBAL_RELATIVE_ALT,
                  M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT)
        if msg.coordinate_frame not in frames:
            self.log.warn('target-frame', f'ignored SET_POSITION_TARGET_GLOBAL_INT in frame '
                          f'{msg.coordinate_frame}')
            return
        if not math.isfinite(msg.alt):
            self.log.warn('target-nan', 'ignored a non-finite depth target')
            return
        surface = self.sim.config.origin_alt \
            if msg.coordinate_frame in (M.MAV_FRAME_GLOBAL_INT, M.MAV_FRAME_GLOBAL) else 0.0
        result = self.sim.set_depth_target(surface - msg.alt)
        if result != ACCEPTED:
            self.log.warn('target-mode', 'depth target ignored: the vehicle is in '
                          f'{MODE_NAMES.get(self.sim.mode)} (ALT_HOLD needed)')

    def _on_request_data_stream(self, link: Link, msg) -> None:
        if not self._for_us(msg.target_system):
            return
        ids = STREAM_GROUPS.get(msg.req_stream_id)
        if ids is None:
            return
        rate = msg.req_message_rate
        for msg_id in ids:
            if msg.start_stop == 0 or rate <= 0:
                link.intervals.pop(msg_id, None)
            else:
                link.intervals[msg_id] = 1.0 / rate
                link.next_due[msg_id] = self.sim.time

    @staticmethod
    def _param_name(raw) -> str:
        text = raw.decode(errors='replace') if isinstance(raw, bytes) else str(raw)
        return text.split('\x00', 1)[0]

    def _on_param_request_read(self, link: Link, msg) -> None:
        if not self._for_us(msg.target_system, msg.target_component):
            return
        names = list(VEHICLE_PARAMS)
        if msg.param_index < 0:
            name = self._param_name(msg.param_id)
        else:
            name = names[msg.param_index] if msg.param_index < len(names) else ''
        if name in VEHICLE_PARAMS:
            self._send_param(link, name)
        else:  # ArduPilot answers nothing for a parameter it does not have
            self.log.warn('param-unknown', f'PARAM_REQUEST_READ of unknown {name!r} ignored')

    def _on_param_request_list(self, link: Link, msg) -> None:
        if self._for_us(msg.target_system, msg.target_component):
            for name in VEHICLE_PARAMS:
                self._send_param(link, name)

    def _on_param_set(self, link: Link, msg) -> None:
        if not self._for_us(msg.target_system, msg.target_component):
            return
        name = self._param_name(msg.param_id)
        key = VEHICLE_PARAMS.get(name)
        if key is None:
            self.log.warn('param-unknown', f'PARAM_SET of unknown {name!r} ignored')
            return
        if not math.isfinite(msg.param_value):
            self.log.warn('param-bad', f'PARAM_SET {name} to a non-finite value ignored')
            return  # ArduPilot drops these without an answer
        value, reason = check_value(key, msg.param_value)
        if reason is None and self.on_change is not None:
            reason = self.on_change(key, value)
        if reason is None:
            self.sim.reconfigure(key, value)
        else:
            self.log.warn('param-bad', f'PARAM_SET {name} refused: {reason}')
        # The value in force, to every GCS, as ArduPilot announces a parameter change.
        for other in self.links:
            self._send_param(other, name)

    def _on_command_long(self, link: Link, msg) -> None:
        if not self._for_us(msg.target_system, msg.target_component):
            return
        params = (msg.param1, msg.param2, msg.param3, msg.param4, msg.param5, msg.param6,
                  msg.param7)
        self._ack(link, msg, msg.command, self._command(link, msg.command, params))

    def _on_command_int(self, link: Link, msg) -> None:
        if not self._for_us(msg.target_system, msg.target_component):
            return
        params = (msg.param1, msg.param2, msg.param3, msg.param4, float(msg.x), float(msg.y),
                  msg.z)
        self._ack(link, msg, msg.command, self._command(link, msg.command, params))

    # ----- commands ------------------------------------------------------------------
    def _set_mode(self, base_mode: float, custom_mode: float) -> int:
        if not (math.isfinite(base_mode) and math.isfinite(custom_mode)):
            return DENIED
        if not int(base_mode) & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            return UNSUPPORTED
        if not float(custom_mode).is_integer():
            return DENIED
        return self.sim.set_mode(int(custom_mode))

    def _command(self, link: Link, command: int, p: tuple) -> int:
        sim = self.sim
        if command == M.MAV_CMD_COMPONENT_ARM_DISARM:
            if p[0] == 1.0:
                return sim.arm(force=p[1] == 21196)
            if p[0] == 0.0:
                return sim.disarm()
            return DENIED
        if command == M.MAV_CMD_DO_SET_MODE:
            return self._set_mode(p[0], p[1])
        if command == M.MAV_CMD_DO_MOUNT_CONTROL:
            mode = p[6]
            if mode == M.MAV_MOUNT_MODE_MAVLINK_TARGETING:
                return sim.set_camera_tilt(p[0])
            if mode in (M.MAV_MOUNT_MODE_RETRACT, M.MAV_MOUNT_MODE_NEUTRAL):
                return sim.center_camera()
            return UNSUPPORTED
        if command == M.MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW:
            if math.isfinite(p[0]):
                return sim.set_camera_tilt(p[0])
            return UNSUPPORTED  # rate control is not modelled
        if command == M.MAV_CMD_DO_GRIPPER:
            if p[1] not in (M.GRIPPER_ACTION_RELEASE, M.GRIPPER_ACTION_GRAB):
                return DENIED
            return sim.gripper_action(p[1] == M.GRIPPER_ACTION_GRAB)
        if command == M.MAV_CMD_DO_SET_SERVO:
            result = sim.set_servo(p[0], p[1])
            if result != ACCEPTED:
                self.log.warn('servo', f'DO_SET_SERVO on output {p[0]} refused')
            return result
        if command == M.MAV_CMD_SET_MESSAGE_INTERVAL:
            return self._set_interval(link, p[0], p[1])
        if command == M.MAV_CMD_GET_MESSAGE_INTERVAL:
            if not math.isfinite(p[0]):
                return DENIED
            msg_id = int(p[0])
            interval = link.intervals.get(msg_id)
            link.send(M.MAVLink_message_interval_message(
                msg_id, -1 if interval is None else int(interval * 1e6)))
            return ACCEPTED
        if command == M.MAV_CMD_REQUEST_MESSAGE:
            if not math.isfinite(p[0]) or int(p[0]) not in self._encoders():
                return UNSUPPORTED
            self._send_telemetry(link, int(p[0]), sim.snapshot())
            return ACCEPTED
        if command == M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
            self._send_version(link)
            return ACCEPTED
        self.log.warn(f'cmd-{command}', f'command {command} is not supported')
        return UNSUPPORTED

    def _set_interval(self, link: Link, msg_id: float, interval_us: float) -> int:
        if not (math.isfinite(msg_id) and math.isfinite(interval_us)):
            return DENIED
        msg_id = int(msg_id)
        if msg_id not in self._encoders():
            return UNSUPPORTED
        if interval_us < 0:
            link.intervals.pop(msg_id, None)
        elif interval_us == 0:
            if msg_id in DEFAULT_INTERVALS:
                link.intervals[msg_id] = DEFAULT_INTERVALS[msg_id]
            else:
                link.intervals.pop(msg_id, None)
        else:
            link.intervals[msg_id] = max(interval_us / 1e6, self.sim.dt)
        link.next_due[msg_id] = self.sim.time
        return ACCEPTED

    def _ack(self, link: Link, msg, command: int, result: int) -> None:
        link.send(M.MAVLink_command_ack_message(command, result, 0, 0, msg.get_srcSystem(),
                                                msg.get_srcComponent()))

    def _send_param(self, link: Link, name: str) -> None:
        names = list(VEHICLE_PARAMS)
        link.send(M.MAVLink_param_value_message(
            name.encode(), self.sim.get_param(name), PARAM_TYPES[name], len(names),
            names.index(name)))

    def _send_version(self, link: Link) -> None:
        caps = (M.MAV_PROTOCOL_CAPABILITY_MAVLINK2 | M.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
                | M.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_GLOBAL_INT
                | M.MAV_PROTOCOL_CAPABILITY_COMMAND_INT)
        link.send(M.MAVLink_autopilot_version_message(
            caps, 0x04050000, 0, 0, 0, b'rov_sim\0', b'\0' * 8, b'\0' * 8, 0, 0, 0))

    # ----- telemetry -----------------------------------------------------------------
    def _encoders(self) -> dict[int, Callable[[Snapshot], list]]:
        return {
            M.MAVLINK_MSG_ID_HEARTBEAT: self._heartbeat,
            M.MAVLINK_MSG_ID_ATTITUDE: self._attitude,
            M.MAVLINK_MSG_ID_VFR_HUD: self._vfr_hud,
            M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: self._global_position,
            M.MAVLINK_MSG_ID_LOCAL_POSITION_NED: self._local_position,
            M.MAVLINK_MSG_ID_SYS_STATUS: self._sys_status,
            M.MAVLINK_MSG_ID_SCALED_PRESSURE2: self._pressure,
            M.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW: self._servo_output,
            M.MAVLINK_MSG_ID_NAMED_VALUE_FLOAT: self._named_values,
            M.MAVLINK_MSG_ID_SYSTEM_TIME: self._system_time,
        }

    def _send_telemetry(self, link: Link, msg_id: int, snap: Snapshot) -> None:
        for msg in self._encoders()[msg_id](snap):
            link.send(msg)

    def tick(self) -> None:
        """After a physics step: send what is due on every link, and STATUSTEXTs."""
        texts = self.sim.drain_messages()
        if not self.links:
            return
        now = self.sim.time
        snap = None
        encoders = self._encoders()
        for link in self.links:
            for severity, text in texts:
                link.send(M.MAVLink_statustext_message(severity, text.encode()[:50]))
            for msg_id, interval in link.intervals.items():
                due = link.next_due.get(msg_id, now)
                if now + 1e-9 < due:
                    continue
                # Keep the phase, but never queue a burst after a pause.
                link.next_due[msg_id] = max(due + interval, now)
                if snap is None:
                    snap = self.sim.snapshot()
                for msg in encoders[msg_id](snap):
                    link.send(msg)

    def _time_ms(self, snap: Snapshot) -> int:
        return int(snap.time * 1000) & 0xFFFFFFFF

    def _heartbeat(self, s: Snapshot) -> list:
        base = M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | M.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
        if s.mode != 19:
            base |= M.MAV_MODE_FLAG_STABILIZE_ENABLED
        if s.armed:
            base |= M.MAV_MODE_FLAG_SAFETY_ARMED
        status = M.MAV_STATE_ACTIVE if s.armed else M.MAV_STATE_STANDBY
        if s.armed and (s.failsafe_pilot or s.failsafe_gcs):
            status = M.MAV_STATE_CRITICAL
        return [M.MAVLink_heartbeat_message(M.MAV_TYPE_SUBMARINE, M.MAV_AUTOPILOT_ARDUPILOTMEGA,
                                            base, s.mode, status, 3)]

    def _attitude(self, s: Snapshot) -> list:
        yaw_ned = wrap_angle(math.pi / 2.0 - s.body.yaw)
        return [M.MAVLink_attitude_message(self._time_ms(s), 0.0, 0.0, yaw_ned, 0.0, 0.0,
                                           -s.body.r)]

    def _heading_deg(self, s: Snapshot) -> float:
        return math.degrees(math.pi / 2.0 - s.body.yaw) % 360.0

    def _vfr_hud(self, s: Snapshot) -> list:
        ve, vn = s.body.world_velocity
        speed = math.hypot(ve, vn)
        throttle = int(round(50 + 50 * max(-1.0, min(1.0, s.sticks.z)))) if s.armed else 0
        return [M.MAVLink_vfr_hud_message(speed, speed, int(self._heading_deg(s)) % 360,
                                          throttle, -s.body.depth, -s.body.w)]

    def _latlon(self, s: Snapshot) -> tuple[int, int]:
        c = self.sim.config
        lat = c.origin_lat + math.degrees(s.body.y / EARTH_RADIUS)
        lon = c.origin_lon + math.degrees(
            s.body.x / (EARTH_RADIUS * math.cos(math.radians(c.origin_lat))))
        return int(round(lat * 1e7)), int(round(lon * 1e7))

    def _global_position(self, s: Snapshot) -> list:
        ve, vn = s.body.world_velocity
        lat, lon = self._latlon(s)
        alt_mm = int(round((self.sim.config.origin_alt - s.body.depth) * 1000))
        return [M.MAVLink_global_position_int_message(
            self._time_ms(s), lat, lon, alt_mm, int(round(-s.body.depth * 1000)),
            int(round(vn * 100)), int(round(ve * 100)), int(round(s.body.w * 100)),
            int(round(self._heading_deg(s) * 100)) % 36000)]

    def _local_position(self, s: Snapshot) -> list:
        ve, vn = s.body.world_velocity
        return [M.MAVLink_local_position_ned_message(self._time_ms(s), s.body.y, s.body.x,
                                                     s.body.depth, vn, ve, s.body.w)]

    def _sys_status(self, s: Snapshot) -> list:
        sensors = (M.MAV_SYS_STATUS_SENSOR_3D_GYRO | M.MAV_SYS_STATUS_SENSOR_3D_ACCEL
                   | M.MAV_SYS_STATUS_SENSOR_3D_MAG | M.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
                   | M.MAV_SYS_STATUS_SENSOR_BATTERY)
        if s.armed:
            sensors |= M.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
        return [M.MAVLink_sys_status_message(
            sensors, sensors, sensors, 150, int(round(s.battery_voltage * 1000)),
            int(round(s.battery_current * 100)), int(round(s.battery_remaining * 100)),
            0, 0, 0, 0, 0, 0)]

    def _pressure(self, s: Snapshot) -> list:
        c = self.sim.config
        hpa = c.surface_pressure_hpa + c.water_density * GRAVITY * s.body.depth / 100.0
        return [M.MAVLink_scaled_pressure2_message(self._time_ms(s), hpa, 0.0,
                                                   int(round(c.water_temperature * 100)))]

    def _servo_output(self, s: Snapshot) -> list:
        return [M.MAVLink_servo_output_raw_message(int(s.time * 1e6) & 0xFFFFFFFF, 0,
                                                   *s.servo)]

    def _named_values(self, s: Snapshot) -> list:
        # ArduSub's formula: CamTilt = 1 - (servo_norm / 2 + 0.5), servo_norm in [-1, 1].
        norm = (s.servo[self.sim.config.camera_channel - 1] - 1500) / 400.0
        cam_tilt = 1.0 - (max(-1.0, min(1.0, norm)) / 2.0 + 0.5)
        return [M.MAVLink_named_value_float_message(self._time_ms(s), b'CamTilt', cam_tilt)]

    def _system_time(self, s: Snapshot) -> list:
        unix_us = int((self._boot_wall + s.time) * 1e6)
        return [M.MAVLink_system_time_message(unix_us, self._time_ms(s))]

