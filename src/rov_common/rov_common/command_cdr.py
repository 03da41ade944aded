# SPDX-License-Identifier: Apache-2.0
"""The small messages of the command path as CDR bytes (ROS-free).

Every camera frame makes the landmark and gesture nodes publish the head pose and the
hand state, the mapping node take them and publish up to four commands, and the bridge
take those, one after another on the frame's critical path. Woken from idle at the
camera rate, as they are, rclpy took 0.1-0.2 ms to build and convert each one before
Fast DDS saw it, and about as long again to build the received one in the bridge
(docs/benchmarks.md, "Mapping"). Written and read here with `struct`, the same messages
cost a few µs: the nodes publish the bytes (`publish(bytes)`) and subscribe raw.

The layouts are those of geometry_msgs/TwistStamped, PointStamped and PoseStamped,
sensor_msgs/JointState, std_msgs/Float64 and the pose of nav_msgs/Odometry;
test_command_cdr checks both directions against rclpy's own serialisation. A reader
raises CdrError for bytes that are not the message (the bridge then rejects the command
as it rejects a NaN; the mapping node takes it as no face or no hand).
"""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
import struct

from rov_common.cdr import CdrError, CdrReader, CdrWriter, ENCAPSULATION_LE

__all__ = ['CdrError', 'JointCommand', 'PointCommand', 'PoseCommand', 'Stamp', 'TwistCommand',
           'float64_bytes', 'joint_state_bytes', 'parse_joint_state', 'parse_odometry_pose',
           'parse_point_stamped', 'parse_pose_stamped', 'parse_twist_stamped',
           'point_stamped_bytes', 'pose_stamped_bytes', 'twist_stamped_bytes']

Vector = tuple[float, float, float]


@dataclass(frozen=True)
class Stamp:
    """A message header's stamp as builtin_interfaces/Time has it."""

    sec: int
    nanosec: int

    @classmethod
    def from_ns(cls, ns: int) -> Stamp:
        return cls(*divmod(int(ns), 1_000_000_000))

    @property
    def ns(self) -> int:
        return self.sec * 1_000_000_000 + self.nanosec


@dataclass(frozen=True)
class TwistCommand:
    stamp: Stamp
    frame_id: str
    linear: Vector
    angular: Vector


@dataclass(frozen=True)
class PointCommand:
    stamp: Stamp
    frame_id: str
    point: Vector


@dataclass(frozen=True)
class PoseCommand:
    stamp: Stamp
    frame_id: str
    position: Vector
    orientation: tuple[float, float, float, float]     # x, y, z, w


@dataclass(frozen=True)
class JointCommand:
    """A JointState's fields, named as in the message."""

    stamp: Stamp
    frame_id: str
    name: tuple[str, ...]
    position: tuple[float, ...]
    velocity: tuple[float, ...]
    effort: tuple[float, ...]


def _header(stamp: Stamp, frame_id: str) -> CdrWriter:
    writer = CdrWriter()
    writer.stamp(stamp.sec, stamp.nanosec)
    writer.string(frame_id)
    return writer


def twist_stamped_bytes(stamp: Stamp, frame_id: str, linear: Vector,
                        angular: Vector) -> bytes:
    writer = _header(stamp, frame_id)
    writer.f64s(*linear, *angular)
    return writer.bytes()


def point_stamped_bytes(stamp: Stamp, frame_id: str, point: Vector) -> bytes:
    writer = _header(stamp, frame_id)
    writer.f64s(*point)
    return writer.bytes()


def pose_stamped_bytes(stamp: Stamp, frame_id: str, position: Vector,
                       orientation: Sequence[float]) -> bytes:
    writer = _header(stamp, frame_id)
    writer.f64s(*position, *orientation)
    return writer.bytes()


def joint_state_bytes(stamp: Stamp, frame_id: str, name: Sequence[str],
                      position: Sequence[float] = (), velocity: Sequence[float] = (),
                      effort: Sequence[float] = ()) -> bytes:
    writer = _header(stamp, frame_id)
    writer.u32(len(name))
    for joint in name:
        writer.string(joint)
    for values in (position, velocity, effort):
        writer.f64_sequence(values)
    return writer.bytes()


def float64_bytes(value: float) -> bytes:
    return ENCAPSULATION_LE + struct.pack('<d', value)


def _read_header(reader: CdrReader) -> tuple[Stamp, str]:
    sec, nanosec = reader.stamp()
    return Stamp(sec, nanosec), reader.string()


def parse_twist_stamped(buf: bytes | memoryview) -> TwistCommand:
    reader = CdrReader(buf)
    stamp, frame_id = _read_header(reader)
    lx, ly, lz, ax, ay, az = reader.f64s(6)
    return TwistCommand(stamp, frame_id, (lx, ly, lz), (ax, ay, az))


def parse_point_stamped(buf: bytes | memoryview) -> PointCommand:
    reader = CdrReader(buf)
    stamp, frame_id = _read_header(reader)
    x, y, z = reader.f64s(3)
    return PointCommand(stamp, frame_id, (x, y, z))


def parse_joint_state(buf: bytes | memoryview) -> JointCommand:
    reader = CdrReader(buf)
    stamp, frame_id = _read_header(reader)
    # A count beyond the bytes fails at the first name past their end.
    name = tuple(reader.string() for _ in range(reader.u32()))
    position, velocity, effort = (reader.f64_sequence() for _ in range(3))
    return JointCommand(stamp, frame_id, name, position, velocity, effort)


def _read_pose(reader: CdrReader, stamp: Stamp, frame_id: str) -> PoseCommand:
    px, py, pz, qx, qy, qz, qw = reader.f64s(7)
    return PoseCommand(stamp, frame_id, (px, py, pz), (qx, qy, qz, qw))


def parse_pose_stamped(buf: bytes | memoryview) -> PoseCommand:
    reader = CdrReader(buf)
    return _read_pose(reader, *_read_header(reader))


def parse_odometry_pose(buf: bytes | memoryview) -> PoseCommand:
    """Read a nav_msgs/Odometry's header and pose (not its covariances, nor its twist)."""
    reader = CdrReader(buf)
    stamp, frame_id = _read_header(reader)
    reader.string()     # child_frame_id
    return _read_pose(reader, stamp, frame_id)
