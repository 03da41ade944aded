# SPDX-License-Identifier: Apache-2.0
"""Replay a rosbag2 bag (mcap or sqlite3) with its recorded timing, as raw CDR.

Like `ros2 bag play`: each topic is published with its recorded type and QoS, at the
recorded pace times --rate, optionally from --start-offset, looped, remapped, filtered,
with /clock for use_sim_time. Prints a summary; bad bags end with a named error (exit 2).

Exit status: 0 when every message of the played topics went out (or the only losses are
those of a damaged bag that --recover accepted, named with counts); 2 when nothing was
played (bad bag, bad options, no topic whose type is installed); 3 when it played but
not everything: topics skipped because their message type has no Python module here
(choose the others with --topics to accept that), or the storage failed mid-way.
"""
from __future__ import annotations

import argparse
from collections.abc import Sequence
from dataclasses import dataclass, field
import sys
import threading
import time

import rclpy
from rclpy.duration import Duration
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message
from rov_common.entry import exit_now, Tool, tool_main

from rov_bag_tools.bagio import (
    BagError,
    BagReader,
    import_message_type,
    Message,
    QosSpec,
    replay,
    split_ros_args,
)

# History depth of a replayed reliable volatile topic, at least (see BagPlayer).
RELIABLE_BURST = 1000
# --sim-clock: the player's progress (~/progress) goes out at most this often (clock ns).
PROGRESS_PERIOD_NS = 20_000_000
# --restamp keeps the spacing of these (a tracker's timestamps); see BagPlayer._restamp.
SPACED_TYPES = ('sensor_msgs/msg/Image', 'sensor_msgs/msg/CompressedImage')
# --restamp: messages with one header stamp received within this of each other in the bag
# are one frame's outputs (hand landmarks and head pose), and keep sharing a stamp.
FRAME_GROUP_NS = 5_000_000


@dataclass
class PlayOptions:
    """How to replay; the CLI flags of bag_play."""

    rate: float = 1.0
    start_offset: float = 0.0
    loop: bool = False
    remap: dict[str, str] = field(default_factory=dict)
    topics: list[str] | None = None
    clock_hz: float = 0.0
    wait_subscribers: int = 0
    # Per published topic, a subscriber count that overrides wait_subscribers.
    wait_for: dict[str, int] = field(default_factory=dict)
    wait_timeout: float = 30.0
    progress: bool = True
    # Make a replayed session look live to the nodes (see BagPlayer._restamp): camera
    # frames and paced topics keep their stamps' spacing, shifted by (clock at start - bag
    # start); every other stamped input is stamped when it enters the chain.
    restamp: bool = False
    # Paced topic -> the topic whose message carrying the same header stamp says that its
    # consumer took it (e.g. /image_raw -> /hand/landmarks). See BagPlayer._hold.
    pace: dict[str, str] = field(default_factory=dict)
    pace_timeout: float = 2.0
    # Pace by the node's clock under use_sim_time (the simulator's /clock in a --rate run)
    # instead of the wall clock: rate is then relative to that clock, and a restamped
    # session is stamped in it. The player spins its node on a thread to hear /clock.
    sim_clock: bool = False


@dataclass
class PlaySummary:
    """What a whole replay (all loops) published, and what it could not."""

    counts: dict[str, int] = field(default_factory=dict)
    bag_seconds: float = 0.0
    wall_seconds: float = 0.0
    loops: int = 0
    stopped: bool = False
    # topic -> (type, messages in the bag, why it was not played)
    skipped: dict[str, tuple[str, int, str]] = field(default_factory=dict)
    # topic -> messages the storage holds that the first pass did not publish
    shortfall: dict[str, int] = field(default_factory=dict)
    salvage: str = ''  # what --recover accepted as lost
    # Reliable topics whose subscribers had not acknowledged everything at the end.
    unacked: list[str] = field(default_factory=list)
    # --pace: seconds the replay was held for the consumers, how often, and how many
    # paced messages were never answered within --pace-timeout.
    # p50, p99, max (ms) of how late messages left against the schedule.
    lag_ms: tuple[float, float, float] | None = None
    held_seconds: float = 0.0
    holds: int = 0
    pace_timeouts: int = 0

    @property
    def complete(self) -> bool:
        """Whether every message of the chosen topics was published (none skipped)."""
        return not self.stopped and not self.shortfall and not any(
            count for _, count, _ in self.skipped.values())

    @property
    def total(self) -> int:
        return sum(self.counts.values())

    @property
    def times_real_time(self) -> float:
        return self.bag_seconds / self.wall_seconds if self.wall_seconds > 0 else 0.0

    def text(self) -> str:
        lines = [f'bag_play: published {self.total} messages, {self.bag_seconds:.2f} s of bag '
                 f'time in {self.wall_seconds:.2f} s ({self.times_real_time:.2f}x real time'
                 f', {self.loops} pass{"es" if self.loops != 1 else ""}'
                 f'{", stopped early" if self.stopped else ""})']
        lines += [f'  {topic}: {count}' for topic, count in sorted(self.counts.items())]
        if self.lag_ms is not None:
            lines.append('  late against the schedule: p50 {:.2f} ms, p99 {:.2f} ms, max '
                         '{:.2f} ms'.format(*self.lag_ms))
        for topic, (msgtype, count, why) in sorted(self.skipped.items()):
            lines.append(f'  {topic}: skipped {count} messages [{msgtype}]: {why}')
        for topic, count in sorted(self.shortfall.items()):
            lines.append(f'  {topic}: {count} messages of the storage were not published')
        if self.salvage:
            lines.append(f'  damaged bag, accepted with --recover: {self.salvage}')
        if self.unacked:
            lines.append('  not acknowledged by every reliable subscriber at the end: '
                         + ', '.join(self.unacked))
        if self.holds or self.pace_timeouts:
            lines.append(f'  paced: held {self.held_seconds:.2f} s in {self.holds} waits for '
                         f'the consumers, {self.pace_timeouts} messages unanswered within '
                         'the timeout')
        return '\n'.join(lines)


def _absolute(name: str) -> str:
    return name if name.startswith('/') else '/' + name


def publisher_qos(offered: Sequence[QosSpec]) -> QoSProfile:
    """Return a publisher QoS that repeats what the recorded publishers offered."""
    reliable = all(q.reliability == 'reliable' for q in offered) if offered else True
    latched = bool(offered) and all(q.durability == 'transient_local' for q in offered)
    depths = [q.depth for q in offered if q.history == 'keep_last' and q.depth > 0]
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST, depth=max(depths) if depths else 10,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=(DurabilityPolicy.TRANSIENT_LOCAL if latched
                    else DurabilityPolicy.VOLATILE))


def parse_remaps(items: Sequence[str]) -> dict[str, str]:
    """Turn ['from:=to', ...] into {'/from': 'to'} (bag topics are absolute)."""
    remap = {}
    for item in items:
        source, sep, target = item.partition(':=')
        if not sep or not source or not target:
            raise BagError(f'bad remap {item!r}: write it as from:=to')
        remap[_absolute(source)] = target
    return remap


def parse_pace(items: Sequence[str]) -> dict[str, str]:
    """Parse TOPIC=ANSWER items (a played topic and the topic its consumer answers on)."""
    pace = {}
    for item in items:
        topic, sep, answer = item.partition('=')
        if not sep or not topic or not answer:
            raise BagError(f'bad --pace {item!r}: write it as topic=answer, e.g. '
                           '/image_raw=/hand/landmarks')
        pace[_absolute(topic)] = _absolute(answer)
    return pace


def header_stamp_ns(data: bytes) -> int | None:
    """Return the header stamp of a serialised message that starts with std_msgs/Header.

    CDR: a 4-byte encapsulation (byte 1 odd: little endian), then int32 sec, uint32 nanosec.
    """
    if len(data) < 12:
        return None
    order = 'little' if data[1] & 1 else 'big'
    sec = int.from_bytes(data[4:8], order, signed=True)
    return sec * 10**9 + int.from_bytes(data[8:12], order)


def with_header_stamp(data: bytes, stamp_ns: int) -> bytes:
    """Return a serialised message that starts with std_msgs/Header, stamped stamp_ns."""
    order = 'little' if data[1] & 1 else 'big'
    sec, nanosec = divmod(stamp_ns, 10**9)
    return data[:4] + sec.to_bytes(4, order, signed=True) + nanosec.to_bytes(4, order) \
        + data[12:]


def parse_wait_for(items: Sequence[str]) -> dict[str, int]:
    """Parse TOPIC=N items (a published topic and its subscriber count to wait for)."""
    counts = {}
    for item in items:
        topic, sep, count = item.rpartition('=')
        if not sep or not topic or not count.isdigit():
            raise BagError(f'bad --wait-for {item!r}: write it as topic=count, e.g. /joy=2')
        counts[_absolute(topic)] = int(count)
    return counts


class BagPlayer(Node):
    """Publish a bag's messages; play() blocks, start() runs it on a thread."""

    def __init__(self, reader: BagReader, options: PlayOptions | None = None,
                 node_name: str = 'bag_play') -> None:
        opts = options or PlayOptions()
        overrides = [Parameter('use_sim_time', value=True)] if opts.sim_clock else []
        super().__init__(node_name, parameter_overrides=overrides)
        self.reader = reader
        self.options = opts
        self._clock_pace = None
        if opts.sim_clock:
            from rov_common.sim_clock import ClockPace
            from rov_common.spin import make_executor
            self._clock_pace = ClockPace(self.get_clock(), max_wait=0.01)
            # The player's waits spin its node (one thread: /clock is taken the moment it
            # arrives, never behind a publishing thread), on the EventsExecutor: the
            # SingleThreadedExecutor rebuilt its wait set in Python for every /clock message.
            self._executor = make_executor('events', self.context)
            self._executor.add_node(self)
            # The simulator holds its clock within a lead of this (rov_sim.pacing.ClockGate):
            # a stalled player stops simulated time instead of starving the chain.
            from rov_common.qos import EVENTS
            from std_msgs.msg import Header
            self._progress_pub = self.create_publisher(Header, '~/progress', EVENTS)
            self._progress_msg = Header()
            self._progress_ns = 0
        if opts.rate <= 0:
            raise BagError(f'--rate must be > 0, got {opts.rate}')
        if opts.start_offset < 0:
            raise BagError(f'--start-offset must be >= 0, got {opts.start_offset}')
        topics = reader.topics
        # Early bags store relative names ('chatter'); options name topics either way.
        by_name = {_absolute(t): t for t in topics}
        if opts.topics is not None:
            wanted = [_absolute(t) for t in opts.topics]
            absent = [t for t in wanted if t not in by_name]
            if absent:
                raise BagError(f'topics not in the bag: {", ".join(absent)} (it holds '
                               f'{", ".join(sorted(topics)) or "nothing"})')
            self.topics = [by_name[t] for t in wanted]
        else:
            self.topics = sorted(topics)
        self._bag_pubs = {}
        # Reliable topics: [published since all were acknowledged, history depth].
        self._unacked: dict[str, list[int]] = {}
        self._header_types = {}
        self._spaced: set[str] = set()
        # Header-stamped topics whose header is the first field: restamped in the CDR bytes.
        self._header_first: set[str] = set()
        # --restamp: recorded header stamp -> (bag receive ns, the stamp it was given).
        self._entered: dict[int, tuple[int, int]] = {}
        self._stamp_offset_ns: int | None = 0
        self._origin_ns = 0
        self._pass_start: float | None = None
        self._lag_ms: list[float] = []
        # topic -> (type, count, reason): types without an importable Python class are
        # not published (rclpy publishes raw CDR only through the type's own support).
        self.skipped: dict[str, tuple[str, int, str]] = {}
        for name in self.topics:
            info = topics[name]
            try:
                cls = import_message_type(info.msgtype)
            except BagError:
                self.skipped[name] = (info.msgtype, info.count, _why_not(reader, info.msgtype))
                continue
            target = opts.remap.get(_absolute(name), name)
            qos = publisher_qos(info.qos)
            if (qos.reliability == ReliabilityPolicy.RELIABLE
                    and qos.durability == DurabilityPolicy.VOLATILE):
                # The writer's history is what a reliable reader's lost samples are
                # resent from: a burst deeper than it loses them (a dense bag, a high
                # rate). For a volatile topic a deeper history changes nothing else.
                qos.depth = max(qos.depth, RELIABLE_BURST)
            self._bag_pubs[name] = self.create_publisher(cls, target, qos)
            if qos.reliability == ReliabilityPolicy.RELIABLE:
                self._unacked[name] = [0, qos.depth]
            fields = cls.get_fields_and_field_types()
            if fields.get('header') == 'std_msgs/Header':
                self._header_types[name] = cls
                if next(iter(fields)) == 'header':
                    self._header_first.add(name)
                if info.msgtype in SPACED_TYPES or _absolute(name) in opts.pace:
                    self._spaced.add(name)
        if not any(topics[t].count for t in self._bag_pubs) and any(
                count for _, count, _ in self.skipped.values()):
            raise BagError('no topic can be played: ' + '; '.join(
                f'{topic} [{msgtype}] {count} messages skipped: {why}'
                for topic, (msgtype, count, why) in sorted(self.skipped.items())))
        self.topics = [t for t in self.topics if t in self._bag_pubs]
        self._clock_pub = None
        if opts.clock_hz > 0:
            from rosgraph_msgs.msg import Clock
            self._clock_pub = self.create_publisher(Clock, '/clock', 10)
            self._clock_cls = Clock
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.summary: PlaySummary | None = None
        self.published = 0
        self.error: BagError | None = None
        not_paceable = [t for t in opts.pace if t not in by_name
                        or by_name[t] not in self._header_types]
        if not_paceable:
            raise BagError(f'--pace: {", ".join(not_paceable)} is not a played topic whose '
                           'messages carry a std_msgs/Header')
        self._pace = {by_name[t]: answer for t, answer in opts.pace.items()}
        self._pacer: _Pacer | None = None
        self._now = self._clock_pace.now if self._clock_pace else time.monotonic
        # Seconds the replay was held for its consumers: replay() runs on a clock that
        # stops meanwhile, so the rest of the bag keeps its spacing after a hold.
        self._held = 0.0
        self._holds = 0
        self._pace_timeouts = 0

    # -- helpers --------------------------------------------------------------------------
    def stop(self) -> None:
        """Ask a running play() to stop at the next message."""
        self._stop.set()

    def _wait(self, seconds: float) -> bool:
        if self._clock_pace is not None:
            if self._stop.is_set() or not self.context.ok():
                return True
            # replay() waits only when everything due by the clock has gone out.
            self._report_progress(self.get_clock().now().nanoseconds)
            self._executor.spin_once(timeout_sec=self._clock_pace.wall(seconds))
            return self._stop.is_set() or not self.context.ok()
        return self._stop.wait(min(seconds, 0.2)) or not self.context.ok()

    def _replay_clock(self) -> float:
        now = self._now() - self._held
        if self._pass_start is None:
            self._pass_start = now
        if self._stamp_offset_ns is None:
            # replay() takes its start from its first call: the restamped stamps start at
            # that very moment. Taken before the progress bar was set up (tqdm's import
            # alone), they were 35 ms older than the schedule at load 10, and every
            # stamp-based latency downstream was that much too long.
            self._stamp_offset_ns = self.get_clock().now().nanoseconds - self._origin_ns
            if self._clock_pace is not None:
                # From the schedule's start: its first messages (the first chunk read, the
                # first of each type serialised) must not find the clock gone on.
                self._progress_ns = 0
                self._report_progress(self._stamp_offset_ns + self._origin_ns)
        return now

    def _hold(self, topic: str) -> None:
        """Wait until the consumer answered the topic's previous message (--pace).

        The replay's clock stops meanwhile: everything after it goes out that much later,
        so a consumer slower than the bag's rate takes every message instead of the newest
        of several. Header stamps keep the bag's spacing (restamped or not): stamp-based
        latencies then include the time held, which the summary reports.
        """
        if self._pacer is None:
            return
        start = self._now()
        answered = self._pacer.wait(topic, self.options.pace_timeout, self._stop)
        waited = self._now() - start
        if answered is None:
            return
        self._held += waited
        self._holds += waited > 0.0005
        self._pace_timeouts += not answered

    def _report_progress(self, stamp_ns: int | None) -> None:
        """Say up to which clock time everything due was sent (None: the replay ended).

        At most every PROGRESS_PERIOD of the clock: the simulator's lead is several times
        that, so it never waits for a report that was only skipped.
        """
        msg = self._progress_msg
        if stamp_ns is None:
            msg.frame_id = 'end'
        elif stamp_ns <= 0 or stamp_ns - self._progress_ns < PROGRESS_PERIOD_NS:
            return  # no clock yet, or said a moment ago
        else:
            self._progress_ns = stamp_ns
            msg.stamp.sec, msg.stamp.nanosec = divmod(stamp_ns, 10**9)
        try:
            self._progress_pub.publish(msg)
        except Exception:  # noqa: BLE001 - the context is shutting down (Ctrl-C)
            pass

    def _wall_wait(self, seconds: float) -> bool:
        """Wait `seconds` of the wall clock (discovery does not run on simulated time)."""
        if self._clock_pace is None:
            return self._wait(seconds)
        end = time.monotonic() + seconds
        while (left := end - time.monotonic()) > 0:
            if self._stop.is_set() or not self.context.ok():
                return True
            # Nothing is due before the schedule starts: the clock may go on, and a clock
            # source that waits for the player knows it before the first message.
            self._report_progress(self.get_clock().now().nanoseconds)
            self._executor.spin_once(timeout_sec=min(left, 0.05))
        return self._stop.is_set() or not self.context.ok()

    def _wait_for_clock(self) -> None:
        deadline = time.monotonic() + self.options.wait_timeout
        while not self._clock_pace.started():
            if time.monotonic() > deadline:
                raise BagError(f'no /clock within {self.options.wait_timeout:g} s '
                               '(--sim-clock needs a clock source: the simulator)')
            if self._wall_wait(0.05):
                return

    def _publish(self, msg: Message) -> None:
        if msg.topic in self._pace:
            self._hold(msg.topic)
        self.published += 1
        if self._pass_start is not None:
            # How late this message leaves against the schedule (the time held excluded):
            # with --restamp, stamp-based latencies downstream count it.
            due = self._pass_start + (msg.stamp_ns - self._origin_ns) / self.options.rate / 1e9
            self._lag_ms.append((self._replay_clock() - due) * 1e3)
        pub = self._bag_pubs[msg.topic]
        unacked = self._unacked.get(msg.topic)
        if unacked is not None:
            # A keep-last writer drops its oldest sample when its history is full, acked
            # or not: a burst longer than the history on a reliable topic would lose
            # messages. Once `depth` went out since the last check, wait for the
            # acknowledgements; a reader that is gone holds the replay 1 s at most.
            if unacked[0] >= unacked[1]:
                pub.wait_for_all_acked(Duration(seconds=1.0))
                unacked[0] = 0
            unacked[0] += 1
        cls = self._header_types.get(msg.topic) if self.options.restamp else None
        if cls is None:
            if self._pacer is not None and msg.topic in self._pace:
                self._pacer.expect(msg.topic, header_stamp_ns(msg.data))
            pub.publish(msg.data)
            return
        recorded = header_stamp_ns(msg.data) if msg.topic in self._header_first else None
        if recorded is not None:
            # The stamp is written into the bytes: decoding and encoding a message (21
            # poses, a camera frame) took longer than publishing it, and one frame's
            # landmarks and head pose left that much apart.
            ns = self._restamp(msg, recorded)
            data: object = with_header_stamp(msg.data, ns)
        else:
            data = deserialize_message(msg.data, cls)
            stamp = data.header.stamp
            ns = self._restamp(msg, stamp.sec * 10**9 + stamp.nanosec)
            stamp.sec, stamp.nanosec = divmod(ns, 10**9)
        if self._pacer is not None and msg.topic in self._pace:
            self._pacer.expect(msg.topic, ns)
        pub.publish(data)

    def _restamp(self, msg: Message, recorded_ns: int) -> int:
        """Return the header stamp a message is published with under --restamp.

        Camera frames (and paced topics) keep the bag's spacing exactly, shifted to start
        with the schedule: a tracker (MediaPipe's video mode) takes their stamps as its
        timestamps, and a pace hold must not change them. Every other stamped input
        (landmarks, head pose, joy) stands for a node upstream of the chain and is stamped
        with the clock when it is published, the moment it enters the chain: a
        landmark-level session recorded its inputs some time after their camera stamps
        (20 ms, the perception it stood for, in the bundled session), and the player can
        be late against its schedule (its summary says how late); neither is the chain's.
        One frame's outputs (the same recorded stamp, received together) share a stamp.
        """
        if msg.topic in self._spaced:
            return recorded_ns + self._stamp_offset_ns
        entered = self._entered.get(recorded_ns)
        if entered is not None and abs(msg.stamp_ns - entered[0]) <= FRAME_GROUP_NS:
            return entered[1]
        ns = self.get_clock().now().nanoseconds
        if len(self._entered) > 64:  # only the last frame or two can still be shared
            self._entered = {k: v for k, v in self._entered.items()
                             if abs(msg.stamp_ns - v[0]) <= FRAME_GROUP_NS}
        self._entered[recorded_ns] = (msg.stamp_ns, ns)
        return ns

    def _publish_clock(self, stamp_ns: int) -> None:
        clock = self._clock_cls()
        clock.clock.sec, clock.clock.nanosec = divmod(int(stamp_ns), 10**9)
        self._clock_pub.publish(clock)

    def wait_for_subscribers(self) -> None:
        """Block until every publisher has its subscriptions (wait_for, wait_subscribers)."""
        opts = self.options
        need = {pub.topic_name: opts.wait_for.get(pub.topic_name, opts.wait_subscribers)
                for pub in self._bag_pubs.values()}
        if not any(need.values()):
            return
        deadline = time.monotonic() + opts.wait_timeout
        while True:
            seen = {pub.topic_name: pub.get_subscription_count()
                    for pub in self._bag_pubs.values()}
            short = [f'{topic} ({count} of {need[topic]})' for topic, count in seen.items()
                     if count < need[topic]]
            if not short:
                # Our publisher has seen them; give their side of discovery a moment too.
                self._wall_wait(0.2)
                return
            if time.monotonic() > deadline:
                raise BagError(f'waited {opts.wait_timeout:g} s for the subscribers of: '
                               f'{", ".join(short)}')
            if self._wall_wait(0.05):
                return

    # -- playing --------------------------------------------------------------------------
    def play(self) -> PlaySummary:
        """Replay the bag (all loops) and return what was published."""
        opts = self.options
        reader = self.reader
        promised = sum(reader.topics[t].count for t in self.topics)
        if reader.duration_ns and opts.start_offset * 1e9 > reader.duration_ns:
            raise BagError(f'--start-offset {opts.start_offset:g} s is past the end of the bag '
                           f'({reader.duration_ns / 1e9:.3f} s long)')
        self.wait_for_subscribers()
        if self._pace and self._pacer is None:
            self._pacer = _Pacer(self, self._pace, opts.wait_timeout)
        if self._clock_pace is not None:
            self._wait_for_clock()
        origin = reader.start_ns + int(opts.start_offset * 1e9)
        self._origin_ns = origin
        self._stamp_offset_ns = None   # set when the replay's schedule starts
        summary = PlaySummary(skipped=dict(self.skipped))
        if reader.recovered and (reader.problems or reader.lost):
            summary.salvage = f'{sum(reader.lost.values())} messages lost' if reader.lost \
                else 'the loss is not known'
        span = max(reader.end_ns - origin, 0) / 1e9
        bar = None
        if opts.progress:
            from tqdm import tqdm
            bar = tqdm(total=round(span, 2), unit='s', file=sys.stderr, mininterval=0.5,
                       desc='bag_play', bar_format='{l_bar}{bar}| {n:.1f}/{total:.1f} s '
                       '[{elapsed}<{remaining}]')
        started = time.monotonic()
        try:
            while True:
                progress = _Progress(bar, origin)
                self._pass_start = None
                self._entered.clear()   # a loop's stamps repeat the last pass's
                stats = replay(reader.messages(self.topics, start_ns=origin), self._publish,
                               origin, opts.rate,
                               clock_period=1.0 / opts.clock_hz if opts.clock_hz > 0 else 0.0,
                               publish_clock=self._publish_clock if self._clock_pub else None,
                               wait=self._wait, now=self._replay_clock,
                               on_progress=progress if bar is not None else None)
                summary.loops += 1
                if summary.loops == 1 and not stats.stopped and opts.start_offset == 0:
                    # The last guard against a silent loss: the pass published what the
                    # storage counted.
                    summary.shortfall = {
                        t: reader.topics[t].count - stats.counts.get(t, 0)
                        for t in self.topics
                        if stats.counts.get(t, 0) < reader.topics[t].count}
                summary.bag_seconds += stats.bag_seconds
                for topic, count in stats.counts.items():
                    summary.counts[topic] = summary.counts.get(topic, 0) + count
                if stats.stopped:
                    summary.stopped = True
                    break
                if stats.total == 0 and promised:
                    raise BagError(f'bag {reader.path} promises {promised} messages on '
                                   f'{", ".join(self.topics)} but none could be read '
                                   'from its storage')
                if not opts.loop or stats.total == 0:
                    break
                if bar is not None:
                    bar.reset()
        finally:
            if self._clock_pace is not None:
                self._report_progress(None)  # the clock need not wait for the player now
            if bar is not None:
                bar.n = bar.total if not summary.stopped else bar.n
                bar.close()
        summary.wall_seconds = time.monotonic() - started
        summary.held_seconds, summary.holds = self._held, self._holds
        summary.pace_timeouts = self._pace_timeouts
        if self._lag_ms:
            lag = sorted(self._lag_ms)
            summary.lag_ms = (lag[len(lag) // 2], lag[min(len(lag) - 1, round(0.99 * len(lag)))],
                              lag[-1])
        self.summary = summary
        summary.unacked = self.wait_for_acks()
        return summary

    def wait_for_acks(self, timeout: float = 10.0) -> list[str]:
        """Wait until reliable subscribers acknowledged everything (so exiting loses none).

        A loaded subscriber may still be taking a burst when the bag ends; the samples it
        has not acknowledged die with the publisher. Returns the topics still not
        acknowledged after `timeout` s (a subscriber that hangs, or went away).
        """
        deadline = time.monotonic() + timeout
        late = []
        for pub in self._bag_pubs.values():
            left = max(0.0, deadline - time.monotonic())
            if not pub.wait_for_all_acked(Duration(seconds=left)):
                late.append(pub.topic_name)
        return late

    def destroy_node(self) -> None:
        if self._pacer is not None:
            self._pacer.close()
            self._pacer = None
        if self._clock_pace is not None:
            self._executor.remove_node(self)
        super().destroy_node()

    def start(self) -> threading.Thread:
        """Play on a background thread (for in-process use); join it or call stop()."""
        def run() -> None:
            try:
                self.play()
            except BagError as err:
                self.error = err
        self._thread = threading.Thread(target=run, name='bag_play', daemon=True)
        self._thread.start()
        return self._thread


def _why_not(reader: BagReader, msgtype: str) -> str:
    pkg = msgtype.split('/')[0]
    store, _ = reader.typestore()
    where = ('its definition is known (bag_info --decode reads it)'
             if msgtype in store.fielddefs else 'and the bag carries no definition of it')
    return f'no Python module {pkg} is installed to publish it; {where}'


class _Pacer:
    """The answers of --pace: a node of its own, spun on its own thread.

    Its subscriptions take the answer topics raw and keep the header stamps seen; the
    player's thread waits on them. Separate from the player node so that a caller who
    spins the player (BagPlayer.start() in a process of its own) is not disturbed.
    """

    def __init__(self, player: BagPlayer, pace: dict[str, str], timeout: float) -> None:
        from rov_common.spin import make_executor
        self.pace = pace
        self.node = Node(f'{player.get_name()}_pace', context=player.context)
        self.executor = make_executor('events', player.context)
        self.executor.add_node(self.node)
        self._seen: dict[str, set[int]] = {answer: set() for answer in pace.values()}
        self._expected: dict[str, int | None] = {}
        self._cond = threading.Condition()
        self._closed = threading.Event()
        self._thread = threading.Thread(target=self._spin, name='bag_play_pace', daemon=True)
        self._thread.start()
        # Best effort depth 100: matches reliable and best-effort answers alike.
        qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.BEST_EFFORT)
        deadline = time.monotonic() + timeout
        subs = []
        for answer in self._seen:
            msgtype = self._discover(answer, deadline)
            subs.append(self.node.create_subscription(
                import_message_type(msgtype), answer,
                lambda data, a=answer: self._answer(a, data), qos, raw=True))
        # A subscription that has not matched its publisher yet would miss the first answer.
        while any(sub.get_publisher_count() == 0 for sub in subs):
            if time.monotonic() > deadline:
                raise BagError('--pace: no publisher of ' + ', '.join(
                    sub.topic_name for sub in subs if sub.get_publisher_count() == 0))
            time.sleep(0.02)

    def _discover(self, topic: str, deadline: float) -> str:
        while True:
            types = dict(self.node.get_topic_names_and_types())
            if types.get(topic):
                return types[topic][0]
            if time.monotonic() > deadline:
                raise BagError(f'--pace: nothing publishes {topic} (waited for its publisher)')
            time.sleep(0.05)

    def _spin(self) -> None:
        while not self._closed.is_set() and self.node.context.ok():
            try:
                self.executor.spin_once(timeout_sec=0.05)
            except ExternalShutdownException:
                return

    def _answer(self, topic: str, data: bytes) -> None:
        stamp = header_stamp_ns(data)
        with self._cond:
            seen = self._seen[topic]
            seen.add(stamp)
            if len(seen) > 1000:  # only the newest few matter
                seen.difference_update(sorted(seen)[:500])
            self._cond.notify_all()

    def expect(self, topic: str, stamp_ns: int | None) -> None:
        """Note the stamp of the paced message just published."""
        self._expected[topic] = stamp_ns

    def wait(self, topic: str, timeout: float, stop: threading.Event) -> bool | None:
        """Wait for the answer to the topic's previous message.

        Returns None when there was no previous message, True when it was answered, False
        when `timeout` passed (the message or its answer was lost) or the player stops.
        """
        stamp = self._expected.get(topic)
        if stamp is None:
            return None
        seen = self._seen[self.pace[topic]]
        deadline = time.monotonic() + timeout
        with self._cond:
            while stamp not in seen:
                left = deadline - time.monotonic()
                if left <= 0 or stop.is_set():
                    return False
                self._cond.wait(min(left, 0.1))
        return True

    def close(self) -> None:
        self._closed.set()
        self._thread.join(1.0)
        self.executor.shutdown(timeout_sec=0.5)
        self.node.destroy_node()


class _Progress:
    """Advance a tqdm bar in bag seconds, updating it at most every 0.1 s of bag time."""

    def __init__(self, bar, origin_ns: int) -> None:
        self.bar = bar
        self.origin_ns = origin_ns
        self.shown = 0.0

    def __call__(self, stamp_ns: int) -> None:
        seconds = (stamp_ns - self.origin_ns) / 1e9
        if seconds - self.shown >= 0.1:
            self.bar.update(round(seconds - self.shown, 2))
            self.shown += round(seconds - self.shown, 2)


def parse_args(argv: Sequence[str]) -> argparse.Namespace:
    parser = argparse.ArgumentParser(
        prog='bag_play', description='Replay a rosbag2 bag (mcap or sqlite3) as raw CDR.')
    parser.add_argument('bag', help='bag folder (or a bare .mcap / .db3 file)')
    parser.add_argument('-r', '--rate', type=float, default=1.0,
                        help='speed factor over recorded time (default 1.0; large = as '
                        'fast as possible)')
    parser.add_argument('--start-offset', type=float, default=0.0, metavar='S',
                        help='skip the first S seconds of the bag (default 0)')
    parser.add_argument('-l', '--loop', action='store_true', help='replay until stopped')
    parser.add_argument('--remap', nargs='+', default=[], metavar='FROM:=TO',
                        help='publish bag topic FROM on TO')
    parser.add_argument('--topics', nargs='+', default=None, help='replay only these topics')
    parser.add_argument('--clock', type=float, nargs='?', const=40.0, default=0.0,
                        metavar='HZ', help='publish /clock at HZ (40 when given '
                        'without a value) for use_sim_time nodes')
    parser.add_argument('--wait-subscribers', type=int, default=0, metavar='N',
                        help='before playing, wait until every topic has N subscribers')
    parser.add_argument('--wait-for', nargs='+', default=[], metavar='TOPIC=N',
                        help='before playing, wait until TOPIC (as published, after '
                        'remapping) has N subscribers; overrides --wait-subscribers there')
    parser.add_argument('--wait-timeout', type=float, default=30.0, metavar='S',
                        help='how long --wait-subscribers waits before failing (default 30)')
    parser.add_argument('--exit-on-end', action=argparse.BooleanOptionalAction, default=True,
                        help='exit when the bag ends (default); --no-exit-on-end keeps the '
                        'node (and its publishers) alive until Ctrl-C')
    parser.add_argument('--recover', action='store_true',
                        help='play what a truncated or damaged bag still holds, accepting '
                        'the loss (named with counts); without it such a bag is refused')
    parser.add_argument('--progress', action=argparse.BooleanOptionalAction, default=True,
                        help='show a progress bar on stderr (default on)')
    parser.add_argument('--pace', nargs='+', default=[], metavar='TOPIC=ANSWER',
                        help='publish the next TOPIC message only once its consumer '
                        'answered the previous one: a message on ANSWER with the same '
                        'header stamp (e.g. /image_raw=/hand/landmarks). The whole replay '
                        'waits meanwhile, so a slow consumer takes every message')
    parser.add_argument('--pace-timeout', type=float, default=2.0, metavar='S',
                        help='longest wait for one answer of --pace (default 2): a lost '
                        'message or answer holds the replay that long, and is counted')
    parser.add_argument('--sim-clock', action='store_true',
                        help='pace (and --restamp) by /clock, as a use_sim_time node: the '
                        "bag's seconds are the clock's, --rate is relative to it; "
                        '~/progress (std_msgs/Header) says up to which clock time everything '
                        "due went out, frame_id 'end' at the end (a clock source may wait "
                        'for it)')
    parser.add_argument('--restamp', action='store_true',
                        help='make the session look live: camera frames (and --pace '
                        'topics) are stamped from the clock at the start of playing, their '
                        'spacing kept; other stamped messages with the clock when they are '
                        "published, so stamp-based latencies are the chain's own")
    args = parser.parse_args(argv)
    if args.rate <= 0:
        parser.error('--rate must be > 0')
    if args.start_offset < 0:
        parser.error('--start-offset must be >= 0')
    if args.pace_timeout <= 0:
        parser.error('--pace-timeout must be > 0')
    if args.clock < 0 or args.wait_subscribers < 0 or args.wait_timeout <= 0:
        parser.error('--clock and --wait-subscribers must be >= 0, --wait-timeout > 0')
    return args


def main(args: list[str] | None = None) -> int:
    argv, ros_argv = split_ros_args(sys.argv if args is None else args)
    cli = parse_args(argv)
    try:
        options = PlayOptions(rate=cli.rate, start_offset=cli.start_offset, loop=cli.loop,
                              remap=parse_remaps(cli.remap), topics=cli.topics,
                              clock_hz=cli.clock, wait_subscribers=cli.wait_subscribers,
                              wait_for=parse_wait_for(cli.wait_for),
                              wait_timeout=cli.wait_timeout, progress=cli.progress,
                              restamp=cli.restamp, pace=parse_pace(cli.pace),
                              pace_timeout=cli.pace_timeout, sim_clock=cli.sim_clock)
        reader = BagReader(cli.bag, recover=cli.recover)
    except BagError as err:
        print(f'bag_play: error: {err}', file=sys.stderr)
        return 2
    if reader.recovered:
        print(f'bag_play: warning: {reader.recovered}', file=sys.stderr)
    for note in reader.notes:
        print(f'bag_play: note: {note}', file=sys.stderr)
    with reader:
        code = tool_main(lambda tool: play(tool, reader, options, cli.exit_on_end), ros_argv)
    if args is None:  # the program itself: the bag is closed, the rest is teardown
        exit_now(code)
    return code


def play(tool: Tool, reader: BagReader, options: PlayOptions, exit_on_end: bool) -> int:
    """Play the bag once (or --loop) until its end or a stop; return the exit code."""
    node = None
    try:
        node = tool.add(BagPlayer(reader, options))
        tool.on_stop(node.stop)  # nothing more goes out after the signal
        for topic, (msgtype, count, why) in sorted(node.skipped.items()):
            if count:
                print(f'bag_play: warning: skipping {topic} [{msgtype}], {count} messages: '
                      f'{why}', file=sys.stderr)
        summary = node.play()
        print(summary.text(), flush=True)
        code = 0
        if not summary.complete and not summary.stopped:
            missing = sum(c for _, c, _ in summary.skipped.values()) + sum(
                summary.shortfall.values())
            print(f'bag_play: incomplete: {missing} messages of the bag were not published '
                  '(listed above)', file=sys.stderr)
            code = 3
        if not exit_on_end:
            try:
                rclpy.spin(node)
            except ExternalShutdownException:  # the stop: still the code of the play
                pass
        return code
    except BagError as err:
        published = node.published if node is not None else 0
        print(f'bag_play: error: {err}' + (f' (after publishing {published} messages)'
                                           if published else ''), file=sys.stderr)
        return 3 if published else 2


if __name__ == '__main__':
    sys.exit(main())
