# SPDX-License-Identifier: Apache-2.0
"""hand/landmarks (geometry_msgs/PoseArray) as CDR bytes, written and read with numpy.

21 Pose objects built field by field in Python, then serialised by rclpy, cost the
landmark node about a third of a millisecond a frame, and the gesture node reading them
back as Python objects about as much again, both holding the interpreter lock. A
PoseArray is a header and a run of float64: seven per pose (position x, y, z, orientation
x, y, z, w). Here the run is one numpy array, written into or viewed from the message's
bytes; the nodes publish the bytes (`publish(bytes)`) and subscribe raw
(`create_subscription(..., raw=True)`).

XCDR1 plain little-endian, what rmw_fastrtps writes (rov_common.cdr).
"""
from __future__ import annotations

from builtin_interfaces.msg import Time
import numpy as np
from rov_common.cdr import CdrError, CdrReader, CdrWriter
from std_msgs.msg import Header

__all__ = ['CdrError', 'parse_pose_array', 'pose_array_bytes']

POSE_FIELDS = 7
# Identity orientation of every landmark pose (docs/interfaces.md).
_IDENTITY = np.array([0.0, 0.0, 0.0, 1.0])


def pose_array_bytes(stamp_sec: int, stamp_nanosec: int, frame_id: str,
                     points: np.ndarray | None) -> bytes:
    """Serialise a PoseArray: one pose per row of points (N, 3), identity orientations.

    None or an empty array gives the empty PoseArray ("no hand").
    """
    writer = CdrWriter()
    writer.stamp(stamp_sec, stamp_nanosec)
    writer.string(frame_id)
    count = 0 if points is None else len(points)
    writer.u32(count)
    if count:
        poses = np.empty((count, POSE_FIELDS), dtype='<f8')
        poses[:, :3] = points[:, :3]
        poses[:, 3:] = _IDENTITY
        writer.put(poses.tobytes(), 8)
    return writer.bytes()


def parse_pose_array(buf: bytes | memoryview) -> tuple[Header, np.ndarray]:
    """Read a serialised PoseArray: its header and an (N, 7) float64 array of the poses.

    The array is a copy (the received buffer is not kept). CdrError when the bytes are not
    a PoseArray.
    """
    reader = CdrReader(buf)
    sec, nanosec = reader.stamp()
    header = Header(stamp=Time(sec=sec, nanosec=nanosec), frame_id=reader.string())
    count = reader.u32()
    if not count:
        return header, np.empty((0, POSE_FIELDS))
    start = reader.take(8 * POSE_FIELDS * count, 8)
    dtype = '<f8' if reader.little_endian else '>f8'
    poses = np.frombuffer(reader.view, dtype=dtype, count=POSE_FIELDS * count,
                          offset=start).reshape(count, POSE_FIELDS)
    return header, poses.astype(np.float64)
