# SPDX-License-Identifier: Apache-2.0
"""The executables: bad bags end with a named error, not a traceback.

(Their --help: test/test_workspace.py, for every executable of the workspace.)
"""
import importlib
from pathlib import Path
import subprocess

from ament_index_python.packages import get_package_prefix
import pytest
from rosbags.rosbag2 import Writer
from rosbags.rosbag2.enums import StoragePlugin
from rov_bag_tools.bagio import BagWriter, jazzy_typestore, RELIABLE_QOS, to_rosbags_qos
import yaml

pytestmark = pytest.mark.e2e


def run(executable: str, *args: str, timeout: float = 120.0) -> subprocess.CompletedProcess:
    exe = Path(get_package_prefix('rov_bag_tools')) / 'lib' / 'rov_bag_tools' / executable
    return subprocess.run([str(exe), *args], capture_output=True, text=True, timeout=timeout)


def good_bag(path: Path, count: int = 50) -> Path:
    store = jazzy_typestore()
    cls = store.types['std_msgs/msg/String']
    with BagWriter(path, flush_interval=3600.0) as writer:
        writer.add_topic('/cli/a', 'std_msgs/msg/String', [RELIABLE_QOS])
        for i in range(count):
            writer.write('/cli/a', 10**18 + i * 10**7,
                         bytes(store.serialize_cdr(cls(data=f'{i}' * 50), cls.__msgtype__)))
    return path


def in_process(capsys, executable: str, *args: str) -> subprocess.CompletedProcess:
    """Run an executable's main() in this process, for an error it gives before ROS starts."""
    module = importlib.import_module(f'rov_bag_tools.{executable}')
    code = module.main([executable, *args])
    out = capsys.readouterr()
    return subprocess.CompletedProcess([executable, *args], code, out.out, out.err)


def expect_error(done: subprocess.CompletedProcess, *words: str) -> None:
    assert done.returncode == 2, done.stdout + done.stderr
    assert 'Traceback' not in done.stderr, done.stderr
    for word in words:
        assert word in done.stderr, done.stderr


@pytest.mark.unit  # refused before ROS starts: bag_play's main in this process
def test_bad_bags_are_named(tmp_path, capsys):
    def run(*args: str) -> subprocess.CompletedProcess:
        return in_process(capsys, *args)
    # Missing.
    expect_error(run('bag_play', str(tmp_path / 'absent')), 'does not exist')
    # Truncated mcap, with its metadata.yaml.
    bag = good_bag(tmp_path / 'truncated')
    mcap = bag / 'truncated.mcap'
    mcap.write_bytes(mcap.read_bytes()[:-400])
    expect_error(run('bag_play', str(bag)), 'truncated', '--recover')
    # Garbage bytes where the storage should be.
    bag = good_bag(tmp_path / 'garbage')
    (bag / 'garbage.mcap').write_bytes(b'\x13\x37 definitely not mcap ' * 64)
    expect_error(run('bag_play', str(bag)), 'magic')
    # metadata.yaml promising messages that are not there.
    bag = good_bag(tmp_path / 'liar')
    meta = yaml.safe_load((bag / 'metadata.yaml').read_text())
    meta['rosbag2_bagfile_information']['topics_with_message_count'][0]['message_count'] = 80
    (bag / 'metadata.yaml').write_text(yaml.safe_dump(meta))
    expect_error(run('bag_play', str(bag)), 'promises 80, storage holds 50')


def test_truncated_bag_recovers_on_request(tmp_path):
    bag = good_bag(tmp_path / 'truncated')
    mcap = bag / 'truncated.mcap'
    mcap.write_bytes(mcap.read_bytes()[:-400])  # the summary goes, the chunk stays
    done = run('bag_play', str(bag), '--recover', '--rate', '100', '--no-progress')
    assert done.returncode == 0, done.stderr
    assert 'salvaged 50 complete messages' in done.stderr
    assert 'published 50 messages' in done.stdout


def test_unknown_message_type_is_named(tmp_path):
    out = tmp_path / 'unknown'
    with Writer(out, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        conn = writer.add_connection('/thing', 'nosuch_msgs/msg/Thing', msgdef='int32 x',
                                     rihs01='RIHS01_' + '0' * 64,
                                     offered_qos_profiles=[to_rosbags_qos(RELIABLE_QOS)])
        writer.write(conn, 10**18, b'\x00\x01\x00\x00\x05\x00\x00\x00')
    expect_error(run('bag_play', str(out)), 'nosuch_msgs/msg/Thing', '/thing')


def test_player_refuses_bad_options(tmp_path):
    bag = good_bag(tmp_path / 'bag')
    expect_error(run('bag_play', str(bag), '--topics', '/nope'), '/nope', '/cli/a')
    expect_error(run('bag_play', str(bag), '--start-offset', '5'), 'past the end')
    expect_error(run('bag_play', str(bag), '--remap', 'no_separator'), 'from:=to')
    expect_error(run('bag_play', str(bag), '--rate', '0'), '--rate')


def test_recorder_refuses_bad_options(tmp_path):
    expect_error(run('bag_record', '-o', str(tmp_path / 'x')), '--all')
    (tmp_path / 'there').mkdir()
    expect_error(run('bag_record', '/a', '-o', str(tmp_path / 'there')), 'exists')


def test_waiting_for_subscribers_that_never_come_is_a_named_error(tmp_path):
    # Nobody subscribes here: the per-topic count is waited for, then named with what
    # was seen, instead of playing into the void.
    bag = good_bag(tmp_path / 'lonely', count=5)
    done = run('bag_play', str(bag), '--wait-for', '/cli/a=2', '--wait-timeout', '1',
               '--no-progress')
    expect_error(done, 'waited 1 s for the subscribers of: /cli/a (0 of 2)')
    expect_error(run('bag_play', str(bag), '--wait-for', '/cli/a=two'), 'bad --wait-for')
