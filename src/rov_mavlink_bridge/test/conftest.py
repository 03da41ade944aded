# SPDX-License-Identifier: Apache-2.0
"""A raw MAVLink peer on a real loopback socket, standing in for ArduSub.

Used where a test must control every byte (garbage, forged signatures, other system ids).
"""
from collections.abc import Callable, Iterator
import socket
import threading
import time

from pymavlink.dialects.v20 import ardupilotmega as mavlink
import pytest

SUBMARINE = mavlink.MAV_TYPE_SUBMARINE
ARDUPILOT = mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA


class FakeVehicle:
    """TCP server (like SITL on 5760) or UDP sender speaking a small ArduSub subset."""

    def __init__(self, port: int, system_id: int = 1, heartbeat_rate: float = 5.0,
                 signing_key: bytes | None = None) -> None:
        self.port = port
        self.system_id = system_id
        self.heartbeat_rate = heartbeat_rate
        self.custom_mode = 19
        self.armed = False
        self.ack_result = 0
        # Impairments and answers a test can set:
        # Drop this many arm / mode COMMAND_LONGs on arrival (a lossy link).
        self.drop_commands = 0
        self.duplicate_acks = False  # answer every COMMAND_LONG twice
        self.params: dict[str, float] = {'FS_PILOT_TIMEOUT': 3.0}
        self.answer_params = True  # False: PARAM_SET is never answered
        self.param_clamp: dict[str, float] = {}  # name -> the most the vehicle accepts
        self.arm_transitions = 0  # times the armed state changed
        self.dark = False  # a dark tether: nothing sent, everything received is lost
        self.alt = 0.0  # VFR_HUD alt = -depth
        self.received: list[tuple[float, object]] = []
        self.bad: list[str] = []
        self.signing_key = signing_key
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._client: socket.socket | None = None
        self._server: socket.socket | None = None
        self._mav = self._make_mav()
        self._thread: threading.Thread | None = None

    def _make_mav(self) -> mavlink.MAVLink:
        mav = mavlink.MAVLink(self, srcSystem=self.system_id, srcComponent=1)
        mav.robust_parsing = True
        if self.signing_key is not None:
            mav.signing.secret_key = self.signing_key
            mav.signing.sign_outgoing = True
            mav.signing.link_id = 0
            mav.signing.timestamp = int((time.time() - 1420070400) * 1e5)
        return mav

    # pymavlink file interface
    def write(self, buf: bytes) -> None:
        client = self._client
        if client is not None:
            try:
                client.sendall(bytes(buf))
            except OSError:
                self._client = None

    def start(self) -> 'FakeVehicle':
        self._stop.clear()
        self._server = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self._server.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self._server.bind(('127.0.0.1', self.port))
        self._server.listen(1)
        self._server.settimeout(0.05)
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        if self._thread:
            self._thread.join(2.0)
        for sock in (self._client, self._server):
            if sock is not None:
                sock.close()
        self._client = None

    @property
    def connected(self) -> bool:
        """Whether a client is connected (False again once it closed and all was read)."""
        return self._client is not None

    def send(self, msg) -> None:
        with self._lock:
            self._mav.send(msg)

    def send_raw(self, data: bytes) -> None:
        with self._lock:
            self.write(data)

    def _heartbeat(self) -> None:
        base = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        if self.armed:
            base |= mavlink.MAV_MODE_FLAG_SAFETY_ARMED
        self.send(self._mav.heartbeat_encode(SUBMARINE, ARDUPILOT, base, self.custom_mode, 4))
        self.send(self._mav.vfr_hud_encode(0, 0, 0, 0, self.alt, 0))

    def _run(self) -> None:
        next_hb = 0.0
        while not self._stop.is_set():
            if self._client is None:
                try:
                    client, _ = self._server.accept()
                except OSError:
                    continue
                client.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
                client.settimeout(0.02)
                self._mav = self._make_mav()
                self._client = client
            now = time.monotonic()
            if now >= next_hb and not self.dark:
                self._heartbeat()
                next_hb = now + 1.0 / self.heartbeat_rate
            client = self._client
            if client is None:
                continue
            try:
                data = client.recv(4096)
            except TimeoutError:
                continue
            except OSError:
                self._client = None
                continue
            if not data:
                self._client = None
                continue
            if self.dark:
                continue
            for msg in self._mav.parse_buffer(data) or []:
                self._on(msg)

    def _on(self, msg) -> None:
        if msg.get_type() == 'BAD_DATA':
            self.bad.append(msg.reason)
            return
        self.received.append((time.monotonic(), msg))
        if msg.get_type() == 'COMMAND_LONG':
            if self.drop_commands > 0 and msg.command in (
                    mavlink.MAV_CMD_DO_SET_MODE, mavlink.MAV_CMD_COMPONENT_ARM_DISARM):
                self.drop_commands -= 1
                return
            if msg.command == mavlink.MAV_CMD_DO_SET_MODE and self.ack_result == 0:
                self.custom_mode = int(msg.param2)
            if msg.command == mavlink.MAV_CMD_COMPONENT_ARM_DISARM and self.ack_result == 0:
                armed = msg.param1 > 0.5
                self.arm_transitions += armed != self.armed
                self.armed = armed
            if self.ack_result is not None:  # None: a vehicle that never answers
                for _ in range(2 if self.duplicate_acks else 1):
                    self.send(self._mav.command_ack_encode(
                        msg.command, self.ack_result, 0, 0, msg.get_srcSystem(),
                        msg.get_srcComponent()))
        elif msg.get_type() == 'PARAM_SET' and self.answer_params:
            name = msg.param_id
            if name in self.params:
                self.params[name] = min(msg.param_value, self.param_clamp.get(name, 1e9))
                self.send(self._mav.param_value_encode(
                    name.encode(), self.params[name], mavlink.MAV_PARAM_TYPE_REAL32,
                    len(self.params), list(self.params).index(name)))

    def messages(self, mtype: str, since: float = 0.0) -> list:
        return [m for t, m in list(self.received) if m.get_type() == mtype and t >= since]


@pytest.fixture
def free_port() -> Callable[[str], int]:
    """Give a function returning an unused loopback port ('tcp' or 'udp')."""
    from rov_common.processes import free_port as find_free_port
    return find_free_port


def wait_for(predicate: Callable[[], bool], timeout: float = 10.0) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(0.01)
    return predicate()


@pytest.fixture
def fake_vehicle(free_port) -> Iterator[Callable[..., FakeVehicle]]:
    started: list[FakeVehicle] = []

    def make(**kwargs) -> FakeVehicle:
        vehicle = FakeVehicle(kwargs.pop('port', None) or free_port('tcp'), **kwargs).start()
        started.append(vehicle)
        return vehicle

    yield make
    for vehicle in started:
        vehicle.stop()


@pytest.fixture
def wait() -> Callable[..., bool]:
    return wait_for
