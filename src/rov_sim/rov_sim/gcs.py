# SPDX-License-Identifier: Apache-2.0
"""A small scripted ground station over pymavlink, for the demo, the benchmark and tests.

It does what QGroundControl does for this job: HEARTBEAT at 1 Hz, MANUAL_CONTROL at 25 Hz
(scaled by the simulator's speed so simulated rates stay right), COMMAND_LONGs answered by
COMMAND_ACK; a background thread keeps the newest message of each type.
"""
from __future__ import annotations

from collections.abc import Callable
import os
import threading
import time

os.environ.setdefault('MAVLINK20', '1')
from pymavlink import mavutil

# ArduSub mode numbers by name, from pymavlink.
MODES = {name: number for number, name in mavutil.mode_mapping_sub.items()}
DEPTH_ONLY_MASK = 0b110111111011


class Gcs:
    """One MAVLink connection acting as the pilot's ground station (system 255)."""

    def __init__(self, url: str, speed: float = 1.0, source_system: int = 255,
                 signing_key: bytes | None = None, manual_rate: float = 25.0,
                 heartbeat_rate: float = 1.0, connect_timeout: float = 20.0,
                 accept_unverified: bool = False) -> None:
        self.speed = max(1.0, speed)
        self.conn = mavutil.mavlink_connection(url, source_system=source_system,
                                               source_component=190, autoreconnect=False)
        if signing_key is not None:
            # accept_unverified: still read what fails our check (a client with a wrong key).
            self.conn.setup_signing(signing_key, sign_outgoing=True,
                                    allow_unsigned_callback=(lambda _m, _i: True)
                                    if accept_unverified else None)
        self.disconnected = False
        if hasattr(self.conn, 'handle_eof'):  # TCP: stop, rather than print on every recv
            self.conn.handle_eof = self.conn.handle_disconnect = self._on_disconnect
        self.lock = threading.RLock()
        self.latest: dict[str, object] = {}
        self.acks: list = []
        self.texts: list[str] = []
        self.counts: dict[str, int] = {}
        self.sticks: tuple[int, int, int, int] | None = None  # x, y, z, r; None: not sent
        self.depth_target: float | None = None
        self._manual_period = 1.0 / (manual_rate * self.speed)
        self._hb_period = 1.0 / (heartbeat_rate * self.speed)
        self._target_period = 0.5 / self.speed
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._loop, name='gcs', daemon=True)
        self._thread.start()
        if not self.wait(lambda: 'HEARTBEAT' in self.latest, connect_timeout):
            self.close()
            raise TimeoutError(f'no HEARTBEAT from {url}')

    # ----- background ----------------------------------------------------------------
    def _on_disconnect(self) -> None:
        self.disconnected = True
        self._stop.set()

    def _loop(self) -> None:
        next_manual = next_hb = next_target = time.monotonic()
        while not self._stop.is_set():
            try:
                msg = self.conn.recv_match(blocking=True, timeout=0.005)
            except (OSError, ValueError):
                msg = None
                time.sleep(0.01)
            while msg is not None:
                self._record(msg)
                try:
                    msg = self.conn.recv_match(blocking=False)
                except (OSError, ValueError):
                    msg = None
            now = time.monotonic()
            with self.lock:
                try:
                    if now >= next_hb:
                        self.conn.mav.heartbeat_send(mavutil.mavlink.MAV_TYPE_GCS,
                                                     mavutil.mavlink.MAV_AUTOPILOT_INVALID,
                                                     0, 0, mavutil.mavlink.MAV_STATE_ACTIVE)
                        next_hb = now + self._hb_period
                    if self.sticks is not None and now >= next_manual:
                        x, y, z, r = self.sticks
                        self.conn.mav.manual_control_send(1, x, y, z, r, 0)
                        next_manual = now + self._manual_period
                    if self.depth_target is not None and now >= next_target:
                        self.send_depth_target(self.depth_target)
                        next_target = now + self._target_period
                except OSError:
                    pass

    def _record(self, msg) -> None:
        kind = msg.get_type()
        if kind == 'BAD_DATA':
            return
        with self.lock:
            self.counts[kind] = self.counts.get(kind, 0) + 1
            if kind == 'COMMAND_ACK':
                self.acks.append(msg)
            elif kind == 'STATUSTEXT':
                self.texts.append(msg.text)
            elif kind == 'NAMED_VALUE_FLOAT':
                kind = f'NAMED_VALUE_FLOAT:{msg.name}'
            self.latest[kind] = msg

    # ----- API -----------------------------------------------------------------------
    def wait(self, predicate: Callable[[], bool], timeout: float) -> bool:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            with self.lock:
                if predicate():
                    return True
            time.sleep(0.01)
        with self.lock:
            return predicate()

    def get(self, kind: str):
        with self.lock:
            return self.latest.get(kind)

    def command(self, command: int, *params: float, timeout: float = 10.0):
        """COMMAND_LONG to system 1; returns its COMMAND_ACK (or None on timeout)."""
        return self._await_ack(command, lambda: self.conn.mav.command_long_send(
            1, 1, command, 0, *(list(params) + [0.0] * (7 - len(params)))), timeout)

    def _await_ack(self, command: int, send: Callable[[], None], timeout: float):
        with self.lock:
            start = len(self.acks)
            send()
        found: list = []

        def acked() -> bool:
            found[:] = [a for a in self.acks[start:] if a.command == command]
            return bool(found)
        return found[0] if self.wait(acked, timeout) else None

    def arm(self, arm: bool = True, timeout: float = 10.0):
        return self.command(mavutil.mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1.0 if arm else 0.0,
                            timeout=timeout)

    def set_mode(self, mode: str | int):
        number = MODES[mode] if isinstance(mode, str) else mode
        return self.command(mavutil.mavlink.MAV_CMD_DO_SET_MODE,
                            mavutil.mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, number)

    def set_mode_message(self, number: int, timeout: float = 10.0):
        """Send the SET_MODE message (answered with COMMAND_ACK command=11)."""
        return self._await_ack(11, lambda: self.conn.mav.set_mode_send(
            1, mavutil.mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, number), timeout)

    def tilt(self, pitch_deg: float):
        return self.command(mavutil.mavlink.MAV_CMD_DO_MOUNT_CONTROL, pitch_deg, 0, 0, 0, 0, 0,
                            mavutil.mavlink.MAV_MOUNT_MODE_MAVLINK_TARGETING)

    def gripper(self, grab: bool):
        return self.command(mavutil.mavlink.MAV_CMD_DO_GRIPPER, 1, 1 if grab else 0)

    def servo(self, channel: int, pwm: float):
        return self.command(mavutil.mavlink.MAV_CMD_DO_SET_SERVO, channel, pwm)

    def send_depth_target(self, depth: float) -> None:
        with self.lock:
            self.conn.mav.set_position_target_global_int_send(
                0, 1, 1, mavutil.mavlink.MAV_FRAME_GLOBAL_INT, DEPTH_ONLY_MASK, 0, 0, -depth,
                0, 0, 0, 0, 0, 0, 0, 0)

    def send_raw(self, data: bytes) -> None:
        with self.lock:
            self.conn.write(data)

    def armed(self) -> bool:
        hb = self.latest.get('HEARTBEAT')
        return bool(hb and hb.base_mode & mavutil.mavlink.MAV_MODE_FLAG_SAFETY_ARMED)

    def depth(self) -> float | None:
        pos = self.latest.get('GLOBAL_POSITION_INT')
        return None if pos is None else -pos.relative_alt / 1000.0

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2.0)
        try:
            self.conn.close()
        except OSError:
            pass
