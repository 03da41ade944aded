# SPDX-License-Identifier: Apache-2.0
"""A serialised sensor_msgs/Image read in place, without rclpy's deserialisation.

rclpy turns a 640x480 bgr8 frame's 0.9 MB `data` into an array.array in the executor's
thread, holding the interpreter lock (0.3-0.7 ms a frame on this machine). Taken raw
(`create_subscription(..., raw=True)`), the CDR bytes are read here instead: the fields
are a few offsets, and `data` stays a view of the received buffer until the decode
converts it to RGB, which copies it once anyway. The reader is rov_common.cdr's.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from builtin_interfaces.msg import Time
from rov_common.cdr import CdrError, CdrReader
from std_msgs.msg import Header

__all__ = ['CdrError', 'RawImage', 'parse_image', 'parse_stamp']


@dataclass
class RawImage:
    """The fields of a sensor_msgs/Image; `data` is a memoryview of the received bytes."""

    header: Header
    height: int
    width: int
    encoding: str
    is_bigendian: int
    step: int
    data: Any


def parse_image(buf: bytes) -> RawImage:
    """Read a serialised sensor_msgs/Image; CdrError when the bytes are not one."""
    reader = CdrReader(buf)
    sec, nanosec = reader.stamp()
    header = Header(stamp=Time(sec=sec, nanosec=nanosec), frame_id=reader.string())
    height, width = reader.u32(), reader.u32()
    encoding = reader.string()
    is_bigendian = reader.u8()
    step = reader.u32()
    return RawImage(header, height, width, encoding, is_bigendian, step, reader.octets())


def parse_stamp(buf: bytes) -> Time:
    """Read only the header stamp of a serialised message (its first field)."""
    sec, nanosec = CdrReader(buf).stamp()
    return Time(sec=sec, nanosec=nanosec)
