# SPDX-License-Identifier: Apache-2.0
"""Receive an RTP/H.264 stream on UDP and decode it, on a thread of its own: ROS-free.

`RtpH264Receiver` binds a UDP port (5600 by default, where QGroundControl listens), and
one thread reads every datagram, reassembles access units (rtp_h264), decodes them
(decoder) and, at a capped rate, JPEG-encodes the picture for viewers. Decoded frames wait
in a short queue for the consumer (`frames()`); a consumer too slow loses the oldest
(counted), never the newest. `notify` is called after each frame, from the thread: a ROS
node takes the frames and publishes them there, or wakes another thread.

Nothing that arrives can stop the thread: malformed packets, loss, a sender that
restarts (new SSRC or a sequence jump), a new frame size, garbage the decoder refuses; each
is counted, and the stream resumes at the next keyframe. `snapshot()` gives the counters
and the rates since the last snapshot for diagnostics.
"""
from __future__ import annotations

from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
import ipaddress
import select
import socket
import threading
import time

import cv2
import numpy as np

from rov_video.decoder import H264Decoder
from rov_video.rtp_h264 import CAPTURE_TIME_EXTENSION_ID, H264Depacketizer

DEFAULT_PORT = 5600
# What is asked of the kernel for the socket's receive buffer (it caps at
# net.core.rmem_max): a 1280x720 keyframe is 100-200 datagrams in one burst.
RECEIVE_BUFFER = 4 << 20
_MAX_DATAGRAM = 65536


@dataclass
class ReceivedFrame:
    """One decoded picture and when it was taken."""

    image: np.ndarray  # HxWx3 uint8 BGR
    stamp_ns: int  # capture time from the header extension, else arrival (clock_ns)
    from_capture_time: bool
    arrival_ns: int  # when the unit's first packet arrived, by clock_ns
    arrival_monotonic_ns: int
    decoded_monotonic_ns: int
    rtp_timestamp: int
    ssrc: int
    keyframe: bool
    decode_ms: float = 0.0  # the decoder's time on this frame's access unit
    jpeg: bytes | None = None  # the picture as JPEG, when one was due


@dataclass
class ReceiverSnapshot:
    """Counters since start, rates since the previous snapshot, the stream's state now."""

    packets: int = 0
    bytes: int = 0
    malformed: int = 0
    lost: int = 0
    late: int = 0
    restarts: int = 0
    stray: int = 0  # packets of another source (or far out of sequence) never followed
    dropped_units: int = 0
    access_units: int = 0
    frames_decoded: int = 0
    decode_errors: int = 0
    frames_dropped: int = 0  # decoded but taken over by newer ones before the consumer came
    size_changes: int = 0
    internal_errors: int = 0
    fps: float = 0.0
    bitrate_bps: float = 0.0
    decode_ms_p50: float = 0.0
    decode_ms_p99: float = 0.0
    frame_age_s: float | None = None  # since the last frame was decoded; None: never
    packet_age_s: float | None = None  # since the last datagram arrived
    size: tuple[int, int] | None = None  # (width, height) of the last frame
    ssrc: int | None = None
    capture_time: bool = False  # the last frame carried a capture time
    last_error: str = ''
    receive_buffer: int = 0
    recent: dict[str, int] = field(default_factory=dict)  # counters' growth since last


_COUNTERS = ('packets', 'bytes', 'malformed', 'lost', 'late', 'restarts', 'stray',
             'dropped_units',
             'access_units', 'frames_decoded', 'decode_errors', 'frames_dropped',
             'size_changes', 'internal_errors')


def _percentile(values: list[float], q: float) -> float:
    if not values:
        return 0.0
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, round(q * (len(ordered) - 1)))]


class RtpH264Receiver:
    """A UDP RTP/H.264 receiver and decoder running on its own thread."""

    def __init__(self, port: int = DEFAULT_PORT, host: str = '0.0.0.0', *,
                 clock_ns: Callable[[], int] = time.time_ns,
                 notify: Callable[[], None] | None = None, queue_size: int = 2,
                 capture_time_extension_id: int = CAPTURE_TIME_EXTENSION_ID,
                 use_capture_time: bool = True, jpeg_quality: int = 80,
                 jpeg_max_fps: float = 0.0, decoder_threads: int = 1) -> None:
        """Bind the socket (OSError if the port is taken); start() starts the thread.

        clock_ns: the clock frames are stamped with when no capture time came (a ROS
        node's clock, so use_sim_time holds). jpeg_max_fps 0: no JPEG.
        """
        if not 0 <= port <= 65535:
            raise ValueError(f'port {port} must be in [0, 65535]')
        self.clock_ns = clock_ns
        self.notify = notify
        self.use_capture_time = use_capture_time
        self.jpeg_quality = jpeg_quality
        self.jpeg_max_fps = jpeg_max_fps
        self._depacketizer = H264Depacketizer(capture_time_extension_id)
        self._decoder = H264Decoder(threads=decoder_threads)
        self._queue: deque[ReceivedFrame] = deque()
        self._queue_size = max(1, queue_size)
        self._lock = threading.Lock()
        self._socket = self._bind(host, port)
        self.address = self._socket.getsockname()[:2]
        self._wake_r, self._wake_w = socket.socketpair()
        self._thread: threading.Thread | None = None
        self._stop = False
        self._restarts_seen = 0
        self._frames_decoded = 0
        self._frames_dropped = 0
        self._size_changes = 0
        self._internal_errors = 0
        self._last_error = ''
        self._size: tuple[int, int] | None = None
        self._capture_time = False
        self._last_frame_mono: int | None = None
        self._last_packet_mono: int | None = None
        self._jpeg_tokens = 1.0
        self._jpeg_at: int | None = None
        self._decode_ms: list[float] = []
        self._previous: tuple[int, dict[str, int]] = (time.monotonic_ns(), {})

    @staticmethod
    def _bind(host: str, port: int) -> socket.socket:
        try:
            group = ipaddress.ip_address(host)
        except ValueError:
            group = None
        family = socket.AF_INET6 if group is not None and group.version == 6 \
            else socket.AF_INET
        sock = socket.socket(family, socket.SOCK_DGRAM)
        try:
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, RECEIVE_BUFFER)
            if group is not None and group.is_multicast and group.version == 4:
                # A multicast group: bind the port on all interfaces and join the group.
                sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
                sock.bind(('', port))
                membership = socket.inet_aton(host) + socket.inet_aton('0.0.0.0')
                sock.setsockopt(socket.IPPROTO_IP, socket.IP_ADD_MEMBERSHIP, membership)
            else:
                sock.bind((host, port))
            sock.setblocking(False)
        except OSError:
            sock.close()
            raise
        return sock

    @property
    def receive_buffer(self) -> int:
        """The receive buffer the kernel granted (bytes; Linux reports twice the request)."""
        return self._socket.getsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF)

    def start(self) -> None:
        if self._thread is None:
            self._thread = threading.Thread(target=self._run, name='rtp_h264_receiver',
                                            daemon=True)
            self._thread.start()

    def close(self) -> None:
        """Stop the thread and close the socket (idempotent)."""
        self._stop = True
        try:
            self._wake_w.send(b'x')
        except OSError:
            pass
        if self._thread is not None:
            self._thread.join(timeout=5.0)
        for sock in (self._socket, self._wake_r, self._wake_w):
            sock.close()

    def frames(self) -> list[ReceivedFrame]:
        """Take the decoded frames waiting, oldest first."""
        with self._lock:
            out = list(self._queue)
            self._queue.clear()
        return out

    def _run(self) -> None:
        while not self._stop:
            try:
                ready, _, _ = select.select([self._socket, self._wake_r], [], [], 0.5)
            except (OSError, ValueError):
                return  # closed under us
            if self._wake_r in ready or self._stop:
                return
            # Everything queued, then back to select: one wake-up per burst.
            while not self._stop:
                try:
                    datagram = self._socket.recv(_MAX_DATAGRAM)
                except BlockingIOError:
                    break
                except OSError as exc:
                    self._error(f'socket: {exc}')
                    break
                try:
                    self._datagram(datagram)
                except Exception as exc:  # noqa: BLE001 - the stream must outlive any bug
                    self._internal_errors += 1
                    self._error(f'internal error: {type(exc).__name__}: {exc}')

    def _error(self, text: str) -> None:
        self._last_error = text

    def _datagram(self, datagram: bytes) -> None:
        now = time.monotonic_ns()
        self._last_packet_mono = now
        stats = self._depacketizer.stats
        error = stats.last_error
        units = self._depacketizer.push(datagram, now)
        if stats.last_error is not error:
            self._last_error = stats.last_error
        if stats.restarts != self._restarts_seen:
            # A new stream: its parameter sets may differ; start from its first keyframe.
            self._restarts_seen = stats.restarts
            self._decoder.reset()
        for unit in units:
            start = time.monotonic_ns()
            errors = self._decoder.errors
            decoded = self._decoder.decode(unit.data, unit.keyframe)
            done = time.monotonic_ns()
            if self._decoder.errors != errors:
                self._last_error = self._decoder.last_error
            if not decoded:
                continue
            decode_ms = (done - start) / 1e6
            self._decode_ms.append(decode_ms)
            arrival = self.clock_ns() - (done - unit.arrival_ns)
            for picture in decoded:
                self._frame(picture.image, unit, arrival, done, decode_ms)

    def _frame(self, image: np.ndarray, unit, arrival: int, done: int,
               decode_ms: float) -> None:
        height, width = image.shape[:2]
        if self._size is not None and self._size != (width, height):
            self._size_changes += 1
        self._size = (width, height)
        self._frames_decoded += 1
        self._last_frame_mono = done
        captured = self.use_capture_time and unit.capture_time_ns is not None
        self._capture_time = unit.capture_time_ns is not None
        frame = ReceivedFrame(image, unit.capture_time_ns if captured else arrival, captured,
                              arrival, unit.arrival_ns, done, unit.rtp_timestamp, unit.ssrc,
                              unit.keyframe, decode_ms)
        frame.jpeg = self._jpeg(image, done)
        with self._lock:
            if len(self._queue) >= self._queue_size:
                self._queue.popleft()
                self._frames_dropped += 1
            self._queue.append(frame)
        if self.notify is not None:
            self.notify()

    def _jpeg(self, image: np.ndarray, now: int) -> bytes | None:
        rate = self.jpeg_max_fps
        if rate <= 0:
            self._jpeg_tokens, self._jpeg_at = 1.0, None
            return None
        # A token bucket of two: at most `rate` JPEGs a second in the long run; a frame
        # up to a third of a period early passes (decoding jitter), and so does one
        # decoded right after a late one (a burst after a stall) when the stream's rate
        # is within the cap.
        if self._jpeg_at is not None:
            self._jpeg_tokens = min(2.0, self._jpeg_tokens + (now - self._jpeg_at) * rate / 1e9)
        self._jpeg_at = now
        if self._jpeg_tokens < 2.0 / 3.0:
            return None
        self._jpeg_tokens -= 1.0
        ok, data = cv2.imencode('.jpg', image, [cv2.IMWRITE_JPEG_QUALITY,
                                                int(self.jpeg_quality)])
        return data.tobytes() if ok else None

    def _counters(self) -> dict[str, int]:
        s = self._depacketizer.stats
        return {'packets': s.packets, 'bytes': s.bytes, 'malformed': s.malformed,
                'lost': s.lost, 'late': s.late, 'restarts': s.restarts, 'stray': s.stray,
                'dropped_units': s.dropped_units, 'access_units': s.access_units,
                'frames_decoded': self._frames_decoded,
                'decode_errors': self._decoder.errors, 'frames_dropped': self._frames_dropped,
                'size_changes': self._size_changes, 'internal_errors': self._internal_errors}

    def snapshot(self) -> ReceiverSnapshot:
        """Return the counters, and rates since the previous call."""
        now = time.monotonic_ns()
        counters = self._counters()
        decode_ms, self._decode_ms = self._decode_ms, []
        then, before = self._previous
        self._previous = (now, counters)
        dt = max(1e-9, (now - then) / 1e9)
        recent = {k: counters[k] - before.get(k, 0) for k in _COUNTERS}
        return ReceiverSnapshot(
            **counters, fps=recent['frames_decoded'] / dt,
            bitrate_bps=8 * recent['bytes'] / dt,
            decode_ms_p50=_percentile(decode_ms, 0.5),
            decode_ms_p99=_percentile(decode_ms, 0.99),
            frame_age_s=None if self._last_frame_mono is None
            else (now - self._last_frame_mono) / 1e9,
            packet_age_s=None if self._last_packet_mono is None
            else (now - self._last_packet_mono) / 1e9,
            size=self._size, ssrc=self._depacketizer.ssrc, capture_time=self._capture_time,
            last_error=self._last_error, receive_buffer=self.receive_buffer,
            recent=recent)
