# SPDX-License-Identifier: Apache-2.0
"""The ROS-free bag core: write, read, validate, recover, schedule."""
from pathlib import Path
import shutil

import pytest
from rov_bag_tools.bagio import (
    BagError,
    BagReader,
    BagWriter,
    import_message_type,
    jazzy_typestore,
    Message,
    RELIABLE_QOS,
    replay,
    salvage_mcap,
    SENSOR_QOS,
)
import yaml

pytestmark = pytest.mark.unit


def string_cdr(text: str) -> bytes:
    store = jazzy_typestore()
    cls = store.types['std_msgs/msg/String']
    return bytes(store.serialize_cdr(cls(data=text), 'std_msgs/msg/String'))


def write_bag(path: Path, storage: str = 'mcap', count: int = 20, period_ns: int = 10**8,
              close: bool = True, flush_interval: float = 0.0) -> BagWriter:
    writer = BagWriter(path, storage=storage, flush_interval=flush_interval)
    writer.add_topic('/a', 'std_msgs/msg/String', [RELIABLE_QOS])
    writer.add_topic('/b', 'std_msgs/msg/String', [SENSOR_QOS])
    for i in range(count):
        writer.write('/a', 10**18 + i * period_ns, string_cdr(f'a{i}'))
        writer.write('/b', 10**18 + i * period_ns + 1, string_cdr(f'b{i}'))
    if close:
        writer.close()
    return writer


@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
def test_round_trip_keeps_types_qos_order_and_bytes(tmp_path, storage):
    write_bag(tmp_path / 'bag', storage)
    meta = yaml.safe_load((tmp_path / 'bag' / 'metadata.yaml').read_text())
    info = meta['rosbag2_bagfile_information']
    assert info['version'] == 9
    assert info['storage_identifier'] == storage
    assert info['message_count'] == 40
    qos = {t['topic_metadata']['name']: t['topic_metadata']['offered_qos_profiles'][0]
           for t in info['topics_with_message_count']}
    assert qos['/a']['reliability'] == 'reliable'
    assert qos['/b']['reliability'] == 'best_effort'
    assert qos['/b']['depth'] == 5
    assert qos['/a']['deadline'] == {'sec': 9223372036, 'nsec': 854775807}

    with BagReader(tmp_path / 'bag') as reader:
        assert reader.recovered is None
        assert {n: (t.msgtype, t.count) for n, t in reader.topics.items()} == {
            '/a': ('std_msgs/msg/String', 20), '/b': ('std_msgs/msg/String', 20)}
        assert reader.topics['/b'].qos == [SENSOR_QOS]
        assert reader.duration_ns == 19 * 10**8 + 1
        msgs = list(reader.messages())
        assert [m.data for m in msgs if m.topic == '/a'] == [string_cdr(f'a{i}')
                                                             for i in range(20)]
        stamps = [m.stamp_ns for m in msgs]
        assert stamps == sorted(stamps)
        only_b = list(reader.messages(['/b'], start_ns=10**18 + 10 * 10**8))
        assert [m.data for m in only_b] == [string_cdr(f'b{i}') for i in range(10, 20)]


@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
def test_unfinished_bag_is_recovered_from_its_storage(tmp_path, storage):
    writer = write_bag(tmp_path / 'live', storage, close=False)
    writer.flush()
    # A copy taken now is what a SIGKILL leaves: flushed data, no metadata.yaml.
    shutil.copytree(tmp_path / 'live', tmp_path / 'killed')
    writer.close()
    assert not (tmp_path / 'killed' / 'metadata.yaml').exists()
    with BagReader(tmp_path / 'killed') as reader:
        assert 'no metadata.yaml' in reader.recovered
        assert reader.message_count == 40
        assert [m.data for m in reader.messages(['/a'])][-1] == string_cdr('a19')


def test_truncated_mcap_is_an_error_unless_recovering(tmp_path):
    write_bag(tmp_path / 'bag', count=200)
    mcap = tmp_path / 'bag' / 'bag.mcap'
    data = mcap.read_bytes()
    mcap.write_bytes(data[:len(data) // 4])  # inside the data section
    with pytest.raises(BagError, match='truncated'):
        BagReader(tmp_path / 'bag')
    with BagReader(tmp_path / 'bag', recover=True) as reader:
        assert 'salvaged' in reader.recovered
        msgs = list(reader.messages())
        assert 0 < len(msgs) < 400
        # Every salvaged message is whole: it decodes.
        store = jazzy_typestore()
        for msg in msgs:
            store.deserialize_cdr(msg.data, msg.msgtype)


def test_salvage_of_a_cut_chunk_keeps_the_complete_ones(tmp_path):
    writer = write_bag(tmp_path / 'bag', count=30, close=False, flush_interval=3600.0)
    mcap = tmp_path / 'bag' / 'bag.mcap'
    writer.flush()  # one complete chunk with 60 messages
    first = mcap.stat().st_size
    for i in range(30, 40):
        writer.write('/a', 10**18 + i * 10**8, string_cdr(f'a{i}'))
    writer.flush()
    second = mcap.stat().st_size
    mcap.write_bytes(mcap.read_bytes()[:(first + second) // 2])  # cut the second chunk
    messages, topics, complete = salvage_mcap(mcap)
    assert not complete
    # The complete chunk whole, then the whole messages at the start of the cut one
    # (its second half is gone): a30, a31, ... in order, each one intact.
    assert [m.data for m in messages[:60]] == [
        string_cdr(f'{t}{i}') for i in range(30) for t in 'ab']
    tail = [m.data for m in messages[60:]]
    assert 0 < len(tail) < 10
    assert tail == [string_cdr(f'a{i}') for i in range(30, 30 + len(tail))]
    assert topics['/a'].count == 30 + len(tail)
    assert topics['/b'].count == 30


def test_garbage_bytes_are_named(tmp_path):
    bag = tmp_path / 'garbage'
    bag.mkdir()
    (bag / 'garbage.mcap').write_bytes(b'this is not a bag at all' * 40)
    with pytest.raises(BagError, match='magic'):
        BagReader(bag)
    (bag / 'garbage.mcap').unlink()
    (bag / 'garbage.db3').write_bytes(b'\x00garbage' * 100)
    with pytest.raises(BagError, match='garbage'):
        BagReader(bag)


def test_metadata_promising_absent_messages_is_an_error(tmp_path):
    write_bag(tmp_path / 'bag', 'sqlite3')
    path = tmp_path / 'bag' / 'metadata.yaml'
    meta = yaml.safe_load(path.read_text())
    info = meta['rosbag2_bagfile_information']
    info['topics_with_message_count'][0]['message_count'] = 500
    info['message_count'] = 520
    path.write_text(yaml.safe_dump(meta))
    with pytest.raises(BagError, match='promises 500, storage holds 20'):
        BagReader(tmp_path / 'bag')


def test_missing_bag_and_missing_storage_are_named(tmp_path):
    with pytest.raises(BagError, match='does not exist'):
        BagReader(tmp_path / 'nothing')
    (tmp_path / 'empty').mkdir()
    with pytest.raises(BagError, match='no metadata.yaml and no .mcap'):
        BagReader(tmp_path / 'empty')
    write_bag(tmp_path / 'bag')
    (tmp_path / 'bag' / 'bag.mcap').unlink()
    with pytest.raises(BagError, match='missing'):
        BagReader(tmp_path / 'bag')


def test_unknown_types_are_named():
    with pytest.raises(BagError, match='nosuch_msgs/msg/Thing'):
        import_message_type('nosuch_msgs/msg/Thing')
    with pytest.raises(BagError, match='malformed'):
        import_message_type('String')
    assert import_message_type('std_msgs/msg/String').__name__ == 'String'


def test_writer_refuses_existing_output_and_bad_storage(tmp_path):
    (tmp_path / 'there').mkdir()
    with pytest.raises(BagError, match='exists'):
        BagWriter(tmp_path / 'there')
    with pytest.raises(BagError, match='unknown storage'):
        BagWriter(tmp_path / 'x', storage='rosbag1')


class FakeTime:
    """A clock that sleeping advances, plus a systematic oversleep, to expose drift."""

    def __init__(self, oversleep: float = 0.0) -> None:
        self.t = 100.0
        self.oversleep = oversleep

    def now(self) -> float:
        return self.t

    def wait(self, seconds: float) -> bool:
        self.t += seconds + self.oversleep
        return False


def msgs(n: int, period_ns: int) -> list[Message]:
    return [Message('/a', 'std_msgs/msg/String', i * period_ns, b'x') for i in range(n)]


@pytest.mark.parametrize('rate', [1.0, 10.0])
def test_schedule_does_not_drift_when_sleeps_run_long(rate):
    clock = FakeTime(oversleep=0.004)
    sent = []
    stats = replay(msgs(1000, 10**7), lambda m: sent.append(clock.now()), 0, rate,
                   wait=clock.wait, now=clock.now)
    assert stats.total == 1000
    # 4 ms late on every sleep, yet the last message leaves 4 ms late, not 4 s.
    expected_last = 100.0 + 999 * 0.01 / rate
    assert sent[-1] - expected_last < 0.0041
    assert stats.bag_seconds == pytest.approx(9.99)


def test_schedule_publishes_clock_ticks_in_bag_time():
    clock = FakeTime()
    ticks = []
    replay(msgs(11, 10**8), lambda m: None, 0, 2.0, clock_period=0.1,
           publish_clock=ticks.append, wait=clock.wait, now=clock.now)
    # 1 s of bag time at rate 2 is 0.5 s wall: ticks every 0.1 s wall are 0.2 s of bag.
    assert ticks == sorted(ticks)
    assert ticks[0] == 0
    assert ticks[-1] == 10**9
    assert 5 <= len(ticks) <= 8
    steps = [b - a for a, b in zip(ticks[:-2], ticks[1:-1], strict=True)]
    assert steps == pytest.approx([2 * 10**8] * len(steps), abs=10**6)


def test_schedule_stops_when_asked():
    calls = []
    clock = FakeTime()

    def wait(seconds: float) -> bool:
        clock.wait(seconds)
        return len(calls) >= 2

    stats = replay(msgs(5, 10**9), calls.append, 0, 1.0, wait=wait, now=clock.now)
    assert stats.stopped
    assert len(calls) == 2
    with pytest.raises(BagError, match='rate'):
        replay([], print, 0, 0.0)
