# SPDX-License-Identifier: Apache-2.0
"""Benchmark: one DDS hop between two processes, publish -> subscriber callback, per executor.

Run: . tools/env.sh && python benchmarks/bench_hop.py [--seconds 10] [--rate 30]

This process publishes a stamped PoseArray of 21 poses (the size of hand/landmarks) at
--rate on `hop/in`; a relay process (this file with --relay, a node spun by
rov_common.spin with the executor under test) takes each one in its callback, notes
callback time minus stamp (one hop: serialisation, Fast DDS on loopback / shared memory,
the executor's dispatch) and republishes it on `hop/out`. This process, on a
SingleThreadedExecutor thread, notes arrival minus stamp of the returned copy (two hops)
and reads the relay's CPU time. Each executor in turn, `--rounds` times, alternating, so
both see the same moment of the machine. The figure the chain's classify / map / send
stages add beyond their work. Prints figures and the load average; asserts nothing.
"""
import argparse
from contextlib import contextmanager
import os
from pathlib import Path
import subprocess
import sys
import threading
import time

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_perception import cpu_seconds, load, Samples


def relay(kind: str) -> None:
    """Relay hop/in to hop/out and publish each one-way latency on hop/latency."""
    from geometry_msgs.msg import PoseArray
    import rclpy
    from rclpy.node import Node
    from rov_common.qos import QUIET_PUBLISHER, QUIET_SUBSCRIPTION, SENSOR
    from rov_common.spin import spin
    from std_msgs.msg import Float64

    rclpy.init()
    node = Node('bench_hop_relay')
    out = node.create_publisher(PoseArray, 'hop/out', SENSOR, event_callbacks=QUIET_PUBLISHER)
    lat = node.create_publisher(Float64, 'hop/latency', 100, event_callbacks=QUIET_PUBLISHER)

    def on_msg(msg: PoseArray) -> None:
        now = node.get_clock().now().nanoseconds
        stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        out.publish(msg)
        lat.publish(Float64(data=(now - stamp) * 1e-6))
    node.create_subscription(PoseArray, 'hop/in', on_msg, SENSOR,
                             event_callbacks=QUIET_SUBSCRIPTION)
    try:
        spin(node, kind)
    except (KeyboardInterrupt, Exception):  # noqa: BLE001 - ExternalShutdownException
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


def measure(node, executor_kind: str, seconds: float, rate: float) -> dict:
    from geometry_msgs.msg import Pose, PoseArray
    from rov_common.qos import QUIET_PUBLISHER, QUIET_SUBSCRIPTION, SENSOR
    from std_msgs.msg import Float64
    proc = subprocess.Popen([sys.executable, __file__, '--relay', executor_kind],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    one, two = Samples(), Samples()
    measuring = threading.Event()

    def on_out(msg: PoseArray) -> None:
        if measuring.is_set():
            now = node.get_clock().now().nanoseconds
            two.add((now - (msg.header.stamp.sec * 1_000_000_000
                            + msg.header.stamp.nanosec)) * 1e-6)
    subs = [node.create_subscription(PoseArray, 'hop/out', on_out, SENSOR,
                                     event_callbacks=QUIET_SUBSCRIPTION),
            node.create_subscription(Float64, 'hop/latency',
                                     lambda m: measuring.is_set() and one.add(m.data), 100,
                                     event_callbacks=QUIET_SUBSCRIPTION)]
    pub = node.create_publisher(PoseArray, 'hop/in', SENSOR, event_callbacks=QUIET_PUBLISHER)
    msg = PoseArray(poses=[Pose() for _ in range(21)])
    msg.header.frame_id = 'operator_camera'
    try:
        deadline = time.monotonic() + 30.0
        while pub.get_subscription_count() == 0 and time.monotonic() < deadline:
            time.sleep(0.05)
        time.sleep(1.0)     # discovery settles; the relay's first callbacks are warm-up
        count = int(seconds * rate)
        start = time.monotonic()
        cpu0 = cpu_seconds(proc.pid)
        measuring.set()
        for i in range(count):
            delay = start + i / rate - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            msg.header.stamp = node.get_clock().now().to_msg()
            pub.publish(msg)
        time.sleep(0.3)
        measuring.clear()
        cpu = (cpu_seconds(proc.pid) - cpu0) / count * 1e3
    finally:
        proc.send_signal(2)
        proc.wait(10)
        for sub in subs:
            node.destroy_subscription(sub)
        node.destroy_publisher(pub)
    return {'one': one, 'two': two, 'cpu_ms': cpu, 'sent': count}


@contextmanager
def spun_node(name: str):
    """Yield a node of this process in a leased ROS domain, spun on a background thread."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rov_common.domains import isolated_domain
    from rov_common.spin import spinning_in_background
    domain, lease = isolated_domain()  # the lease is held until this process ends
    os.environ['ROS_DOMAIN_ID'] = str(domain)
    rclpy.init()
    node = rclpy.create_node(name)
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    try:
        with spinning_in_background(executor):
            yield node
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--relay', metavar='EXECUTOR', help=argparse.SUPPRESS)
    parser.add_argument('--seconds', type=float, default=10.0)
    parser.add_argument('--rate', type=float, default=30.0, help='messages per second')
    parser.add_argument('--rounds', type=int, default=2)
    opts = parser.parse_args()
    if opts.relay:
        relay(opts.relay)
        return 0
    with spun_node('bench_hop') as node:
        print(f'bench_hop {time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())}: '
              f'{os.cpu_count()} cores, {load()}; {opts.rate:g} Hz for {opts.seconds:g} s, '
              f'{opts.rounds} rounds per executor, domain {os.environ["ROS_DOMAIN_ID"]}')
        results: dict[str, list[dict]] = {'single': [], 'events': []}
        for _ in range(opts.rounds):
            for kind in results:
                results[kind].append(measure(node, kind, opts.seconds, opts.rate))
                print(f'  {kind} done; {load()}')
    print()
    print('| relay executor | round | n | one hop p50 | p99 | max | there and back p50 | p99 '
          '| relay CPU per message (ms) |')
    print('| --- | --- | --- | --- | --- | --- | --- | --- | --- |')
    for kind, rounds in results.items():
        for i, r in enumerate(rounds, 1):
            one, two = r['one'], r['two']
            if not one.n:
                print(f'| {kind} | {i} | 0 of {r["sent"]} | - | - | - | - | - | - |')
                continue
            print(f'| {kind} | {i} | {one.n} of {r["sent"]} | {one.p(50):.2f} | '
                  f'{one.p(99):.2f} | {one.max():.2f} | {two.p(50):.2f} | {two.p(99):.2f} | '
                  f'{r["cpu_ms"]:.3f} |')
    print(f'end: {load()}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
