# SPDX-License-Identifier: Apache-2.0
"""The simulation loop thread against the threads that reconfigure and read it (sim_node)."""
import threading
import time

import pytest
from rov_sim.sim_server import SimServer
from rov_sim.simulator import make_config

pytestmark = pytest.mark.unit


def test_loop_survives_live_changes_and_reads_from_another_thread():
    # sim_node's executor changes speed and settings and takes snapshots while the loop
    # steps; set_speed() clearing the pacing anchor once killed the loop mid-step.
    server = SimServer(make_config({'tcp_port': 0, 'speed': 50.0}))
    server.open()
    errors: list[BaseException] = []

    def loop() -> None:
        try:
            server.run()
        except BaseException as err:  # noqa: BLE001 - the point of the test
            errors.append(err)
    thread = threading.Thread(target=loop)
    thread.start()
    try:
        deadline = time.monotonic() + 1.0
        changes = 0
        while time.monotonic() < deadline:
            server.set_speed(50.0 + changes % 7)
            with server.lock:
                server.sim.reconfigure('max_forward_speed', 0.9 + 0.01 * (changes % 5))
            server.snapshot()
            changes += 1
        steps = server.steps
        time.sleep(0.2)
        assert not errors, repr(errors[0])
        assert thread.is_alive() and server.steps > steps and changes > 100
    finally:
        server.stop()
        thread.join(5.0)
        server.close()


@pytest.mark.timeout(30)
def test_a_stall_at_high_speed_pauses_the_world_instead_of_firing_the_pilot_failsafe():
    # At 10x a 0.5 s stall of the simulator's process is 5 s of simulated time. Stepped
    # through in one burst, faster than any client can answer, it outlasted FS_PILOT_TIMEOUT
    # (3 s) and disarmed the vehicle (sim_demo, a loaded CI run). The burst is bounded by
    # half that timeout: the simulated world slips behind instead.
    server = SimServer(make_config({'tcp_port': 0, 'speed': 10.0}))
    server.open()
    thread = threading.Thread(target=server.run)
    thread.start()
    try:
        time.sleep(0.3)
        with server.lock:       # the loop cannot step: the process stood still
            before = server.sim.time
            time.sleep(0.5)
        time.sleep(0.2)         # the catch-up, if any, is long over
        after = server.snapshot().time
        limit = 0.5 * server.config.fs_pilot_timeout
        # What 0.2 s at 10x adds (2 s), one bounded burst, and slack for the loop's pace.
        assert after - before <= 2.0 + limit + 0.5, (before, after)
        assert after - before >= 1.0, 'the loop went on after the stall'
    finally:
        server.stop()
        thread.join(5.0)
        server.close()
