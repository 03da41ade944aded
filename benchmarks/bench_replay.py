# SPDX-License-Identifier: Apache-2.0
"""Benchmark of bag replay: throughput of the landmark-level operator session.

Run: . tools/env.sh && python benchmarks/bench_replay.py [--bag bags/operator_session]
     [--rates 50 100 1000] [--repeats 1]
Prints messages per second and times real time (a) for bag_play as a real process feeding
a counting subscriber in this process over Fast DDS, and (b) for the in-process BagPlayer
class with a counting subscriber on its own thread. Goal: at least 50x real time.
"""
import argparse
from pathlib import Path
import re
import subprocess
import threading
import time

REPO = Path(__file__).resolve().parents[1]


class Counter:
    """Raw best-effort subscriptions on every session topic, counting arrivals."""

    def __init__(self, node, topics: dict[str, str]) -> None:
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from rov_bag_tools.bagio import import_message_type
        qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.BEST_EFFORT)
        self.count = 0
        self.first = self.last = 0.0
        self.subs = [node.create_subscription(import_message_type(msgtype), name,
                                              self._on, qos, raw=True)
                     for name, msgtype in topics.items()]

    def _on(self, _data: bytes) -> None:
        now = time.monotonic()
        if not self.count:
            self.first = now
        self.count += 1
        self.last = now


def spin_in_thread(node):
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    stop = threading.Event()

    def run() -> None:
        while not stop.is_set() and rclpy.ok():
            executor.spin_once(timeout_sec=0.05)
    thread = threading.Thread(target=run, daemon=True)
    thread.start()
    return stop, thread


def bench_process(bag: Path, rate: float, topics: dict[str, str], total: int,
                  bag_seconds: float) -> None:
    from ament_index_python.packages import get_package_prefix
    import rclpy
    exe = Path(get_package_prefix('rov_bag_tools')) / 'lib' / 'rov_bag_tools' / 'bag_play'
    node = rclpy.create_node('bench_replay_counter')
    counter = Counter(node, topics)
    stop, thread = spin_in_thread(node)
    done = subprocess.run([str(exe), str(bag), '--rate', str(rate), '--wait-subscribers', '1',
                           '--no-progress'], capture_output=True, text=True, timeout=600)
    time.sleep(0.5)
    stop.set()
    thread.join()
    node.destroy_node()
    match = re.search(r'published (\d+) messages, ([\d.]+) s of bag time in ([\d.]+) s '
                      r'\(([\d.]+)x real time', done.stdout)
    if done.returncode != 0 or not match:
        print(f'bag_play failed ({done.returncode}): {done.stderr[-2000:]}')
        return
    sent, bag_s, wall_s, times = (int(match[1]), float(match[2]), float(match[3]),
                                  float(match[4]))
    span = counter.last - counter.first
    print(f'bag_play process --rate {rate:g}: published {sent} msgs in {wall_s:.3f} s = '
          f'{sent / wall_s:,.0f} msg/s, {times:.1f}x real time; subscriber got '
          f'{counter.count}/{total} ({100 * counter.count / total:.1f} %) over {span:.3f} s '
          f'= {counter.count / span if span else 0:,.0f} msg/s, '
          f'{bag_s / span if span else 0:.1f}x real time')


def bench_in_process(bag: Path, rate: float, topics: dict[str, str], total: int) -> None:
    import rclpy
    from rov_bag_tools.bag_play import BagPlayer, PlayOptions
    from rov_bag_tools.bagio import BagReader
    node = rclpy.create_node('bench_replay_counter_in')
    counter = Counter(node, topics)
    stop, thread = spin_in_thread(node)
    with BagReader(bag) as reader:
        player = BagPlayer(reader, PlayOptions(rate=rate, wait_subscribers=1, progress=False))
        summary = player.play()
        player.destroy_node()
    time.sleep(0.5)
    stop.set()
    thread.join()
    node.destroy_node()
    print(f'BagPlayer in-process --rate {rate:g}: published {summary.total} msgs in '
          f'{summary.wall_seconds:.3f} s = {summary.total / summary.wall_seconds:,.0f} msg/s, '
          f'{summary.times_real_time:.1f}x real time; subscriber got {counter.count}/{total} '
          f'({100 * counter.count / total:.1f} %)')


def bench_read(bag: Path) -> None:
    """Open (which verifies every chunk) and iterate every message."""
    from rov_bag_tools.bagio import BagReader
    start = time.perf_counter()
    with BagReader(bag) as reader:
        count = sum(1 for _ in reader.messages())
        seconds = reader.duration_ns / 1e9
    wall = time.perf_counter() - start
    print(f'reading alone (open + iterate, no DDS): {count} msgs in {wall:.3f} s = '
          f'{count / wall:,.0f} msg/s, {seconds / wall:.0f}x real time')


def bench_read_rosbags(bag: Path) -> None:
    """Time the rosbags Reader alone, which bag_play used before it read the storage."""
    from rosbags.rosbag2 import Reader
    start = time.perf_counter()
    with Reader(bag) as reader:
        count = sum(1 for _ in reader.messages())
    wall = time.perf_counter() - start
    print(f'rosbags Reader alone (for comparison): {count} msgs in {wall:.3f} s = '
          f'{count / wall:,.0f} msg/s')


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--bag', type=Path, default=REPO / 'bags' / 'operator_session')
    parser.add_argument('--rates', type=float, nargs='+', default=[50.0, 100.0, 1000.0],
                        help='replay rate factors; large = as fast as possible')
    parser.add_argument('--repeats', type=int, default=1)
    args = parser.parse_args()

    import rclpy
    from rov_bag_tools.bagio import BagReader
    with BagReader(args.bag) as reader:
        topics = {name: info.msgtype for name, info in reader.topics.items()}
        total = reader.message_count
        bag_seconds = reader.duration_ns / 1e9
    print(f'bag {args.bag}: {total} messages on {len(topics)} topics over '
          f'{bag_seconds:.1f} s (goal: >= 50x real time)')
    bench_read(args.bag)
    bench_read_rosbags(args.bag)
    rclpy.init()
    try:
        for rate in args.rates:
            for _ in range(args.repeats):
                bench_process(args.bag, rate, topics, total, bag_seconds)
        for rate in args.rates:
            for _ in range(args.repeats):
                bench_in_process(args.bag, rate, topics, total)
    finally:
        rclpy.try_shutdown()


if __name__ == '__main__':
    main()
