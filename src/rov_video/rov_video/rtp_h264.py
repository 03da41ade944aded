# SPDX-License-Identifier: Apache-2.0
"""H.264 over RTP (RFC 3550, RFC 6184), as a BlueROV2 sends its camera: ROS-free.

- `H264Packetizer` turns Annex-B access units into RTP packets: a NAL unit that fits is
  sent alone (single NAL unit packet), a larger one is split into FU-A fragments, and small
  NAL units of one access unit (SPS, PPS, SEI) may be aggregated into STAP-A packets, as
  GStreamer's rtph264pay does with `aggregate-mode=zero-latency`. Payload type 96, 90 kHz
  timestamps, the marker bit on the last packet of an access unit.
- `H264Depacketizer` does the reverse for single NAL unit, STAP-A and FU-A packets. It has
  no jitter buffer (QGroundControl's low-latency mode has none either): a packet that comes
  late is dropped, a sequence gap damages the access unit it falls into, and after damage
  nothing is handed on until the next keyframe (an IDR), so the decoder never sees a
  picture with holes.
- An optional RFC 8285 one-byte header extension carries the capture time of the frame in
  the format of WebRTC's abs-capture-time (a 64-bit NTP timestamp, UQ32.32 seconds since
  1900). A receiver that knows the extension's id stamps frames with it; one that does not
  (QGroundControl, Cockpit) skips it as RFC 8285 requires.
"""
from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field
import os
import re
import struct

PAYLOAD_TYPE = 96
CLOCK_RATE = 90_000
# RTP payload bytes per packet: under a 1500-byte Ethernet MTU with IP/UDP/RTP headers
# and the extension, and under the tunnels a tether may carry (rtph264pay's mtu is 1400).
DEFAULT_MAX_PAYLOAD = 1200
MIN_MAX_PAYLOAD = 64
MAX_MAX_PAYLOAD = 8192
# The header extension id of the capture time (1-14 in the one-byte form).
CAPTURE_TIME_EXTENSION_ID = 1

NAL_IDR = 5
NAL_SEI = 6
NAL_SPS = 7
NAL_PPS = 8
NAL_AUD = 9
STAP_A = 24
FU_A = 28

_RTP_HEADER = struct.Struct('!BBHII')
_ONE_BYTE_PROFILE = 0xBEDE
# Seconds from the NTP epoch (1900) to the Unix epoch (1970).
_NTP_UNIX_OFFSET = 2_208_988_800
_START_CODE = re.compile(b'\x00\x00\x01')
# A jump this large (forward or back) is a new stream, not loss: a sender that restarted
# with the same SSRC, or packets from before a restart.
_RESYNC_GAP = 1000
# Packets in sequence that make another source (or a far jump) the stream.
_PROBATION = 2


class RtpError(ValueError):
    """A datagram that is not a valid RTP packet (the message says what is wrong)."""


def split_annexb(data: bytes) -> list[bytes]:
    """Return the NAL units of an Annex-B byte stream (3- or 4-byte start codes)."""
    starts = [m.end() for m in _START_CODE.finditer(data)]
    nals = []
    for i, start in enumerate(starts):
        end = starts[i + 1] - 3 if i + 1 < len(starts) else len(data)
        nal = data[start:end]
        # The zero of a 4-byte start code (and any trailing_zero_8bits) ends the NAL before.
        nal = nal.rstrip(b'\x00') if i + 1 < len(starts) else nal
        if nal:
            nals.append(bytes(nal))
    return nals


def join_annexb(nals: Iterable[bytes]) -> bytes:
    """Return NAL units as an Annex-B byte stream with 4-byte start codes."""
    return b''.join(b'\x00\x00\x00\x01' + bytes(nal) for nal in nals)


def nal_type(nal: bytes) -> int:
    return nal[0] & 0x1F


def ns_to_ntp(time_ns: int) -> int:
    """Return a Unix time in ns as a 64-bit NTP timestamp (UQ32.32 since 1900)."""
    seconds, rest = divmod(int(time_ns), 1_000_000_000)
    fraction = (rest * (1 << 32) + 500_000_000) // 1_000_000_000
    return (((seconds + _NTP_UNIX_OFFSET) << 32) + fraction) & 0xFFFF_FFFF_FFFF_FFFF


def ntp_to_ns(ntp: int) -> int:
    """Return a 64-bit NTP timestamp as Unix time in ns (exact inverse of ns_to_ntp)."""
    seconds = (ntp >> 32) - _NTP_UNIX_OFFSET
    fraction = ntp & 0xFFFF_FFFF
    return seconds * 1_000_000_000 + (fraction * 1_000_000_000 + (1 << 31)) // (1 << 32)


@dataclass
class RtpPacket:
    """One parsed RTP packet (RFC 3550) with its RFC 8285 one-byte extension elements."""

    payload_type: int
    marker: bool
    sequence: int
    timestamp: int
    ssrc: int
    payload: bytes
    extensions: dict[int, bytes] = field(default_factory=dict)


def _one_byte_extension(elements: dict[int, bytes]) -> bytes:
    body = b''
    for ext_id, value in elements.items():
        if not 1 <= ext_id <= 14 or not 1 <= len(value) <= 16:
            raise ValueError(f'extension {ext_id} of {len(value)} bytes does not fit the '
                             'one-byte form (id 1-14, 1-16 bytes)')
        body += bytes([(ext_id << 4) | (len(value) - 1)]) + value
    body += b'\x00' * (-len(body) % 4)
    return struct.pack('!HH', _ONE_BYTE_PROFILE, len(body) // 4) + body


def build_rtp(packet: RtpPacket) -> bytes:
    """Return the datagram of an RTP packet."""
    ext = _one_byte_extension(packet.extensions) if packet.extensions else b''
    first = 0x80 | (0x10 if ext else 0)
    second = (0x80 if packet.marker else 0) | (packet.payload_type & 0x7F)
    return _RTP_HEADER.pack(first, second, packet.sequence & 0xFFFF,
                            packet.timestamp & 0xFFFF_FFFF, packet.ssrc & 0xFFFF_FFFF
                            ) + ext + packet.payload


def parse_rtp(data: bytes) -> RtpPacket:
    """Parse a datagram; raise RtpError naming what makes it invalid."""
    if len(data) < _RTP_HEADER.size:
        raise RtpError(f'{len(data)} bytes, shorter than an RTP header')
    first, second, sequence, timestamp, ssrc = _RTP_HEADER.unpack_from(data)
    if first >> 6 != 2:
        raise RtpError(f'RTP version {first >> 6}, not 2')
    offset = _RTP_HEADER.size + 4 * (first & 0x0F)
    end = len(data)
    if first & 0x20:
        pad = data[-1] if end > offset else 0
        if pad == 0 or pad > end - offset:
            raise RtpError(f'padding of {pad} bytes does not fit the packet')
        end -= pad
    extensions: dict[int, bytes] = {}
    if first & 0x10:
        if offset + 4 > end:
            raise RtpError('header extension past the end of the packet')
        profile, words = struct.unpack_from('!HH', data, offset)
        body_end = offset + 4 + 4 * words
        if body_end > end:
            raise RtpError('header extension past the end of the packet')
        if profile == _ONE_BYTE_PROFILE:
            extensions = _parse_one_byte(data[offset + 4:body_end])
        offset = body_end
    if offset > end:
        raise RtpError('CSRC list past the end of the packet')
    return RtpPacket(second & 0x7F, bool(second & 0x80), sequence, timestamp, ssrc,
                     bytes(data[offset:end]), extensions)


def _parse_one_byte(body: bytes) -> dict[int, bytes]:
    elements = {}
    i = 0
    while i < len(body):
        byte = body[i]
        if byte == 0:  # padding between elements
            i += 1
            continue
        ext_id, length = byte >> 4, (byte & 0x0F) + 1
        if ext_id == 15:  # reserved: stop reading, as RFC 8285 says
            break
        if i + 1 + length > len(body):
            raise RtpError(f'header extension element {ext_id} past the extension')
        elements[ext_id] = body[i + 1:i + 1 + length]
        i += 1 + length
    return elements


def capture_time_element(capture_time_ns: int) -> bytes:
    """Return the abs-capture-time element's value for a capture time (8 bytes)."""
    return struct.pack('!Q', ns_to_ntp(capture_time_ns))


def capture_time_from(value: bytes) -> int | None:
    """Return the capture time in ns from an abs-capture-time value, or None if malformed."""
    if len(value) not in (8, 16):  # 16: with the estimated clock offset, ignored here
        return None
    return ntp_to_ns(struct.unpack_from('!Q', value)[0])


class H264Packetizer:
    """Packetize access units into RTP packets (RFC 6184, non-interleaved mode)."""

    def __init__(self, ssrc: int | None = None, payload_type: int = PAYLOAD_TYPE,
                 max_payload: int = DEFAULT_MAX_PAYLOAD, sequence: int | None = None,
                 aggregate: bool = True,
                 capture_time_extension_id: int = CAPTURE_TIME_EXTENSION_ID) -> None:
        """Make a packetizer; capture_time_extension_id 0 sends no header extension.

        ssrc and the first sequence number are random unless given (RFC 3550 5.1).
        aggregate puts consecutive NAL units that fit together into STAP-A packets.
        """
        if not MIN_MAX_PAYLOAD <= max_payload <= MAX_MAX_PAYLOAD:
            raise ValueError(f'max_payload {max_payload} must be in '
                             f'[{MIN_MAX_PAYLOAD}, {MAX_MAX_PAYLOAD}] bytes')
        if not 0 <= payload_type <= 127:
            raise ValueError(f'payload type {payload_type} must be in [0, 127]')
        if not 0 <= capture_time_extension_id <= 14:
            raise ValueError('the capture time extension id must be in [0, 14] (0: off)')
        self.ssrc = _random32() if ssrc is None else ssrc & 0xFFFF_FFFF
        self.sequence = (_random32() & 0xFFFF) if sequence is None else sequence & 0xFFFF
        self.payload_type = payload_type
        self.max_payload = max_payload
        self.aggregate = aggregate
        self.extension_id = capture_time_extension_id

    def packetize(self, access_unit: bytes | Iterable[bytes], timestamp: int,
                  capture_time_ns: int | None = None) -> list[bytes]:
        """Return the datagrams of one access unit (Annex-B bytes or a list of NAL units)."""
        nals = split_annexb(bytes(access_unit)) if isinstance(access_unit, (bytes, bytearray,
                                                                            memoryview)) \
            else [bytes(n) for n in access_unit if n]
        payloads = self._payloads(nals)
        extensions = {}
        if self.extension_id and capture_time_ns is not None:
            # On every packet: an access unit is used only when all of it came, and any
            # of its packets then gives the time.
            extensions = {self.extension_id: capture_time_element(capture_time_ns)}
        datagrams = []
        for i, payload in enumerate(payloads):
            datagrams.append(build_rtp(RtpPacket(
                self.payload_type, i == len(payloads) - 1, self.sequence, timestamp,
                self.ssrc, payload, extensions)))
            self.sequence = (self.sequence + 1) & 0xFFFF
        return datagrams

    def _payloads(self, nals: list[bytes]) -> list[bytes]:
        payloads: list[bytes] = []
        group: list[bytes] = []

        def flush() -> None:
            if len(group) == 1:
                payloads.append(group[0])
            elif group:
                # STAP-A: F is the OR of the units', NRI their maximum (RFC 6184 5.7.1).
                forbidden = max(n[0] & 0x80 for n in group)
                nri = max(n[0] & 0x60 for n in group)
                payloads.append(bytes([forbidden | nri | STAP_A]) + b''.join(
                    struct.pack('!H', len(n)) + n for n in group))
            group.clear()

        for nal in nals:
            if len(nal) > self.max_payload:
                flush()
                payloads.extend(self._fragments(nal))
                continue
            if self.aggregate:
                size = 1 + sum(2 + len(n) for n in group) + 2 + len(nal)
                if group and size > self.max_payload:
                    flush()
                group.append(nal)
            else:
                payloads.append(nal)
        flush()
        return payloads

    def _fragments(self, nal: bytes) -> list[bytes]:
        indicator = (nal[0] & 0xE0) | FU_A
        kind = nal[0] & 0x1F
        body = nal[1:]
        step = self.max_payload - 2
        pieces = [body[i:i + step] for i in range(0, len(body), step)]
        out = []
        for i, piece in enumerate(pieces):
            header = kind | (0x80 if i == 0 else 0) | (0x40 if i == len(pieces) - 1 else 0)
            out.append(bytes([indicator, header]) + piece)
        return out


def _random32() -> int:
    return int.from_bytes(os.urandom(4), 'big')


@dataclass
class AccessUnit:
    """One complete access unit out of the depacketizer."""

    data: bytes  # Annex-B, 4-byte start codes
    rtp_timestamp: int
    ssrc: int
    keyframe: bool  # holds an IDR slice
    arrival_ns: int  # when its first packet arrived (the caller's clock)
    capture_time_ns: int | None  # from the header extension, where it came
    packets: int


@dataclass
class DepacketizerStats:
    """Counters since the depacketizer was made; they only grow."""

    packets: int = 0
    bytes: int = 0
    malformed: int = 0  # not RTP, or not a valid H.264 payload
    lost: int = 0  # sequence numbers never seen (gaps)
    late: int = 0  # out of order or duplicated, dropped
    dropped_units: int = 0  # access units damaged, or waiting for a keyframe
    access_units: int = 0  # handed on
    restarts: int = 0  # a new SSRC, or a sequence jump too large to be loss
    stray: int = 0  # packets of another source that never became the stream
    last_error: str = ''


class H264Depacketizer:
    """Reassemble access units from RTP packets (single NAL unit, STAP-A, FU-A)."""

    def __init__(self, capture_time_extension_id: int = CAPTURE_TIME_EXTENSION_ID) -> None:
        """Make a depacketizer; capture_time_extension_id 0 ignores header extensions."""
        self.extension_id = capture_time_extension_id
        self.stats = DepacketizerStats()
        self.ssrc: int | None = None
        self._next_seq: int | None = None
        self._need_keyframe = True
        self._held: list[tuple[RtpPacket, int]] = []
        self._reset_unit()

    def _reset_unit(self) -> None:
        self._nals: list[bytes] = []
        self._fu: bytearray | None = None
        self._unit_ts: int | None = None
        self._unit_arrival = 0
        self._unit_capture: int | None = None
        self._unit_packets = 0
        self._damaged = False

    def push(self, datagram: bytes, arrival_ns: int) -> list[AccessUnit]:
        """Take one datagram; return the access units it completes (zero, one or two)."""
        self.stats.packets += 1
        self.stats.bytes += len(datagram)
        try:
            packet = parse_rtp(datagram)
        except RtpError as exc:
            self._malformed(str(exc))
            return []
        if self.ssrc is None or self._next_seq is None:
            self._resync(packet)
        else:
            gap = (packet.sequence - self._next_seq) & 0xFFFF
            jump = 0x10000 - gap if gap >= 0x8000 else gap
            if packet.ssrc != self.ssrc or jump > _RESYNC_GAP:
                return self._probation(packet, arrival_ns)
            if gap >= 0x8000:  # a little behind the expected number
                self.stats.late += 1
                return []
            if gap:
                self.stats.lost += gap
                self.stats.last_error = f'{gap} packets lost'
                self._need_keyframe = True
                # The lost packets belong to the open unit, or to units never seen; a
                # unit whose start was lost shows it (an FU-A without its start) or is
                # not a keyframe, and waits like the rest.
                if self._unit_ts is not None:
                    self._damaged = True
        return self._accept(packet, arrival_ns)

    def _probation(self, packet: RtpPacket, arrival_ns: int) -> list[AccessUnit]:
        """Hold a packet of another source; two in sequence make it the stream (RFC 3550).

        One stray datagram that parses as RTP (noise, a probe) must not cost a keyframe
        interval of video; a sender that restarted sends packet after packet, and its
        first ones are kept, so its first keyframe is whole.
        """
        held = self._held
        if held and held[-1][0].ssrc == packet.ssrc and \
                (held[-1][0].sequence + 1) & 0xFFFF == packet.sequence:
            held.append((packet, arrival_ns))
            if len(held) >= _PROBATION:
                self._held = []
                self.stats.restarts += 1
                self.stats.last_error = (
                    f'new SSRC {packet.ssrc:#010x} (stream restarted)' if packet.ssrc !=
                    self.ssrc else 'sequence number jumped (stream restarted)')
                self._resync(held[0][0])
                out: list[AccessUnit] = []
                for p, arrival in held:
                    out.extend(self._accept(p, arrival))
                return out
            return []
        if held:
            self.stats.stray += len(held)
        self._held = [(packet, arrival_ns)]
        return []

    def _accept(self, packet: RtpPacket, arrival_ns: int) -> list[AccessUnit]:
        """Take a packet of the current stream, in sequence or after a gap."""
        out: list[AccessUnit] = []
        self._next_seq = (packet.sequence + 1) & 0xFFFF
        if self._unit_ts is not None and packet.timestamp != self._unit_ts:
            # A new timestamp before the marker: the last unit's end was lost.
            self._damaged = True
            out.extend(self._finish())
        if self._unit_ts is None:
            self._unit_ts = packet.timestamp
            self._unit_arrival = arrival_ns
        self._unit_packets += 1
        if self.extension_id and self._unit_capture is None:
            value = packet.extensions.get(self.extension_id)
            if value is not None:
                self._unit_capture = capture_time_from(value)
        self._payload(packet.payload)
        if packet.marker:
            out.extend(self._finish())
        return out

    def _resync(self, packet: RtpPacket) -> None:
        if self._unit_ts is not None:
            self.stats.dropped_units += 1
        self._reset_unit()
        self.ssrc = packet.ssrc
        self._next_seq = packet.sequence
        self._need_keyframe = True

    def _malformed(self, reason: str) -> None:
        self.stats.malformed += 1
        self.stats.last_error = f'malformed packet: {reason}'

    def _bad_payload(self, reason: str) -> None:
        self._malformed(reason)
        self._damaged = True
        self._need_keyframe = True

    def _payload(self, payload: bytes) -> None:
        if not payload:
            self._bad_payload('empty RTP payload')
            return
        kind = payload[0] & 0x1F
        if kind != FU_A and self._fu is not None:
            self._bad_payload('FU-A fragment without its end')
            self._fu = None
        if 1 <= kind <= 23:
            self._nals.append(payload)
        elif kind == STAP_A:
            i = 1
            while i < len(payload):
                if i + 2 > len(payload):
                    self._bad_payload('STAP-A unit size past the end')
                    return
                (size,) = struct.unpack_from('!H', payload, i)
                if size == 0 or i + 2 + size > len(payload):
                    self._bad_payload(f'STAP-A unit of {size} bytes does not fit')
                    return
                self._nals.append(payload[i + 2:i + 2 + size])
                i += 2 + size
            if i == 1:
                self._bad_payload('empty STAP-A')
        elif kind == FU_A:
            if len(payload) < 3:
                self._bad_payload('FU-A fragment without data')
                return
            header = payload[1]
            start, end = bool(header & 0x80), bool(header & 0x40)
            if start:
                if self._fu is not None:
                    self._bad_payload('FU-A start inside another fragmented unit')
                self._fu = bytearray([(payload[0] & 0xE0) | (header & 0x1F)])
            elif self._fu is None:
                # The start was lost (a gap already said so) or never sent.
                self._damaged = True
                self._need_keyframe = True
                return
            self._fu += payload[2:]
            if end:
                self._nals.append(bytes(self._fu))
                self._fu = None
        else:
            self._bad_payload(f'unsupported NAL unit type {kind} (STAP-B, MTAP, FU-B or 0)')

    def _finish(self) -> list[AccessUnit]:
        if self._fu is not None:
            self._bad_payload('access unit ends inside a fragmented NAL unit')
        nals = [n for n in self._nals if not n[0] & 0x80]  # F bit: the sender says broken
        keyframe = any(nal_type(n) == NAL_IDR for n in nals)
        unit = AccessUnit(join_annexb(nals), self._unit_ts or 0, self.ssrc or 0, keyframe,
                          self._unit_arrival, self._unit_capture, self._unit_packets)
        damaged = self._damaged or not nals
        self._reset_unit()
        if damaged:
            self.stats.dropped_units += 1
            self._need_keyframe = True
            return []
        if self._need_keyframe:
            if not keyframe:
                self.stats.dropped_units += 1
                return []
            self._need_keyframe = False
        self.stats.access_units += 1
        return [unit]
