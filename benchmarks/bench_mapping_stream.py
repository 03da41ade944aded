# SPDX-License-Identifier: Apache-2.0
"""Benchmark of the mapping node's command stream: how often it publishes each output.

The bundled operator session is played into a real mapping_node process (head/pose and
joy from bags/operator_session, hand/state from bags/operator_session_golden, as the
gesture node produced it), and a subscriber counts what comes out over a window.

Run: . tools/env.sh && python benchmarks/bench_mapping_stream.py [--seconds 20]
Goal: the commands at the node's `rate` (25 Hz), not once per input message.
"""
import argparse
import os
from pathlib import Path
import shlex
import statistics
import sys
import tempfile
import time

REPO = Path(__file__).resolve().parent.parent
OUTPUTS = ('cmd_vel', 'cmd_depth', 'cmd_camera_tilt', 'cmd_gripper', 'engaged')


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--seconds', type=float, default=20.0, help='counting window, s')
    parser.add_argument('--skip', type=float, default=3.0,
                        help='seconds of playing before the window opens')
    parser.add_argument('-p', dest='params', action='append', default=[],
                        metavar='NAME:=VALUE', help='a mapping_node parameter (repeatable)')
    parser.add_argument('--node', metavar='COMMAND',
                        help="command starting another mapping node to measure (e.g. an "
                        "older version: --node 'python -m rov_teleop_mapping.mapping_node')")
    opts = parser.parse_args()

    from geometry_msgs.msg import PointStamped, TwistStamped
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from rov_common.processes import executable, Process
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Bool

    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    logs = Path(tempfile.mkdtemp(prefix='bench_mapping_stream_'))
    # The depth measurement the bridge would publish, so that cmd_depth flows as well.
    rclpy.init()
    node = rclpy.create_node('stream_counter')
    times: dict[str, list[float]] = {topic: [] for topic in OUTPUTS}
    # cmd_vel's age on arrival: receive time minus the stamp of the input that caused it
    # (the bag is played restamped, so stamps are on this machine's clock).
    ages: list[tuple[float, float]] = []

    def on_vel(msg) -> None:
        now = node.get_clock().now().nanoseconds * 1e-9
        stamp = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
        ages.append((time.monotonic(), now - stamp))
    types = {'cmd_vel': TwistStamped, 'cmd_depth': PointStamped,
             'cmd_camera_tilt': JointState, 'cmd_gripper': JointState, 'engaged': Bool}
    # Reliable and volatile: matches every publisher this node has had (volatile or latched).
    qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.VOLATILE)
    for topic in OUTPUTS:
        node.create_subscription(types[topic], topic,
                                 lambda _msg, t=topic: times[t].append(time.monotonic()), qos)
    node.create_subscription(TwistStamped, 'cmd_vel', on_vel, qos)
    depth_pub = node.create_publisher(PointStamped, 'depth', 10)
    node.create_timer(0.1, lambda: depth_pub.publish(PointStamped()))
    executor = SingleThreadedExecutor()
    executor.add_node(node)

    ros_args = ['--ros-args', *[a for p in opts.params for a in ('-p', p)]] \
        if opts.params else []
    command = shlex.split(opts.node) if opts.node else [
        executable('rov_teleop_mapping', 'mapping_node')]
    mapping = Process('mapping_node', [*command, *ros_args], logs / 'mapping.log')
    play = [executable('rov_bag_tools', 'bag_play'), '--no-progress', '--restamp',
            '--wait-subscribers', '1']
    players = []
    try:
        deadline = time.monotonic() + 30.0
        while not times['cmd_vel'] and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
        if not times['cmd_vel']:
            sys.exit(f'mapping_node published nothing:\n{mapping.tail()}')
        players = [
            Process('session', [*play, str(REPO / 'bags' / 'operator_session'),
                                '--topics', '/head/pose', '/joy'], logs / 'session.log'),
            Process('hand', [*play, str(REPO / 'bags' / 'operator_session_golden'),
                             '--topics', '/hand/state'], logs / 'hand.log'),
        ]
        start = time.monotonic() + opts.skip
        end = start + opts.seconds
        while time.monotonic() < end:
            executor.spin_once(timeout_sec=0.01)
    finally:
        for proc in players:
            proc.stop()
        mapping.stop()
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()

    load = os.getloadavg()
    print(f'mapping_node {" ".join(opts.params)} output over {opts.seconds:.0f} s of the '
          f'operator session (load average {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}):')
    for topic in OUTPUTS:
        inside = [t for t in times[topic] if start <= t < end]
        gaps = [(b - a) * 1e3 for a, b in zip(inside, inside[1:])]
        if len(gaps) < 2:
            print(f'  {topic:<16} {len(inside):5d} messages')
            continue
        gaps.sort()
        print(f'  {topic:<16} {len(inside) / opts.seconds:6.1f} Hz  gap median '
              f'{statistics.median(gaps):5.1f} ms, min {gaps[0]:5.1f} ms, '
              f'p99 {gaps[int(0.99 * (len(gaps) - 1))]:5.1f} ms, max {gaps[-1]:6.1f} ms')

    age_ms = sorted(age * 1e3 for t, age in ages if start <= t < end)
    if age_ms:
        print(f'  cmd_vel age on arrival (receive time - stamp of its newest input): median '
              f'{statistics.median(age_ms):.1f} ms, p90 {age_ms[int(0.9 * (len(age_ms) - 1))]:.1f}'
              f' ms, p99 {age_ms[int(0.99 * (len(age_ms) - 1))]:.1f} ms')


if __name__ == '__main__':
    main()
