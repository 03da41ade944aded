# SPDX-License-Identifier: Apache-2.0
"""The ROS-free core: the telemetry model, client queues, frames and access rules."""
import asyncio
from pathlib import Path

import numpy as np
import pytest
from rov_teleop_console.clients import ClientQueue
from rov_teleop_console.frames import (
    FrameError,
    jpeg_size,
    pack,
    RawFrame,
    to_jpeg,
    unpack,
    unpack_stream,
)
from rov_teleop_console.overlay import draw, head_axes_pixels, Overlay
from rov_teleop_console.security import (
    AccessPolicy,
    bearer,
    is_loopback,
    RateLimiter,
    resolve_static,
)
from rov_teleop_console.telemetry import FailsafeTracker, json_safe, Series, TelemetryModel

pytestmark = pytest.mark.unit


class FakeClock:
    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


def test_groups_age_and_go_stale():
    clock = FakeClock()
    model = TelemetryModel(clock=clock, wall_clock=lambda: 0.0, stale_after={'depth': 1.0})
    model.set('depth', {'depth': 2.0})
    clock.t += 0.5
    snap = model.snapshot()['groups']['depth']
    assert snap['v'] == {'depth': 2.0}
    assert snap['age'] == pytest.approx(0.5)
    assert not snap['stale']
    clock.t += 0.6
    assert model.snapshot()['groups']['depth']['stale']
    model.set('depth', {'depth': 2.5})
    snap = model.snapshot()['groups']['depth']
    assert not snap['stale'] and snap['n'] == 2


def test_latched_state_is_stale_only_without_a_publisher():
    clock = FakeClock()
    model = TelemetryModel(clock=clock, wall_clock=lambda: 0.0)
    model.set('engaged', {'engaged': True})
    clock.t += 60.0  # published on change: a minute without a change is not stale
    snap = model.snapshot()['groups']['engaged']
    assert not snap['stale'] and snap['stale_after'] is None and snap['age'] == 60.0
    model.set_alive('engaged', False)
    assert model.snapshot()['groups']['engaged']['stale']


def test_non_finite_values_become_null():
    assert json_safe({'a': float('nan'), 'b': [1.0, float('inf')], 'c': 'x'}) == {
        'a': None, 'b': [1.0, None], 'c': 'x'}


def test_series_are_read_from_a_cursor_and_say_when_entries_were_lost():
    series = Series(3)
    assert series.since(0) == ([], 0, False)
    for i in range(5):
        series.append(i)
    items, nxt, lost = series.since(0)
    assert items == [2, 3, 4] and nxt == 5 and not lost  # a new reader: not a loss
    assert series.since(3) == ([3, 4], 5, False)
    assert series.since(1) == ([2, 3, 4], 5, True)
    assert series.since(5) == ([], 5, False)


def test_track_keeps_points_that_moved():
    model = TelemetryModel(track_step=0.1)
    assert model.add_track_point(0.0, 0.0)
    assert not model.add_track_point(0.05, 0.0)
    assert model.add_track_point(0.2, 0.0)
    assert not model.add_track_point(float('nan'), 0.0)
    assert model.since({})['track']['items'] == [[0.0, 0.0], [0.2, 0.0]]


def test_failsafes_raise_and_clear_from_statustext():
    tracker = FailsafeTracker()
    assert tracker.feed('Lost manual control')
    assert not tracker.feed('Lost manual control')
    assert tracker.feed('MYGCS: 255, heartbeat lost')
    assert sorted(tracker.active) == ['GCS heartbeat', 'pilot input']
    assert tracker.feed('Pilot input restored')
    assert list(tracker.active) == ['GCS heartbeat']
    assert tracker.feed('GCS Failsafe Cleared')
    assert tracker.active == {}
    assert not tracker.feed('Arming motors')


def test_client_queue_keeps_only_the_newest_of_each_kind():
    async def run():
        queue = ClientQueue()
        assert queue.put('frame', 1)
        assert not queue.put('frame', 2)       # replaced the unsent frame 1
        queue.put('telemetry', 'a')
        assert queue.skipped == {'telemetry': 0, 'frame': 1}
        assert await queue.get() == ('frame', 2)   # waited longest
        assert await queue.get() == ('telemetry', 'a')
        assert queue.take() is None
        waiter = asyncio.ensure_future(queue.get())
        await asyncio.sleep(0)
        queue.put('frame', 3)
        assert await asyncio.wait_for(waiter, 1.0) == ('frame', 3)
        closed = asyncio.ensure_future(queue.get())
        await asyncio.sleep(0)
        queue.close()
        assert await asyncio.wait_for(closed, 1.0) is None
    asyncio.run(run())


def test_a_thousand_frames_for_a_client_that_never_reads_hold_one():
    async def run():
        queue = ClientQueue()
        for _ in range(1000):
            queue.put('frame', bytes(10_000))
        assert queue.skipped['frame'] == 999
        assert queue.take()[0] == 'frame' and queue.take() is None
    asyncio.run(run())


def test_frames_encode_rgb_and_pass_jpeg_through():
    rgb = np.zeros((48, 64, 3), np.uint8)
    rgb[:, :, 0] = 255  # red in RGB
    jpeg = to_jpeg(RawFrame(1.5, rgb.tobytes(), 'rgb8', 64, 48, 64 * 3))
    import cv2
    back = cv2.imdecode(np.frombuffer(jpeg, np.uint8), cv2.IMREAD_COLOR)
    assert back.shape == (48, 64, 3)
    assert back[..., 2].mean() > 200 and back[..., 0].mean() < 50  # red stays red (BGR)
    assert to_jpeg(RawFrame(1.5, jpeg, 'jpeg')) == jpeg
    small = to_jpeg(RawFrame(0.0, rgb.tobytes(), 'rgb8', 64, 48, 0), max_width=32)
    assert cv2.imdecode(np.frombuffer(small, np.uint8), cv2.IMREAD_COLOR).shape[1] == 32
    seq, stamp, body = unpack(pack(7, 1.5, jpeg))
    assert (seq, stamp) == (7, 1.5) and body == jpeg


def test_rov_frames_are_their_own_stream_and_their_size_is_read_without_decoding():
    import array

    import cv2
    for w, h in ((640, 480), (1280, 720), (480, 640), (33, 17)):
        jpeg = cv2.imencode('.jpg', np.full((h, w, 3), 90, np.uint8))[1].tobytes()
        assert jpeg_size(jpeg) == (w, h)
        assert jpeg_size(memoryview(array.array('B', jpeg))) == (w, h)  # as rclpy gives it
        progressive = cv2.imencode('.jpg', np.full((h, w, 3), 90, np.uint8),
                                   [cv2.IMWRITE_JPEG_PROGRESSIVE, 1])[1].tobytes()
        assert jpeg_size(progressive) == (w, h)
    assert jpeg_size(b'not a jpeg') == (0, 0)
    assert jpeg_size(b'\xff\xd8\xff') == (0, 0)
    assert jpeg_size(jpeg[:20]) == (0, 0)
    stream, seq, stamp, body = unpack_stream(pack(3, 2.5, jpeg, 'rov'))
    assert (stream, seq, stamp, body) == ('rov', 3, 2.5, jpeg)
    assert unpack_stream(pack(4, 1.0, jpeg))[0] == 'operator'
    with pytest.raises(FrameError, match='not a console frame'):
        unpack(b'XXXX' + bytes(36) + jpeg)


def test_bad_frames_are_refused_with_a_reason():
    with pytest.raises(FrameError, match='encoding'):
        to_jpeg(RawFrame(0.0, b'', '16UC1', 2, 2, 4))
    with pytest.raises(FrameError, match='does not fit'):
        to_jpeg(RawFrame(0.0, bytes(10), 'rgb8', 64, 48, 192))
    with pytest.raises(FrameError, match='decode'):
        to_jpeg(RawFrame(0.0, b'not a jpeg', 'png'))
    with pytest.raises(FrameError):
        unpack(b'short')


def test_loopback_needs_no_token_and_other_addresses_always_do():
    assert is_loopback('127.0.0.1') and is_loopback('::1') and is_loopback('localhost')
    assert not is_loopback('0.0.0.0') and not is_loopback('192.168.1.4')
    local = AccessPolicy.create('127.0.0.1', 8080)
    assert local.token is None and local.token_ok(None)
    assert local.url() == 'http://127.0.0.1:8080/'
    wide = AccessPolicy.create('0.0.0.0', 8080)
    assert wide.token and len(wide.token) >= 32
    assert not wide.token_ok(None) and not wide.token_ok('x' * 43)
    assert wide.token_ok(wide.token)
    assert wide.url() == f'http://127.0.0.1:8080/?token={wide.token}'
    with pytest.raises(ValueError, match='at least 16'):
        AccessPolicy.create('0.0.0.0', 8080, 'short')
    with pytest.raises(ValueError, match='URL-safe|letters'):
        AccessPolicy.create('0.0.0.0', 8080, 'a' * 16 + '&x=1')


def test_origin_must_be_the_console_itself_and_host_loopback_on_loopback():
    local = AccessPolicy.create('127.0.0.1', 8080)
    assert local.origin_ok('http://127.0.0.1:8080', '127.0.0.1:8080')
    assert local.origin_ok('http://localhost:8080', 'localhost:8080')
    assert not local.origin_ok('http://evil.example:8080', '127.0.0.1:8080')
    assert not local.origin_ok(None, '127.0.0.1:8080')
    assert not local.origin_ok('null', '127.0.0.1:8080')
    # DNS rebinding: the attacker's name now points at 127.0.0.1, Origin matches Host.
    assert not local.host_ok('evil.example:8080')
    assert not local.origin_ok('http://evil.example:8080', 'evil.example:8080')
    wide = AccessPolicy.create('0.0.0.0', 8080, 'a' * 20)
    assert wide.origin_ok('http://rov-topside:8080', 'rov-topside:8080')
    assert bearer('Bearer abc') == 'abc' and bearer('Basic abc') is None


def test_static_paths_stay_in_their_folder(tmp_path: Path):
    root = tmp_path / 'static'
    root.mkdir()
    (root / 'index.html').write_text('hi')
    (root / '.hidden').write_text('no')
    (tmp_path / 'secret.txt').write_text('secret')
    (root / 'link.txt').symlink_to(tmp_path / 'secret.txt')
    assert resolve_static(root, 'index.html') == (root / 'index.html').resolve()
    for bad in ('../secret.txt', 'a/../../secret.txt', '/etc/passwd', '..\\secret.txt',
                '.hidden', 'link.txt', '', 'index.html\x00.js', 'missing.js', '.', 'sub/'):
        assert resolve_static(root, bad) is None, bad


def test_rate_limiter_allows_bursts_then_the_rate():
    clock = FakeClock()
    limiter = RateLimiter(rate=2.0, burst=3, max_keys=2, clock=clock)
    assert [limiter.allow('a') for _ in range(4)] == [True, True, True, False]
    clock.t += 0.5
    assert limiter.allow('a') and not limiter.allow('a')
    assert limiter.allow('b') and limiter.allow('c')  # 'a' forgotten: at most 2 keys kept


def yaw_quaternion(yaw: float) -> tuple[float, float, float, float]:
    import math
    return (0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2))


def test_head_axes_point_where_the_operator_looks_in_the_mirrored_view():
    # Straight into the camera: the face axis points at the camera, so it projects onto
    # the head's own centre; turned to their left (yaw > 0), the mirrored (selfie) view
    # shows it going left, as a mirror would; nodding down (pitch > 0), going down.
    import math
    ahead = head_axes_pixels(Overlay(head_quaternion=(0.0, 0.0, 0.0, 1.0)), 640, 480)
    assert ahead[1] == pytest.approx(ahead[0], abs=1e-6)
    assert ahead[3][1] < ahead[0][1]  # z (up) goes up the image
    left = head_axes_pixels(Overlay(head_quaternion=yaw_quaternion(0.5)), 640, 480)
    assert left[1][0] < left[0][0] - 20
    unmirrored = head_axes_pixels(Overlay(head_quaternion=yaw_quaternion(0.5), mirror=False),
                                  640, 480)
    assert unmirrored[1][0] > unmirrored[0][0] + 20
    s, c = math.sin(0.25), math.cos(0.25)
    down = head_axes_pixels(Overlay(head_quaternion=(0.0, s, 0.0, c)), 640, 480)
    assert down[1][1] > down[0][1] + 20
    assert head_axes_pixels(Overlay(), 640, 480) is None


def test_the_overlay_mirrors_the_frame_and_draws_the_hand():
    frame = np.zeros((480, 640, 3), np.uint8)
    frame[:, :320] = 200  # left half bright
    landmarks = np.column_stack([np.linspace(100, 300, 21), np.linspace(100, 300, 21)])
    out = draw(frame, Overlay(landmarks=landmarks, label='OPEN 0.93'))
    assert out[240, 600].mean() > 150 and out[10, 10].mean() < 50  # mirrored
    assert out[205, 205, 1] > 150  # the green skeleton on the diagonal, between points
    plain = draw(frame, Overlay(mirror=False, hand_seen=False, face_seen=False))
    assert plain[240, 10].mean() > 150
    jpeg = to_jpeg(RawFrame(0.0, cv2_jpeg(frame), 'jpeg', overlay=Overlay()))
    assert jpeg[:2] == b'\xff\xd8'


def cv2_jpeg(frame: np.ndarray) -> bytes:
    import cv2
    return cv2.imencode('.jpg', frame)[1].tobytes()


def test_vehicle_events_from_the_state_and_the_failsafe_texts():
    from rov_teleop_console.telemetry import VehicleEvents
    events = VehicleEvents()
    assert events.state(True, False, 'manual') == ['vehicle connected', 'disarmed',
                                                   'mode MANUAL']
    assert events.state(True, True, 'alt_hold') == ['armed', 'mode ALT_HOLD']
    assert events.state(True, True, 'alt_hold') == []
    assert events.state(False, False, 'alt_hold') == ['link lost']  # nothing new heard
    assert events.state(True, False, 'alt_hold') == ['vehicle connected', 'disarmed']
    assert VehicleEvents.failsafe_text('MYGCS: 255, heartbeat lost')
    assert VehicleEvents.failsafe_text('GCS Failsafe Cleared')
    assert VehicleEvents.failsafe_text('Lost manual control')
    assert not VehicleEvents.failsafe_text('Arming motors')
    model = TelemetryModel(wall_clock=lambda: 100.0)
    model.add_event('armed')
    assert model.since({})['events']['items'] == [{'t': 100.0, 'text': 'armed'}]
