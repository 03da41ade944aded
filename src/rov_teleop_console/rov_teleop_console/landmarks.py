"""Hand landmarks straight from the serialized message (ROS-free).

The console subscribes to hand/landmarks raw: building 21 Pose, Point and Quaternion
Python objects for every message cost more of the node's CPU than anything else it does
with them (docs/console.md, "CPU"). It only needs the 21 (x, y) pixels, which this reads
from the message's CDR bytes with numpy.

geometry_msgs/PoseArray in CDR (XCDR1, the encoding rmw_fastrtps writes): a 4-byte
encapsulation header (its second byte 1 for little-endian), then, aligned relative to
the end of that header: the header's stamp (int32 sec, uint32 nanosec), frame_id
(uint32 length including the NUL, the bytes), the pose count (uint32, 4-aligned), then
the poses (8-aligned), 7 float64 each: position x, y, z, orientation x, y, z, w.
"""
from __future__ import annotations

import numpy as np

LITTLE_ENDIAN = (0x00, 0x01)   # CDR_LE; PL_CDR_LE (0x00, 0x03) does not carry a PoseArray
POSE_DOUBLES = 7


class LandmarkError(ValueError):
    """Bytes that are not a little-endian CDR PoseArray."""


def pose_array_xy(cdr: bytes | memoryview) -> np.ndarray:
    """Return the (n, 2) position x, y of a serialized PoseArray's poses."""
    data = memoryview(cdr)
    if len(data) < 16 or tuple(data[:2]) != LITTLE_ENDIAN:
        raise LandmarkError('not a little-endian CDR message')
    body = data[4:]
    name_length = int.from_bytes(body[8:12], 'little')
    offset = (12 + name_length + 3) & ~3
    if offset + 4 > len(body):
        raise LandmarkError('frame_id runs past the end of the message')
    count = int.from_bytes(body[offset:offset + 4], 'little')
    offset = (offset + 4 + 7) & ~7
    if count and offset + count * POSE_DOUBLES * 8 > len(body):
        raise LandmarkError(f'{count} poses do not fit the message')
    if not count:
        return np.empty((0, 2))
    poses = np.frombuffer(body, '<f8', count * POSE_DOUBLES, offset)
    return poses.reshape(count, POSE_DOUBLES)[:, :2].copy()
