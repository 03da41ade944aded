"""A serialised sensor_msgs/Image read in place, without rclpy's deserialisation.

rclpy turns a 640x480 bgr8 frame's 0.9 MB `data` into an array.array in the executor's
thread, holding the interpreter lock (0.3-0.7 ms a frame on this machine). Taken raw
(`create_subscription(..., raw=True)`), the CDR bytes are read here instead: the fields
are a few offsets, and `data` stays a view of the received buffer until the decode
converts it to RGB, which copies it once anyway.
"""
from __future__ import annotations

from dataclasses import dataclass
import struct
from typing import Any

from builtin_interfaces.msg import Time
from std_msgs.msg import Header


class CdrError(ValueError):
    """Bytes that are not a serialised sensor_msgs/Image."""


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


class _Reader:
    """XCDR1 plain reader: alignment counts from the byte after the 4-byte encapsulation."""

    def __init__(self, buf: bytes) -> None:
        if len(buf) < 4 or buf[0] != 0 or buf[1] not in (0, 1):
            raise CdrError('not a CDR encapsulation (plain CDR, either byte order)')
        self.view = memoryview(buf)
        self.order = '<' if buf[1] == 1 else '>'
        self.pos = 0

    def _take(self, size: int, align: int) -> int:
        self.pos += -self.pos % align
        start = self.pos + 4
        if start + size > len(self.view):
            raise CdrError(f'truncated at byte {start} (need {size} of {len(self.view)})')
        self.pos += size
        return start

    def u32(self) -> int:
        return struct.unpack_from(self.order + 'I', self.view, self._take(4, 4))[0]

    def i32(self) -> int:
        return struct.unpack_from(self.order + 'i', self.view, self._take(4, 4))[0]

    def u8(self) -> int:
        return self.view[self._take(1, 1)]

    def string(self) -> str:
        size = self.u32()   # with its terminating NUL
        start = self._take(size, 1)
        raw = bytes(self.view[start:start + size])
        return raw[:-1].decode('utf-8', 'replace') if size else ''

    def octets(self) -> memoryview:
        size = self.u32()
        start = self._take(size, 1)
        return self.view[start:start + size]


def parse_image(buf: bytes) -> RawImage:
    """Read a serialised sensor_msgs/Image; CdrError when the bytes are not one."""
    reader = _Reader(buf)
    stamp = Time(sec=reader.i32(), nanosec=reader.u32())
    header = Header(stamp=stamp, frame_id=reader.string())
    height, width = reader.u32(), reader.u32()
    encoding = reader.string()
    is_bigendian = reader.u8()
    step = reader.u32()
    return RawImage(header, height, width, encoding, is_bigendian, step, reader.octets())


def parse_stamp(buf: bytes) -> Time:
    """Read only the header stamp of a serialised message (its first field)."""
    reader = _Reader(buf)
    return Time(sec=reader.i32(), nanosec=reader.u32())
