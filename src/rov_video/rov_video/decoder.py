# SPDX-License-Identifier: Apache-2.0
"""An H.264 decoder for access units off the wire (PyAV's FFmpeg h264): ROS-free.

FFmpeg's decoder follows SPS changes by itself (a new size, a new profile); what it
refuses raises, and here that is counted and answered by a fresh decoder that waits for
the next keyframe, so one bad unit never stops the stream.
"""
from __future__ import annotations

from dataclasses import dataclass

import av
import numpy as np


@dataclass
class DecodedFrame:
    image: np.ndarray  # HxWx3 uint8, BGR
    keyframe: bool


class H264Decoder:
    """Decode Annex-B access units to BGR frames, low delay (one frame out per unit in)."""

    def __init__(self, threads: int = 1) -> None:
        """Make a decoder; threads 1 decodes in the caller's thread with no frame delay.

        Frame threading would hold frames back by one per thread: a latency a live view
        does not want. Slice threading adds none, but x264's zerolatency slices are small.
        """
        self.threads = threads
        self.errors = 0
        self.last_error = ''
        self._need_keyframe = True
        self._context = self._make()

    def _make(self) -> av.VideoCodecContext:
        context = av.CodecContext.create('h264', 'r')
        context.thread_count = self.threads
        context.thread_type = 'SLICE'
        # Output each picture as soon as it is decoded (no reordering delay).
        context.flags |= av.codec.context.Flags.low_delay
        return context

    def reset(self) -> None:
        """Start again with a fresh decoder (a new stream); it waits for a keyframe."""
        self._context = self._make()
        self._need_keyframe = True

    def decode(self, data: bytes, keyframe: bool) -> list[DecodedFrame]:
        """Decode one access unit; a unit the decoder refuses is counted, never raised."""
        if self._need_keyframe and not keyframe:
            return []
        try:
            frames = self._context.decode(av.Packet(data))
            if any(f.is_corrupt for f in frames):
                # FFmpeg concealed damage; what follows would smear it: wait for an IDR.
                raise ValueError('the decoder flagged the picture corrupt')
            out = [DecodedFrame(f.to_ndarray(format='bgr24'), bool(f.key_frame))
                   for f in frames]
        except (av.FFmpegError, ValueError) as exc:
            self.errors += 1
            self.last_error = f'decode: {type(exc).__name__}: {exc}'
            self.reset()
            return []
        self._need_keyframe = False
        return out
