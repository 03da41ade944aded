# SPDX-License-Identifier: Apache-2.0
"""Send camera frames as H.264 in RTP over UDP, the way a BlueROV2 (BlueOS) does: ROS-free.

`RtpH264Sender(host, port, fps)` encodes each frame given to `send(frame_bgr,
capture_time_ns)` with the low-latency encoder and sends its RTP packets to host:port
(QGroundControl listens on UDP 5600). The capture time travels in an RFC 8285 header
extension (abs-capture-time format), so rov_video's receiver stamps the frame with it; a
receiver that does not know the extension ignores it. The frame size may change between
calls: the encoder is re-made and the stream goes on, with a keyframe, on the same SSRC.
"""
from __future__ import annotations

from dataclasses import dataclass
import socket

import numpy as np

from rov_video.encoder import H264Encoder
from rov_video.rtp_h264 import (
    CAPTURE_TIME_EXTENSION_ID,
    CLOCK_RATE,
    DEFAULT_MAX_PAYLOAD,
    H264Packetizer,
    PAYLOAD_TYPE,
)

DEFAULT_PORT = 5600  # BlueOS's first camera; where QGroundControl and Cockpit listen


def parse_endpoint(text: str, default_port: int = DEFAULT_PORT) -> tuple[str, int]:
    """Return (host, port) from 'HOST:PORT', 'HOST', ':PORT' or '[V6ADDR]:PORT'."""
    text = text.strip()
    if text.startswith('['):
        host, _, rest = text[1:].partition(']')
        port_text = rest[1:] if rest.startswith(':') else ''
    elif text.count(':') == 1:
        host, _, port_text = text.partition(':')
    else:
        host, port_text = text, ''
    try:
        port = int(port_text) if port_text else default_port
    except ValueError:
        raise ValueError(f'{text!r}: the port must be a number') from None
    if not 1 <= port <= 65535:
        raise ValueError(f'{text!r}: port {port} must be in [1, 65535]')
    return host or '127.0.0.1', port


@dataclass
class SenderStats:
    frames: int = 0
    keyframes: int = 0
    packets: int = 0
    bytes: int = 0  # RTP bytes sent (UDP payloads)
    send_errors: int = 0  # datagrams the socket refused (the stream goes on)
    last_error: str = ''


class RtpH264Sender:
    """Encode frames to H.264 and send them as RTP (payload 96, 90 kHz) over UDP."""

    def __init__(self, host: str, port: int, fps: float, *,
                 keyframe_interval: int | None = None, bitrate_kbps: int = 0,
                 max_payload: int = DEFAULT_MAX_PAYLOAD, payload_type: int = PAYLOAD_TYPE,
                 capture_time_extension: bool = True, ssrc: int | None = None,
                 aggregate: bool = True) -> None:
        """Open the UDP socket and make the encoder.

        keyframe_interval: frames between keyframes, default one second's worth of fps.
        bitrate_kbps: 0 for constant quality, else a cap (x264 VBV).
        max_payload: RTP payload bytes per packet (FU-A splits larger NAL units).
        """
        if not 1 <= port <= 65535:
            raise ValueError(f'port {port} must be in [1, 65535]')
        interval = keyframe_interval if keyframe_interval is not None else max(1, round(fps))
        self.encoder = H264Encoder(fps=fps, keyframe_interval=interval,
                                   bitrate_kbps=bitrate_kbps)
        self.packetizer = H264Packetizer(
            ssrc=ssrc, payload_type=payload_type, max_payload=max_payload,
            aggregate=aggregate,
            capture_time_extension_id=CAPTURE_TIME_EXTENSION_ID if capture_time_extension
            else 0)
        family, kind, proto, _, address = socket.getaddrinfo(
            host, port, type=socket.SOCK_DGRAM)[0]
        self.address = address
        self._socket = socket.socket(family, kind, proto)
        # A keyframe at 1280x720 is a burst of 100+ datagrams: room for it in the kernel.
        self._socket.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, 1 << 20)
        if family == socket.AF_INET and _is_multicast(str(address[0])):
            self._socket.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_TTL, 1)
        self.stats = SenderStats()
        self._last_timestamp: int | None = None
        self._closed = False

    @property
    def ssrc(self) -> int:
        return self.packetizer.ssrc

    def rtp_timestamp(self, capture_time_ns: int) -> int:
        """Return the 90 kHz RTP timestamp of a capture time, strictly increasing."""
        timestamp = int(capture_time_ns) * CLOCK_RATE // 1_000_000_000
        if self._last_timestamp is not None and timestamp <= self._last_timestamp:
            # A clock that stood still or went back (a paused simulation): the RTP clock
            # must not, or a receiver would join two frames into one.
            timestamp = self._last_timestamp + 1
        self._last_timestamp = timestamp
        return timestamp

    def send(self, frame_bgr: np.ndarray, capture_time_ns: int) -> None:
        """Encode one HxWx3 uint8 BGR frame and send it; capture_time_ns stamps it.

        Raises ValueError for a frame that is not bgr8, RuntimeError after close().
        A datagram the network refuses is counted in stats, not raised: a video stream
        goes on past a cable pulled out.
        """
        if self._closed:
            raise RuntimeError('send() after close()')
        units = self.encoder.encode(frame_bgr)
        timestamp = self.rtp_timestamp(capture_time_ns)
        for unit in units:
            self.stats.frames += 1
            self.stats.keyframes += unit.keyframe
            for datagram in self.packetizer.packetize(unit.data, timestamp, capture_time_ns):
                try:
                    self._socket.sendto(datagram, self.address)
                except OSError as exc:
                    self.stats.send_errors += 1
                    self.stats.last_error = f'{type(exc).__name__}: {exc}'
                    continue
                self.stats.packets += 1
                self.stats.bytes += len(datagram)

    def close(self) -> None:
        """Close the encoder and the socket; further send() calls raise."""
        if not self._closed:
            self._closed = True
            self.encoder.close()
            self._socket.close()

    def __enter__(self) -> RtpH264Sender:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _is_multicast(address: str) -> bool:
    try:
        return 224 <= int(address.split('.')[0]) <= 239
    except ValueError:
        return False
