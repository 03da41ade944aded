# SPDX-License-Identifier: Apache-2.0
"""Read and write serialised ROS messages field by field (plain CDR, ROS-free).

Where a node needs a few fields of a large or frequent message (a camera frame, 21
landmark poses, a command), reading them from the received bytes costs microseconds,
against rclpy building every field as a Python object in the executor's thread. The nodes
subscribe raw (`create_subscription(..., raw=True)`) and read with `CdrReader`; they
write with `CdrWriter` and publish the bytes (`publish(bytes)`).

XCDR1 plain encoding, what rmw_fastrtps writes: a 4-byte encapsulation header (its
second byte 1 for little-endian, 0 for big-endian), then the fields in order, each
aligned to its own size counted from the byte after that header. A string is a uint32
length (its NUL included) and the bytes; a sequence is a uint32 count and the elements.
"""
from __future__ import annotations

from collections.abc import Sequence
import struct


class CdrError(ValueError):
    """Bytes that are not the serialised message they were read as."""


class CdrReader:
    """Read a message's fields one after another, in their order."""

    def __init__(self, buf: bytes | memoryview) -> None:
        view = memoryview(buf)
        if len(view) < 4 or view[0] != 0 or view[1] not in (0, 1):
            raise CdrError('not a CDR encapsulation (plain CDR, either byte order)')
        self.view = view
        self.little_endian = view[1] == 1
        self.order = '<' if self.little_endian else '>'
        self.pos = 0

    def take(self, size: int, align: int) -> int:
        """Skip to the next multiple of align, claim size bytes; returns their offset."""
        self.pos += -self.pos % align
        start = self.pos + 4
        if start + size > len(self.view):
            raise CdrError(f'truncated at byte {start} (need {size} of {len(self.view)})')
        self.pos += size
        return start

    def u32(self) -> int:
        return struct.unpack_from(self.order + 'I', self.view, self.take(4, 4))[0]

    def i32(self) -> int:
        return struct.unpack_from(self.order + 'i', self.view, self.take(4, 4))[0]

    def u8(self) -> int:
        return self.view[self.take(1, 1)]

    def string(self) -> str:
        size = self.u32()   # with its terminating NUL
        start = self.take(size, 1)
        raw = bytes(self.view[start:start + size])
        return raw[:-1].decode('utf-8', 'replace') if size else ''

    def octets(self) -> memoryview:
        """Read a uint8[] field as a view of the message's bytes (no copy)."""
        size = self.u32()
        start = self.take(size, 1)
        return self.view[start:start + size]

    def f64s(self, count: int) -> tuple[float, ...]:
        """Read consecutive float64 fields."""
        return struct.unpack_from(f'{self.order}{count}d', self.view, self.take(8 * count, 8))

    def f64_sequence(self) -> tuple[float, ...]:
        count = self.u32()     # one beyond the bytes: take() raises
        return self.f64s(count) if count else ()

    def stamp(self) -> tuple[int, int]:
        """Read a builtin_interfaces/Time as (sec, nanosec)."""
        return self.i32(), self.u32()


ENCAPSULATION_LE = b'\x00\x01\x00\x00'    # plain CDR, little endian


class CdrWriter:
    """Write a message's fields one after another, in their order (little endian)."""

    def __init__(self) -> None:
        self._parts: list[bytes] = [ENCAPSULATION_LE]
        self.pos = 0

    def put(self, data: bytes, align: int) -> None:
        """Write bytes at the next multiple of `align` (a block of float64: 8)."""
        pad = -self.pos % align
        if pad:
            self._parts.append(b'\x00' * pad)
        self._parts.append(data)
        self.pos += pad + len(data)

    def u32(self, value: int) -> None:
        self.put(struct.pack('<I', value), 4)

    def i32(self, value: int) -> None:
        self.put(struct.pack('<i', value), 4)

    def f64s(self, *values: float) -> None:
        """Write consecutive float64 fields (a Vector3 or a Point is three)."""
        self.put(struct.pack(f'<{len(values)}d', *values), 8)

    def string(self, text: str) -> None:
        raw = text.encode('utf-8') + b'\x00'
        self.u32(len(raw))
        self.put(raw, 1)

    def f64_sequence(self, values: Sequence[float]) -> None:
        self.u32(len(values))
        if values:     # an empty sequence has no elements to align
            self.f64s(*values)

    def stamp(self, sec: int, nanosec: int) -> None:
        """Write a builtin_interfaces/Time."""
        self.i32(sec)
        self.u32(nanosec)

    def bytes(self) -> bytes:
        return b''.join(self._parts)
