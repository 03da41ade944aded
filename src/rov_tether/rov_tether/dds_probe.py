"""One end of a ROS graph split across the tether: telemetry one way, commands the other.

    python -m rov_tether.dds_probe --role rov|topside --qos reliable|best_effort
                                   --seconds 20 --out result.json

role rov publishes `tether_probe/telemetry` (PointStamped, 10 Hz, like the bridge's depth)
and subscribes `tether_probe/cmd_vel` (TwistStamped); role topside does the reverse at
25 Hz, as the mapping node does. Both stamp with the ROS clock (one machine: one clock
for both namespaces), so that
- telemetry latency = arrival at topside - stamp, for each sample that arrived;
- delivered = the share of the peer's samples (sequence numbers) in the window that
  arrived;
- command freshness = at each 25 Hz control tick on the rov side, the age of the newest
  command it holds (what a bridge there would send to the vehicle).
Commands are keep-last 1 (rov_common.qos.COMMANDS with the reliability asked for);
telemetry keep-last 5. Writes a JSON summary at the end; stops by itself.
"""
from __future__ import annotations

import argparse
import json
import sys
import time

from geometry_msgs.msg import PointStamped, TwistStamped
import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from rov_tether.analysis import percentiles


def profile(kind: str, depth: int) -> QoSProfile:
    reliability = (ReliabilityPolicy.RELIABLE if kind == 'reliable'
                   else ReliabilityPolicy.BEST_EFFORT)
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth, reliability=reliability,
                      durability=DurabilityPolicy.VOLATILE)


def _seconds(stamp) -> float:
    return stamp.sec + stamp.nanosec * 1e-9


class DdsProbe(Node):
    def __init__(self, role: str, kind: str) -> None:
        super().__init__(f'dds_probe_{role}')
        self.role = role
        self.samples: list[float] = []  # latencies of what arrived (s)
        self.freshness: list[float] = []
        self.sent = 0
        self.seqs: set[int] = set()
        self.newest: float | None = None
        if role == 'rov':
            self.pub = self.create_publisher(PointStamped, 'tether_probe/telemetry',
                                             profile(kind, 5))
            self.create_subscription(TwistStamped, 'tether_probe/cmd_vel', self._on_cmd,
                                     profile(kind, 1))
            self.create_timer(0.1, self._publish_telemetry)
            self.create_timer(0.04, self._control_tick)
        else:
            self.pub = self.create_publisher(TwistStamped, 'tether_probe/cmd_vel',
                                             profile(kind, 1))
            self.create_subscription(PointStamped, 'tether_probe/telemetry',
                                     self._on_telemetry, profile(kind, 5))
            self.create_timer(0.04, self._publish_cmd)

    def _now(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def _publish_telemetry(self) -> None:
        msg = PointStamped()
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.point.z = -1.0
        msg.point.x = float(self.sent)  # a sequence number: the share that arrived
        self.pub.publish(msg)
        self.sent += 1

    def _publish_cmd(self) -> None:
        msg = TwistStamped()
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.twist.linear.x = 0.3
        msg.twist.linear.y = float(self.sent)
        self.pub.publish(msg)
        self.sent += 1

    def _on_cmd(self, msg: TwistStamped) -> None:
        self.seqs.add(int(msg.twist.linear.y))
        stamp = _seconds(msg.header.stamp)
        self.samples.append(self._now() - stamp)
        if self.newest is None or stamp > self.newest:
            self.newest = stamp

    def _control_tick(self) -> None:
        if self.newest is not None:
            self.freshness.append(self._now() - self.newest)

    def _on_telemetry(self, msg: PointStamped) -> None:
        self.seqs.add(int(msg.point.x))
        self.samples.append(self._now() - _seconds(msg.header.stamp))

    def summary(self) -> dict:
        ms = [round(v * 1e3, 1) if v is not None else None
              for v in percentiles(self.samples, (0.5, 0.99, 1.0))]
        span = max(self.seqs) - min(self.seqs) + 1 if self.seqs else 0
        out = {'role': self.role, 'sent': self.sent, 'received': len(self.samples),
               'delivered': round(len(self.seqs) / span, 4) if span else None,
               'latency_ms_p50': ms[0], 'latency_ms_p99': ms[1], 'latency_ms_max': ms[2]}
        if self.role == 'rov':
            fresh = [round(v * 1e3, 1) if v is not None else None
                     for v in percentiles(self.freshness, (0.5, 0.99, 1.0))]
            out.update({'freshness_ms_p50': fresh[0], 'freshness_ms_p99': fresh[1],
                        'freshness_ms_max': fresh[2],
                        'stale_over_500ms': sum(v > 0.5 for v in self.freshness),
                        'ticks': len(self.freshness)})
        return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog='dds_probe', description=__doc__.splitlines()[0])
    p.add_argument('--role', choices=('rov', 'topside'), required=True)
    p.add_argument('--qos', choices=('reliable', 'best_effort'), required=True)
    p.add_argument('--seconds', type=float, default=20.0)
    p.add_argument('--warmup', type=float, default=5.0,
                   help='seconds for discovery before measuring (samples then are dropped)')
    p.add_argument('--out', required=True)
    args, ros_args = p.parse_known_args(argv)
    rclpy.init(args=ros_args)
    node = None
    try:
        node = DdsProbe(args.role, args.qos)
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        print('dds_probe ready', flush=True)
        warm = time.monotonic() + args.warmup
        while time.monotonic() < warm:
            executor.spin_once(timeout_sec=0.05)
        node.samples.clear()
        node.freshness.clear()
        node.seqs.clear()
        end = time.monotonic() + args.seconds
        while rclpy.ok() and time.monotonic() < end:
            executor.spin_once(timeout_sec=0.05)
        with open(args.out, 'w', encoding='utf-8') as out:
            json.dump({**node.summary(), 'qos': args.qos}, out)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
