# SPDX-License-Identifier: Apache-2.0
"""One end of a ROS graph split across the tether: telemetry one way, commands the other.

    python -m rov_tether.dds_probe --role rov|topside
                                   --stream best_effort:5 --stream reliable:30
                                   --seconds 20 --out result.json
                                   [--warmup 6 [--warmup-after-data 1 --linger 2]]

Each `--stream QOS:DEPTH` is a pair of topics, `tether_probe/<qos>_<depth>/telemetry` and
`.../cmd_vel`, so that several QoS settings cross the same tether at the same time (the
same loss, the same load). Role rov publishes each telemetry topic (PointStamped, 10 Hz,
like the bridge's depth; keep-last DEPTH) and subscribes each cmd_vel (TwistStamped,
keep-last 1, as rov_common.qos.COMMANDS); role topside does the reverse at 25 Hz, as the
mapping node does. Both stamp with the ROS clock (one machine: one clock for both
namespaces), so that, per stream:
- telemetry latency = arrival at topside - stamp, for each sample that arrived;
- delivered = the share of the peer's samples (sequence numbers) in the window that
  arrived; `settled_delivered` the same over the samples published at least `--settle`
  s before the newest one that arrived (a reliable repair still under way at the end of
  the window is not a loss); `missing` lists the lost sequence numbers;
- command freshness = at each 25 Hz control tick on the rov side, the age of the newest
  command it holds (what a bridge there would send to the vehicle).
The window of `--seconds` starts after `--warmup` s of discovery, or with
`--warmup-after-data S` sooner: S s after every stream has had a sample. Writes a JSON
summary at the end of the window, keeps publishing `--linger` s more (the peer's window
may have started a little later), then stops by itself.
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time

from geometry_msgs.msg import PointStamped, TwistStamped
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rov_common.entry import Tool, tool_main

from rov_tether.analysis import percentiles

TELEMETRY_PERIOD = 0.1  # s
COMMAND_PERIOD = 0.04  # s
KINDS = ('reliable', 'best_effort')


def profile(kind: str, depth: int) -> QoSProfile:
    reliability = (ReliabilityPolicy.RELIABLE if kind == 'reliable'
                   else ReliabilityPolicy.BEST_EFFORT)
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth, reliability=reliability,
                      durability=DurabilityPolicy.VOLATILE)


def parse_stream(text: str) -> tuple[str, int]:
    """Parse 'QOS:DEPTH' (QOS reliable or best_effort, DEPTH >= 1)."""
    kind, _, depth = text.partition(':')
    if kind not in KINDS or not depth.isdigit() or int(depth) < 1:
        raise argparse.ArgumentTypeError(
            f'stream {text!r}: expected QOS:DEPTH, QOS one of {KINDS}, DEPTH >= 1')
    return kind, int(depth)


def stream_name(kind: str, depth: int) -> str:
    return f'{kind}_{depth}'


def _seconds(stamp) -> float:
    return stamp.sec + stamp.nanosec * 1e-9


def _ms(values: list[float]) -> list[float | None]:
    return [round(v * 1e3, 1) if v is not None else None
            for v in percentiles(values, (0.5, 0.99, 1.0))]


class Stream:
    """What one end records of one QoS pair of topics."""

    def __init__(self, kind: str, depth: int) -> None:
        self.kind = kind
        self.depth = depth
        self.sent = 0
        self.samples: list[float] = []  # latencies of what arrived (s)
        self.seqs: set[int] = set()
        self.freshness: list[float] = []
        self.newest: float | None = None
        self.pub = None

    def clear(self) -> None:
        self.samples.clear()
        self.seqs.clear()
        self.freshness.clear()

    def summary(self, role: str, settle_samples: int) -> dict:
        ms = _ms(self.samples)
        out = {'qos': self.kind, 'depth': self.depth, 'sent': self.sent,
               'received': len(self.samples), 'delivered': None, 'latency_ms_p50': ms[0],
               'latency_ms_p99': ms[1], 'latency_ms_max': ms[2]}
        if self.seqs:
            low, high = min(self.seqs), max(self.seqs)
            missing = sorted(set(range(low, high + 1)) - self.seqs)
            out['delivered'] = round(len(self.seqs) / (high - low + 1), 4)
            settled_high = high - settle_samples
            if settled_high >= low:
                lost = sum(s <= settled_high for s in missing)
                out['settled_samples'] = settled_high - low + 1
                out['settled_delivered'] = round(1 - lost / (settled_high - low + 1), 4)
            out['missing'] = [s - high for s in missing]  # relative to the newest (<= 0)
        if role == 'rov':
            fresh = _ms(self.freshness)
            out.update({'freshness_ms_p50': fresh[0], 'freshness_ms_p99': fresh[1],
                        'freshness_ms_max': fresh[2],
                        'stale_over_500ms': sum(v > 0.5 for v in self.freshness),
                        'ticks': len(self.freshness)})
            del out['missing']  # keep-last 1 drops superseded commands on purpose
        return out


class DdsProbe(Node):
    def __init__(self, role: str, streams: list[tuple[str, int]]) -> None:
        super().__init__(f'dds_probe_{role}')
        self.role = role
        self.streams = {stream_name(k, d): Stream(k, d) for k, d in streams}
        for name, s in self.streams.items():
            telemetry, cmd = f'tether_probe/{name}/telemetry', f'tether_probe/{name}/cmd_vel'
            if role == 'rov':
                s.pub = self.create_publisher(PointStamped, telemetry,
                                              profile(s.kind, s.depth))
                self.create_subscription(TwistStamped, cmd,
                                         lambda msg, s=s: self._on_cmd(s, msg),
                                         profile(s.kind, 1))
            else:
                s.pub = self.create_publisher(TwistStamped, cmd, profile(s.kind, 1))
                self.create_subscription(PointStamped, telemetry,
                                         lambda msg, s=s: self._on_telemetry(s, msg),
                                         profile(s.kind, s.depth))
        if role == 'rov':
            self.create_timer(TELEMETRY_PERIOD, self._publish_telemetry)
            self.create_timer(COMMAND_PERIOD, self._control_tick)
        else:
            self.create_timer(COMMAND_PERIOD, self._publish_cmd)

    def _now(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def _publish_telemetry(self) -> None:
        stamp = self.get_clock().now().to_msg()
        for s in self.streams.values():
            msg = PointStamped()
            msg.header.stamp = stamp
            msg.point.z = -1.0
            msg.point.x = float(s.sent)  # a sequence number: the share that arrived
            s.pub.publish(msg)
            s.sent += 1

    def _publish_cmd(self) -> None:
        stamp = self.get_clock().now().to_msg()
        for s in self.streams.values():
            msg = TwistStamped()
            msg.header.stamp = stamp
            msg.twist.linear.x = 0.3
            msg.twist.linear.y = float(s.sent)
            s.pub.publish(msg)
            s.sent += 1

    def _on_cmd(self, s: Stream, msg: TwistStamped) -> None:
        s.seqs.add(int(msg.twist.linear.y))
        stamp = _seconds(msg.header.stamp)
        s.samples.append(self._now() - stamp)
        if s.newest is None or stamp > s.newest:
            s.newest = stamp

    def _control_tick(self) -> None:
        now = self._now()
        for s in self.streams.values():
            if s.newest is not None:
                s.freshness.append(now - s.newest)

    def _on_telemetry(self, s: Stream, msg: PointStamped) -> None:
        s.seqs.add(int(msg.point.x))
        s.samples.append(self._now() - _seconds(msg.header.stamp))

    def clear(self) -> None:
        for s in self.streams.values():
            s.clear()

    def has_data(self) -> bool:
        """Whether every stream has received a sample (its peer is discovered)."""
        return all(s.seqs for s in self.streams.values())

    def summary(self, settle: float) -> dict:
        settle_samples = int(round(settle / TELEMETRY_PERIOD))
        return {'role': self.role, 'settle_s': settle,
                'streams': {name: s.summary(self.role, settle_samples)
                            for name, s in self.streams.items()}}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog='dds_probe', description=__doc__.splitlines()[0])
    p.add_argument('--role', choices=('rov', 'topside'), required=True)
    p.add_argument('--stream', type=parse_stream, action='append', required=True,
                   help='QOS:DEPTH, e.g. best_effort:5 (repeatable)')
    p.add_argument('--seconds', type=float, default=20.0)
    p.add_argument('--warmup', type=float, default=5.0,
                   help='seconds for discovery before measuring (samples then are dropped)')
    p.add_argument('--warmup-after-data', type=float, default=None, metavar='S',
                   help='end the warmup S s after every stream has had a sample (at '
                   '--warmup at the latest); default: the whole --warmup')
    p.add_argument('--linger', type=float, default=0.0, metavar='S',
                   help='s to go on publishing after the window (for the peer)')
    p.add_argument('--settle', type=float, default=1.5,
                   help='s: samples this much older than the newest count as settled')
    p.add_argument('--out', required=True)
    args, ros_args = p.parse_known_args(argv)
    return tool_main(lambda tool: probe(tool, args), [p.prog, *ros_args])


def probe(tool: Tool, args: argparse.Namespace) -> int:
    """Warm up, measure the window, write the summary, linger; return the exit code."""
    node = tool.add(DdsProbe(args.role, args.stream))
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    print('dds_probe ready', flush=True)
    warm = time.monotonic() + args.warmup
    early = args.warmup_after_data is not None
    while time.monotonic() < warm:
        executor.spin_once(timeout_sec=0.05)
        if early and node.has_data():
            early = False
            warm = min(warm, time.monotonic() + args.warmup_after_data)
    node.clear()
    end = time.monotonic() + args.seconds
    while rclpy.ok() and time.monotonic() < end:
        executor.spin_once(timeout_sec=0.05)
    # Whole or not at all: a caller may take the file's existence for the window's end.
    part = f'{args.out}.part'
    with open(part, 'w', encoding='utf-8') as out:
        json.dump(node.summary(args.settle), out)
    os.replace(part, args.out)
    linger = time.monotonic() + args.linger
    while rclpy.ok() and time.monotonic() < linger:
        executor.spin_once(timeout_sec=0.05)
    return 0


if __name__ == '__main__':
    sys.exit(main())
