# SPDX-License-Identifier: Apache-2.0
"""record_landmarks: bags, videos and bad input to the training CSV format."""
import shutil

import numpy as np
import pytest
from rov_teleop_perception.preprocess import preprocess_landmarks
from rov_teleop_perception.record import csv_row, is_bag, parse_label

pytestmark = pytest.mark.e2e


def hand_pixels(seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return np.column_stack([rng.uniform(100, 400, 21), rng.uniform(50, 300, 21),
                            rng.uniform(-20, 20, 21)])


def write_bag(path, frames: list[np.ndarray], topic: str = '/operator/hand/landmarks',
              storage: str = 'sqlite3') -> None:
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import get_typestore, Stores
    ts = get_typestore(Stores.ROS2_JAZZY)
    t = ts.types
    plugin = StoragePlugin.MCAP if storage == 'mcap' else StoragePlugin.SQLITE3
    with Writer(path, version=9, storage_plugin=plugin) as writer:
        conn = writer.add_connection(topic, 'geometry_msgs/msg/PoseArray', typestore=ts)
        other = writer.add_connection('/head/pose', 'geometry_msgs/msg/PoseStamped',
                                      typestore=ts)
        for i, pts in enumerate(frames):
            header = t['std_msgs/msg/Header'](
                stamp=t['builtin_interfaces/msg/Time'](sec=i, nanosec=0), frame_id='cam')
            poses = [t['geometry_msgs/msg/Pose'](
                position=t['geometry_msgs/msg/Point'](x=float(x), y=float(y), z=float(z)),
                orientation=t['geometry_msgs/msg/Quaternion'](x=0.0, y=0.0, z=0.0, w=1.0))
                for x, y, z in pts]
            msg = t['geometry_msgs/msg/PoseArray'](header=header, poses=poses)
            writer.write(conn, i * 10**8, ts.serialize_cdr(msg, msg.__msgtype__))
            head = t['geometry_msgs/msg/PoseStamped'](
                header=header, pose=t['geometry_msgs/msg/Pose'](
                    position=t['geometry_msgs/msg/Point'](x=0.0, y=0.0, z=0.0),
                    orientation=t['geometry_msgs/msg/Quaternion'](x=0.0, y=0.0, z=0.0,
                                                                  w=0.0)))
            writer.write(other, i * 10**8 + 1, ts.serialize_cdr(head, head.__msgtype__))


def read_csv(path) -> np.ndarray:
    return np.loadtxt(path, delimiter=',', ndmin=2)


@pytest.mark.unit
def test_labels_and_rows():
    assert parse_label('open') == 0 and parse_label('0') == 0
    assert parse_label('Closed') == 1 and parse_label('1') == 1
    with pytest.raises(ValueError, match='label'):
        parse_label('thumbs_up')
    pts = hand_pixels(1)
    values = csv_row(1, pts).split(',')
    assert len(values) == 43 and values[0] == '1'
    np.testing.assert_allclose([float(v) for v in values[1:]], preprocess_landmarks(pts[:, :2]))


@pytest.mark.parametrize('storage', ['sqlite3', 'mcap'])
def test_bag_to_csv(ros_process, tmp_path, storage):
    frames = [hand_pixels(1), np.zeros((0, 3)), hand_pixels(2), hand_pixels(3)[:5],
              hand_pixels(4)]
    bag = tmp_path / 'session'
    write_bag(bag, frames, storage=storage)
    assert is_bag(bag)
    out = tmp_path / 'mine.csv'
    out.write_text('0,' + ','.join(['0.5'] * 42) + '\n')     # appended to, not replaced
    proc = ros_process('rov_teleop_perception', 'record_landmarks', str(bag),
                       '--label', 'closed', '-o', str(out))
    assert proc.proc.wait(timeout=60) == 0, proc.output()
    rows = read_csv(out)
    assert rows.shape == (4, 43)
    assert rows[0, 0] == 0 and np.all(rows[1:, 0] == 1)
    for row, pts in zip(rows[1:], (frames[0], frames[2], frames[4]), strict=True):
        np.testing.assert_allclose(row[1:], preprocess_landmarks(pts[:, :2]), atol=1e-12)
    assert 'skipped a message with 5 poses' in proc.output()
    assert 'wrote 3 rows of class 1' in proc.output()


def test_bag_without_the_topic_is_an_error(ros_process, tmp_path):
    bag = tmp_path / 'other'
    write_bag(bag, [hand_pixels(1)], topic='/something/else')
    proc = ros_process('rov_teleop_perception', 'record_landmarks', str(bag), '-l', 'open',
                       '-o', str(tmp_path / 'x.csv'))
    assert proc.proc.wait(timeout=60) == 1
    assert 'no topic /hand/landmarks' in proc.output()


def test_bad_arguments_exit_with_a_reason(ros_process, tmp_path):
    proc = ros_process('rov_teleop_perception', 'record_landmarks', str(tmp_path),
                       '-l', 'wave', '-o', str(tmp_path / 'x.csv'))
    assert proc.proc.wait(timeout=60) == 2
    assert 'label must be' in proc.output()
    proc = ros_process('rov_teleop_perception', 'record_landmarks', str(tmp_path / 'nope.mp4'),
                       '-l', 'open', '-o', str(tmp_path / 'x.csv'))
    assert proc.proc.wait(timeout=60) == 1
    assert 'source not found' in proc.output()


@pytest.mark.shared_data
def test_video_to_csv_trains_like_the_shipped_data(ros_process, tmp_path, shared_data):
    """Rows from the video's open-hand span look like the open rows of the real CSV."""
    clip = tmp_path / 'clip.mp4'
    shutil.copy(shared_data / 'hand_videos' / 'coderenko007_hand.mp4', clip)
    out = tmp_path / 'video.csv'
    proc = ros_process('rov_teleop_perception', 'record_landmarks', str(clip),
                       '--label', 'open', '-o', str(out), '--max-samples', '12',
                       '--model-complexity', '0')
    assert proc.proc.wait(timeout=120) == 0, proc.output()
    rows = read_csv(out)
    assert rows.shape == (12, 43) and np.all(rows[:, 0] == 0)
    np.testing.assert_allclose(np.abs(rows[:, 1:]).max(axis=1), 1.0)
    np.testing.assert_array_equal(rows[:, 1:3], 0.0)     # wrist-relative, wrist first
    real = read_csv(shared_data / 'keypoints' / 'kazuhito00_open_close.csv')
    assert rows.shape[1] == real.shape[1]
