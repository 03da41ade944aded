# SPDX-License-Identifier: Apache-2.0
"""Record chosen topics into a rosbag2 bag (mcap or sqlite3) as raw CDR.

Like `ros2 bag record`: each topic's type comes from the graph, its publishers' QoS is
stored as offered_qos_profiles, messages are stamped with their receive time from the
node clock. The bag is flushed every --flush-interval seconds so that a killed recorder
leaves readable data; SIGINT, SIGTERM and SIGHUP close it properly (metadata.yaml).
"""
from __future__ import annotations

import argparse
from collections.abc import Sequence
from datetime import datetime
import sys

import rclpy
from rclpy.node import Node
from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    LivelinessPolicy,
    QoSProfile,
    ReliabilityPolicy,
)
from rov_common.entry import exit_now, Tool, tool_main
from rov_common.spin import make_executor

from rov_bag_tools.bagio import (
    BagError,
    BagWriter,
    import_message_type,
    QosSpec,
    split_ros_args,
    STORAGES,
)


def _policy_name(kind: type, value: object) -> str:
    try:
        return kind(int(value)).name.lower()
    except (ValueError, TypeError):
        return 'unknown'


def qos_spec(profile: QoSProfile) -> QosSpec:
    """Describe a discovered publisher's QoS the way rosbag2 stores it."""
    return QosSpec(
        reliability=_policy_name(ReliabilityPolicy, profile.reliability),
        durability=_policy_name(DurabilityPolicy, profile.durability),
        history=_policy_name(HistoryPolicy, profile.history),
        depth=int(profile.depth),
        deadline_ns=int(profile.deadline.nanoseconds),
        lifespan_ns=int(profile.lifespan.nanoseconds),
        liveliness=_policy_name(LivelinessPolicy, profile.liveliness),
        liveliness_lease_ns=int(profile.liveliness_lease_duration.nanoseconds),
    )


def subscription_qos(offered: Sequence[QosSpec]) -> QoSProfile:
    """Pick a subscription QoS that matches every publisher (rosbag2's adaptive choice)."""
    reliable = bool(offered) and all(q.reliability == 'reliable' for q in offered)
    latched = bool(offered) and all(q.durability == 'transient_local' for q in offered)
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST, depth=100,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=(DurabilityPolicy.TRANSIENT_LOCAL if latched
                    else DurabilityPolicy.VOLATILE))


class BagRecorder(Node):
    """Subscribe raw to the wanted topics as they appear and write them to a BagWriter."""

    def __init__(self, output: str, topics: Sequence[str] = (), all_topics: bool = False,
                 storage: str = 'mcap', flush_interval: float = 0.5,
                 discovery_period: float = 0.5, max_duration: float = 0.0,
                 compress: bool = False, node_name: str = 'bag_record') -> None:
        super().__init__(node_name)
        if not topics and not all_topics:
            raise BagError('name the topics to record, or pass --all')
        self.writer = BagWriter(output, storage=storage, compress=compress,
                                flush_interval=flush_interval)
        self.all_topics = all_topics
        self.wanted = {self.resolve_topic_name(t) for t in topics}
        self._recorded: dict[str, object] = {}
        self._before_clock: list[tuple[str, bytes]] = []
        self._started = self.get_clock().now()
        self.max_duration = max_duration
        self.done = False
        self._discover()
        self.create_timer(discovery_period, self._discover)
        self.create_timer(max(flush_interval, 0.05), self.writer.flush)
        self.get_logger().info(
            f'recording {"all topics" if all_topics else ", ".join(sorted(self.wanted))} '
            f'into {output} ({storage})')

    def _discover(self) -> None:
        if self.max_duration > 0 and (
                self.get_clock().now() - self._started).nanoseconds * 1e-9 >= self.max_duration:
            self.done = True
            return
        for name, types in self.get_topic_names_and_types():
            if name in self._recorded or not types:
                continue
            if not self.all_topics and name not in self.wanted:
                continue
            if self.all_topics and name in ('/rosout', '/parameter_events'):
                continue
            self._subscribe(name, types)

    def _subscribe(self, name: str, types: Sequence[str]) -> None:
        offered = [qos_spec(info.qos_profile)
                   for info in self.get_publishers_info_by_topic(name)]
        if not offered:
            # Seen through a subscriber only: the publisher's QoS (latched or not) is not
            # known yet. Subscribed now, a latched start-up value would be missed (the main
            # job's own client subscribes to /engaged before the mapping node is seen).
            return
        msgtype = types[0]
        if len(types) > 1:
            self.get_logger().warning(f'{name} has several types {types}; recording {msgtype}')
        try:
            cls = import_message_type(msgtype)
            self.writer.add_topic(name, msgtype, offered)
        except BagError as err:
            # Remember the topic so that the error is not repeated every discovery period.
            self._recorded[name] = None
            self.get_logger().error(f'not recording {name}: {err}')
            return
        self._recorded[name] = self.create_subscription(
            cls, name, lambda data, topic=name: self._on_message(topic, data),
            subscription_qos(offered), raw=True)
        self.get_logger().info(f'subscribed to {name} [{msgtype}]')

    def _on_message(self, topic: str, data: bytes) -> None:
        now = self.get_clock().now().nanoseconds
        if now == 0:
            # On simulated time (use_sim_time) before the first /clock: a latched value
            # taken now is written with the clock's first time, not with time 0.
            self._before_clock.append((topic, data))
            return
        for early_topic, early in self._before_clock:
            self.writer.write(early_topic, now, early)
        self._before_clock.clear()
        self.writer.write(topic, now, data)

    def close(self) -> dict[str, int]:
        """Close the bag (writes metadata.yaml); returns the message count per topic."""
        for topic, data in self._before_clock:   # the clock never came: time 0 it is
            self.writer.write(topic, 0, data)
        self._before_clock.clear()
        self.writer.close()
        return dict(self.writer.counts)


def parse_args(argv: Sequence[str]) -> argparse.Namespace:
    parser = argparse.ArgumentParser(
        prog='bag_record', description='Record topics into a rosbag2 bag (raw CDR).')
    parser.add_argument('topics', nargs='*', help='topics to record (relative names resolve '
                        'in the node namespace)')
    parser.add_argument('--topics', nargs='+', default=[], dest='topic_list', metavar='TOPIC',
                        help='topics to record (the Jazzy `ros2 bag record --topics` form; '
                        'adds to the positional ones)')
    parser.add_argument('-a', '--all', action='store_true', help='record every topic seen')
    parser.add_argument('-o', '--output', '--out', default=None,
                        help='bag folder to create (default rosbag2_<date>_<time>)')
    parser.add_argument('-s', '--storage', choices=STORAGES, default='mcap',
                        help='storage plugin (default mcap)')
    parser.add_argument('--compress', action='store_true',
                        help='zstd-compress mcap chunks')
    parser.add_argument('--flush-interval', type=float, default=0.5, metavar='S',
                        help='seconds between flushes to disk (default 0.5)')
    parser.add_argument('--discovery-period', type=float, default=0.5, metavar='S',
                        help='seconds between looks for new topics (default 0.5)')
    parser.add_argument('--max-duration', type=float, default=0.0, metavar='S',
                        help='stop after this many seconds (default 0: until Ctrl-C)')
    args = parser.parse_args(argv)
    args.topics = [*args.topics, *args.topic_list]
    if args.flush_interval <= 0 or args.discovery_period <= 0 or args.max_duration < 0:
        parser.error('--flush-interval and --discovery-period must be > 0, '
                     '--max-duration >= 0')
    if args.output is None:
        args.output = datetime.now().strftime('rosbag2_%Y_%m_%d-%H_%M_%S')
    return args


def main(args: list[str] | None = None) -> int:
    argv, ros_argv = split_ros_args(sys.argv if args is None else args)
    options = parse_args(argv)
    # A bag's close (the last chunk, metadata.yaml) is not cut short at node_main's 1.5 s:
    # on a loaded machine it can take longer, and the bag would be left without metadata.
    code = tool_main(lambda tool: record(tool, options), ros_argv, stop_deadline=10.0)
    if args is None:  # the program itself: the bag is closed, the rest is teardown
        exit_now(code)
    return code


def record(tool: Tool, options: argparse.Namespace) -> int:
    """Record until a stop (or --max-duration), then close the bag; return the exit code."""
    node = None
    # The EventsExecutor: rclpy's SingleThreadedExecutor rebuilds its wait set in Python
    # for every message, which took the recorder to half the main job's CPU (21 topics,
    # 22 of 45 s of CPU in a 72 s run).
    executor = make_executor('events')
    try:
        node = tool.add(BagRecorder(options.output, options.topics, options.all,
                                    options.storage, options.flush_interval,
                                    options.discovery_period, options.max_duration,
                                    options.compress))
        executor.add_node(node)
        while rclpy.ok() and not node.done:
            executor.spin_once(timeout_sec=0.1)
    except BagError as err:
        print(f'bag_record: error: {err}', file=sys.stderr)
        return 2
    finally:
        executor.shutdown()
        if node is not None:
            counts = node.close()
            total = sum(counts.values())
            print(f'bag_record: wrote {total} messages to {options.output}: ' + ', '.join(
                f'{topic} {count}' for topic, count in sorted(counts.items())), flush=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())
