# SPDX-License-Identifier: Apache-2.0
"""Diagnostics read at a high rate while the link thread is flooded with real telemetry.

Issue 10 section 2: the bridge died with 'deque mutated during iteration' when the
executor summed a byte-rate window that the link thread was appending to. Here a UDP
peer blasts real MAVLink (heartbeats, attitude, depth, packets from another system id,
garbage, sequence gaps) at the bridge's udpin socket as fast as it can, while another
thread reads every statistic, or publishes the node's whole diagnostics, in a tight loop.
"""
import socket
import threading
import time

from pymavlink.dialects.v20 import ardupilotmega as mavlink
import pytest
from rclpy.parameter import Parameter
from rov_mavlink_bridge.bridge_core import BridgeCore, CoreConfig
from rov_mavlink_bridge.connection import LinkSpec
from rov_mavlink_bridge.vehicle_link import VehicleLink

pytestmark = pytest.mark.node

FLOOD_SECONDS = 3.0


class Blaster:
    """Sends real MAVLink telemetry to a UDP port as fast as one thread can."""

    def __init__(self, port: int) -> None:
        self.addr = ('127.0.0.1', port)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.vehicle = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
        self.stranger = mavlink.MAVLink(None, srcSystem=7, srcComponent=1)
        self.sent = 0
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._run, daemon=True)

    def _packets(self, i: int) -> list[bytes]:
        v = self.vehicle
        if i % 7 == 0:
            v.seq = (v.seq + 3) % 256  # a gap: packets 'lost' on the way
        out = [v.heartbeat_encode(mavlink.MAV_TYPE_SUBMARINE,
                                  mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA,
                                  mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 19, 4).pack(v),
               v.attitude_encode(i, 0.01, -0.02, 0.5, 0.0, 0.0, 0.1).pack(v),
               v.vfr_hud_encode(0.1, 0.1, 90, 50, -1.5, 0.0).pack(v)]
        if i % 5 == 0:
            s = self.stranger
            out.append(s.heartbeat_encode(mavlink.MAV_TYPE_SUBMARINE,
                                          mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA, 0, 0,
                                          4).pack(s))
        if i % 11 == 0:
            out.append(b'\xfd\x09garbage' + bytes(range(i % 40)))
        return out

    def _run(self) -> None:
        i = 0
        while not self.stop.is_set():
            self.sock.sendto(b''.join(self._packets(i)), self.addr)
            self.sent += 1
            i += 1
            if i % 200 == 0:
                time.sleep(0)  # let the receiver run too

    def __enter__(self) -> 'Blaster':
        self.thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self.stop.set()
        self.thread.join(2.0)
        self.sock.close()


def hammer(read, seconds: float) -> tuple[int, list[BaseException]]:
    """Call read() in a tight loop on another thread; return (calls, exceptions)."""
    errors: list[BaseException] = []
    calls = [0]

    def run() -> None:
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            try:
                read()
            except BaseException as err:  # noqa: BLE001 - the point of the test
                errors.append(err)
                return
            calls[0] += 1
    thread = threading.Thread(target=run)
    thread.start()
    thread.join(seconds + 10)
    return calls[0], errors


@pytest.mark.e2e
def test_link_statistics_survive_a_telemetry_flood(free_port, wait):
    port = free_port('udp')
    events: list[tuple[str, str]] = []
    link = VehicleLink(LinkSpec('udpin', '127.0.0.1', port), reconnect_period=0.1,
                       on_event=lambda lvl, txt: events.append((lvl, txt)))
    core = BridgeCore(link, CoreConfig(control_rate=50.0), on_event=lambda *e: None)
    link.on_message = core.on_message
    core.start()
    try:
        def read() -> None:
            now = time.monotonic()
            link.rx_rate.rate(now)
            link.tx_rate.rate(now)
            link.loss.counts()
            dict(link.rejected.items())
            dict(link.counts.items())
            core.latency.p(99)
            core.period_errors.values()
            core.set_velocity(0.1, 0.0, 0.0, 0.0, time.time_ns())  # sends from this thread
        with Blaster(port) as blaster:
            assert wait(lambda: link.state.connected, 10)
            calls, errors = hammer(read, FLOOD_SECONDS)
        assert not errors, repr(errors[0])
        assert calls > 1000 and blaster.sent > 1000
        received, lost, _ = link.loss.counts()
        assert received > 1000 and lost > 0
        assert link.rejected.get('other system') > 0 and link.rejected.get('bad data') > 0
        assert link.rx_rate.total > 100_000
        assert core._thread.is_alive() and link._thread.is_alive()
        assert not [e for e in events if e[0] == 'error' and 'failed' in e[1]]
    finally:
        core.stop()


@pytest.mark.node
def test_node_diagnostics_survive_a_telemetry_flood(rclpy_init, free_port, wait):
    from rov_mavlink_bridge.bridge_node import BridgeNode
    port = free_port('udp')
    bridge = BridgeNode(parameter_overrides=[
        Parameter('connection', value=f'udpin:127.0.0.1:{port}'),
        Parameter('reconnect_period', value=0.1)])
    try:
        def read() -> None:
            bridge._publish_diagnostics()
            bridge._publish_state_on_change()
        with Blaster(port):
            assert wait(lambda: bridge.link.state.connected, 10)
            calls, errors = hammer(read, FLOOD_SECONDS)
        assert not errors, repr(errors[0])
        assert calls > 50
        assert bridge.link._thread.is_alive() and bridge.core._thread.is_alive()
    finally:
        bridge.destroy_node()
