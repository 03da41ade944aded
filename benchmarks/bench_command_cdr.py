# SPDX-License-Identifier: Apache-2.0
"""Benchmark: a frame's four commands as rclpy messages against CDR bytes, both ends.

Run: . tools/env.sh && python benchmarks/bench_command_cdr.py [--bursts 300] [--rounds 3]

The mapping node publishes up to four commands a camera frame (cmd_vel, cmd_depth,
cmd_camera_tilt, cmd_gripper) and the bridge takes them. Both wake from idle for each
frame, so here too every burst follows 33 ms of sleep.

- Publishing: this process times each burst of four publishes (build and publish),
  as rclpy messages and as bytes from `rov_common.command_cdr`, in alternating runs.
- Taking: a subscriber process (this file with --take MODE EXECUTOR) gets the bursts,
  as rclpy messages (reading a stamp) or raw (parsed by command_cdr); its CPU time per
  burst is read from /proc, per executor.

Prints figures and the load average; asserts nothing.
"""
import argparse
import os
from pathlib import Path
import subprocess
import sys
import time

from geometry_msgs.msg import PointStamped, TwistStamped
import numpy as np
import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rov_common.command_cdr import (
    joint_state_bytes,
    parse_joint_state,
    parse_point_stamped,
    parse_twist_stamped,
    point_stamped_bytes,
    Stamp,
    twist_stamped_bytes,
)
from rov_common.qos import COMMANDS, COMMANDS_SUBSCRIBER
from rov_common.spin import spin
from sensor_msgs.msg import JointState

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_perception import load, machine

TOPICS = (('cmd_vel', TwistStamped, parse_twist_stamped),
          ('cmd_depth', PointStamped, parse_point_stamped),
          ('cmd_camera_tilt', JointState, parse_joint_state),
          ('cmd_gripper', JointState, parse_joint_state))
PERIOD = 1.0 / 30.0
BLOCK = 50


def take(mode: str, executor: str) -> None:
    """Subscribe to the four topics and spin until killed."""
    rclpy.init()
    node = Node('bench_command_take')
    for topic, kind, parse in TOPICS:
        if mode == 'raw':
            node.create_subscription(kind, topic, parse, COMMANDS_SUBSCRIBER, raw=True)
        else:
            node.create_subscription(kind, topic, lambda m: m.header.stamp.sec,
                                     COMMANDS_SUBSCRIBER)
    try:
        spin(node, executor)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass


def as_messages(node: Node, pubs: list) -> None:
    stamp = node.get_clock().now().to_msg()
    vel = TwistStamped()
    vel.header.stamp, vel.header.frame_id = stamp, 'base_link'
    vel.twist.linear.x, vel.twist.angular.z = 0.3, 0.1
    pubs[0].publish(vel)
    depth = PointStamped()
    depth.header.stamp, depth.header.frame_id = stamp, 'odom'
    depth.point.z = -1.0
    pubs[1].publish(depth)
    tilt = JointState(name=['camera_tilt'], position=[0.1])
    tilt.header.stamp = stamp
    pubs[2].publish(tilt)
    grip = JointState(name=['gripper'], velocity=[0.3])
    grip.header.stamp = stamp
    pubs[3].publish(grip)


def as_bytes(node: Node, pubs: list) -> None:
    stamp = Stamp.from_ns(node.get_clock().now().nanoseconds)
    pubs[0].publish(twist_stamped_bytes(stamp, 'base_link', (0.3, 0.0, 0.0), (0.0, 0.0, 0.1)))
    pubs[1].publish(point_stamped_bytes(stamp, 'odom', (0.0, 0.0, -1.0)))
    pubs[2].publish(joint_state_bytes(stamp, '', ('camera_tilt',), position=(0.1,)))
    pubs[3].publish(joint_state_bytes(stamp, '', ('gripper',), velocity=(0.3,)))


def cpu_of(pid: int) -> float:
    fields = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


def wait_for(pubs: list, present: bool) -> None:
    while any((p.get_subscription_count() > 0) != present for p in pubs):
        time.sleep(0.05)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--bursts', type=int, default=300, help='bursts per block')
    parser.add_argument('--rounds', type=int, default=3)
    parser.add_argument('--take', nargs=2, metavar=('MODE', 'EXECUTOR'), help=argparse.SUPPRESS)
    opts = parser.parse_args()
    if opts.take:
        take(*opts.take)
        return
    print(f'bench_command_cdr {time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())}: '
          f'{machine()}')
    rclpy.init()
    node = Node('bench_command_publish')
    pubs = [node.create_publisher(kind, topic, COMMANDS) for topic, kind, _ in TOPICS]
    bursts: dict[str, list[float]] = {'messages': [], 'bytes': []}
    taken: dict[tuple[str, str], list[float]] = {}
    for _ in range(opts.rounds):
        for executor in ('single', 'events'):
            for mode in ('messages', 'raw'):
                proc = subprocess.Popen([sys.executable, __file__, '--take', mode, executor])
                wait_for(pubs, True)
                time.sleep(1.5)     # past discovery and start-up
                before = cpu_of(proc.pid)
                # The publishing side alternates too, in runs of BLOCK bursts: within
                # a run only one way's code is warm, as in a node.
                for i in range(opts.bursts):
                    kind = 'messages' if (i // BLOCK) % 2 else 'bytes'
                    start = time.perf_counter()
                    (as_messages if kind == 'messages' else as_bytes)(node, pubs)
                    bursts[kind].append(time.perf_counter() - start)
                    time.sleep(PERIOD)
                time.sleep(0.2)
                taken.setdefault((mode, executor), []).append(
                    (cpu_of(proc.pid) - before) / opts.bursts)
                proc.terminate()
                proc.wait(10)
                wait_for(pubs, False)
    print('\n| publishing a burst of four (µs) | n | p50 | p90 | p99 |')
    print('| --- | --- | --- | --- | --- |')
    for kind, values in bursts.items():
        us = np.array(values) * 1e6
        print(f'| as {kind} | {len(us)} | {np.percentile(us, 50):.0f} | '
              f'{np.percentile(us, 90):.0f} | {np.percentile(us, 99):.0f} |')
    print('\n| taking a burst of four: subscriber CPU (µs per burst, each round) | single | '
          'events |')
    print('| --- | --- | --- |')
    for mode in ('messages', 'raw'):
        cells = [', '.join(f'{v * 1e6:.0f}' for v in taken[(mode, e)])
                 for e in ('single', 'events')]
        print(f'| as {mode} | {cells[0]} | {cells[1]} |')
    print(f'end: {load()}')
    node.destroy_node()
    rclpy.try_shutdown()


if __name__ == '__main__':
    main()
