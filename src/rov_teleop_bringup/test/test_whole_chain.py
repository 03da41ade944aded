"""Whole-chain regression: the bundled session through every node, compared with its golden.

Every node runs for real, over real DDS and real MAVLink.

Both ways of running are covered: every node in its own process (through the ChainRun
API the regression command uses), and all nodes composed in one process (through the
main job's own executable, as README's first command runs it).
Re-bless after an intended change (see bags/README.md):
    tools/ros2run rov_teleop_bringup chain_regress --golden bags/operator_session_golden --bless
"""
import json
from pathlib import Path
import subprocess

from ament_index_python.packages import get_package_share_directory
import pytest
from rov_common.processes import executable
from rov_teleop_bringup.chain import ChainConfig, ChainRun
from rov_teleop_bringup.golden import compare, load_series, report
from rov_teleop_bringup.session_report import summarise, World

REPO = Path(__file__).resolve().parents[3]
SESSION = REPO / 'bags' / 'operator_session'
DEMO = executable('rov_teleop_bringup', 'teleop_demo')
GOLDEN = REPO / 'bags' / 'operator_session_golden'


def check_against_golden(bag: Path, world: World) -> None:
    results = compare(load_series(GOLDEN), load_series(bag))
    text = report(results)
    print(text)
    assert all(r.passed for r in results), f'the run differs from the golden:\n{text}'
    # Beyond "same as before": the run did the job the session scripts.
    summary, _ = summarise(bag, world)
    assert summary.grasped == ['sample'], f'the sample was not grasped:\n{summary.text()}'
    assert summary.delivered == ['sample'], f'not delivered to the zone:\n{summary.text()}'
    assert summary.max_depth > 1.0, summary.text()
    assert summary.distance > 3.0, summary.text()


def test_session_through_separate_processes_matches_golden(tmp_path):
    run = ChainRun(ChainConfig(session=SESSION, out_dir=tmp_path))
    bag = run.run()
    check_against_golden(bag, World.from_params(*run.sim_param_files()))


def test_main_job_composed_in_one_process_matches_golden(tmp_path):
    out = tmp_path / 'demo'
    proc = subprocess.run([executable('rov_teleop_bringup', 'teleop_demo'), '--composed',
                           '--session', str(SESSION), '--out', str(out)],
                          capture_output=True, text=True, timeout=400)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    assert 'run summary' in proc.stdout and 'objects grasped' in proc.stdout
    assert (out / 'run.png').stat().st_size > 10_000
    summary = json.loads((out / 'summary.json').read_text())
    assert summary['delivered'] == ['sample']
    world = World.from_params(*ChainRun(ChainConfig(SESSION, out)).sim_param_files())
    check_against_golden(out / 'run_bag', world)


def test_golden_bag_is_committed_and_aligned():
    if not (GOLDEN / 'metadata.yaml').is_file():
        pytest.fail(f'no golden run at {GOLDEN}: bless one (see bags/README.md)')
    series = load_series(GOLDEN)
    for topic in ('cmd_vel', 'cmd_depth', 'cmd_camera_tilt', 'cmd_gripper', 'hand/state',
                  'sim_node/odom', 'sim_node/grasped'):
        assert series.get(topic) and series[topic].values, f'golden lacks {topic}'


def test_main_job_against_a_vehicle_it_does_not_start(tmp_path, free_port):
    # --connection: the demo starts no simulator and talks to whatever listens there,
    # here sim_server without ROS, as ArduSub SITL would be; positions then come from
    # the vehicle's own telemetry through the bridge.
    port = free_port('tcp')
    world = Path(get_package_share_directory('rov_teleop_bringup')) / 'config' / \
        'operator_session_world.yaml'
    vehicle = subprocess.Popen([executable('rov_sim', 'sim_server'), '--tcp-port', str(port),
                                '--config', str(world)], stdout=subprocess.PIPE, text=True)
    try:
        assert 'sim ready' in vehicle.stdout.readline()
        out = tmp_path / 'demo'
        proc = subprocess.run([DEMO, '--session', str(SESSION),
                               '--connection', f'tcp:127.0.0.1:{port}', '--out', str(out)],
                              capture_output=True, text=True, timeout=400)
    finally:
        vehicle.terminate()
        vehicle.wait(10)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    assert 'positions from      vehicle telemetry' in proc.stdout
    summary = json.loads((out / 'summary.json').read_text())
    assert summary['distance'] > 3.0 and summary['max_depth'] > 1.0, proc.stdout


def test_main_job_on_the_real_video(tmp_path, shared_data):
    # An image-level session built at test time: the real hand video (a fist, then one
    # to five fingers) through the landmark node and the whole chain, the gamepad from
    # the bundled session.
    video = shared_data / 'hand_videos' / 'coderenko007_hand.mp4'
    out = tmp_path / 'video'
    proc = subprocess.run([DEMO, '--session', str(SESSION),
                           '--video', str(video), '--out', str(out)],
                          capture_output=True, text=True, timeout=400)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    series = load_series(out / 'run_bag')
    states = {v['hand_open'] for v in series['hand/state'].values if 'hand_open' in v}
    assert states == {0.0, 1.0}, 'the video shows a fist and an open hand'
    speeds = [v['gripper'] for v in series['cmd_gripper'].values]
    assert max(speeds) > 0.3 and min(speeds) < -0.3, 'the hand opened and closed the gripper'


def label_at(records: list[dict], stamp: float) -> dict:
    """Return the offline record of the frame nearest to a stamp (s from the first frame)."""
    return min(records, key=lambda r: abs(r['stamp'] - stamp))


def test_main_job_on_an_image_session_bag_matches_the_perception_core(tmp_path, shared_data):
    # An image-level session built at test time (the frames of the real video as JPEG on
    # /image_raw/compressed, a gamepad script beside them): the main job sees the image
    # topic and brings in the landmark node, so the chain runs from camera images to
    # MAVLink. Its hand states must agree with the ROS-free perception core run offline
    # on the same video, frame by frame.
    video = shared_data / 'hand_videos' / 'coderenko007_hand.mp4'
    session = tmp_path / 'image_session'
    made = subprocess.run([executable('rov_teleop_bringup', 'session_generate'), '--from-video',
                           str(video), '--out', str(session)],
                          capture_output=True, text=True, timeout=120)
    assert made.returncode == 0, made.stderr
    assert '/image_raw/compressed 493' in made.stdout
    out = tmp_path / 'demo'
    proc = subprocess.run([DEMO, '--session', str(session),
                           '--out', str(out)], capture_output=True, text=True, timeout=400)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    assert (out / 'logs' / 'landmark_node.log').is_file(), 'the landmark node did not run'
    offline = subprocess.run([executable('rov_teleop_perception', 'perception_offline'),
                              str(video)], capture_output=True, text=True, timeout=300)
    assert offline.returncode == 0, offline.stderr[-3000:]
    records = [json.loads(line) for line in offline.stdout.splitlines() if line.strip()]
    assert len(records) == 493

    series = load_series(out / 'run_bag')
    compared = agreed = 0
    for stamp, values in zip(series['hand/state'].stamps, series['hand/state'].values):
        if stamp is None or stamp < 0 or 'hand_open_probability' not in values:
            continue
        compared += 1
        chain_open = values['hand_open_probability'] >= 0.5
        agreed += chain_open == (label_at(records, stamp)['label'] == 'open')
    # The landmark node drops frames it cannot keep up with (it works on the newest),
    # so the chain classifies a part of them; every hand it saw must be classified.
    assert compared > 100, f'only {compared} hand states from the chain'
    assert agreed >= 0.95 * compared, f'{agreed}/{compared} frames agree with offline'
    speeds = [v['gripper'] for v in series['cmd_gripper'].values]
    assert max(speeds) > 0.3 and min(speeds) < -0.3, 'the hand opened and closed the gripper'
