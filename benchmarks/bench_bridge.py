# SPDX-License-Identifier: Apache-2.0
"""Benchmark the MAVLink bridge as a real process: command latency, rate jitter, bytes/s.

Run: . tools/env.sh && python benchmarks/bench_bridge.py [--seconds 10]

--bridge COMMAND and --config-dir DIR run another bridge (e.g. an older commit's sources
on PYTHONPATH: --bridge 'python -m rov_mavlink_bridge.bridge_node') with that commit's
profiles, for before/after figures in one sitting.

A raw pymavlink peer in this process plays the vehicle on a loopback TCP socket (it sends
HEARTBEAT, answers PARAM_SET as ArduSub does and records when each MAVLink message
arrives); bridge_node runs as its own
process, started as `ros2 run` would; a ROS node here publishes cmd_vel. Latency is the
arrival of the MANUAL_CONTROL carrying a command minus the command's header stamp (both
the system clock). Bytes per second are what the vehicle receives, per profile. With
--sim, the bridge also drives rov_sim's sim_server and the telemetry bytes/s it receives
in each profile are read from its /diagnostics.
"""
import argparse
from collections import Counter
import math
import os
from pathlib import Path
import signal
import socket
import statistics
import subprocess
import sys
import threading
import time

from ament_index_python.packages import get_package_prefix, get_package_share_directory
from pymavlink.dialects.v20 import ardupilotmega as mavlink


def percentile(values: list[float], q: float) -> float:
    ordered = sorted(values)
    if not ordered:
        return math.nan
    pos = (len(ordered) - 1) * q / 100
    low = int(pos)
    high = min(low + 1, len(ordered) - 1)
    return ordered[low] + (ordered[high] - ordered[low]) * (pos - low)


class Peer:
    """The vehicle side: TCP server, heartbeats, arrival log of everything received."""

    def __init__(self) -> None:
        self.server = socket.socket()
        self.server.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self.server.bind(('127.0.0.1', 0))
        self.server.listen(1)
        self.port = self.server.getsockname()[1]
        self.mav = mavlink.MAVLink(self, srcSystem=1, srcComponent=1)
        self.parser = mavlink.MAVLink(None)
        self.parser.robust_parsing = True
        self.arrivals: list[tuple[int, object]] = []  # (time.time_ns(), msg)
        self.bytes: list[tuple[float, int]] = []
        self.client: socket.socket | None = None
        self.stop = threading.Event()
        threading.Thread(target=self._run, daemon=True).start()

    def write(self, buf: bytes) -> None:
        if self.client is not None:
            self.client.sendall(bytes(buf))

    def _run(self) -> None:
        self.client, _ = self.server.accept()
        self.client.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self.client.settimeout(0.01)
        next_hb = 0.0
        while not self.stop.is_set():
            if time.monotonic() >= next_hb:
                self.mav.send(self.mav.heartbeat_encode(12, 3, 129, 19, 4))
                next_hb = time.monotonic() + 1.0
            try:
                data = self.client.recv(65536)
            except TimeoutError:
                continue
            except OSError:
                return
            now_ns = time.time_ns()
            if not data:
                return
            self.bytes.append((time.monotonic(), len(data)))
            for msg in self.parser.parse_buffer(data) or []:
                self.arrivals.append((now_ns, msg))
                if msg.get_type() == 'PARAM_SET':  # answered as ArduSub does: the value held
                    self.mav.send(self.mav.param_value_encode(
                        msg.param_id.encode(), msg.param_value, msg.param_type, 1, 0))

    def close(self) -> None:
        self.stop.set()
        for sock in (self.client, self.server):
            if sock is not None:
                sock.close()


BRIDGE: list[str] = []       # --bridge, split; empty: the installed executable
CONFIG_DIR: Path | None = None


def start_bridge(port: int, profile: str) -> subprocess.Popen:
    exe = BRIDGE or [str(Path(get_package_prefix('rov_mavlink_bridge')) / 'lib' /
                         'rov_mavlink_bridge' / 'bridge_node')]
    config = CONFIG_DIR or Path(get_package_share_directory('rov_mavlink_bridge')) / 'config'
    params = config / f'{profile}.yaml'
    return subprocess.Popen([*exe, '--ros-args', '--params-file', str(params),
                             '-p', f'connection:=tcp:127.0.0.1:{port}'],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            start_new_session=True)


def stop(proc: subprocess.Popen) -> None:
    proc.send_signal(signal.SIGINT)
    try:
        proc.wait(10)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()


def run_profile(node, profile: str, seconds: float, rate: float) -> dict:
    from geometry_msgs.msg import TwistStamped
    from std_msgs.msg import Float64
    peer = Peer()
    bridge = start_bridge(peer.port, profile)
    pub = node.create_publisher(TwistStamped, 'cmd_vel', 10)
    reported: list[float] = []
    sub = node.create_subscription(Float64, 'mavlink_bridge/command_latency',
                                   lambda m: reported.append(m.data), 10)
    try:
        deadline = time.monotonic() + 30
        while not (pub.get_subscription_count() and
                   any(m.get_type() == 'MANUAL_CONTROL' for _, m in peer.arrivals)):
            if time.monotonic() > deadline:
                raise RuntimeError('bridge did not come up')
            time.sleep(0.05)
        time.sleep(1.0)
        # 1) commands at the mapping node's rate, each with a distinct x
        stamps: dict[int, int] = {}
        t_start = time.monotonic()
        count = 0
        while time.monotonic() - t_start < seconds:
            x = 50 + count % 900
            msg = TwistStamped()
            now = node.get_clock().now()
            msg.header.stamp = now.to_msg()
            msg.twist.linear.x = x / 1000 * 0.95  # bridge default: 0.95 m/s is x = 1000
            stamps[x] = now.nanoseconds
            pub.publish(msg)
            count += 1
            time.sleep(1.0 / rate)
        t_end = time.monotonic()
        time.sleep(0.5)
        latencies = []
        seen = set()
        for arrival, m in list(peer.arrivals):
            if m.get_type() == 'MANUAL_CONTROL' and m.x in stamps and m.x not in seen \
                    and arrival >= stamps[m.x]:
                seen.add(m.x)
                latencies.append((arrival - stamps[m.x]) * 1e-9)
        sent = sum(n for t, n in peer.bytes if t_start <= t <= t_end)
        wall = (time.time_ns() - time.monotonic_ns()) * 1e-9   # monotonic -> time_ns
        flowing = [a for a, m in list(peer.arrivals) if m.get_type() == 'MANUAL_CONTROL'
                   and (t_start + wall) * 1e9 <= a <= (t_end + wall) * 1e9]
        kinds = Counter(m.get_type() for a, m in peer.arrivals)
        # 2) steady rate with no new commands (neutral after the stale timeout)
        time.sleep(1.5)
        quiet_from = time.time_ns()
        time.sleep(min(seconds, 5.0))
        times = [a for a, m in list(peer.arrivals)
                 if m.get_type() == 'MANUAL_CONTROL' and a >= quiet_from]
        periods = [(b - a) * 1e-9 for a, b in zip(times, times[1:], strict=False)]
        return {
            'profile': profile, 'commands': count, 'matched': len(latencies),
            'latency': latencies, 'reported': list(reported),
            'bytes_per_s': sent / (t_end - t_start), 'periods': periods, 'kinds': kinds,
            'manual_rate': len(flowing) / (t_end - t_start),
        }
    finally:
        node.destroy_publisher(pub)
        node.destroy_subscription(sub)
        stop(bridge)
        peer.close()


def sim_telemetry(node, profile: str, seconds: float) -> dict[str, float]:
    """Run the bridge on rov_sim; return bytes/s each way from the bridge's /diagnostics."""
    from diagnostic_msgs.msg import DiagnosticArray
    with socket.socket() as probe:
        probe.bind(('127.0.0.1', 0))
        port = probe.getsockname()[1]
    sim_exe = Path(get_package_prefix('rov_sim')) / 'lib' / 'rov_sim' / 'sim_server'
    sim = subprocess.Popen([str(sim_exe), '--tcp-port', str(port)], stdout=subprocess.PIPE,
                           stderr=subprocess.DEVNULL, text=True, start_new_session=True)
    sim.stdout.readline()  # 'sim ready ...'
    bridge = start_bridge(port, profile)
    values: dict[str, float] = {}

    def on_diag(msg) -> None:
        for status in msg.status:
            if status.name.endswith(': link'):
                for kv in status.values:
                    if kv.key.startswith('bytes_per_s'):
                        values[kv.key] = float(kv.value)
    sub = node.create_subscription(DiagnosticArray, '/diagnostics', on_diag, 10)
    try:
        time.sleep(seconds)
        return dict(values)
    finally:
        node.destroy_subscription(sub)
        stop(bridge)
        stop(sim)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--seconds', type=float, default=10.0, help='per phase (s)')
    parser.add_argument('--rate', type=float, default=30.0, help='cmd_vel rate (Hz)')
    parser.add_argument('--sim', action='store_true',
                        help='also measure telemetry bytes/s against rov_sim')
    parser.add_argument('--bridge', metavar='COMMAND', default='',
                        help='command that starts the bridge (default: the installed one)')
    parser.add_argument('--config-dir', type=Path, default=None,
                        help='folder with bridge.yaml and bridge_thin.yaml')
    args = parser.parse_args()
    global CONFIG_DIR
    BRIDGE[:] = args.bridge.split()
    CONFIG_DIR = args.config_dir
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    rclpy.init()
    node = rclpy.create_node('bench_bridge')
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    spinner = threading.Thread(target=executor.spin, daemon=True)
    spinner.start()
    results = []
    try:
        for profile in ('bridge', 'bridge_thin'):
            results.append(run_profile(node, profile, args.seconds, args.rate))
        telemetry = {p: sim_telemetry(node, p, args.seconds) for p in
                     ('bridge', 'bridge_thin')} if args.sim else {}
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
    print(f'cmd_vel published at {args.rate:g} Hz for {args.seconds:g} s per profile; '
          f'{os.cpu_count()} CPUs; load average {os.getloadavg()[0]:.2f} at the end; bridge '
          f'{args.bridge or "installed"}')
    for r in results:
        lat = [v * 1e3 for v in r['latency']]
        rep = [v * 1e3 for v in r['reported']]
        per = [v * 1e3 for v in r['periods']]
        print(f'\n[{r["profile"]}]')
        print(f'  ROS publish -> MANUAL_CONTROL at the vehicle socket: n={len(lat)} of '
              f'{r["commands"]}  p50 {percentile(lat, 50):.2f} ms  p99 '
              f'{percentile(lat, 99):.2f} ms  max {max(lat, default=math.nan):.2f} ms')
        if rep:
            print(f'  bridge ~/command_latency (stamp -> send): p50 {percentile(rep, 50):.2f} ms'
                  f'  p99 {percentile(rep, 99):.2f} ms')
        if per:
            print(f'  steady MANUAL_CONTROL period: mean {statistics.mean(per):.2f} ms  '
                  f'stdev {statistics.pstdev(per):.3f} ms  p99 |error| '
                  f'{percentile([abs(p - statistics.mean(per)) for p in per], 99):.3f} ms')
        print(f'  command stream to the vehicle: {r["bytes_per_s"]:.0f} bytes/s '
              f'({", ".join(f"{k} {v}" for k, v in r["kinds"].most_common())}); '
              f'MANUAL_CONTROL while commands flowed {r["manual_rate"]:.1f} Hz')
    for profile, values in telemetry.items():
        print(f'\n[{profile} on rov_sim] bytes/s in (telemetry) '
              f'{values.get("bytes_per_s_in", math.nan):.0f}, out (commands) '
              f'{values.get("bytes_per_s_out", math.nan):.0f}')
    sys.stdout.flush()


if __name__ == '__main__':
    main()
