# SPDX-License-Identifier: Apache-2.0
"""hand/landmarks written and read as CDR with numpy: the messages rclpy makes and reads."""
from builtin_interfaces.msg import Time
from geometry_msgs.msg import Point, Pose, PoseArray, Quaternion
import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from rov_teleop_perception.landmarks_cdr import CdrError, parse_pose_array, pose_array_bytes
from std_msgs.msg import Header

pytestmark = [pytest.mark.unit, pytest.mark.timeout(30)]


def rclpy_pose_array(sec: int, nanosec: int, frame_id: str, points) -> PoseArray:
    msg = PoseArray(header=Header(stamp=Time(sec=sec, nanosec=nanosec), frame_id=frame_id))
    msg.poses = [Pose(position=Point(x=float(x), y=float(y), z=float(z)),
                      orientation=Quaternion(x=0.0, y=0.0, z=0.0, w=1.0))
                 for x, y, z in points]
    return msg


@pytest.mark.parametrize('frame_id', ['', 'c', 'camera', 'operator_camera'])
@pytest.mark.parametrize('count', [0, 1, 21])
def test_the_bytes_are_rclpys(frame_id, count):
    # Every frame_id length pads differently before the float64 run.
    points = np.random.default_rng(count).uniform(-50, 700, (count, 3))
    ours = pose_array_bytes(1_798_000_000, 123_456_789, frame_id, points if count else None)
    msg = rclpy_pose_array(1_798_000_000, 123_456_789, frame_id, points)
    theirs = serialize_message(msg)
    # Equal but for the padding bytes, which rclpy leaves uninitialised.
    assert len(ours) == len(theirs)
    assert deserialize_message(ours, PoseArray) == msg


@pytest.mark.parametrize('frame_id', ['', 'camera', 'operator_camera'])
def test_parse_reads_what_rclpy_wrote(frame_id):
    points = np.random.default_rng(1).uniform(-50, 700, (21, 3))
    data = serialize_message(rclpy_pose_array(-3, 999_999_999, frame_id, points))
    header, poses = parse_pose_array(data)
    assert (header.stamp.sec, header.stamp.nanosec, header.frame_id) == (-3, 999_999_999,
                                                                        frame_id)
    assert poses.shape == (21, 7)
    assert np.array_equal(poses[:, :3], points)
    assert np.array_equal(poses[:, 3:], np.tile([0.0, 0.0, 0.0, 1.0], (21, 1)))
    empty_header, empty = parse_pose_array(serialize_message(PoseArray()))
    assert empty.shape == (0, 7) and empty_header.frame_id == ''


def test_bad_bytes_are_a_named_error():
    data = pose_array_bytes(1, 2, 'camera', np.zeros((21, 3)))
    for bad in (b'', b'\x07\x07\x00\x00' + data[4:], data[:-8]):
        with pytest.raises(CdrError):
            parse_pose_array(bad)
