# SPDX-License-Identifier: Apache-2.0
"""Camera frames for the page: raw image bytes to JPEG, and the binary message (ROS-free).

A frame goes to the browser as one binary WebSocket message: a 40-byte header, then the
JPEG. The header is four bytes naming the stream (`RVF2` the operator camera, `ROV2` the
ROV camera), the stream's frame number (uint32, little-endian), the frame's own stamp
(float64 s, the camera frame's header stamp), and three moments on the console's wall
clock (float64 s since the epoch): when the node's callback got the frame, when the
server left it for the clients and when it handed it to this client's socket. So the
page can show how old the picture is, and a benchmark can time it from the camera to the
screen stage by stage.
"""
from __future__ import annotations

from dataclasses import dataclass
import struct

import cv2
import numpy as np

from rov_teleop_console.overlay import draw, Overlay

MAGIC = b'RVF2'
# The magic of each stream: the operator's own camera and the ROV's camera (main view).
STREAM_MAGIC = {'operator': MAGIC, 'rov': b'ROV2'}
HEADER = struct.Struct('<4sIdddd')
# Where the send time is in the header: the sender writes it into its client's copy.
SENT = struct.Struct('<d')
SENT_OFFSET = 32
# Encodings of sensor_msgs/Image the console shows, with their channel counts.
CHANNELS = {'rgb8': 3, 'bgr8': 3, 'mono8': 1, 'rgba8': 4, 'bgra8': 4}


class FrameError(ValueError):
    """A frame that cannot be shown (unknown encoding, wrong size)."""


@dataclass(frozen=True)
class RawFrame:
    """One camera frame as it came: raw pixels (sensor_msgs/Image) or compressed bytes."""

    stamp: float
    data: bytes | memoryview
    encoding: str            # an Image encoding, or 'jpeg' / 'png' for a CompressedImage
    width: int = 0
    height: int = 0
    step: int = 0
    overlay: Overlay | None = None   # drawn on the frame before it is encoded
    arrived: float = 0.0             # wall clock (s) when the node's callback got it


def to_bgr(frame: RawFrame) -> np.ndarray:
    """Return the frame's pixels as a BGR (or grey) array, ready for the JPEG encoder."""
    channels = CHANNELS.get(frame.encoding)
    if channels is None:
        raise FrameError(f'encoding {frame.encoding!r} is not one of {", ".join(CHANNELS)}')
    h, w = frame.height, frame.width
    step = frame.step or w * channels
    if h <= 0 or w <= 0 or step < w * channels or len(frame.data) < step * h:
        raise FrameError(f'{w}x{h} {frame.encoding} does not fit {len(frame.data)} bytes '
                         f'with step {step}')
    rows = np.frombuffer(frame.data, dtype=np.uint8, count=step * h).reshape(h, step)
    pixels = rows[:, :w * channels].reshape(h, w, channels) if channels > 1 else rows[:, :w]
    if frame.encoding == 'rgb8':
        return cv2.cvtColor(pixels, cv2.COLOR_RGB2BGR)
    if frame.encoding == 'rgba8':
        return cv2.cvtColor(pixels, cv2.COLOR_RGBA2BGR)
    if frame.encoding == 'bgra8':
        return cv2.cvtColor(pixels, cv2.COLOR_BGRA2BGR)
    return pixels


def to_jpeg(frame: RawFrame, quality: int = 75, max_width: int = 0) -> bytes:
    """Return the frame as JPEG, annotated where it has an overlay.

    A JPEG with nothing to draw and no scaling passes through as it is.
    """
    if frame.encoding == 'jpeg' and not max_width and frame.overlay is None:
        return bytes(frame.data)
    if frame.encoding in ('jpeg', 'png'):
        pixels = cv2.imdecode(np.frombuffer(frame.data, dtype=np.uint8), cv2.IMREAD_COLOR)
        if pixels is None:
            raise FrameError(f'a {frame.encoding} frame that does not decode')
    else:
        pixels = to_bgr(frame)
    if frame.overlay is not None:
        if pixels.ndim == 2:
            pixels = cv2.cvtColor(pixels, cv2.COLOR_GRAY2BGR)
        pixels = draw(pixels, frame.overlay)
    if max_width and pixels.shape[1] > max_width:
        scale = max_width / pixels.shape[1]
        pixels = cv2.resize(pixels, (max_width, max(1, round(pixels.shape[0] * scale))),
                            interpolation=cv2.INTER_AREA)
    ok, jpeg = cv2.imencode('.jpg', pixels, [cv2.IMWRITE_JPEG_QUALITY, int(quality)])
    if not ok:
        raise FrameError('the JPEG encoder refused the frame')
    return jpeg.tobytes()


# JPEG start-of-frame markers (baseline, extended, progressive, lossless; not DHT/JPG/DAC).
SOF_MARKERS = frozenset(range(0xC0, 0xD0)) - {0xC4, 0xC8, 0xCC}


def jpeg_size(data: bytes | memoryview) -> tuple[int, int]:
    """Return a JPEG's (width, height) from its frame header; (0, 0) where none is found.

    Walks the marker segments from the start (a few hundred bytes), never decodes.
    """
    view = memoryview(data).cast('B') if not isinstance(data, bytes) else data
    n = len(view)
    if n < 4 or view[0] != 0xFF or view[1] != 0xD8:
        return 0, 0
    i = 2
    while i + 4 <= n:
        if view[i] != 0xFF:
            return 0, 0
        marker = view[i + 1]
        if marker == 0xFF:  # fill byte
            i += 1
            continue
        length = (view[i + 2] << 8) | view[i + 3]
        if marker in SOF_MARKERS:
            if i + 9 > n:
                return 0, 0
            height = (view[i + 5] << 8) | view[i + 6]
            width = (view[i + 7] << 8) | view[i + 8]
            return width, height
        if marker == 0xDA or length < 2:  # start of scan: no frame header before it
            return 0, 0
        i += 2 + length
    return 0, 0


def pack(seq: int, stamp: float, jpeg: bytes, stream: str = 'operator', arrived: float = 0.0,
         queued: float = 0.0) -> bytes:
    """Return the binary WebSocket message of one frame of a stream (sent time 0)."""
    return HEADER.pack(STREAM_MAGIC[stream], seq & 0xFFFFFFFF, stamp, arrived, queued,
                       0.0) + jpeg


def stamp_sent(message: bytes, sent: float) -> bytearray:
    """Return a copy of a frame message with the time it goes to a client's socket."""
    copy = bytearray(message)
    SENT.pack_into(copy, SENT_OFFSET, sent)
    return copy


def unpack_stream(message: bytes) -> tuple[str, int, float, bytes]:
    """Return (stream, frame number, stamp, JPEG) of a binary frame message."""
    if len(message) < HEADER.size:
        raise FrameError('a frame message shorter than its header')
    magic, seq, stamp, *_ = HEADER.unpack_from(message)
    for stream, known in STREAM_MAGIC.items():
        if magic == known:
            return stream, seq, stamp, message[HEADER.size:]
    raise FrameError('not a console frame message')


def unpack(message: bytes) -> tuple[int, float, bytes]:
    """Return (frame number, stamp, JPEG) of a binary frame message."""
    _, seq, stamp, jpeg = unpack_stream(message)
    return seq, stamp, jpeg
