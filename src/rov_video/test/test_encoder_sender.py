# SPDX-License-Identifier: Apache-2.0
"""The H.264 encoder, the decoder and the RTP sender over a real UDP loopback socket."""
import socket
import time

import numpy as np
import pytest
from rov_video.decoder import H264Decoder
from rov_video.encoder import check_frame, H264Encoder
from rov_video.rtp_h264 import (
    H264Depacketizer,
    NAL_IDR,
    NAL_PPS,
    NAL_SPS,
    nal_type,
    parse_rtp,
    split_annexb,
)
from rov_video.sender import parse_endpoint, RtpH264Sender

pytestmark = pytest.mark.unit


def scene(width: int, height: int, t: int) -> np.ndarray:
    """Return a smooth moving picture an encoder codes well (PSNR means something there)."""
    y, x = np.mgrid[0:height, 0:width].astype(np.float32)
    img = np.empty((height, width, 3), np.uint8)
    img[..., 0] = (127 + 100 * np.sin((x + 3 * t) / 23.0)).astype(np.uint8)
    img[..., 1] = (127 + 100 * np.cos((y - 2 * t) / 17.0)).astype(np.uint8)
    img[..., 2] = ((x + y + 5 * t) % 256).astype(np.uint8)
    return img


def psnr(a: np.ndarray, b: np.ndarray) -> float:
    mse = np.mean((a.astype(np.float64) - b.astype(np.float64)) ** 2)
    return 99.0 if mse == 0 else 10 * np.log10(255.0 ** 2 / mse)


def test_every_frame_comes_out_at_once_and_keyframes_carry_sps_and_pps():
    encoder = H264Encoder(fps=30, keyframe_interval=5)
    units = []
    for t in range(12):
        out = encoder.encode(scene(320, 240, t))
        assert len(out) == 1, 'zerolatency: one access unit per frame, none held back'
        units += out
    assert [u.keyframe for u in units] == [t % 5 == 0 for t in range(12)]
    for unit in units:
        types = [nal_type(n) for n in split_annexb(unit.data)]
        assert (NAL_SPS in types and NAL_PPS in types and NAL_IDR in types) == unit.keyframe
    assert encoder.close() == []


@pytest.mark.parametrize('width, height', [(640, 480), (480, 640), (642, 362), (641, 479),
                                           (17, 33), (1280, 720)])
def test_any_size_and_aspect_decodes_to_the_same_size_and_picture(width, height):
    encoder = H264Encoder(fps=30, keyframe_interval=30)
    decoder = H264Decoder()
    for t in range(3):
        source = scene(width, height, t)
        (unit,) = encoder.encode(source)
        (frame,) = decoder.decode(unit.data, unit.keyframe)
        assert frame.image.shape == (height, width, 3)
        assert psnr(frame.image, source) > 30


def test_a_size_change_remakes_the_encoder_with_a_keyframe():
    encoder = H264Encoder(fps=30, keyframe_interval=100)
    decoder = H264Decoder()
    shapes = []
    for width, height in [(320, 240)] * 3 + [(240, 320)] * 3 + [(640, 360)] * 2:
        (unit,) = encoder.encode(scene(width, height, 0))
        shapes += [f.image.shape[:2] for f in decoder.decode(unit.data, unit.keyframe)]
    assert shapes == [(240, 320)] * 3 + [(320, 240)] * 3 + [(360, 640)] * 2
    assert encoder.restarts == 2 and decoder.errors == 0


def test_bad_frames_are_refused_with_a_reason():
    for frame, reason in [(np.zeros((10, 10, 3), np.uint8), 'outside'),
                          (np.zeros((32, 32), np.uint8), 'HxWx3'),
                          (np.zeros((32, 32, 3), np.float32), 'uint8'),
                          ([[1]], 'numpy')]:
        with pytest.raises(ValueError, match=reason):
            check_frame(frame)


def test_the_decoder_survives_garbage_and_resumes_at_a_keyframe():
    encoder = H264Encoder(fps=30, keyframe_interval=4)
    decoder = H264Decoder()
    units = [encoder.encode(scene(160, 120, t))[0] for t in range(8)]
    assert decoder.decode(units[1].data, False) == []  # no keyframe yet: skipped
    for garbage in (b'', b'\x00\x00\x00\x01\x65' + bytes(range(256)) * 3,
                    units[0].data[:40], b'\x00\x00\x00\x01\x67\xff\xff'):
        decoder.decode(garbage, True)
    got = [f for u in units[4:] for f in decoder.decode(u.data, u.keyframe)]
    assert len(got) == 4 and got[0].image.shape == (120, 160, 3)


@pytest.mark.parametrize('text, expected', [
    ('10.0.0.1:5602', ('10.0.0.1', 5602)), ('host', ('host', 5600)),
    (':7000', ('127.0.0.1', 7000)), ('[::1]:5600', ('::1', 5600))])
def test_endpoints(text, expected):
    assert parse_endpoint(text) == expected


def test_endpoint_errors():
    for text in ('a:b', 'a:0', 'a:70000'):
        with pytest.raises(ValueError):
            parse_endpoint(text)


def test_the_sender_streams_rtp_h264_a_receiver_decodes():
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as rx:
        rx.bind(('127.0.0.1', 0))
        rx.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 21)
        rx.settimeout(5.0)
        port = rx.getsockname()[1]
        sender = RtpH264Sender('127.0.0.1', port, fps=30, keyframe_interval=10)
        base = time.time_ns()
        sources = [scene(320, 240, t) for t in range(5)]
        depacketizer = H264Depacketizer()
        decoder = H264Decoder()
        frames, units = [], []
        for t, source in enumerate(sources):
            sender.send(source, base + t * 33_333_333)
            # Read what this frame sent before the next: a small socket buffer never
            # overflows whatever the machine's load.
            while len(units) <= t:
                data = rx.recv(65536)
                assert parse_rtp(data).payload_type == 96
                for unit in depacketizer.push(data, time.monotonic_ns()):
                    units.append(unit)
                    frames += decoder.decode(unit.data, unit.keyframe)
        sender.close()
        with pytest.raises(RuntimeError):
            sender.send(sources[0], 0)
    assert [u.capture_time_ns for u in units] == [base + t * 33_333_333 for t in range(5)]
    stamps = [u.rtp_timestamp for u in units]
    assert [b - a for a, b in zip(stamps, stamps[1:])] == [3000] * 4  # 90 kHz
    assert all(psnr(f.image, s) > 30 for f, s in zip(frames, sources))
    assert sender.stats.frames == 5 and sender.stats.keyframes == 1
    assert depacketizer.stats.packets == sender.stats.packets


def test_rtp_timestamps_never_go_back_when_the_clock_does():
    sender = RtpH264Sender('127.0.0.1', 9, fps=30)
    try:
        stamps = [sender.rtp_timestamp(t) for t in (10**9, 10**9, 5 * 10**8, 2 * 10**9)]
    finally:
        sender.close()
    assert stamps == [90000, 90001, 90002, 180000]


def test_ffmpegs_own_rtp_depacketizer_decodes_what_the_sender_sends(tmp_path):
    """An independent RFC 6184 receiver (FFmpeg's, given an SDP) reads the stream as is.

    It skips the capture-time header extension, as QGroundControl's GStreamer does.
    """
    import threading

    import av
    from rov_common.processes import free_port
    sources = [scene(320, 240, t) for t in range(40)]
    frames, errors = [], []
    for _attempt in range(3):  # the port (and RTCP's, the next) may be taken meanwhile
        port = free_port('udp')
        while port % 2:  # RTP on an even port, RTCP on the next
            port = free_port('udp')
        sdp = tmp_path / 'stream.sdp'
        sdp.write_text('v=0\no=- 0 0 IN IP4 127.0.0.1\ns=rov\nc=IN IP4 127.0.0.1\nt=0 0\n'
                       f'm=video {port} RTP/AVP 96\na=rtpmap:96 H264/90000\n'
                       'a=fmtp:96 packetization-mode=1\n')
        frames, errors, opened = [], [], threading.Event()

        def receive(path=sdp, frames=frames, errors=errors, opened=opened) -> None:
            try:
                with av.open(str(path), format='sdp', timeout=10, options={
                        'protocol_whitelist': 'file,udp,rtp', 'reorder_queue_size': '0'}
                             ) as container:
                    opened.set()
                    for frame in container.decode(video=0):
                        frames.append(frame.to_ndarray(format='bgr24'))
                        if len(frames) >= 10:
                            return
            except Exception as exc:  # noqa: BLE001 - reported below
                errors.append(exc)
            finally:
                opened.set()

        thread = threading.Thread(target=receive, daemon=True)
        thread.start()
        # FFmpeg probes the stream inside av.open: send while it waits, paced, until it
        # has ten pictures (or gave up).
        with RtpH264Sender('127.0.0.1', port, fps=30, keyframe_interval=5) as sender:
            deadline = time.monotonic() + 60
            t = 0
            while thread.is_alive() and time.monotonic() < deadline:
                sender.send(sources[t % len(sources)], time.time_ns())
                t += 1
                time.sleep(1 / 30)
        thread.join(10)
        if frames or not errors:
            break
    assert not errors, errors
    assert len(frames) >= 10
    # Each picture is one of the sources, intact.
    for frame in frames:
        assert frame.shape == (240, 320, 3)
        assert max(psnr(frame, s) for s in sources) > 30
