# SPDX-License-Identifier: Apache-2.0
"""A low-latency H.264 encoder (PyAV's libx264), configured as a live camera stream: ROS-free.

- preset ultrafast, tune zerolatency, no B-frames: every frame comes out as one access
  unit at once, nothing is held back for look-ahead.
- A keyframe (IDR) every `keyframe_interval` frames and no scene-cut keyframes in between,
  SPS and PPS repeated before every keyframe (x264's repeat-headers, what rtph264pay's
  config-interval=-1 gives), so a receiver can join at any keyframe.
- yuv420p, the format of BlueOS's cameras and what every decoder takes. 4:2:0 cannot
  carry an odd width or height (H.264 crops in steps of 2 there), so an odd-sized frame is
  sent in yuv444p (High 4:4:4 Predictive), which keeps its exact size; FFmpeg, and so
  QGroundControl's software decoder, decode it.
- The encoder is re-made when the frame size changes; the new stream starts with a
  keyframe carrying the new SPS.
"""
from __future__ import annotations

from dataclasses import dataclass
from fractions import Fraction

import av
import numpy as np

PRESET = 'ultrafast'
TUNE = 'zerolatency'


@dataclass(frozen=True)
class EncodedUnit:
    """One access unit: Annex-B bytes (start codes included)."""

    data: bytes
    keyframe: bool
    width: int
    height: int


def check_frame(frame_bgr: np.ndarray) -> None:
    """Raise ValueError unless frame_bgr is an HxWx3 uint8 image of at least 16x16."""
    if not isinstance(frame_bgr, np.ndarray):
        raise ValueError(f'a frame must be a numpy array, not {type(frame_bgr).__name__}')
    if frame_bgr.dtype != np.uint8 or frame_bgr.ndim != 3 or frame_bgr.shape[2] != 3:
        raise ValueError(f'a frame must be HxWx3 uint8 (bgr8), not {frame_bgr.shape} '
                         f'{frame_bgr.dtype}')
    height, width = frame_bgr.shape[:2]
    if width < 16 or height < 16 or width > 8192 or height > 8192:
        raise ValueError(f'a frame of {width}x{height} is outside 16x16 to 8192x8192')


class H264Encoder:
    """Encode BGR frames into H.264 access units, one out for every frame in."""

    def __init__(self, fps: float = 30.0, keyframe_interval: int = 30,
                 bitrate_kbps: int = 0, crf: int = 23, threads: int = 0) -> None:
        """Make an encoder; bitrate_kbps 0 encodes at constant quality (crf).

        keyframe_interval is in frames (30 at 30 fps: a receiver joins within a second).
        threads 0 lets x264 choose (sliced threads under zerolatency).
        """
        if not 0.1 <= fps <= 240:
            raise ValueError(f'fps {fps} must be in [0.1, 240]')
        if not 1 <= keyframe_interval <= 1000:
            raise ValueError(f'keyframe_interval {keyframe_interval} must be in [1, 1000]')
        if bitrate_kbps < 0 or not 0 <= crf <= 51:
            raise ValueError('bitrate_kbps must be >= 0 and crf in [0, 51]')
        self.fps = fps
        self.keyframe_interval = keyframe_interval
        self.bitrate_kbps = bitrate_kbps
        self.crf = crf
        self.threads = threads
        self._context: av.VideoCodecContext | None = None
        self._size: tuple[int, int] | None = None
        self._pts = 0
        self.restarts = 0  # encoders made after the first (size changes)

    @property
    def size(self) -> tuple[int, int] | None:
        """(width, height) of the current stream, None before the first frame."""
        return self._size

    def _open(self, width: int, height: int) -> None:
        context = av.CodecContext.create('libx264', 'w')
        context.width = width
        context.height = height
        context.pix_fmt = 'yuv420p' if width % 2 == 0 and height % 2 == 0 else 'yuv444p'
        context.framerate = Fraction(self.fps).limit_denominator(1001)
        context.time_base = 1 / context.framerate
        context.gop_size = self.keyframe_interval
        context.max_b_frames = 0
        context.thread_count = self.threads
        params = [f'keyint={self.keyframe_interval}', 'min-keyint=1', 'scenecut=0',
                  'bframes=0', 'repeat-headers=1', 'annexb=1', 'aud=0']
        options = {'preset': PRESET, 'tune': TUNE}
        if self.bitrate_kbps:
            context.bit_rate = self.bitrate_kbps * 1000
            # A VBV of half a second keeps the rate near the cap frame by frame.
            params += [f'vbv-maxrate={self.bitrate_kbps}',
                       f'vbv-bufsize={max(1, self.bitrate_kbps // 2)}']
        else:
            options['crf'] = str(self.crf)
        options['x264-params'] = ':'.join(params)
        context.options = options
        context.open()
        if self._size is not None:
            self.restarts += 1
        self._context = context
        self._size = (width, height)
        self._pts = 0

    def encode(self, frame_bgr: np.ndarray) -> list[EncodedUnit]:
        """Encode one frame; return its access unit(s). The size may change between calls."""
        check_frame(frame_bgr)
        height, width = frame_bgr.shape[:2]
        if self._size != (width, height):
            self.close()
            self._open(width, height)
        assert self._context is not None
        frame = av.VideoFrame.from_ndarray(np.ascontiguousarray(frame_bgr), format='bgr24')
        frame = frame.reformat(format=self._context.pix_fmt)
        frame.pts = self._pts
        self._pts += 1
        return [self._unit(p) for p in self._context.encode(frame)]

    def _unit(self, packet: av.Packet) -> EncodedUnit:
        width, height = self._size or (0, 0)
        return EncodedUnit(bytes(packet), bool(packet.is_keyframe), width, height)

    def close(self) -> list[EncodedUnit]:
        """Flush and close the current encoder; return what it still held (normally none)."""
        units: list[EncodedUnit] = []
        if self._context is not None:
            try:
                units = [self._unit(p) for p in self._context.encode(None)]
            except av.error.EOFError:
                pass
            self._context = None
        return units
