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
