# SPDX-License-Identifier: Apache-2.0
"""Damaged MCAP and sqlite3 bags: refused with counts, or salvaged with --recover.

The bags are made here (zstd chunks, two of them, as the session bags are) and damaged
in tmp_path the two ways issue 10 saw: 5,000 bytes of 0xFF written into the middle of
the .mcap, and the file cut to 300 KB. The committed operator session is damaged the
same way in a copy, where the repository has it.
"""
import hashlib
from pathlib import Path
import random
import shutil
import sqlite3
import subprocess

from ament_index_python.packages import get_package_prefix
import pytest
from rov_bag_tools.bagio import BagError, BagReader, BagWriter, jazzy_typestore, RELIABLE_QOS

pytestmark = pytest.mark.e2e

REPO = Path(__file__).resolve().parents[3]
COUNT = 4000


def tool(name: str) -> str:
    return str(Path(get_package_prefix('rov_bag_tools')) / 'lib' / 'rov_bag_tools' / name)


def digest(messages) -> str:
    sha = hashlib.sha256()
    for msg in messages:
        sha.update(f'{msg.topic}\0{msg.stamp_ns}\0'.encode() + bytes(msg.data))
    return sha.hexdigest()


@pytest.fixture(scope='module')
def made_bag(tmp_path_factory) -> Path:
    """4000 String messages of 400 hex digits on two topics, zstd chunks (two of them)."""
    store = jazzy_typestore()
    cls = store.types['std_msgs/msg/String']
    noise = random.Random(10)
    out = tmp_path_factory.mktemp('made') / 'bag'
    with BagWriter(out, compress=True, flush_interval=3600.0) as writer:
        writer.add_topic('/a', 'std_msgs/msg/String', [RELIABLE_QOS])
        writer.add_topic('/b', 'std_msgs/msg/String', [RELIABLE_QOS])
        for i in range(COUNT):
            text = f'{i:05d}' + ''.join(noise.choices('0123456789abcdef', k=400))
            writer.write('/a' if i % 3 else '/b', 10**18 + i * 10**7,
                         bytes(store.serialize_cdr(cls(data=text), cls.__msgtype__)))
    return out


def damaged(source: Path, tmp_path: Path, how: str) -> Path:
    bag = tmp_path / how
    shutil.copytree(source, bag)
    mcap = next(bag.glob('*.mcap'))
    data = bytearray(mcap.read_bytes())
    if how == 'overwritten':
        middle = len(data) // 2
        data[middle:middle + 5000] = b'\xff' * 5000
    elif how == 'cut':
        data = data[:300_000]
    elif how == 'stump':
        data = data[:100]
    elif how == 'summary':
        data[-300:-100] = b'\xff' * 200
    mcap.write_bytes(bytes(data))
    return bag


@pytest.fixture(scope='module')
def originals(made_bag):
    with BagReader(made_bag) as reader:
        assert len(reader.files) == 1 and reader.message_count == COUNT
        return list(reader.messages())


@pytest.mark.unit
def test_overwritten_middle_is_refused_then_salvaged(made_bag, originals, tmp_path):
    bag = damaged(made_bag, tmp_path, 'overwritten')
    with pytest.raises(BagError, match=rf'damaged.* of {COUNT} messages readable.*--recover'):
        BagReader(bag)
    with BagReader(bag, recover=True) as reader:
        kept = list(reader.messages())
        lost = sum(reader.lost.values())
        assert 'salvaged' in reader.recovered and f'{lost} lost' in reader.recovered
    assert 0 < len(kept) < COUNT and len(kept) + lost == COUNT
    # Nothing of the overwritten chunk leaks out: what is kept is the original, exactly.
    by_stamp = {m.stamp_ns: m for m in originals}
    assert digest(kept) == digest(by_stamp[m.stamp_ns] for m in kept)


@pytest.mark.unit
def test_cut_inside_the_first_chunk_keeps_its_whole_messages(made_bag, originals, tmp_path):
    bag = damaged(made_bag, tmp_path, 'cut')
    with pytest.raises(BagError, match='truncated.*--recover'):
        BagReader(bag)
    with BagReader(bag, recover=True) as reader:
        kept = list(reader.messages())
    assert 0 < len(kept) < COUNT
    assert digest(kept) == digest(originals[:len(kept)])


@pytest.mark.unit
def test_nothing_salvaged_is_a_failure_and_summary_damage_loses_nothing(made_bag, originals,
                                                                        tmp_path):
    with pytest.raises(BagError, match='nothing could be salvaged'):
        BagReader(damaged(made_bag, tmp_path, 'stump'), recover=True)
    with BagReader(damaged(made_bag, tmp_path, 'summary')) as reader:
        assert not reader.problems and not reader.lost
        assert any('summary section is damaged' in n for n in reader.notes)
        assert digest(reader.messages()) == digest(originals)


def run(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(list(args), capture_output=True, text=True, timeout=120)


@pytest.mark.e2e
@pytest.mark.parametrize('how', ['overwritten', 'cut'])
def test_damaged_bag_exit_status_and_counts(made_bag, tmp_path, how):
    bag = damaged(made_bag, tmp_path, how)
    with BagReader(bag, recover=True) as reader:
        kept, lost = reader.message_count, sum(reader.lost.values())
    refused = run(tool('bag_play'), str(bag), '--no-progress')
    assert refused.returncode == 2, refused.stdout + refused.stderr
    assert f'{kept} of {COUNT} messages readable, {lost} lost' in refused.stderr
    assert 'published' not in refused.stdout and 'Traceback' not in refused.stderr
    played = run(tool('bag_play'), str(bag), '--recover', '--rate', '1000', '--no-progress')
    assert played.returncode == 0, played.stdout + played.stderr
    assert f'salvaged {kept} complete messages' in played.stderr
    assert f'published {kept} messages' in played.stdout
    assert f'accepted with --recover: {lost} messages lost' in played.stdout
    info = run(tool('bag_info'), str(bag))
    assert info.returncode == 3, info.stdout + info.stderr
    assert f'DAMAGED: {kept} messages readable, {lost} lost' in info.stdout


@pytest.mark.e2e
def test_stump_with_recover_fails(made_bag, tmp_path):
    done = run(tool('bag_play'), str(damaged(made_bag, tmp_path, 'stump')), '--recover',
               '--no-progress')
    assert done.returncode == 2 and 'nothing could be salvaged' in done.stderr, done.stderr


@pytest.mark.e2e
def test_the_operator_session_damaged_as_issue_10_saw_it(tmp_path):
    session = REPO / 'bags' / 'operator_session'
    if not session.is_dir():
        pytest.skip(f'no operator session at {session}')
    with BagReader(session) as reader:
        total = reader.message_count
    for how in ('overwritten', 'cut'):
        bag = damaged(session, tmp_path, how)
        refused = run(tool('bag_play'), str(bag), '--no-progress')
        assert refused.returncode == 2, refused.stderr
        assert f'of {total} messages readable' in refused.stderr
        played = run(tool('bag_play'), str(bag), '--recover', '--rate', '1000',
                     '--no-progress')
        assert played.returncode == 0, played.stderr
        with BagReader(bag, recover=True) as reader:
            assert 0 < reader.message_count < total
            assert f'published {reader.message_count} messages' in played.stdout


@pytest.mark.e2e
def test_overwritten_sqlite3_is_named(tmp_path):
    store = jazzy_typestore()
    cls = store.types['std_msgs/msg/String']
    bag = tmp_path / 'db'
    with BagWriter(bag, storage='sqlite3') as writer:
        writer.add_topic('/a', 'std_msgs/msg/String', [RELIABLE_QOS])
        for i in range(3000):
            writer.write('/a', 10**18 + i * 10**6, bytes(store.serialize_cdr(
                cls(data=f'{i}' * 40), cls.__msgtype__)))
    db = next(bag.glob('*.db3'))
    with sqlite3.connect(db) as conn:  # our own copy: settle it into one file
        conn.execute('PRAGMA wal_checkpoint(TRUNCATE)')
    data = bytearray(db.read_bytes())
    data[len(data) // 2:len(data) // 2 + 5000] = b'\xff' * 5000
    db.write_bytes(bytes(data))
    done = run(tool('bag_play'), str(bag), '--rate', '1000', '--no-progress')
    assert done.returncode in (2, 3), done.stdout + done.stderr
    assert 'corrupt' in done.stderr or 'promises' in done.stderr, done.stderr
    assert 'Traceback' not in done.stderr
