# SPDX-License-Identifier: Apache-2.0
"""The scripted operator session: deterministic, long enough, and holding its episodes."""
import hashlib
import json
import math
from pathlib import Path
import subprocess

import numpy as np
import pytest
from rov_bag_tools.bagio import BagReader, jazzy_typestore
from rov_common.processes import executable
from rov_teleop_bringup.session import (
    compare_sessions,
    hand_model,
    mapping_defaults,
    quaternion,
    SessionConfig,
    SessionGenerator,
    write_session,
)

pytestmark = pytest.mark.unit

REPO = Path(__file__).resolve().parents[3]


def digest(path: Path) -> str:
    """Return a file's SHA-256: large files are compared by digest, never with ==."""
    return hashlib.sha256(path.read_bytes()).hexdigest()


@pytest.fixture(scope='module')
def session(tmp_path_factory):
    """Generate the session and decode it: {topic: [(receive ns, message)]}."""
    out = tmp_path_factory.mktemp('a') / 'operator_session'
    write_session(out)
    store = jazzy_typestore()
    decoded = {}
    with BagReader(out) as reader:
        for msg in reader.messages():
            decoded.setdefault(msg.topic, []).append(
                (msg.stamp_ns, store.deserialize_cdr(msg.data, msg.msgtype)))
        topics = reader.topics
    return out, topics, decoded


def test_same_seed_same_bytes(session, tmp_path):
    # On one machine (one zstd build) the same seed writes the same file.
    out, _, _ = session
    again = tmp_path / 'operator_session'
    write_session(again)
    assert digest(again / 'operator_session.mcap') == digest(out / 'operator_session.mcap')
    assert (again / 'metadata.yaml').read_text() == (out / 'metadata.yaml').read_text()
    assert compare_sessions(again, out) == []
    other = tmp_path / 'seed8' / 'operator_session'
    write_session(other, SessionConfig(seed=8))
    assert digest(other / 'operator_session.mcap') != digest(out / 'operator_session.mcap')
    differences = compare_sessions(other, out)
    assert differences and all('message' in line for line in differences)


def test_the_committed_session_is_what_the_generator_writes(session):
    # Across machines the values must agree, not the bytes: the compressed chunks depend
    # on the zstd build, and a double may differ in its last bit between CPUs.
    out, _, _ = session
    committed = REPO / 'bags' / 'operator_session'
    if not (committed / 'metadata.yaml').is_file():
        pytest.skip(f'no committed session at {committed}')
    assert compare_sessions(out, committed) == []


def test_session_comparison_names_the_first_difference(session, tmp_path):
    base, _, _ = session
    moved = tmp_path / 'b' / 'operator_session'
    write_session(moved, SessionConfig(jitter_px=1.2 + 1e-6))
    differences = compare_sessions(base, moved)
    assert differences[0].startswith('message ') and 'poses[' in differences[0]
    assert len(differences) <= 10


def test_topics_rates_duration_and_size(session):
    out, topics, decoded = session
    assert {n: t.msgtype for n, t in topics.items()} == {
        '/hand/landmarks': 'geometry_msgs/msg/PoseArray',
        '/head/pose': 'geometry_msgs/msg/PoseStamped', '/joy': 'sensor_msgs/msg/Joy'}
    assert all(t.qos[0].reliability == 'best_effort' for t in topics.values())
    size = sum(f.stat().st_size for f in out.iterdir())
    assert size < 2_000_000
    for topic, rate in (('/hand/landmarks', 30.0), ('/head/pose', 30.0), ('/joy', 25.0)):
        stamps = np.array([m.header.stamp.sec + m.header.stamp.nanosec * 1e-9
                           for _, m in decoded[topic]])
        assert stamps[-1] - stamps[0] >= 60.0
        assert np.diff(stamps) == pytest.approx(1.0 / rate, abs=1e-6)
        received = np.array([t for t, _ in decoded[topic]]) * 1e-9
        assert np.all(received >= stamps)  # received after the frame was taken


def test_hand_opens_closes_is_lost_and_has_one_nan(session):
    _, _, decoded = session
    seen = [(t, m) for t, m in decoded['/hand/landmarks'] if m.poses]
    assert all(len(m.poses) == 21 for _, m in seen)
    for _, m in seen:
        for p in m.poses:
            assert (p.orientation.x, p.orientation.y, p.orientation.z,
                    p.orientation.w) == (0.0, 0.0, 0.0, 1.0)

    def spread(m) -> float:
        """Mean fingertip distance from the wrist over the palm length (open ~2, fist ~1)."""
        xy = np.array([[p.position.x, p.position.y] for p in m.poses])
        palm = np.linalg.norm(xy[9] - xy[0])
        return float(np.mean(np.linalg.norm(xy[[8, 12, 16, 20]] - xy[0], axis=1)) / palm)

    states = []
    for _, m in seen:
        xy = np.array([[p.position.x, p.position.y] for p in m.poses])
        if not np.all(np.isfinite(xy)):
            continue
        assert np.all((xy >= 0) & (xy <= [640, 480]))
        state = 'open' if spread(m) > 1.5 else 'fist'
        if not states or states[-1] != state:
            states.append(state)
    assert states == ['open', 'fist', 'open']
    nan_frames = [m for _, m in decoded['/hand/landmarks']
                  if any(math.isnan(p.position.x) for p in m.poses)]
    assert len(nan_frames) == 1
    # Hand-loss episode: empty frames while the hand is closed (between open episodes).
    sequence = ['none' if not m.poses else 'hand' for _, m in decoded['/hand/landmarks']]
    runs = [k for i, k in enumerate(sequence) if i == 0 or sequence[i - 1] != k]
    assert runs == ['none', 'hand', 'none', 'hand', 'none']


def test_head_pose_has_face_loss_nan_and_a_pitch_nod(session):
    _, _, decoded = session
    losses, nans, pitches = 0, 0, []
    previous_lost = False
    for _, m in decoded['/head/pose']:
        q = m.pose.orientation
        values = (q.x, q.y, q.z, q.w)
        if any(math.isnan(v) for v in values):
            nans += 1
            continue
        lost = values == (0.0, 0.0, 0.0, 0.0)
        losses += lost and not previous_lost
        previous_lost = lost
        if not lost:
            assert sum(v * v for v in values) == pytest.approx(1.0)
            pitches.append(math.asin(2 * (q.w * q.y - q.z * q.x)))
    assert losses == 1
    assert nans == 1
    assert max(pitches) > 0.25  # nods down to tilt the camera
    assert min(pitches) < -0.15  # and looks up later


def test_joy_enable_forward_and_depth(session):
    _, _, decoded = session
    joys = [m for _, m in decoded['/joy']]
    assert all(len(m.axes) == 6 and len(m.buttons) == 11 for m in joys)
    enabled = [bool(m.buttons[4]) for m in joys]
    assert enabled[0] is False and enabled[-1] is False
    assert sum(enabled) / 25.0 == pytest.approx(64.0, abs=0.1)
    assert max(m.axes[1] for m in joys) > 0.55
    assert min(m.axes[1] for m in joys) < -0.25
    assert min(m.axes[4] for m in joys) < -0.65  # dive: stick down
    assert max(m.axes[4] for m in joys) > 0.45  # rise: stick up
    assert all(m.axes[2] == 1.0 and m.axes[5] == 1.0 for m in joys)


def test_episodes_are_in_the_metadata(session):
    out, _, _ = session
    import yaml
    meta = yaml.safe_load((out / 'metadata.yaml').read_text())
    custom = json.loads(meta['rosbag2_bagfile_information']['custom_data']['rov_sim.session'])
    assert custom['seed'] == 7
    assert any('grasp' in e[2] for e in custom['episodes'])


def test_hand_model_and_quaternion_basics():
    open_hand, fist = hand_model(1.0), hand_model(0.0)
    assert open_hand.shape == (21, 3)
    assert np.all(open_hand[[8, 12, 16, 20], 1] > 1.5)  # fingertips well above the wrist
    assert np.all(fist[[8, 12, 16, 20], 1] < 1.2)
    assert np.all(fist[[6, 10, 14, 18], 2] > 0.3)  # knuckles curled toward the camera
    assert np.all(fist[[8, 12, 16, 20], 2] > 0.1)
    x, y, z, w = quaternion(0.0, 0.3)
    assert (x, z) == (0.0, 0.0) and y == pytest.approx(math.sin(0.15))
    gen = SessionGenerator()
    assert len(gen.messages()) == 2 * 2161 + 1801


def test_joy_indices_follow_the_mapping_config(tmp_path):
    cfg = tmp_path / 'mapping.yaml'
    cfg.write_text('mapping_node:\n  ros__parameters:\n    axis_forward: 0\n'
                   '    axis_depth: 3\n    enable_button: 5\n')
    assert mapping_defaults(cfg) == {'forward_axis': 0, 'depth_axis': 3, 'enable_button': 5}
    assert mapping_defaults(tmp_path / 'absent.yaml') == {}


@pytest.mark.e2e
def test_session_generate_executable(tmp_path):
    exe = executable('rov_teleop_bringup', 'session_generate')
    out = tmp_path / 'operator_session'
    done = subprocess.run([str(exe), '--out', str(out)], capture_output=True, text=True,
                          timeout=120)
    assert done.returncode == 0, done.stderr
    assert 'wrote' in done.stdout
    refused = subprocess.run([str(exe), '--out', str(out)], capture_output=True, text=True,
                             timeout=120)
    assert refused.returncode == 2
    assert '--force' in refused.stderr and 'Traceback' not in refused.stderr
    committed = REPO / 'bags' / 'operator_session'
    if (committed / 'metadata.yaml').is_file():
        assert compare_sessions(out, committed) == []


def test_the_trained_gesture_model_reads_the_scripted_hand():
    """The synthetic hand must look like a hand to the real classifier, or the chain fails."""
    gesture = pytest.importorskip('rov_teleop_perception.gesture_model')
    preprocess = pytest.importorskip('rov_teleop_perception.preprocess')
    classifier = gesture.GestureClassifier.load()
    generator = SessionGenerator()
    script = generator.script
    times = np.arange(33.2, 60.0, 0.5)
    features = np.array([preprocess.preprocess_landmarks(generator.landmarks_px(t)[:, :2])
                         for t in times])
    p_open = classifier.predict_proba(features)[:, 0]
    expected_open = np.array([script.openness(t) > 0.5 for t in times])
    settled = np.array([abs(script.openness(t) - 0.5) > 0.4 for t in times])
    assert np.all((p_open > 0.5)[settled] == expected_open[settled]), p_open
