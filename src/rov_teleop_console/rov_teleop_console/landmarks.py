# SPDX-License-Identifier: Apache-2.0
"""Hand landmarks straight from the serialized message (ROS-free).

The console subscribes to hand/landmarks raw: building 21 Pose, Point and Quaternion
Python objects for every message cost more of the node's CPU than anything else it does
with them (docs/console.md, "CPU"). It only needs the 21 (x, y) pixels, which this reads
from the message's CDR bytes (rov_common.cdr) with numpy.

geometry_msgs/PoseArray: the header's stamp and frame_id, the pose count, then the poses
(8-aligned), 7 float64 each: position x, y, z, orientation x, y, z, w.
"""
from __future__ import annotations

import numpy as np
from rov_common.cdr import CdrError, CdrReader

POSE_DOUBLES = 7


class LandmarkError(CdrError):
    """Bytes that are not a little-endian CDR PoseArray."""


def pose_array_xy(cdr: bytes | memoryview) -> np.ndarray:
    """Return the (n, 2) position x, y of a serialized PoseArray's poses."""
    try:
        reader = CdrReader(cdr)
        reader.stamp()
        reader.string()     # frame_id
        count = reader.u32()
        # no padding after the count of an empty sequence
        start = reader.take(count * POSE_DOUBLES * 8, 8) if count else 0
    except CdrError as err:
        raise LandmarkError(str(err)) from None
    if not reader.little_endian:
        raise LandmarkError('not a little-endian CDR message')
    if not count:
        return np.empty((0, 2))
    poses = np.frombuffer(reader.view, '<f8', count * POSE_DOUBLES, start)
    return poses.reshape(count, POSE_DOUBLES)[:, :2].copy()
