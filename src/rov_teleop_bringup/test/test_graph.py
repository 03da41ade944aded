# SPDX-License-Identifier: Apache-2.0
"""launch/teleop.launch.xml is the one description of the graph, and the main job starts it.

The reader (rov_teleop_bringup.graph) against the installed file; the main job's process
start (ChainRun.start_nodes, processes recorded instead of started) against the file read
here on its own with xml.etree; and the file run by `ros2 launch` where a full ROS 2
install has it.
"""
from pathlib import Path
import shutil
import signal
import subprocess
import time
import xml.etree.ElementTree as ET

from ament_index_python.packages import get_package_prefix, get_package_share_directory
import pytest
from rov_teleop_bringup.chain import ChainConfig, ChainRun, ChainStoppedError
from rov_teleop_bringup.graph import launch_nodes, launch_path, LaunchError

from rov_teleop_bringup import chain

pytestmark = [pytest.mark.unit, pytest.mark.timeout(60)]
SESSION = Path(__file__).resolve().parents[3] / 'bags' / 'operator_session'


def test_the_reader_gives_the_nodes_their_files_conditions_and_respawn():
    every = launch_nodes({'use_sim': True, 'camera': True, 'connection': 'udpin:0.0.0.0:1'})
    assert [n.name for n in every] == ['sim_node', 'mavlink_bridge', 'mapping_node',
                                       'gesture_node', 'landmark_node']
    for node in every:
        assert node.param_files and all(f.is_file() for f in node.param_files), node
    bridge = every[1]
    assert (bridge.package, bridge.executable) == ('rov_mavlink_bridge', 'bridge_node')
    assert bridge.params == {'connection': 'udpin:0.0.0.0:1'}
    assert bridge.respawn and bridge.respawn_delay == pytest.approx(1.0)
    assert not any(n.respawn for n in every if n is not bridge)
    assert [n.name for n in launch_nodes({'use_sim': False, 'camera': False})] == [
        'mavlink_bridge', 'mapping_node', 'gesture_node']
    assert bridge.ros_args() == ['-r', '__node:=mavlink_bridge']


@pytest.mark.parametrize('body,words', [
    ('<include file="x.launch.xml"/>', '<include>'),
    ('<node pkg="a" exec="b" output="screen"/>', "['output']"),
    ('<node pkg="a" exec="b" if="maybe"/>', 'not a launch condition'),
    ('<node pkg="a" exec="b"><env name="X" value="1"/></node>', '<env>'),
])
def test_the_reader_refuses_what_the_main_job_would_leave_out(tmp_path, body, words):
    path = tmp_path / 'x.launch.xml'
    path.write_text(f'<launch>{body}</launch>')
    with pytest.raises(LaunchError, match=words.replace('[', r'\[').replace(']', r'\]')):
        launch_nodes(path=path)


def launch_file_on_its_own(args: dict[str, str]) -> list[dict]:
    """Read the launch file without the reader: what ros2 launch would start."""
    root = ET.parse(launch_path()).getroot()
    values = {a.get('name'): a.get('default') for a in root.iter('arg')} | args

    def sub(text: str) -> str:
        for name, value in values.items():
            text = text.replace(f'$(var {name})', value)
        while '$(find-pkg-share ' in text:
            start = text.index('$(find-pkg-share ')
            end = text.index(')', start)
            text = text[:start] + get_package_share_directory(text[start + 17:end]) + \
                text[end + 1:]
        return text
    nodes = []
    for element in root.iter('node'):
        if 'if' in element.attrib and sub(element.get('if')) != 'true':
            continue
        nodes.append({
            'name': element.get('name'),
            'exe': str(Path(get_package_prefix(element.get('pkg'))) / 'lib' /
                       element.get('pkg') / element.get('exec')),
            'files': [sub(p.get('from')) for p in element.iter('param') if p.get('from')],
            'remaps': [f'{r.get("from")}:={r.get("to")}' for r in element.iter('remap')]})
    return nodes


class Recorded:
    """Stands in for rov_common.processes.Process: notes what would have been started."""

    started: list = []

    def __init__(self, name, argv, log_path, env=None) -> None:
        self.name, self.argv, self.env = name, list(argv), env
        Recorded.started.append(self)


@pytest.mark.parametrize('config,args', [
    ({}, {'use_sim': 'true', 'camera': 'false'}),
    ({'video': 'clip.mp4'}, {'use_sim': 'true', 'camera': 'true'}),
    ({'connection': 'udpin:0.0.0.0:14550'}, {'use_sim': 'false', 'camera': 'false'}),
], ids=['bundled session', 'video', 'real vehicle'])
def test_the_main_job_starts_exactly_what_the_launch_file_starts(tmp_path, monkeypatch,
                                                                 config, args):
    monkeypatch.setattr(chain, 'Process', Recorded)
    Recorded.started = []
    run = ChainRun(ChainConfig(session=SESSION, out_dir=tmp_path, **config))
    run.log_dir.mkdir(parents=True)
    run.domain_id = 1
    run.start_nodes()
    expected = launch_file_on_its_own(args)
    assert [p.name for p in Recorded.started] == [n['name'] for n in expected]
    for proc, node in zip(Recorded.started, expected):
        assert proc.argv[0] == node['exe']
        files = [proc.argv[i + 1] for i, a in enumerate(proc.argv) if a == '--params-file']
        assert all(f in files for f in node['files']), (files, node['files'])
        assert f'__node:={node["name"]}' in proc.argv
        assert all(r in proc.argv for r in node['remaps'])
    # Composed: one process, given the same launch arguments.
    Recorded.started = []
    run.config.composed = True
    run.start_nodes()
    (composed,) = Recorded.started
    assert ('--no-sim' in composed.argv) == (args['use_sim'] == 'false')
    assert ('--landmarks' in composed.argv) == (args['camera'] == 'true')


@pytest.mark.e2e
@pytest.mark.timeout(120)
def test_ros2_launch_starts_the_launch_files_graph(tmp_path):
    if shutil.which('ros2') is None:
        pytest.skip('no ros2 command here: the ROS 2 launch system (launch, launch_ros, '
                    'ros2launch) is not on the package index for this Python, so only a '
                    'full ROS 2 Jazzy install runs the launch file itself')
    log = tmp_path / 'launch.log'
    with open(log, 'w') as out:
        proc = subprocess.Popen(['ros2', 'launch', 'rov_teleop_bringup', 'teleop.launch.xml',
                                 'camera:=false', 'connection:=tcp:127.0.0.1:5760'],
                                stdout=out, stderr=subprocess.STDOUT, start_new_session=True)
    want = {n.name for n in launch_nodes({'camera': False})}
    seen: set[str] = set()
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and not want <= seen:
            listed = subprocess.run(['ros2', 'node', 'list'], capture_output=True, text=True,
                                    timeout=30).stdout
            seen = {line.strip().lstrip('/') for line in listed.splitlines()}
            time.sleep(1.0)
    finally:
        proc.send_signal(signal.SIGINT)
        proc.wait(30)
    assert want <= seen, (want, seen, log.read_text()[-2000:])


def test_a_stop_whose_exception_was_swallowed_is_raised_at_the_next_supervision(tmp_path):
    run = ChainRun(ChainConfig(session=SESSION, out_dir=tmp_path))
    try:
        run.interrupt('SIGTERM')
    except ChainStoppedError:
        pass   # as an at-fork hook or a finalizer swallows it ("Exception ignored")
    with pytest.raises(ChainStoppedError, match='SIGTERM'):
        run.supervise()
