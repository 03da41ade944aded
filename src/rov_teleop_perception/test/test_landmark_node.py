# SPDX-License-Identifier: Apache-2.0
"""landmark_node with real rclpy: nothing-seen messages, stamps, bad images, drops, params."""
from pathlib import Path
import sys
import threading
import time

import cv2
import numpy as np
import pytest
from rclpy.parameter import Parameter
from sensor_msgs.msg import CompressedImage

pytestmark = pytest.mark.node

sys.path.insert(0, str(Path(__file__).resolve().parent))
from landmark_harness import Harness, stamp_key  # noqa: E402
from rov_teleop_perception.budget import DEGRADATION  # noqa: E402
from rov_teleop_perception.hands import choose_hand, Hand, Perception, PerceptionConfig  # noqa: E402


@pytest.fixture
def harness(rclpy_init, spin):
    made: list[Harness] = []

    def make(**params) -> Harness:
        params.setdefault('model_complexity', 0)
        h = Harness(spin, **params)
        made.append(h)
        return h
    yield make
    for h in made:
        h.close()


def grey(width: int = 320, height: int = 240) -> np.ndarray:
    return np.full((height, width, 3), 128, np.uint8)


def test_nothing_seen_is_a_message_with_the_frame_stamp(harness):
    h = harness()
    img = h.publish_rgb(grey(), sec=5, nanosec=7, frame_id='operator_cam')
    hand = h.hand_for(5, 7, resend=img)
    assert hand is not None, 'no hand/landmarks for the frame'
    assert hand.poses == [] and hand.header.frame_id == 'operator_cam'
    assert h.spin(lambda: any(stamp_key(m.header.stamp) == (5, 7) for m in h.heads), 10)
    head = next(m for m in h.heads if stamp_key(m.header.stamp) == (5, 7))
    q = head.pose.orientation
    assert (q.x, q.y, q.z, q.w) == (0.0, 0.0, 0.0, 0.0), 'no face must be the zero quaternion'
    assert head.header.frame_id == 'operator_cam'


@pytest.mark.parametrize('encoding', ['rgb8', 'bgr8', 'mono8'])
def test_raw_encodings_are_processed(harness, encoding):
    h = harness(enable_face=False)
    img = h.publish_rgb(grey(), sec=11, encoding=encoding)
    assert h.hand_for(11, resend=img) is not None
    assert h.node.stats()['bad_images'] == 0


def test_compressed_png_and_jpeg_are_processed(harness):
    h = harness(enable_face=False)
    for sec, ext, fmt in ((21, '.png', 'png'), (22, '.jpg', 'jpeg')):
        ok, buf = cv2.imencode(ext, grey())
        assert ok
        msg = CompressedImage(format=fmt, data=buf.tobytes())
        msg.header.stamp.sec = sec
        h.pub_jpeg.publish(msg)
        assert h.hand_for(sec) is not None, f'{fmt} frame not processed'


def test_bad_images_are_counted_and_the_node_keeps_running(harness):
    h = harness(enable_face=False, diagnostics_period=0.2)
    good = h.publish_rgb(grey(), sec=1)
    assert h.hand_for(1, resend=good) is not None
    bad = []
    zero = type(good)(encoding='rgb8', height=0, width=0, step=0)
    bad.append(zero)
    wrong_step = type(good)(encoding='rgb8', height=good.height, width=good.width,
                            step=good.width * 2, data=bytes(good.width * 2 * good.height))
    bad.append(wrong_step)
    short = type(good)(encoding='rgb8', height=good.height, width=good.width,
                       step=good.step, data=bytes(good.step * good.height - 5))
    bad.append(short)
    yuv = type(good)(encoding='yuv422', height=good.height, width=good.width,
                     step=good.width * 2, data=bytes(good.width * 2 * good.height))
    bad.append(yuv)
    for i, msg in enumerate(bad):
        msg.header.stamp.sec = 100 + i
        h.pub_raw.publish(msg)
        # One at a time: the node keeps only the newest frame.
        assert h.spin(lambda n=i: h.node.stats()['bad_images'] == n + 1, 10), msg.encoding
    corrupt = CompressedImage(format='jpeg', data=b'\xff\xd8\xff\xe0 this is not a jpeg')
    corrupt.header.stamp.sec = 200
    h.pub_jpeg.publish(corrupt)
    assert h.spin(lambda: h.node.stats()['bad_images'] == 5, 10)
    img = h.publish_rgb(grey(), sec=300)
    assert h.hand_for(300, resend=img) is not None, 'node stopped processing after bad images'
    assert h.spin(lambda: h.latest_diag_values().get('bad_images') == '5', 10)
    values = h.latest_diag_values()
    assert 'corrupt' in values['last_bad_image']
    # No message was published for a bad frame.
    assert not any(100 <= m.header.stamp.sec <= 200 for m in h.hands)


def test_old_frames_are_dropped_and_the_newest_processed(harness):
    h = harness(diagnostics_period=0.2)
    frame = np.random.default_rng(0).integers(0, 256, (480, 640, 3), dtype=np.uint8)
    msg = h.publish_rgb(frame, sec=0)
    assert h.hand_for(0, resend=msg) is not None
    # A burst far faster than MediaPipe runs: the callback just overwrites the slot.
    for i in range(1, 61):
        msg.header.stamp.sec = i
        h.pub_raw.publish(msg)
        h.executor.spin_once(timeout_sec=0.001)
    assert h.hand_for(60, resend=msg) is not None, 'the newest frame was not processed'

    def settled() -> bool:
        stats = h.node.stats()
        return stats['frames_processed'] + stats['frames_dropped'] == stats['frames_received']
    # A frame resent while its answer was on the way may still be in the slot or the
    # models (a fresh-clone run read 2 + 58 of 61): every one ends processed or dropped.
    assert h.spin(settled, 10.0), h.node.stats()
    stats = h.node.stats()
    assert stats['frames_dropped'] > 0
    processed = {m.header.stamp.sec for m in h.hands}
    assert len(processed) < 61
    assert h.spin(lambda: int(h.latest_diag_values().get('frames_dropped', 0))
                  == stats['frames_dropped'], 10)


def test_parameters_are_validated_live(harness):
    h = harness(enable_face=False)
    node = h.node
    bad = [Parameter('hand_choice', value='middle'),
           Parameter('model_complexity', value=2),
           Parameter('min_detection_confidence', value=1.5),
           Parameter('pad_fraction', value=-0.1),
           Parameter('source', value='camera:0')]
    for param in bad:
        before = node.get_parameter(param.name).value
        result = node.set_parameters([param])[0]
        assert not result.successful, param.name
        assert result.reason, f'no reason given for {param.name}'
        assert node.get_parameter(param.name).value == before
    result = node.set_parameters([Parameter('hand_choice', value='right'),
                                  Parameter('mirror', value=False)])[0]
    assert result.successful
    assert node.get_parameter('hand_choice').value == 'right'
    # The worker rebuilds MediaPipe with the new settings and keeps answering.
    img = h.publish_rgb(grey(), sec=42)
    assert h.hand_for(42, resend=img) is not None
    desc = node.describe_parameter('min_tracking_confidence')
    assert desc.description and desc.floating_point_range[0].to_value == 1.0


def test_debug_image_has_the_frame_stamp(harness):
    h = harness(publish_debug_image=True)
    h.publish_rgb(grey(200, 150), sec=9)
    assert h.spin(lambda: any(m.header.stamp.sec == 9 for m in h.debug), 20)
    img = next(m for m in h.debug if m.header.stamp.sec == 9)
    assert (img.width, img.height, img.encoding) == (200, 150, 'rgb8')


@pytest.mark.unit
def test_choose_hand():
    def hand(label: str, score: float, size: float) -> Hand:
        pts = np.zeros((21, 3))
        pts[1, :2] = size
        return Hand(landmarks=pts, handedness=label, score=score)
    small_sure, big_unsure = hand('left', 0.99, 50), hand('right', 0.6, 200)
    both = [small_sure, big_unsure]
    assert choose_hand(both, 'largest') is big_unsure
    assert choose_hand(both, 'most_confident') is small_sure
    assert choose_hand(both, 'left') is small_sure
    assert choose_hand(both, 'right') is big_unsure
    assert choose_hand([small_sure], 'right') is None     # never switches to the other hand
    assert choose_hand([], 'largest') is None


def test_unreadable_source_is_reported_not_fatal(harness, tmp_path):
    h = harness(source=str(tmp_path / 'missing.mp4'), diagnostics_period=0.2)

    def error_seen() -> bool:
        return any(st.level == st.ERROR and 'not found' in st.message
                   for d in h.diags for st in d.status)
    assert h.spin(error_seen, 10)
    assert h.node.count_subscribers('hand/landmarks') >= 1     # the node is still up


@pytest.mark.parametrize('name, value, rule', [
    ('hand_choice', 'middle', 'must be one of'),
    ('max_num_hands', 9, 'must be in [1, 4]'),
    ('pad_fraction', 2.0, 'must be in [0, 1]'),
    ('hand_search_interval', 0, 'must be in [1, 300] frames'),
    ('max_num_hands', 'two', 'must be of type int'),
    ('cpu_wakeup_latency', -2, 'must be in [-1, '),
])
def test_bad_start_up_parameter_is_one_line_naming_it(rclpy_init, name, value, rule):
    from rov_common.params import ParameterError
    from rov_teleop_perception.landmark_node import LandmarkNode
    with pytest.raises(ParameterError) as err:
        LandmarkNode(parameter_overrides=[Parameter(name, value=value)])
    text = str(err.value)
    assert '\n' not in text and name in text and repr(value) in text and rule in text


@pytest.mark.e2e
def test_bad_start_up_parameter_exits_non_zero(ros_process):
    proc = ros_process('rov_teleop_perception', 'landmark_node',
                       params={'hand_choice': 'middle'})
    proc.proc.wait(timeout=60)
    assert proc.proc.returncode not in (0, None)
    lines = [line for line in proc.output().splitlines() if 'hand_choice' in line]
    assert lines and "'middle'" in lines[-1], proc.output()[-2000:]


def test_per_stage_latency_is_on_diagnostics(harness):
    """capture, queue, decode, hands, face, models, publish and total: p50, p99, max (ms)."""
    from rov_teleop_perception.landmark_node import STAGES
    h = harness(diagnostics_period=0.2)
    # Stamped with the clock, as a camera driver does, so capture and total are real.
    now = h.node.get_clock().now().to_msg()
    img = h.publish_rgb(grey(), sec=now.sec, nanosec=now.nanosec)
    assert h.hand_for(now.sec, now.nanosec, resend=img) is not None
    assert h.spin(lambda: 'total_ms_p50' in h.latest_diag_values(), 10)
    values = h.latest_diag_values()
    assert int(values['latency_samples']) >= 1
    for stage in STAGES:
        p50, p99, peak = (float(values[f'{stage}_ms_{q}']) for q in ('p50', 'p99', 'max'))
        assert 0.0 <= p50 <= p99 <= peak, stage
    total = float(values['total_ms_max'])
    parts = sum(float(values[f'{s}_ms_max']) for s in ('capture', 'queue', 'decode',
                                                        'models', 'publish'))
    # One frame: the parts add up to the total (each is measured on its own clock read).
    assert total == pytest.approx(parts, abs=2.0)
    assert float(values['models_ms_max']) >= float(values['hands_ms_max']) - 0.5


def test_cpu_wakeup_request_is_held_while_the_node_runs(harness):
    """By default the node asks for CPUs that poll between frames, and says whether it got it."""
    import os

    from rov_common.cpu_latency import current_limit_us, DEVICE
    h = harness(diagnostics_period=0.2)
    assert h.spin(lambda: 'cpu_wakeup_latency' in h.latest_diag_values(), 10)
    status = h.latest_diag_values()['cpu_wakeup_latency']
    if os.access(DEVICE, os.W_OK):
        assert status == 'held at 0 us'
        assert current_limit_us() == 0
    else:
        assert status.startswith('not held: cannot open'), status
    h.close()
    assert not h.node._cpu_latency.held     # the request ends with the node


def test_no_cpu_wakeup_request_when_told_not_to(harness):
    h = harness(diagnostics_period=0.2, cpu_wakeup_latency=-1)
    assert h.spin(lambda: 'cpu_wakeup_latency' in h.latest_diag_values(), 10)
    assert h.latest_diag_values()['cpu_wakeup_latency'] == 'not asked'


@pytest.mark.unit
def test_stage_summary_percentiles():
    from rov_teleop_perception.landmark_node import stage_summary
    values = stage_summary({'hands': [float(i) for i in range(1, 101)], 'total': [5.0]})
    assert values['hands_ms_p50'] == '51.00' and values['hands_ms_p99'] == '99.00'
    assert values['hands_ms_max'] == '100.00' and values['latency_samples'] == '1'
    assert 'face_ms_p50' not in values


class SlowPerceiver:
    """A stand-in for the models that takes 0.1 s a frame, whatever it is set to."""

    used: list[tuple[int, int]] = []     # (face_interval, model_complexity) per frame
    lock = threading.Lock()

    def __init__(self, config: PerceptionConfig) -> None:
        self.config = config
        self._frames = 0

    def process(self, rgb: np.ndarray, hands_done=None, face_done=None) -> Perception:
        time.sleep(0.1)   # never shorter: slower than any frame rate the test sends
        with self.lock:
            self.used.append((self.config.face_interval, self.config.model_complexity))
        face = self._frames % self.config.face_interval == 0
        self._frames += 1
        out = Perception(width=rgb.shape[1], height=rgb.shape[0], face_ran=face)
        if hands_done is not None:
            hands_done(out)
        if face and face_done is not None:
            face_done(out)
        return out

    def prepare(self, rgb: np.ndarray) -> np.ndarray:
        return rgb

    def close(self) -> None:
        pass


@pytest.mark.timeout(120)
def test_a_slow_model_degrades_the_node_in_the_documented_order(rclpy_init, spin, monkeypatch):
    from rov_teleop_perception.landmark_node import LandmarkNode
    monkeypatch.setattr(LandmarkNode, 'perceiver_class', SlowPerceiver)
    SlowPerceiver.used.clear()
    h = Harness(spin, budget_window=5, diagnostics_period=0.2)
    try:
        frame = np.zeros((48, 64, 3), np.uint8)
        msg = h.publish_rgb(frame, sec=1)

        def degraded_fully() -> bool:
            with SlowPerceiver.lock:
                lite = (3, 0) in SlowPerceiver.used
            return lite and h.latest_diag_values().get('degradation_level') == '3'
        deadline = time.monotonic() + 90
        sec = 1
        while not degraded_fully() and time.monotonic() < deadline:
            # Far more frames than a 0.1 s model takes: the budget is exceeded at every
            # level (the stand-in is as slow at each), so the node goes through them all.
            sec += 1
            msg.header.stamp.sec = sec
            h.pub_raw.publish(msg)
            h.spin(lambda: False, 0.01)
        values = h.latest_diag_values()
        assert values.get('degradation_level') == '3', values
        assert values['degradation'] == DEGRADATION[3][0]
        assert int(values['degradation_changes']) == 3
        with SlowPerceiver.lock:
            used = list(SlowPerceiver.used)
        order = [used[0]] + [b for a, b in zip(used, used[1:]) if b != a]
        assert order == [(1, 1), (2, 1), (3, 1), (3, 0)], order
        levels = [int(d['degradation_level']) for d in (
            {kv.key: kv.value for kv in s.values} for diag in h.diags for s in diag.status
            if s.name.startswith('landmark_node')) if 'degradation_level' in d]
        assert levels == sorted(levels), 'a level was left before the last was reached'
        status = [s for diag in h.diags for s in diag.status
                  if s.name.startswith('landmark_node')][-1]
        assert 'degraded to keep up' in status.message
    finally:
        h.close()
