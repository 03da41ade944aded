# SPDX-License-Identifier: Apache-2.0
"""The main job checks its inputs before it starts anything, and stops at once on a dead source.

A bad session, video or camera ends the run with one line and exit code 1, before any
node runs (no logs folder appears). A perception source that the landmark node reports
unusable mid-run stops the run at once instead of replaying a session nobody is in.
"""
from pathlib import Path
import subprocess
import time

import cv2
import numpy as np
import pytest
from rov_common.processes import executable
from rov_teleop_bringup.chain import ChainConfig, ChainError, ChainRun
from rov_teleop_bringup.session_report import RunSummary

pytestmark = pytest.mark.e2e

REPO = Path(__file__).resolve().parents[3]
SESSION = REPO / 'bags' / 'operator_session'


def demo(tmp_path: Path, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run([executable('rov_teleop_bringup', 'teleop_demo'), *args,
                           '--out', str(tmp_path / 'out')], capture_output=True, text=True,
                          timeout=120)


def refused(done: subprocess.CompletedProcess, tmp_path: Path, *words: str) -> str:
    assert done.returncode == 1, done.stdout + done.stderr
    lines = [line for line in done.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith('teleop_demo: '), done.stderr
    assert 'Traceback' not in done.stderr
    for word in words:
        assert word in lines[0], lines[0]
    assert not (tmp_path / 'out' / 'logs').exists(), 'a node was started'
    return lines[0]


@pytest.mark.e2e
def test_a_missing_video_is_refused_before_anything_starts(tmp_path):
    refused(demo(tmp_path, '--video', str(tmp_path / 'nonexistent.mp4')), tmp_path,
            'video not found')


@pytest.mark.e2e
def test_a_garbage_video_is_refused_before_anything_starts(tmp_path):
    garbage = tmp_path / 'garbage.mp4'
    garbage.write_bytes(np.random.default_rng(1).integers(0, 256, 5000, np.uint8).tobytes())
    refused(demo(tmp_path, '--video', str(garbage)), tmp_path, 'OpenCV cannot open')


@pytest.mark.e2e
def test_an_absent_camera_is_refused_before_anything_starts(tmp_path):
    refused(demo(tmp_path, '--camera', '63'), tmp_path, 'camera 63')


@pytest.mark.e2e
def test_a_rate_with_a_real_vehicle_is_refused_in_one_line(tmp_path):
    # A real vehicle or SITL runs in real time: --rate 3 cannot make it faster.
    line = refused(demo(tmp_path, '--rate', '3', '--connection', 'udpin:127.0.0.1:14999'),
                   tmp_path, '--rate 3', '--connection', 'real time')
    assert 'use --rate 1' in line


@pytest.mark.unit
@pytest.mark.parametrize('extra', [{'tether': 'outage'}, {'video': 'clip.mp4'},
                                   {'rate': 0.0}])
def test_other_real_time_sources_refuse_a_rate_too(tmp_path, extra):
    config = ChainConfig(SESSION, tmp_path, **{'rate': 2.0, **extra})
    with pytest.raises(ChainError, match='--rate'):
        ChainRun(config).check_rate()


@pytest.mark.unit
def test_a_rate_of_one_is_real_time_and_any_other_simulated_time(tmp_path):
    assert not ChainRun(ChainConfig(SESSION, tmp_path)).sim_time
    run = ChainRun(ChainConfig(SESSION, tmp_path, rate=5.0))
    params = run.node_params(5760)
    assert all(values['use_sim_time'] for values in params.values())
    assert params['sim_node']['speed'] == 5.0 and params['sim_node']['publish_clock']


@pytest.mark.e2e
def test_a_truncated_session_is_refused_with_a_remedy_it_has(tmp_path):
    session = tmp_path / 'operator_session'
    session.mkdir()
    (session / 'metadata.yaml').write_bytes((SESSION / 'metadata.yaml').read_bytes())
    data = (SESSION / 'operator_session.mcap').read_bytes()
    (session / 'operator_session.mcap').write_bytes(data[:300_000])
    line = refused(demo(tmp_path, '--session', str(session)), tmp_path,
                   'cannot be played', 'session_generate')
    assert '--recover' not in line, 'teleop_demo has no --recover'


@pytest.mark.chain
def test_a_source_the_landmark_node_cannot_use_stops_the_run_at_once(tmp_path):
    # The video passes the runner's check; the landmark node is then pointed elsewhere,
    # as a camera that stops or a file that vanishes would leave it.
    video = tmp_path / 'clip.avi'
    writer = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*'MJPG'), 10, (64, 48))
    for i in range(5):
        writer.write(np.full((48, 64, 3), 40 * i, np.uint8))
    writer.release()
    config = ChainConfig(session=SESSION, out_dir=tmp_path / 'run', video=str(video),
                         play_topics=['/joy'],
                         extra_params={'landmark_node': {'source': str(tmp_path / 'gone.mp4')}})
    started = time.monotonic()
    with pytest.raises(ChainError, match='landmark node reports its source unusable'):
        ChainRun(config).run()
    # The session is 72 s long; the run stopped long before it could have played it.
    assert time.monotonic() - started < 60.0


@pytest.mark.unit
def test_the_summary_says_unknown_without_ground_truth():
    text = RunSummary(source='vehicle telemetry (bridge odom)', grasped=None,
                      delivered=None, domain_id=42, domain_source='from ROS_DOMAIN_ID').text()
    assert 'objects grasped     unknown' in text and 'objects delivered   unknown' in text
    assert 'ROS domain          42 (from ROS_DOMAIN_ID)' in text
    assert 'objects grasped     none' in RunSummary().text()


@pytest.mark.unit
def test_a_run_takes_the_users_domain_or_leases_a_free_one(monkeypatch, tmp_path):
    monkeypatch.setenv('ROS_DOMAIN_ID', '77')
    given = ChainRun(ChainConfig(SESSION, tmp_path / 'a'))
    assert given.take_domain() == 77 and given.domain_source == 'from ROS_DOMAIN_ID'
    assert given.env['ROS_DOMAIN_ID'] == '77'
    given.release_domain()
    monkeypatch.delenv('ROS_DOMAIN_ID')
    first, second = (ChainRun(ChainConfig(SESSION, tmp_path / name)) for name in 'bc')
    try:
        # Two runs at once: two domains, neither the default 0 of a live stack.
        domains = {first.take_domain(), second.take_domain()}
        assert len(domains) == 2 and 0 not in domains
        assert first.domain_source == 'leased, free on this host'
        assert first.env['ROS_DOMAIN_ID'] == str(first.domain_id)
    finally:
        first.release_domain()
        second.release_domain()
