# SPDX-License-Identifier: Apache-2.0
"""The receiver core over real UDP loopback: streams, restarts, sizes, garbage, stamps."""
import os
import socket
import time

import numpy as np
import pytest
from rov_video.receiver import RtpH264Receiver
from rov_video.rtp_h264 import H264Packetizer
from rov_video.sender import RtpH264Sender

pytestmark = pytest.mark.unit


def picture(width: int, height: int, t: int) -> np.ndarray:
    y, x = np.mgrid[0:height, 0:width]
    img = np.zeros((height, width, 3), np.uint8)
    img[..., 0] = (x * 255 // max(1, width - 1)).astype(np.uint8)
    img[..., 1] = (y * 255 // max(1, height - 1)).astype(np.uint8)
    img[..., 2] = ((x // 8 + y // 8 + t) % 2 * 200).astype(np.uint8)
    return img


def psnr(a: np.ndarray, b: np.ndarray) -> float:
    mse = np.mean((a.astype(np.float64) - b.astype(np.float64)) ** 2)
    return 99.0 if mse == 0 else 10 * np.log10(255.0 ** 2 / mse)


@pytest.fixture
def receiver():
    made = []

    def make(**kwargs) -> RtpH264Receiver:
        rx = RtpH264Receiver(0, '127.0.0.1', **kwargs)
        rx.start()
        made.append(rx)
        return rx

    yield make
    for rx in made:
        rx.close()


def wait_frames(rx: RtpH264Receiver, count: int, timeout: float = 20.0) -> list:
    """Collect frames until count came or the deadline passed."""
    got = []
    deadline = time.monotonic() + timeout
    while len(got) < count and time.monotonic() < deadline:
        got += rx.frames()
        time.sleep(0.005)
    return got


def send_and_collect(rx, sender, frames, stamp0=10**18, settle=True):
    """Send frames one at a time, waiting for each (a loaded machine loses nothing)."""
    got = []
    for i, frame in enumerate(frames):
        sender.send(frame, stamp0 + i * 33_333_333)
        want = len(got) + 1
        got += wait_frames(rx, 1, timeout=10.0 if settle else 0.0)
        assert len(got) == want, f'frame {i} did not arrive'
    return got


def datagrams_of(sender: RtpH264Sender, frame: np.ndarray, stamp: int) -> list[bytes]:
    """Encode and packetize a frame as the sender does, without sending it."""
    timestamp = sender.rtp_timestamp(stamp)
    return [d for unit in sender.encoder.encode(frame)
            for d in sender.packetizer.packetize(unit.data, timestamp, stamp)]


def test_frames_come_out_in_order_with_capture_times(receiver):
    rx = receiver(queue_size=100)
    with RtpH264Sender('127.0.0.1', rx.address[1], fps=30, keyframe_interval=10) as tx:
        sources = [picture(320, 240, t) for t in range(12)]
        got = send_and_collect(rx, tx, sources)
    assert [f.stamp_ns for f in got] == [10**18 + i * 33_333_333 for i in range(12)]
    assert all(f.from_capture_time for f in got)
    assert all(psnr(f.image, s) > 30 for f, s in zip(got, sources))
    snap = rx.snapshot()
    assert snap.frames_decoded == 12 and snap.lost == 0 and snap.decode_errors == 0
    assert snap.size == (320, 240) and snap.capture_time and snap.fps > 0


def test_without_capture_time_frames_are_stamped_at_arrival_by_the_given_clock(receiver):
    rx = receiver(clock_ns=lambda: 5_000_000_000)
    with RtpH264Sender('127.0.0.1', rx.address[1], fps=30,
                       capture_time_extension=False) as tx:
        (frame,) = send_and_collect(rx, tx, [picture(64, 48, 0)])
    assert not frame.from_capture_time
    # Arrival of the first packet: the clock's reading less the time since then.
    assert 4_000_000_000 < frame.stamp_ns <= 5_000_000_000
    assert frame.arrival_monotonic_ns <= frame.decoded_monotonic_ns


def test_capture_time_can_be_ignored(receiver):
    rx = receiver(clock_ns=lambda: 7, use_capture_time=False)
    with RtpH264Sender('127.0.0.1', rx.address[1], fps=30) as tx:
        (frame,) = send_and_collect(rx, tx, [picture(64, 48, 0)])
    assert not frame.from_capture_time and frame.stamp_ns <= 7


@pytest.mark.parametrize('sizes', [
    [(640, 480), (480, 640), (1280, 720), (641, 361), (32, 200)],  # portrait, odd, thin
])
def test_any_size_and_a_size_change_come_out_right(receiver, sizes):
    rx = receiver(queue_size=50)
    with RtpH264Sender('127.0.0.1', rx.address[1], fps=30, keyframe_interval=100) as tx:
        for width, height in sizes:
            sources = [picture(width, height, t) for t in range(2)]
            got = send_and_collect(rx, tx, sources)
            assert [f.image.shape for f in got] == [(height, width, 3)] * 2
            assert all(psnr(f.image, s) > 30 for f, s in zip(got, sources))
    assert rx.snapshot().size_changes == len(sizes) - 1


def test_a_sender_that_restarts_is_followed_without_a_restart_here(receiver):
    rx = receiver(queue_size=50)
    port = rx.address[1]
    with RtpH264Sender('127.0.0.1', port, fps=30, keyframe_interval=30) as first:
        send_and_collect(rx, first, [picture(160, 120, t) for t in range(3)])
        cut = datagrams_of(first, picture(160, 120, 3), 0)
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as raw:
            for d in cut[:len(cut) // 2]:  # a frame cut short by the sender's end
                raw.sendto(d, ('127.0.0.1', port))
    with RtpH264Sender('127.0.0.1', port, fps=30, keyframe_interval=30) as second:
        got = send_and_collect(rx, second, [picture(320, 180, t) for t in range(3)])
    assert {f.ssrc for f in got} == {second.ssrc} != {first.ssrc}
    assert rx.snapshot().restarts == 1


def test_garbage_truncated_and_malformed_packets_are_counted_and_survived(receiver):
    rx = receiver(queue_size=50)
    port = rx.address[1]
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as raw, \
            RtpH264Sender('127.0.0.1', port, fps=30, keyframe_interval=2, ssrc=42) as tx:
        send_and_collect(rx, tx, [picture(160, 120, 0)])
        # Noise, a zero-length datagram, RTP with malformed H.264 payloads, and truncated
        # copies of real packets of the same stream.
        for size in (0, 1, 11, 12, 100, 1500):
            raw.sendto(os.urandom(size), ('127.0.0.1', port))
        bogus = H264Packetizer(ssrc=42, sequence=tx.packetizer.sequence)
        for payload in (b'\x18\x00', b'\x1c', b'\x19\x00\x00', b'\x00\x01'):
            raw.sendto(bogus.packetize([payload], 1)[0], ('127.0.0.1', port))
        tx.packetizer.sequence = bogus.sequence
        for d in datagrams_of(tx, picture(160, 120, 1), 1):
            raw.sendto(d[:max(1, len(d) // 3)], ('127.0.0.1', port))
        # A decoder fed a real keyframe header and random slices.
        raw.sendto(bogus.packetize([b'\x65' + os.urandom(900)], 2)[0], ('127.0.0.1', port))
        tx.packetizer.sequence = bogus.sequence
        # The stream goes on: the next frames decode.
        got = send_and_collect(rx, tx, [picture(160, 120, t) for t in range(2, 6)])
    assert len(got) == 4
    snap = rx.snapshot()
    assert snap.malformed >= 6 and snap.internal_errors == 0, snap
    assert snap.last_error


def test_a_consumer_too_slow_loses_the_oldest_frames_counted(receiver):
    rx = receiver(queue_size=2)
    with RtpH264Sender('127.0.0.1', rx.address[1], fps=30) as tx:
        for t in range(6):
            tx.send(picture(64, 48, t), t)
            deadline = time.monotonic() + 10
            while rx.snapshot().frames_decoded < t + 1 and time.monotonic() < deadline:
                time.sleep(0.005)
    got = rx.frames()
    assert [f.rtp_timestamp - got[0].rtp_timestamp for f in got] == [0, 1]
    assert rx._frames_dropped == 4


def test_jpeg_is_made_at_the_capped_rate(receiver):
    import cv2
    rx = receiver(queue_size=100, jpeg_max_fps=1e-3, jpeg_quality=90)
    with RtpH264Sender('127.0.0.1', rx.address[1], fps=30) as tx:
        got = send_and_collect(rx, tx, [picture(96, 64, t) for t in range(3)])
    jpegs = [f.jpeg for f in got]
    assert jpegs[0] is not None and jpegs[1:] == [None, None]
    decoded = cv2.imdecode(np.frombuffer(jpegs[0], np.uint8), cv2.IMREAD_COLOR)
    assert decoded.shape == (64, 96, 3)


def test_a_port_in_use_is_an_os_error():
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as busy:
        busy.bind(('127.0.0.1', 0))
        with pytest.raises(OSError):
            RtpH264Receiver(busy.getsockname()[1], '127.0.0.1')


def test_close_ends_the_thread_at_once():
    rx = RtpH264Receiver(0, '127.0.0.1')
    rx.start()
    start = time.monotonic()
    rx.close()
    assert not rx._thread.is_alive() and time.monotonic() - start < 5


@pytest.mark.parametrize('cap', [30.0, 60.0, 15.0, 10.0])
def test_the_jpeg_cap_keeps_a_jittery_30_fps_stream_at_its_rate(cap):
    """A stream within the cap keeps every JPEG; above it, the cap's rate."""
    rx = RtpH264Receiver(0, '127.0.0.1', jpeg_max_fps=cap)
    try:
        image = np.zeros((16, 16, 3), np.uint8)
        rng = np.random.default_rng(3)
        # 90 frames over three seconds, each up to 5 ms early or late, and a stall:
        # frames 10 and 11 decoded together after a 60 ms pause.
        times = [int(1e9 + i * 1e9 / 30 + rng.uniform(-5e6, 5e6)) for i in range(90)]
        times[10] = times[11] - 1_000_000
        made = sum(rx._jpeg(image, t) is not None for t in times)
    finally:
        rx.close()
    if cap >= 30:
        assert made == 90
    else:  # a frame up to a third of a period early may pass: one more at the edges
        assert 3 * cap <= made <= 3 * cap + 1
