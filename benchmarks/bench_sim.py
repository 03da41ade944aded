# SPDX-License-Identifier: Apache-2.0
"""Simulated seconds per wall second: the physics alone, and with MAVLink telemetry running.

Run: . tools/env.sh && python benchmarks/bench_sim.py
"""
import math
import socket
import threading
import time

from rov_sim.gcs import Gcs
from rov_sim.sim_server import SimServer
from rov_sim.simulator import Simulator

from rov_sim.config import make_config


def physics_alone(sim_seconds: float = 120.0) -> float:
    sim = Simulator(make_config({'fs_pilot_input': 0}))
    sim.arm()
    steps = round(sim_seconds / sim.dt)
    start = time.perf_counter()
    for i in range(steps):
        if i % 4 == 0:  # MANUAL_CONTROL at 25 Hz
            sim.command_manual(600 * math.sin(i / 300), 100, 450, 300)
        sim.step()
    return sim_seconds / (time.perf_counter() - start)


def with_telemetry(sim_seconds: float = 60.0, clients: int = 1) -> tuple[float, int]:
    """Unthrottled server (speed 0) streaming its default telemetry to real TCP clients."""
    with socket.socket() as probe:
        probe.bind(('127.0.0.1', 0))
        port = probe.getsockname()[1]
    # Real time while the clients connect, then unthrottled (speed 0).
    server = SimServer(make_config({'tcp_port': port, 'speed': 1.0}))
    server.open()
    thread = threading.Thread(target=server.run, daemon=True)
    thread.start()
    gcs = [Gcs(f'tcp:127.0.0.1:{port}') for _ in range(clients)]
    for g in gcs:
        g.sticks = (500, 0, 500, 200)
    server.set_speed(0.0)
    t0, w0 = server.snapshot().time, time.perf_counter()
    while server.snapshot().time - t0 < sim_seconds:
        time.sleep(0.05)
    rate = (server.snapshot().time - t0) / (time.perf_counter() - w0)
    received = sum(sum(g.counts.values()) for g in gcs)
    for g in gcs:
        g.close()
    server.stop()
    thread.join(5)
    server.close()
    return rate, received


def main() -> None:
    print(f'physics alone (100 Hz steps, Simulator.step): {physics_alone():8.0f} sim s / wall s')
    for n in (1, 2):
        rate, received = with_telemetry(clients=n)
        print(f'sim_server unthrottled, telemetry to {n} TCP client(s): {rate:8.1f} sim s / '
              f'wall s ({received} messages received)')


if __name__ == '__main__':
    main()
