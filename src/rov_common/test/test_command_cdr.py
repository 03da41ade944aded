# SPDX-License-Identifier: Apache-2.0
"""The command messages as CDR bytes, both ways against rclpy's own serialisation."""
import math
import struct

from builtin_interfaces.msg import Time
from geometry_msgs.msg import PointStamped, PoseStamped, TwistStamped
from nav_msgs.msg import Odometry
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from rov_common.command_cdr import (
    CdrError,
    float64_bytes,
    joint_state_bytes,
    parse_joint_state,
    parse_odometry_pose,
    parse_point_stamped,
    parse_pose_stamped,
    parse_twist_stamped,
    point_stamped_bytes,
    pose_stamped_bytes,
    Stamp,
    twist_stamped_bytes,
)
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64

pytestmark = [pytest.mark.unit, pytest.mark.timeout(30)]

STAMP_NS = 1_798_155_399_238_462_123
STAMP = Stamp.from_ns(STAMP_NS)
FRAMES = ['', 'base_link', 'odom', 'kamera_ø']     # 0-3 bytes of padding after each


@pytest.mark.parametrize('frame', FRAMES)
def test_twist_stamped_written_is_what_rclpy_reads(frame):
    data = twist_stamped_bytes(STAMP, frame, (0.25, -0.5, 1e-9), (0.0, -0.0, -2.5))
    msg = deserialize_message(data, TwistStamped)
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == divmod(STAMP_NS, 10**9)
    assert msg.header.frame_id == frame
    v = msg.twist
    assert (v.linear.x, v.linear.y, v.linear.z) == (0.25, -0.5, 1e-9)
    assert (v.angular.x, v.angular.y, v.angular.z) == (0.0, -0.0, -2.5)


@pytest.mark.parametrize('frame', FRAMES)
def test_twist_stamped_rclpy_wrote_is_read(frame):
    msg = TwistStamped()
    msg.header.stamp = Time(sec=12, nanosec=999_999_999)
    msg.header.frame_id = frame
    msg.twist.linear.x, msg.twist.angular.z = 0.3, -0.7
    cmd = parse_twist_stamped(serialize_message(msg))
    assert cmd.stamp.ns == 12_999_999_999 and cmd.frame_id == frame
    assert cmd.linear == (0.3, 0.0, 0.0) and cmd.angular == (0.0, 0.0, -0.7)


@pytest.mark.parametrize('frame', FRAMES)
def test_point_stamped_both_ways(frame):
    msg = deserialize_message(point_stamped_bytes(STAMP, frame, (1.0, 2.0, -3.5)),
                              PointStamped)
    assert msg.header.frame_id == frame and msg.header.stamp.nanosec == STAMP_NS % 10**9
    assert (msg.point.x, msg.point.y, msg.point.z) == (1.0, 2.0, -3.5)
    cmd = parse_point_stamped(serialize_message(msg))
    assert cmd.point == (1.0, 2.0, -3.5) and cmd.stamp.ns == STAMP_NS


@pytest.mark.parametrize('frame', FRAMES)
def test_pose_stamped_both_ways_and_the_pose_of_an_odometry(frame):
    data = pose_stamped_bytes(STAMP, frame, (1.0, -2.0, 0.5), (0.0, 0.0, 0.0, 0.0))
    msg = deserialize_message(data, PoseStamped)
    p, o = msg.pose.position, msg.pose.orientation
    assert msg.header.frame_id == frame and (p.x, p.y, p.z) == (1.0, -2.0, 0.5)
    assert (o.x, o.y, o.z, o.w) == (0.0, 0.0, 0.0, 0.0)      # "no face"
    o.x, o.w = 0.6, 0.8
    cmd = parse_pose_stamped(serialize_message(msg))
    assert cmd.orientation == (0.6, 0.0, 0.0, 0.8) and cmd.stamp.ns == STAMP_NS
    odom = Odometry()
    odom.header.stamp = Time(sec=3, nanosec=4)
    odom.header.frame_id, odom.child_frame_id = 'odom', frame
    odom.pose.pose.position.z = -1.5
    odom.pose.pose.orientation.z, odom.pose.pose.orientation.w = 0.6, 0.8
    odom.pose.covariance[0] = 9.0
    odom.twist.twist.angular.z = 0.3
    cmd = parse_odometry_pose(serialize_message(odom))
    assert cmd.stamp.ns == 3_000_000_004 and cmd.frame_id == 'odom'
    assert cmd.position == (0.0, 0.0, -1.5) and cmd.orientation == (0.0, 0.0, 0.6, 0.8)


JOINTS = [
    ((), (), (), ()),
    (('gripper',), (), (0.4,), ()),
    (('camera_tilt',), (-0.3,), (), ()),
    (('a', 'bc', 'def', 'ghij'), (1.0, 2.0, 3.0, 4.0), (0.5,), (-1.0, math.inf)),
]


@pytest.mark.parametrize('frame', FRAMES)
@pytest.mark.parametrize('name, position, velocity, effort', JOINTS)
def test_joint_state_both_ways(frame, name, position, velocity, effort):
    msg = deserialize_message(
        joint_state_bytes(STAMP, frame, name, position, velocity, effort), JointState)
    assert msg.header.frame_id == frame
    assert (tuple(msg.name), tuple(msg.position), tuple(msg.velocity),
            tuple(msg.effort)) == (name, position, velocity, effort)
    cmd = parse_joint_state(serialize_message(msg))
    assert cmd.stamp.ns == STAMP_NS and cmd.frame_id == frame
    assert (cmd.name, cmd.position, cmd.velocity, cmd.effort) == (name, position, velocity,
                                                                  effort)


def test_float64_and_nan_pass_as_they_are():
    assert deserialize_message(float64_bytes(0.0123), Float64).data == 0.0123
    assert math.isnan(parse_twist_stamped(twist_stamped_bytes(
        Stamp(0, 0), '', (math.nan, 0.0, 0.0), (0.0, 0.0, 0.0))).linear[0])


def test_a_big_endian_message_is_read_too():
    data = b'\x00\x00\x00\x00' + struct.pack('>iiI', 7, 8, 1) + b'\x00\x00\x00\x00' + \
        struct.pack('>3d', 1.0, 2.0, 3.0)
    cmd = parse_point_stamped(data)
    assert cmd.stamp.ns == 7_000_000_008 and cmd.point == (1.0, 2.0, 3.0)


@pytest.mark.parametrize('data', [
    b'',                                        # nothing
    b'\x00\x07\x00\x00' + bytes(60),            # not plain CDR
    twist_stamped_bytes(STAMP, 'base_link', (1.0, 0.0, 0.0), (0.0, 0.0, 0.0))[:-1],
    joint_state_bytes(STAMP, '', ('gripper',), (), (0.4,))[:30],
    # a name count far beyond the bytes that follow
    b'\x00\x01\x00\x00' + struct.pack('<iiI', 0, 0, 1) + b'\x00\x00\x00\x00' +
    struct.pack('<I', 0xFFFFFFFF),
])
def test_bytes_that_are_not_the_message_raise_cdr_error(data):
    with pytest.raises(CdrError):
        parse_twist_stamped(data)
    for parse in (parse_joint_state, parse_pose_stamped, parse_odometry_pose):
        with pytest.raises(CdrError):
            parse(data)
