# SPDX-License-Identifier: Apache-2.0
"""The ten bags real `ros2 bag` wrote (../shared/data/rosbag2): read, described, replayed.

The true counts are those of ../shared/data/rosbag2/README.md, read there from the
storage files. The folder is read-only and stays untouched: no -wal or -shm file appears.
"""
from pathlib import Path
import time
import uuid

import pytest
from rov_bag_tools.bagio import BagError, BagReader, import_message_type

pytestmark = pytest.mark.unit

SERVICES = {'/test_topic1': 1, '/test_topic2': 1, '/test_service1/_service_event': 4,
            '/test_service2/_service_event': 4, '/events/write_split': 0}
CDR_TEST = {'/test_topic': 3, '/array_topic': 4, '/clock': 0, '/parameter_events': 0}
TRUE_COUNTS = {
    'sqlite3_v1_cdr_test': CDR_TEST,
    'sqlite3_v3_cdr_test': CDR_TEST,
    'sqlite3_v4_zstd_file': {'/topic': 383, '/rosout': 392, '/parameter_events': 0},
    'sqlite3_v4_zstd_message': {'/topic': 369, '/rosout': 758, '/parameter_events': 0},
    'sqlite3_v5_convert_b': {'a_empty': 25, 'c_strings': 50},
    'sqlite3_v8_topics_services': SERVICES,
    'mcap_v4_wbag_5files': {'AAA': 804, 'BBB': 742, 'CCC': 742, 'DDD': 753, 'EEE': 804,
                            'FFF': 772, 'GGG': 731, 'HHH': 726},
    'mcap_v5_convert_a': {'a_empty': 100, 'b_basictypes': 50},
    'mcap_v7_cdr_test': {'/test_topic': 3, '/array_topic': 4},
    'mcap_v8_topics_services': SERVICES,
}
# Bags whose every message decodes with Jazzy types or the bag's own definitions; the
# other two (the sqlite3 cdr_test and convert_b bags) carry no definitions of test_msgs.
DECODABLE = {'sqlite3_v4_zstd_file', 'sqlite3_v4_zstd_message', 'sqlite3_v8_topics_services',
             'mcap_v4_wbag_5files', 'mcap_v5_convert_a', 'mcap_v7_cdr_test',
             'mcap_v8_topics_services'}
BAGS = sorted(TRUE_COUNTS)


def snapshot(folder: Path) -> dict[str, tuple[int, int]]:
    return {str(p.relative_to(folder)): (p.stat().st_size, p.stat().st_mtime_ns)
            for p in sorted(folder.rglob('*'))}


def importable(msgtype: str) -> bool:
    try:
        import_message_type(msgtype)
    except BagError:
        return False
    return True


@pytest.fixture
def rosbag2(shared_data) -> Path:
    folder = shared_data / 'rosbag2'
    if not folder.is_dir():
        pytest.skip(f'no real rosbag2 bags at {folder}')
    before = snapshot(folder)
    yield folder
    assert snapshot(folder) == before, 'reading changed the shared bag folder'


@pytest.mark.unit
@pytest.mark.shared_data
@pytest.mark.parametrize('name', BAGS)
def test_reader_yields_every_message_of_every_bag(rosbag2, name):
    with BagReader(rosbag2 / name) as reader:
        assert not reader.problems and not reader.lost and reader.recovered is None
        assert {t: i.count for t, i in reader.topics.items()} == TRUE_COUNTS[name]
        got: dict[str, int] = {}
        stamps = []
        for msg in reader.messages():
            got[msg.topic] = got.get(msg.topic, 0) + 1
            stamps.append(msg.stamp_ns)
        assert got == {t: n for t, n in TRUE_COUNTS[name].items() if n}
        assert stamps == sorted(stamps)
        assert reader.start_ns == stamps[0] and reader.end_ns == stamps[-1]
        if name in DECODABLE:
            for msg in reader.messages():
                reader.decode(msg)  # raises where a message does not decode


@pytest.mark.unit
@pytest.mark.shared_data
def test_disagreements_of_metadata_and_storage_are_named(rosbag2):
    # The three bags rosbags' Reader yields 0 messages of, with no error.
    with BagReader(rosbag2 / 'sqlite3_v3_cdr_test') as reader:
        assert any('test_msgs/msg/BasicTypes' in n and 'test_msgs/msg/Primitives' in n
                   for n in reader.notes)
        assert reader.topics['/test_topic'].msgtype == 'test_msgs/msg/Primitives'
    for name in ('sqlite3_v5_convert_b', 'mcap_v5_convert_a'):
        with BagReader(rosbag2 / name) as reader:
            assert any('QoS profiles from metadata.yaml' in n for n in reader.notes)
            # The metadata's QoS is used where the storage has none (convert_a: 2 profiles).
            assert reader.topics['a_empty'].qos[0].reliability == 'reliable'
    with BagReader(rosbag2 / 'mcap_v5_convert_a') as reader:
        assert [q.reliability for q in reader.topics['a_empty'].qos] == ['reliable',
                                                                         'best_effort']


@pytest.mark.unit
@pytest.mark.shared_data
def test_service_events_decode_from_the_srv_definition(rosbag2):
    for name in ('sqlite3_v8_topics_services', 'mcap_v8_topics_services'):
        with BagReader(rosbag2 / name) as reader:
            events = [reader.decode(m) for m in reader.messages(
                ['/test_service1/_service_event'])]
            assert len(events) == 4
            # The client's side, twice: REQUEST_SENT with the request, RESPONSE_RECEIVED
            # with the response.
            assert [e.info.event_type for e in events] == [0, 3, 0, 3]
            assert [(len(e.request), len(e.response)) for e in events] == [(1, 0), (0, 1)] * 2


@pytest.mark.shared_data
@pytest.mark.parametrize('name', BAGS)
def test_bag_info_describes_every_bag(rosbag2, name, capsys):
    # bag_info's main in this process: what differs from bag to bag is the description,
    # not the executable (test_bag_damage and test_workspace run that).
    from rov_bag_tools import bag_info
    code = bag_info.main(['bag_info', str(rosbag2 / name)])
    done = capsys.readouterr()
    assert code == 0, done.out + done.err
    out = done.out
    storage = name.split('_')[0]
    assert f'Storage id:        {storage}' in out
    version = name.split('_')[1].lstrip('v')
    assert f'Metadata version:  {version}' in out
    total = sum(TRUE_COUNTS[name].values())
    assert f'Messages:          {total} in the storage, {total} in metadata.yaml' in out
    for topic, count in TRUE_COUNTS[name].items():
        assert f'  {topic} | ' in out and f'| {count} messages |' in out
    assert ('zstd file' in out) == (name == 'sqlite3_v4_zstd_file')
    assert ('zstd message' in out) == (name == 'sqlite3_v4_zstd_message')
    if name == 'sqlite3_v3_cdr_test':
        assert 'Metadata and storage disagree' in out
    assert 'DAMAGED' not in out and 'Traceback' not in done.err


def wait_until(node, predicate, timeout: float) -> bool:
    import rclpy
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and not predicate():
        rclpy.spin_once(node, timeout_sec=0.02)
    return predicate()


@pytest.mark.e2e
@pytest.mark.shared_data
@pytest.mark.timeout(180)
@pytest.mark.parametrize('name', BAGS)
def test_replay_delivers_the_true_counts(rosbag2, rclpy_init, ros_process, name, quick_acks):
    """Replay through Fast DDS into a subscriber; count per topic against the README."""
    import rclpy
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
    counts = TRUE_COUNTS[name]
    with BagReader(rosbag2 / name) as reader:
        types = {t: i.msgtype for t, i in reader.topics.items()}
        span = reader.duration_ns / 1e9
    ns = f'/replay_{uuid.uuid4().hex[:8]}'
    playable = {t: k for t, k in types.items() if importable(k)}
    skipped = {t: counts[t] for t, k in types.items() if t not in playable and counts[t]}
    # Every topic goes to a namespace of its own: /rosout and /parameter_events also
    # carry what the nodes themselves log and announce.
    remaps = [f'{t}:={ns}/{t.lstrip("/")}' for t in types]
    node = rclpy.create_node(f'count_{name}')
    got = dict.fromkeys(playable, 0)
    qos = QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE)
    subs = [node.create_subscription(  # noqa: F841 - kept alive while spinning
        import_message_type(kind), f'{ns}/{t.lstrip("/")}',
        lambda _data, t=t: got.__setitem__(t, got[t] + 1), qos, raw=True)
        for t, kind in playable.items()]
    # About a second of playing whatever the bag's own span.
    rate = max(1.0, span)
    play = ros_process('rov_bag_tools', 'bag_play', str(rosbag2 / name), '--rate', str(rate),
                       '--no-progress', '--wait-subscribers', '1', '--wait-timeout', '60',
                       '--remap', *remaps, env=quick_acks)
    want = {t: counts[t] for t in playable}
    wait_until(node, lambda: not play.alive(), 120.0)
    wait_until(node, lambda: got == want, 10.0)
    code = play.stop()
    out = play.output()
    assert got == want, out
    for topic, count in skipped.items():
        assert f'{topic} [{types[topic]}] {count} messages skipped' in out or \
            f'skipping {topic} [{types[topic]}], {count} messages' in out, out
    if not skipped:
        assert code == 0, out
        assert f'published {sum(want.values())} messages' in out
    elif not any(want.values()):
        assert code == 2 and 'no topic can be played' in out, out
    else:
        assert code == 3 and 'incomplete' in out, out
    assert 'Traceback' not in out
