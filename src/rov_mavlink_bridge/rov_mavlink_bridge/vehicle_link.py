# SPDX-License-Identifier: Apache-2.0
"""One MAVLink link to one vehicle: I/O thread, GCS heartbeat, vehicle tracking, ACKs.

ROS-free. All reading happens on the link's own thread; sending is thread-safe and
returns at once (the bytes are written straight to the socket, so a command leaves
the machine in microseconds rather than a loop period later).
"""
from collections.abc import Callable
from dataclasses import dataclass, replace
import math
import threading
import time
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from rov_mavlink_bridge.commands import CommandLong
from rov_mavlink_bridge.connection import (
    LinkError,
    LinkSpec,
    open_transport,
    TcpClient,
    Transport,
)
from rov_mavlink_bridge.link_stats import ByteRate, Counts, SequenceLoss
from rov_mavlink_bridge.telemetry import (
    MAV_AUTOPILOT_INVALID,
    MAV_MODE_FLAG_SAFETY_ARMED,
    MAV_TYPE_GCS,
)

MAV_STATE_ACTIVE = 4
MAV_RESULT_IN_PROGRESS = 5

EventSink = Callable[[str, str], None]  # (level 'info'|'warn'|'error', text)
RejectSink = Callable[[str, str], None]  # (category, detail)


@dataclass
class VehicleState:
    connected: bool = False
    system_id: int = 0
    component_id: int = 0
    armed: bool = False
    custom_mode: int = -1
    last_heartbeat: float = 0.0  # VehicleLink.clock() of the last vehicle HEARTBEAT
    heartbeats: int = 0


@dataclass(frozen=True)
class CommandOutcome:
    """How a COMMAND_LONG exchange ended: the MAV_RESULT (None: no ACK), and the sends."""

    result: int | None
    attempts: int
    elapsed: float  # s


@dataclass(frozen=True)
class ParamValue:
    """A PARAM_VALUE as the vehicle last reported it."""

    value: float
    received: float  # time.monotonic()
    count: int
    index: int


class VehicleLink:
    """Talks to one vehicle over one transport and keeps talking across restarts."""

    def __init__(self, spec: LinkSpec, *, source_system: int = 255,
                 source_component: int = 190, target_system: int = 0,
                 heartbeat_rate: float = 1.0, heartbeat_timeout: float = 3.0,
                 reconnect_period: float = 1.0, signing_key: bytes | None = None,
                 signing_link_id: int = 1, accept_unsigned: bool = False,
                 on_message: Callable[[object], None] | None = None,
                 on_event: EventSink | None = None,
                 on_reject: RejectSink | None = None,
                 on_connect: Callable[[], None] | None = None,
                 clock: Callable[[], float] | None = None) -> None:
        self.spec = spec
        # The clock of the heartbeat schedule and of the vehicle's heartbeat age (seconds):
        # simulated time in a --rate run, as the vehicle's own failsafe timers are.
        self.clock = clock or time.monotonic
        self.source_system = source_system
        self.fixed_target = target_system
        self.heartbeat_period = 1.0 / heartbeat_rate if heartbeat_rate > 0 else 0.0
        self.heartbeat_timeout = heartbeat_timeout
        self.reconnect_period = reconnect_period
        self.on_message = on_message or (lambda msg: None)
        self.on_event = on_event or (lambda level, text: None)
        self.on_reject = on_reject or (lambda category, detail: None)
        self.on_connect = on_connect or (lambda: None)
        self.state = VehicleState(system_id=target_system)
        self.loss = SequenceLoss()
        self.rx_rate = ByteRate()
        self.tx_rate = ByteRate()
        # Rejected input by category, and other link events ('ack unmatched', 'tx dropped').
        self.rejected = Counts()
        self.counts = Counts()
        self.reconnects = 0
        self._signing_key = signing_key
        self._signing_link_id = signing_link_id
        self._accept_unsigned = accept_unsigned
        self._tx = mavlink.MAVLink(self, srcSystem=source_system, srcComponent=source_component)
        self._rx = self._new_parser()
        if signing_key is not None:
            self._setup_signing(self._tx)
        self._transport: Transport | None = None
        self._broken: str | None = None
        self._send_lock = threading.Lock()
        self._cond = threading.Condition()
        self._acks: dict[int, list[dict]] = {}
        # One outstanding request per command id: an ACK names only the command, so two
        # requests of one command in flight at once could not be told apart.
        self._request_locks: dict[int, threading.Lock] = {}
        self.params: dict[str, ParamValue] = {}
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._last_send_time = 0.0
        self._confirmation = 0

    # ----- setup -----------------------------------------------------------------------
    def _setup_signing(self, mav: mavlink.MAVLink) -> None:
        epoch_2015 = 1420070400
        mav.signing.secret_key = self._signing_key
        mav.signing.sign_outgoing = True
        mav.signing.link_id = self._signing_link_id
        mav.signing.timestamp = int((time.time() - epoch_2015) * 1e5)
        if self._accept_unsigned:
            mav.signing.allow_unsigned_callback = lambda _mav, _msg_id: True

    def _new_parser(self) -> mavlink.MAVLink:
        rx = mavlink.MAVLink(None, srcSystem=self.source_system)
        rx.robust_parsing = True
        if self._signing_key is not None:
            self._setup_signing(rx)
            rx.signing.sign_outgoing = False
        return rx

    def start(self) -> None:
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, name='mavlink-io', daemon=True)
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=3.0)
        self._close('bridge stopping')

    # ----- sending ---------------------------------------------------------------------
    def write(self, buf: bytes) -> None:
        """File interface for pymavlink's MAVLink.send (called with the send lock held)."""
        transport = self._transport
        if transport is None:
            raise LinkError('no transport')
        sent = transport.write(bytes(buf))
        self._last_send_time = time.monotonic()
        if sent:
            self.tx_rate.add(self._last_send_time, sent)
        elif isinstance(transport, TcpClient):
            self.counts.add('tcp dropped')  # backed up: dropped, not queued behind

    def send(self, msg: mavlink.MAVLink_message) -> float | None:
        """Send msg now; returns time.monotonic() when it left, None if it could not."""
        with self._send_lock:
            if self._transport is None or self._broken:
                return None
            try:
                self._tx.send(msg)
            except LinkError as err:
                self._broken = str(err)
                return None
            return self._last_send_time

    @property
    def target_system(self) -> int:
        return self.state.system_id

    @property
    def target_component(self) -> int:
        return self.state.component_id or 1

    def encoder(self) -> mavlink.MAVLink:
        """Return the MAVLink object whose *_encode methods build messages to send."""
        return self._tx

    def command_long(self, cmd: CommandLong, confirmation: int = 0) -> float | None:
        msg = self._tx.command_long_encode(self.target_system, self.target_component,
                                           cmd.command, confirmation, *cmd.params)
        return self.send(msg)

    def request(self, cmd: CommandLong, timeout: float,
                retry_period: float = 0.5) -> CommandOutcome:
        """Send a COMMAND_LONG and block (caller's thread) until its COMMAND_ACK or timeout.

        Re-sent every retry_period with an incremented confirmation until an ACK with a
        final result arrives (IN_PROGRESS keeps waiting without re-sending). Requests of
        one command id are serialised; the ACK goes to the one outstanding request, and an
        ACK with no request outstanding (the vehicle's answer to a retry that crossed the
        first ACK) is counted as 'ack unmatched' and dropped. Never blocks beyond timeout.
        """
        started = time.monotonic()
        deadline = started + timeout
        lock = self._request_locks.setdefault(cmd.command, threading.Lock())
        if not lock.acquire(timeout=timeout):
            return CommandOutcome(None, 0, time.monotonic() - started)
        attempts = 0
        waiter: dict[str, Any] = {'event': threading.Event(), 'result': None,
                                  'progress': False}
        try:
            if not self.state.connected:
                return CommandOutcome(None, 0, time.monotonic() - started)
            with self._cond:
                self._acks.setdefault(cmd.command, []).append(waiter)
            confirmation = 0
            while time.monotonic() < deadline:
                if not waiter['progress']:
                    self.command_long(cmd, confirmation)
                    attempts += 1
                    confirmation = min(confirmation + 1, 255)
                wait = min(retry_period, max(0.0, deadline - time.monotonic()))
                if waiter['event'].wait(wait):
                    return CommandOutcome(waiter['result'], attempts,
                                          time.monotonic() - started)
            return CommandOutcome(None, attempts, time.monotonic() - started)
        finally:
            with self._cond:
                waiters = self._acks.get(cmd.command, [])
                if waiter in waiters:
                    waiters.remove(waiter)
            lock.release()

    def snapshot(self) -> VehicleState:
        """Return a consistent copy of the vehicle state (all fields from one update)."""
        with self._cond:
            return replace(self.state)

    # ----- parameters ------------------------------------------------------------------
    def send_param_set(self, name: str, value: float) -> float | None:
        """Send PARAM_SET (REAL32, as ArduPilot takes every parameter as a float)."""
        msg = self._tx.param_set_encode(self.target_system, self.target_component,
                                        name.encode(), float(value),
                                        mavlink.MAV_PARAM_TYPE_REAL32)
        return self.send(msg)

    def send_param_read(self, name: str) -> float | None:
        msg = self._tx.param_request_read_encode(self.target_system, self.target_component,
                                                 name.encode(), -1)
        return self.send(msg)

    def param(self, name: str) -> ParamValue | None:
        with self._cond:
            return self.params.get(name)

    def wait_heartbeat(self, predicate: Callable[[VehicleState], bool],
                       timeout: float) -> VehicleState | None:
        """Block until a new vehicle HEARTBEAT satisfies predicate; None on timeout."""
        deadline = time.monotonic() + timeout
        with self._cond:
            seen = self.state.heartbeats
            while True:
                if self.state.heartbeats != seen:
                    seen = self.state.heartbeats
                    if predicate(self.state):
                        return VehicleState(**vars(self.state))
                remaining = deadline - time.monotonic()
                if remaining <= 0:
                    return None
                self._cond.wait(remaining)

    # ----- the I/O thread --------------------------------------------------------------
    def _run(self) -> None:
        next_heartbeat = 0.0
        while not self._stop.is_set():
            if self._transport is None:
                if not self._open():
                    self._stop.wait(self.reconnect_period)
                    continue
                next_heartbeat = 0.0
            if self._broken:
                self._close(self._broken)
                continue
            now = self.clock()
            if self.heartbeat_period and now >= next_heartbeat:
                self._send_heartbeat()
                next_heartbeat = now + self.heartbeat_period
            transport = self._transport
            if transport is None:   # closed by a sender since the check above
                continue
            try:
                data = transport.read(min(0.05, max(0.0, next_heartbeat - now)))
            except LinkError as err:
                self._close(str(err))
                continue
            if data:
                self.rx_rate.add(time.monotonic(), len(data))
                for msg in self._rx.parse_buffer(data) or []:
                    self._handle(msg)
            self._check_timeout()

    def _open(self) -> bool:
        try:
            transport = open_transport(self.spec)
        except OSError as err:
            if not getattr(self, '_open_failed', False):
                self.on_event('warn', f'cannot open {self.spec.describe()}: {err}; '
                              f'retrying every {self.reconnect_period:g} s')
            self._open_failed = True
            return False
        self._open_failed = False
        self._rx = self._new_parser()
        with self._send_lock:
            self._transport = transport
            self._broken = None
        self.on_event('info', f'link {self.spec.describe()} open')
        return True

    def _close(self, reason: str) -> None:
        with self._send_lock:
            transport, self._transport = self._transport, None
            self._broken = None
        if transport is not None:
            transport.close()
            self.reconnects += 1
            self.on_event('warn', f'link {self.spec.describe()} lost: {reason}')
        self._set_disconnected('link lost')

    def _send_heartbeat(self) -> None:
        self.send(self._tx.heartbeat_encode(MAV_TYPE_GCS, MAV_AUTOPILOT_INVALID, 0, 0,
                                            MAV_STATE_ACTIVE))

    def _check_timeout(self) -> None:
        state = self.state
        if state.connected and self.clock() - state.last_heartbeat > self.heartbeat_timeout:
            self._set_disconnected(f'no heartbeat for {self.heartbeat_timeout:g} s')

    def _set_disconnected(self, reason: str) -> None:
        with self._cond:
            if not self.state.connected:
                return
            self.state.connected = False
            if not self.fixed_target:
                self.state.system_id = 0  # learn again: the vehicle may come back renumbered
            self.loss.reset()
            self._cond.notify_all()
        self.on_event('error', f'vehicle disconnected: {reason}')

    def _reject(self, category: str, detail: str) -> None:
        self.rejected.add(category)
        self.on_reject(category, detail)

    def _handle(self, msg: mavlink.MAVLink_message) -> None:
        mtype = msg.get_type()
        if mtype == 'BAD_DATA':
            reason = getattr(msg, 'reason', 'unparseable')
            category = 'bad signature' if 'signature' in reason.lower() else 'bad data'
            self._reject(category, f'{reason} ({len(msg.get_msgbuf())} bytes)')
            return
        src, comp = msg.get_srcSystem(), msg.get_srcComponent()
        if src == self.source_system:
            self._reject('own system id', f'{mtype} from system {src} (ours)')
            return
        if self.state.system_id == 0:
            if mtype != 'HEARTBEAT' or msg.type == MAV_TYPE_GCS or \
                    msg.autopilot == MAV_AUTOPILOT_INVALID:
                self._reject('no vehicle yet', f'{mtype} from {src}/{comp} before a vehicle '
                             'heartbeat')
                return
            with self._cond:
                self.state.system_id = src
        if src != self.state.system_id:
            self._reject('other system', f'{mtype} from system {src}, vehicle is '
                         f'{self.state.system_id}')
            return
        self.loss.update(src, comp, msg.get_seq())
        if mtype == 'HEARTBEAT':
            if msg.type == MAV_TYPE_GCS or msg.autopilot == MAV_AUTOPILOT_INVALID:
                self._reject('other system', f'non-vehicle HEARTBEAT from {src}/{comp}')
                return
            self._on_heartbeat(msg, comp)
        elif mtype == 'COMMAND_ACK':
            self._on_ack(msg)
        elif mtype == 'PARAM_VALUE':
            name = msg.param_id.rstrip('\x00') if isinstance(msg.param_id, str) else \
                msg.param_id.decode(errors='replace').rstrip('\x00')
            if math.isfinite(msg.param_value):
                with self._cond:
                    self.params[name] = ParamValue(msg.param_value, time.monotonic(),
                                                   msg.param_count, msg.param_index)
                    self._cond.notify_all()
        try:
            self.on_message(msg)
        except Exception as err:  # noqa: BLE001 - a consumer bug must not kill the link
            self.on_event('error', f'handling {mtype} failed: {err!r}')

    def _on_ack(self, msg: mavlink.MAVLink_message) -> None:
        # MAVLink 2 ACKs name the requester; one for another GCS on the link is not ours.
        target = getattr(msg, 'target_system', 0)
        if target not in (0, self.source_system):
            self.counts.add('ack for another system')
            return
        with self._cond:
            waiters = self._acks.get(msg.command, [])
            if not waiters:
                self.counts.add('ack unmatched')
                return
            waiter = waiters[0]
            if msg.result == MAV_RESULT_IN_PROGRESS:
                waiter['progress'] = True  # a final ACK follows; stop re-sending
                return
            waiters.pop(0)
            waiter['result'] = msg.result
            waiter['event'].set()

    def _on_heartbeat(self, msg: mavlink.MAVLink_message, comp: int) -> None:
        came_back = False
        with self._cond:
            state = self.state
            came_back = not state.connected
            state.connected = True
            state.component_id = comp
            state.armed = bool(msg.base_mode & MAV_MODE_FLAG_SAFETY_ARMED)
            state.custom_mode = msg.custom_mode
            state.last_heartbeat = self.clock()
            state.heartbeats += 1
            self._cond.notify_all()
        if came_back:
            self.on_event('info', f'vehicle {state.system_id} connected over '
                          f'{self.spec.describe()}')
            try:
                self.on_connect()
            except Exception as err:  # noqa: BLE001
                self.on_event('error', f'on_connect failed: {err!r}')
