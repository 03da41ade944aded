# SPDX-License-Identifier: Apache-2.0
"""What a vehicle hears first from the bridge: fresh pilot input, then the lowered timeout.

The race CI saw once in nine runs (test_e2e_sim.py::test_drive_turn_depth_tilt_grip,
"arm: failed ... heartbeat says disarmed"): the bridge lowered FS_PILOT_TIMEOUT to 1 s on
connect while the vehicle's pilot-input timer, which runs from boot, was already 1.2 s
old, so its failsafe fired as the PARAM_SET landed, and an arm in that moment was
disarmed at once. Here the connect is delayed on purpose until the simulator has run
2 s without any MANUAL_CONTROL, so the timer is always old. rov_sim's core, in process, on
a real TCP socket; no ROS.
"""
import threading
import time

import pytest
from rov_mavlink_bridge.bridge_core import BridgeCore, CoreConfig
from rov_mavlink_bridge.connection import LinkSpec
from rov_mavlink_bridge.vehicle_link import VehicleLink
from rov_sim.sim_server import SimServer

from rov_sim.config import make_config

pytestmark = pytest.mark.e2e  # real MAVLink over a real socket


@pytest.fixture
def old_vehicle(free_port):
    """Give a simulator that has been up 2 s of its time without hearing pilot input."""
    server = SimServer(make_config({'tcp_port': free_port(), 'udp_port': 0, 'speed': 4.0}))
    server.open()
    heard: list[tuple[float, str]] = []
    handle = server.endpoint._handle

    def record(link, msg) -> None:
        heard.append((server.sim.time, msg.get_type()))
        handle(link, msg)
    server.endpoint._handle = record
    thread = threading.Thread(target=server.run, daemon=True)
    thread.start()
    deadline = time.monotonic() + 30.0
    while server.snapshot().time < 2.0:
        assert time.monotonic() < deadline, 'the simulator does not advance'
        time.sleep(0.05)
    server.set_speed(1.0)  # from here the bridge's wall-clock rates are the vehicle's
    server.heard = heard
    yield server
    server.stop()
    thread.join(5.0)
    server.close()


@pytest.mark.parametrize('budget', [0.0, 60.0], ids=['immediate', 'thin-link budget'])
def test_pilot_input_reaches_the_vehicle_before_the_lowered_timeout(old_vehicle, wait,
                                                                     budget):
    config = CoreConfig(pilot_timeout=1.0, command_budget=budget,
                        **({'control_rate': 5.0, 'suppress_unchanged': True,
                            'send_immediately': False} if budget else {}))
    link = VehicleLink(LinkSpec('tcp', '127.0.0.1', old_vehicle.tcp_port),
                       reconnect_period=0.2)
    core = BridgeCore(link, config)
    link.on_message = core.on_message
    core.start()
    try:
        assert wait(lambda: core.pilot_timeout.status().state == 'confirmed', 20), \
            core.pilot_timeout.status()
        kinds = [kind for _, kind in old_vehicle.heard]
        assert 'PARAM_SET' in kinds and 'MANUAL_CONTROL' in kinds
        assert kinds.index('MANUAL_CONTROL') < kinds.index('PARAM_SET'), kinds[:12]
        assert old_vehicle.sim.get_param('FS_PILOT_TIMEOUT') == 1.0
        # The failsafe latched once before any GCS came (boot, timer 3 s: no; the sim
        # was up only 2 s), and never from the lowered timeout.
        events = list(old_vehicle.sim.counters.events)
        assert not any('Lost manual control' in line for line in events), events
        # An arm now stays armed: the vehicle has fresh input and the keepalives follow.
        with old_vehicle.lock:
            assert old_vehicle.sim.arm() == 0
        armed_at = old_vehicle.snapshot().time
        assert wait(lambda: old_vehicle.snapshot().time > armed_at + 2.0, 20)
        assert old_vehicle.snapshot().armed
    finally:
        core.stop()
