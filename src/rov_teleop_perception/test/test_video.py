# SPDX-License-Identifier: Apache-2.0
"""The real hand video through the node: as Image messages, and read by the node itself."""
import json
from pathlib import Path
import sys

import numpy as np
import pytest

pytestmark = pytest.mark.e2e

sys.path.insert(0, str(Path(__file__).resolve().parent))
from landmark_harness import Harness  # noqa: E402

OPEN_RANGES = ((161, 238), (438, 492))
FIST_FRAMES = (0, 30)


def check_video_labels(labels: dict[int, str | None], n_frames: int) -> None:
    """Assert a hand in most frames, the open spans open and the first frames a fist."""
    found = sum(v is not None for v in labels.values())
    assert found >= 0.9 * n_frames, f'hand found in only {found}/{n_frames} frames'
    for lo, hi in OPEN_RANGES:
        span = [labels.get(i) for i in range(lo, hi + 1) if i in labels]
        rate = sum(v == 'open' for v in span) / len(span)
        print(f'frames {lo}-{hi}: {rate:.0%} open')
        assert rate >= 0.8, f'frames {lo}-{hi} open in only {rate:.0%}'
    lo, hi = FIST_FRAMES
    span = [labels.get(i) for i in range(lo, hi + 1) if i in labels]
    rate = sum(v == 'closed' for v in span) / len(span)
    print(f'frames {lo}-{hi}: {rate:.0%} closed')
    assert rate >= 0.8, f'the first fist frames are closed in only {rate:.0%}'


@pytest.mark.node
@pytest.mark.shared_data
def test_video_as_image_stream_through_the_node(rclpy_init, spin, shared_data):
    from rov_teleop_perception.gesture_model import GestureClassifier
    from rov_teleop_perception.sources import FrameSource
    clf = GestureClassifier.load()
    h = Harness(spin, enable_face=False, model_complexity=1)
    labels: dict[int, str | None] = {}
    try:
        with FrameSource(str(shared_data / 'hand_videos' / 'coderenko007_hand.mp4')) as src:
            for frame in src:
                if frame.index % 2:
                    continue    # every other frame (15 fps) keeps the test short
                # Lock-step (stamp = frame index) keeps the test independent of CPU load.
                img = h.publish_rgb(frame.rgb, sec=frame.index)
                msg = h.hand_for(frame.index, timeout=20.0, resend=img)
                assert msg is not None, f'no answer for frame {frame.index}'
                assert msg.header.stamp.sec == frame.index
                if msg.poses:
                    px = np.array([(p.position.x, p.position.y) for p in msg.poses])
                    labels[frame.index] = ('open' if clf.predict_proba_open(px) >= 0.5
                                           else 'closed')
                else:
                    labels[frame.index] = None
    finally:
        h.close()
    assert len(labels) == 247
    check_video_labels(labels, 247)


@pytest.mark.shared_data
def test_offline_runner_on_the_video(ros_process, shared_data, tmp_path):
    out = tmp_path / 'video.jsonl'
    proc = ros_process('rov_teleop_perception', 'perception_offline',
                       str(shared_data / 'hand_videos' / 'coderenko007_hand.mp4'),
                       '--no-face', '--model-complexity', '0', '--every', '2',
                       '-o', str(out))
    proc.proc.wait(timeout=180)
    assert proc.proc.returncode == 0, proc.output()
    records = [json.loads(line) for line in out.read_text().splitlines()]
    assert [r['index'] for r in records] == list(range(0, 493, 2))
    assert records[15]['stamp'] == pytest.approx(30 / 29.6, abs=0.05)
    for r in records:
        assert set(r) >= {'index', 'name', 'stamp', 'hand_found', 'label', 'probability',
                          'openness', 'head_yaw', 'head_pitch', 'head_roll'}
        assert r['head_yaw'] is None and not r['face_found']
        if r['hand_found']:
            assert 0.0 <= r['probability'] <= 1.0 and 0.0 <= r['openness'] <= 1.0
    check_video_labels({r['index']: r['label'] for r in records}, 247)
    assert '247 frames' in proc.output()


@pytest.mark.shared_data
def test_node_reads_the_video_file_itself(ros_process, rclpy_init, spin, shared_data):
    """source:=<video>: the node paces the file like a camera and drops what it cannot do."""
    from geometry_msgs.msg import PoseArray
    import rclpy
    from rclpy.qos import qos_profile_sensor_data
    proc = ros_process('rov_teleop_perception', 'landmark_node', params={
        'source': str(shared_data / 'hand_videos' / 'coderenko007_hand.mp4'),
        'enable_face': False, 'model_complexity': 0, 'frame_id': 'video'})
    probe = rclpy.create_node('video_probe')
    got: list[PoseArray] = []
    probe.create_subscription(PoseArray, 'hand/landmarks', got.append, qos_profile_sensor_data)
    try:
        assert spin(probe, lambda: sum(len(m.poses) == 21 for m in got) >= 20, 60), \
            proc.output()[-2000:]
    finally:
        probe.destroy_node()
    assert all(m.header.frame_id == 'video' for m in got)
    assert proc.alive()
    assert proc.stop() == 0, 'Ctrl-C must end the node cleanly'
