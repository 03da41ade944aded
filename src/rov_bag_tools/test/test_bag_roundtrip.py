# SPDX-License-Identifier: Apache-2.0
"""bag_record and bag_play as real processes against real publishers and subscribers."""
from pathlib import Path
import re
import signal
import time
import uuid

import pytest
import rclpy
from rclpy.qos import qos_profile_sensor_data, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message, serialize_message
from rosgraph_msgs.msg import Clock
from rov_bag_tools.bagio import BagReader, BagWriter, RELIABLE_QOS
from sensor_msgs.msg import Joy
from std_msgs.msg import String

pytestmark = pytest.mark.e2e

# Reliable delivery still keeps only `depth` samples the executor has not taken: a
# replay at --rate 20 bursts 20 messages in 50 ms, and a depth of 10 once lost eight
# of them while this process was busy. The probe keeps room for every burst.
RELIABLE = QoSProfile(depth=200, reliability=ReliabilityPolicy.RELIABLE)
# Best effort like sensor data, with room for a burst while the test's executor catches up.
BEST_EFFORT_DEEP = QoSProfile(depth=200, reliability=ReliabilityPolicy.BEST_EFFORT)


def log(proc) -> str:
    """Return a process's output, also after stop() closed its log."""
    return proc.log_path.read_text(errors='replace')


def fresh_namespace(prefix: str) -> str:
    """Return a namespace no earlier test used.

    A recorder killed with SIGKILL leaves its DDS endpoints behind until their lease
    expires; on a reused topic name a publisher would count that ghost as the new
    recorder's subscription and start before the recorder listens.
    """
    return f'/{prefix}_{uuid.uuid4().hex[:8]}'


def wait_for(predicate, timeout: float, node=None) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        if node is not None:
            rclpy.spin_once(node, timeout_sec=0.02)
        else:
            time.sleep(0.02)
    return predicate()


class Collector:
    """Raw subscriptions that keep (topic, bytes, arrival monotonic time)."""

    def __init__(self, node, topics: dict[str, tuple[type, QoSProfile]]) -> None:
        self.got: list[tuple[str, bytes, float]] = []
        self.subs = [node.create_subscription(
            cls, topic, lambda data, t=topic: self.got.append((t, data, time.monotonic())),
            qos, raw=True) for topic, (cls, qos) in topics.items()]

    def of(self, topic: str) -> list[bytes]:
        return [data for t, data, _ in self.got if t == topic]

    def strings(self, topic: str) -> list[str]:
        return [deserialize_message(data, String).data for data in self.of(topic)]


def record_session(node, ros_process, out: Path, storage: str, chat: str, joy: str,
                   count: int = 30, period: float = 0.05):
    """Publish `count` messages on two topics while bag_record records them."""
    chat_pub = node.create_publisher(String, chat, RELIABLE)
    joy_pub = node.create_publisher(Joy, joy, qos_profile_sensor_data)
    rec = ros_process('rov_bag_tools', 'bag_record', chat, joy, '-o', str(out), '-s', storage,
                      '--discovery-period', '0.2')
    assert wait_for(lambda: chat_pub.get_subscription_count() >= 1
                    and joy_pub.get_subscription_count() >= 1, 30.0, node), log(rec)
    time.sleep(0.5)  # the recorder's side of discovery
    # What went out, decoded: DDS pads the CDR payload, so bytes are compared bag to replay.
    sent = {chat: [], joy: []}
    start = time.monotonic()
    for i in range(count):
        msg = String(data=f'message {i}')
        chat_pub.publish(msg)
        sent[chat].append(msg)
        jmsg = Joy(axes=[float(i), -0.5], buttons=[i % 2, 1])
        joy_pub.publish(jmsg)
        sent[joy].append(jmsg)
        time.sleep(max(0.0, start + (i + 1) * period - time.monotonic()))
    return rec, sent


@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
def test_record_then_replay_at_rate_1_and_10(rclpy_init, ros_process, tmp_path, storage,
                                              quick_acks):
    node = rclpy.create_node(f'roundtrip_{storage}')
    ns = fresh_namespace(f'rt_{storage}')
    chat, joy = f'{ns}/chat', f'{ns}/joy'
    out = tmp_path / 'bag'
    rec, sent = record_session(node, ros_process, out, storage, chat, joy)
    time.sleep(0.5)
    assert rec.stop() == 0, log(rec)
    assert 'wrote 60 messages' in log(rec)
    assert (out / 'metadata.yaml').exists()

    with BagReader(out) as reader:
        assert reader.topics[chat].msgtype == 'std_msgs/msg/String'
        assert reader.topics[joy].msgtype == 'sensor_msgs/msg/Joy'
        assert reader.topics[chat].qos[0].reliability == 'reliable'
        assert reader.topics[joy].qos[0].reliability == 'best_effort'
        recorded = {t: [m.data for m in reader.messages([t])] for t in (chat, joy)}
        span = reader.duration_ns / 1e9
    assert [deserialize_message(d, String) for d in recorded[chat]] == sent[chat]
    assert [deserialize_message(d, Joy) for d in recorded[joy]] == sent[joy]
    assert span == pytest.approx(29 * 0.05, abs=0.3)

    collector = Collector(node, {chat: (String, RELIABLE),
                                 joy: (Joy, BEST_EFFORT_DEEP)})
    spans = {}
    for rate in (1.0, 10.0):
        collector.got.clear()
        play = ros_process('rov_bag_tools', 'bag_play', str(out), '--rate', str(rate),
                           '--wait-subscribers', '1', '--no-progress', env=quick_acks)
        assert wait_for(lambda p=play: not p.alive(), 60.0, node), log(play)
        # Take what is still queued in this process's executor.
        wait_for(lambda: len(collector.got) >= 60, 5.0, node)
        assert play.stop() == 0, log(play)
        assert 'published 60 messages' in log(play)
        # Count, per-topic order and every byte survive the round trip.
        assert collector.of(chat) == recorded[chat]
        assert collector.of(joy) == recorded[joy]
        arrivals = [t for _, _, t in collector.got]
        spans[rate] = max(arrivals) - min(arrivals)
    assert spans[1.0] == pytest.approx(span, abs=0.35)
    assert spans[10.0] < spans[1.0] / 3
    assert spans[10.0] == pytest.approx(span / 10, abs=0.3)


@pytest.fixture
def feature_bag(tmp_path) -> Path:
    """2 s of /feat/a at 10 Hz (payload 'a<i>')."""
    out = tmp_path / 'feature'
    with BagWriter(out) as writer:
        writer.add_topic('/feat/a', 'std_msgs/msg/String', [RELIABLE_QOS])
        writer.add_topic('/feat/b', 'std_msgs/msg/String', [RELIABLE_QOS])
        for i in range(20):
            stamp = 1_700_000_000 * 10**9 + i * 10**8
            writer.write('/feat/a', stamp, serialize_message(String(data=f'a{i}')))
            writer.write('/feat/b', stamp, serialize_message(String(data=f'b{i}')))
    return out


def test_remap_topics_filter_and_start_offset(rclpy_init, ros_process, feature_bag,
                                              quick_acks):
    node = rclpy.create_node('features')
    collector = Collector(node, {'/feat/moved': (String, RELIABLE),
                                 '/feat/b': (String, RELIABLE)})
    play = ros_process('rov_bag_tools', 'bag_play', str(feature_bag),
                       '--remap', 'feat/a:=/feat/moved',
                       '--topics', '/feat/a', '--start-offset', '1.0', '--rate', '4',
                       '--wait-subscribers', '1', '--no-progress', env=quick_acks)
    assert wait_for(lambda: not play.alive(), 60.0, node), log(play)
    wait_for(lambda: len(collector.got) >= 10, 5.0, node)
    wait_for(lambda: False, 0.3, node)  # and nothing from /feat/b arrives late
    assert play.stop() == 0, log(play)
    assert collector.strings('/feat/moved') == [f'a{i}' for i in range(10, 20)]
    assert collector.of('/feat/b') == []  # filtered out


def test_loop_and_clock(rclpy_init, ros_process, feature_bag):
    node = rclpy.create_node('loop_clock')
    collector = Collector(node, {'/feat/a': (String, RELIABLE)})
    clocks = []
    node.create_subscription(Clock, '/clock', lambda m: clocks.append(
        m.clock.sec * 10**9 + m.clock.nanosec), 10)
    play = ros_process('rov_bag_tools', 'bag_play', str(feature_bag), '--loop', '--rate', '5',
                       '--clock', '50', '--topics', '/feat/a', '--wait-subscribers', '1',
                       '--no-progress')
    assert wait_for(lambda: len(collector.of('/feat/a')) >= 45, 60.0, node), log(play)
    assert play.alive()
    play.stop()
    got = collector.strings('/feat/a')
    assert got[:45] == [f'a{i % 20}' for i in range(45)]  # it came round, twice
    start = 1_700_000_000 * 10**9
    assert clocks and all(start <= c <= start + 19 * 10**8 for c in clocks)
    assert len(set(clocks)) > 10


@pytest.mark.parametrize(('storage', 'sig'), [('mcap', signal.SIGKILL),
                                              ('sqlite3', signal.SIGKILL),
                                              ('mcap', signal.SIGTERM)])
def test_killed_recorder_leaves_readable_data(rclpy_init, ros_process, tmp_path, storage, sig,
                                              quick_acks):
    node = rclpy.create_node(f'killed_{storage}_{sig.name}')
    ns = fresh_namespace(f'kill_{storage}_{sig.name.lower()}')
    chat, joy = f'{ns}/chat', f'{ns}/joy'
    out = tmp_path / 'bag'
    rec, sent = record_session(node, ros_process, out, storage, chat, joy, count=20)
    time.sleep(1.2)  # more than the flush interval (0.5 s)
    rec.proc.send_signal(sig)
    rec.proc.wait(20)
    assert (out / 'metadata.yaml').exists() == (sig == signal.SIGTERM), log(rec)
    with BagReader(out) as reader:
        assert (reader.recovered is not None) == (sig == signal.SIGKILL)
        assert [deserialize_message(m.data, String)
                for m in reader.messages([chat])] == sent[chat]
    if sig == signal.SIGKILL:
        collector = Collector(node, {chat: (String, RELIABLE)})
        play = ros_process('rov_bag_tools', 'bag_play', str(out), '--topics', chat, '--rate', '20',
                           '--wait-subscribers', '1', '--no-progress', env=quick_acks)
        assert wait_for(lambda: not play.alive(), 60.0, node), log(play)
        wait_for(lambda: len(collector.got) >= len(sent[chat]), 5.0, node)
        assert play.stop() == 0, log(play)
        assert 'no metadata.yaml' in log(play)
        assert collector.strings(chat) == [m.data for m in sent[chat]]


def test_restamp_makes_a_recorded_session_look_live(rclpy_init, ros_process, tmp_path,
                                                    quick_acks):
    # Header stamps from 2023 become stamps from now. Camera frames keep their spacing
    # exactly; landmark-level inputs, recorded 20 ms after their camera stamps, are
    # stamped when they are published (the moment they enter the chain), one frame's
    # landmarks and head pose with one stamp; the bag's data is otherwise untouched.
    from geometry_msgs.msg import PoseArray, PoseStamped
    from sensor_msgs.msg import Image
    bag = tmp_path / 'old_session'
    old = 1_700_000_000 * 10**9
    frame = 33_000_000
    with BagWriter(bag) as writer:
        writer.add_topic('/image_raw', 'sensor_msgs/msg/Image', [RELIABLE_QOS])
        writer.add_topic('/head/pose', 'geometry_msgs/msg/PoseStamped', [RELIABLE_QOS])
        writer.add_topic('/hand/landmarks', 'geometry_msgs/msg/PoseArray', [RELIABLE_QOS])
        for i in range(10):
            stamp = divmod(old + i * frame, 10**9)
            image = Image(height=1, width=1, encoding='mono8', step=1, data=[i])
            image.header.stamp.sec, image.header.stamp.nanosec = stamp
            writer.write('/image_raw', old + i * frame + 1_000_000, serialize_message(image))
            head, hand = PoseStamped(), PoseArray()
            for msg in (head, hand):
                msg.header.stamp.sec, msg.header.stamp.nanosec = stamp
            head.pose.orientation.w = float(i)
            writer.write('/head/pose', old + i * frame + 20_000_000, serialize_message(head))
            writer.write('/hand/landmarks', old + i * frame + 20_000_000,
                         serialize_message(hand))
    node = rclpy.create_node('restamp')
    collector = Collector(node, {'/head/pose': (PoseStamped, RELIABLE),
                                 '/hand/landmarks': (PoseArray, RELIABLE),
                                 '/image_raw': (Image, RELIABLE)})
    before = node.get_clock().now().nanoseconds
    play = ros_process('rov_bag_tools', 'bag_play', str(bag), '--restamp',
                       '--wait-subscribers', '1',
                       '--no-progress', env=quick_acks)
    assert wait_for(lambda: len(collector.got) == 30, 30.0, node), log(play)
    assert play.stop() == 0, log(play)
    after = node.get_clock().now().nanoseconds

    def stamps(topic: str, cls: type) -> list[int]:
        return [m.header.stamp.sec * 10**9 + m.header.stamp.nanosec
                for m in (deserialize_message(d, cls) for d in collector.of(topic))]

    images, heads = stamps('/image_raw', Image), stamps('/head/pose', PoseStamped)
    assert before <= images[0] <= after
    assert [s - images[0] for s in images] == [i * frame for i in range(10)]
    # Published on the schedule: never before the frame was due, never in the future.
    assert all(h >= images[0] + i * frame + 19_000_000 for i, h in enumerate(heads))
    assert all(a < b for a, b in zip(heads, heads[1:])) and heads[-1] <= after
    assert stamps('/hand/landmarks', PoseArray) == heads
    assert [deserialize_message(d, PoseStamped).pose.orientation.w
            for d in collector.of('/head/pose')] == [float(i) for i in range(10)]


def test_pace_holds_the_replay_until_the_consumer_answered(rclpy_init, ros_process, tmp_path,
                                                           quick_acks):
    # A consumer slower than the bag (it answers each frame 0.1 s after taking it, the
    # bag has one every 10 ms) still takes every frame, one at a time: with --pace the
    # player sends the next only once the last was answered. The /joy messages between
    # the frames keep their place in the bag's order, and the stamps their spacing.
    from geometry_msgs.msg import PoseStamped
    from rov_bag_tools.bagio import SENSOR_QOS
    bag = tmp_path / 'frames'
    frames = 12
    with BagWriter(bag) as writer:
        writer.add_topic('/frames', 'geometry_msgs/msg/PoseStamped', [SENSOR_QOS])
        writer.add_topic('/joy', 'sensor_msgs/msg/Joy', [RELIABLE_QOS])
        for i in range(frames):
            t = 1_700_000_000 * 10**9 + i * 10_000_000
            msg = PoseStamped()
            msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(t, 10**9)
            writer.write('/frames', t, serialize_message(msg))
            joy = Joy(axes=[float(i)])
            writer.write('/joy', t + 5_000_000, serialize_message(joy))
    node = rclpy.create_node('pace_consumer')
    answers = node.create_publisher(PoseStamped, '/answers', 10)
    got: list[tuple[str, int]] = []   # (topic, frame stamp or joy axis), in arrival order
    node.create_subscription(PoseStamped, '/frames', lambda m: got.append(
        ('frame', m.header.stamp.sec * 10**9 + m.header.stamp.nanosec)), BEST_EFFORT_DEEP)
    node.create_subscription(Joy, '/joy', lambda m: got.append(('joy', int(m.axes[0]))),
                             RELIABLE)
    play = ros_process('rov_bag_tools', 'bag_play', str(bag), '--restamp', '--pace',
                       '/frames=/answers', '--wait-subscribers', '1', '--no-progress',
                       env=quick_acks)
    answered: list[int] = []
    unanswered_at_arrival = []
    deadline = time.monotonic() + 60
    due: list[tuple[float, int]] = []   # (when the slow model answers, frame stamp)
    while play.alive() and time.monotonic() < deadline:
        # The consumer keeps spinning while its model works (as the landmark node's
        # worker thread lets it), so every message is taken in the order it came.
        rclpy.spin_once(node, timeout_sec=0.01)
        stamps = [s for kind, s in got if kind == 'frame']
        for stamp in stamps[len(answered) + len(due):]:
            # Frames taken but not answered yet: only the one just taken, ever.
            unanswered_at_arrival.append(len(stamps) - len(answered))
            due.append((time.monotonic() + 0.1, stamp))   # the slow model
        while due and due[0][0] <= time.monotonic():
            _, stamp = due.pop(0)
            msg = PoseStamped()
            msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp, 10**9)
            answers.publish(msg)
            answered.append(stamp)
    assert not play.alive(), log(play)
    assert play.stop() == 0, log(play)
    stamps = [s for kind, s in got if kind == 'frame']
    assert len(stamps) == frames, log(play)
    assert set(unanswered_at_arrival) == {1}, unanswered_at_arrival
    assert [s - stamps[0] for s in stamps] == [i * 10_000_000 for i in range(frames)]
    assert [v for kind, v in got if kind == 'joy'] == list(range(frames))
    # Each joy message came after its frame and before the next one.
    assert [kind for kind, _ in got] == ['frame', 'joy'] * frames, got
    assert re.search(r'paced: held \d+\.\d+ s in \d+ waits for the consumers, 0 messages '
                     'unanswered', log(play)), log(play)


def test_pace_refuses_a_topic_without_header(tmp_path, ros_process):
    bag = tmp_path / 'plain'
    with BagWriter(bag) as writer:
        writer.add_topic('/chatter', 'std_msgs/msg/String', [RELIABLE_QOS])
        writer.write('/chatter', 1, serialize_message(String(data='x')))
    play = ros_process('rov_bag_tools', 'bag_play', str(bag), '--pace', '/chatter=/answer',
                       '--no-progress')
    assert wait_for(lambda: not play.alive(), 30.0), log(play)
    assert play.stop() == 2, log(play)
    assert '/chatter is not a played topic whose messages carry a std_msgs/Header' in log(play)


def test_sim_clock_replay_says_how_far_it_got(rclpy_init, ros_process, feature_bag):
    # --sim-clock: ~/progress says up to which clock time everything due went out (a
    # --rate run's simulator holds its clock within a lead of it), then 'end'.
    from std_msgs.msg import Header
    node = rclpy.create_node('progress_probe')
    collector = Collector(node, {'/feat/a': (String, RELIABLE)})
    progress: list[tuple[int, str, int]] = []  # (stamp, frame_id, messages got by then)
    node.create_subscription(Header, '/bag_play/progress', lambda m: progress.append((
        m.stamp.sec * 10**9 + m.stamp.nanosec, m.frame_id, len(collector.of('/feat/a')))),
        RELIABLE)
    clock_pub = node.create_publisher(Clock, '/clock', 10)
    play = ros_process('rov_bag_tools', 'bag_play', str(feature_bag), '--sim-clock',
                       '--topics', '/feat/a', '--wait-subscribers', '1', '--no-progress')
    start = 1_800_000_000 * 10**9
    now = start
    deadline = time.monotonic() + 60
    while play.alive() and time.monotonic() < deadline:
        now += 10**7  # 10 ms of the clock every 5 ms of wall time: twice real time
        msg = Clock()
        msg.clock.sec, msg.clock.nanosec = divmod(now, 10**9)
        clock_pub.publish(msg)
        rclpy.spin_once(node, timeout_sec=0.005)
    wait_for(lambda: progress and progress[-1][1] == 'end', 5.0, node)
    assert play.stop() == 0, log(play)
    assert progress and progress[-1][1] == 'end', progress[-3:]
    during = [(stamp, got) for stamp, frame, got in progress if frame != 'end']
    stamps = [stamp for stamp, _ in during]
    assert len(stamps) > 20 and stamps == sorted(stamps)
    assert start < stamps[0] and stamps[-1] <= now
    # Before its schedule starts (discovery, the clock's start) it reports the clock: nothing
    # is due yet. From the start (at or before its last report with nothing received), what
    # it said it sent by a time had been sent: 10 Hz from the start.
    first = max(stamp for stamp, got in during if got == 0)
    assert first > stamps[0]
    for stamp, got in during:
        if stamp > first:
            assert got >= min(20, (stamp - first) // 10**8), (stamp - first, got)
