# SPDX-License-Identifier: Apache-2.0
"""The models run directly on LiteRT give what MediaPipe's own graphs give, on real frames.

The geometry (crop, projection, anchors, suppression) is checked alone first; then each
direct model against the MediaPipe graph it replaces, on the same frames: the hand
landmarks and their next region against HandLandmarkCpu + HandLandmarkLandmarksToRoi,
the palms against PalmDetectionCpu + PalmDetectionDetectionToRoi, and the face tracker
against the legacy Face Mesh solution.
"""
import math
from pathlib import Path
import threading

import cv2
import numpy as np
import pytest
from rov_teleop_perception.landmark_models import (
    crop,
    hand_roi,
    HandLandmarkModel,
    normalize_angle,
    project,
    Rect,
)
from rov_teleop_perception.palm_detection import palm_anchors, PalmDetector, weighted_nms

pytestmark = [pytest.mark.unit, pytest.mark.timeout(240)]

_HAND_GRAPH = '''
input_stream: "image"
input_stream: "roi"
output_stream: "landmarks"
output_stream: "handedness"
output_stream: "next_roi"
input_side_packet: "model_complexity"
node {
  calculator: "HandLandmarkCpu"
  input_stream: "IMAGE:image"
  input_stream: "ROI:roi"
  output_stream: "LANDMARKS:landmarks"
  output_stream: "HANDEDNESS:handedness"
  input_side_packet: "MODEL_COMPLEXITY:model_complexity"
}
node {
  calculator: "ImagePropertiesCalculator"
  input_stream: "IMAGE:image"
  output_stream: "SIZE:image_size"
}
node {
  calculator: "HandLandmarkLandmarksToRoi"
  input_stream: "IMAGE_SIZE:image_size"
  input_stream: "LANDMARKS:landmarks"
  output_stream: "ROI:next_roi"
}
'''
def solution(graph: str, **side_inputs):
    from mediapipe.python.solution_base import SolutionBase
    from rov_teleop_perception.face_tracker import graph_config
    return SolutionBase(graph_config=graph_config(graph), side_inputs=side_inputs)


def rect_px(r, width: int, height: int) -> np.ndarray:
    return np.array([r.x_center * width, r.y_center * height, r.width * width,
                     r.height * height])


def test_normalize_angle_wraps_into_minus_pi_to_pi():
    for angle, want in ((0.0, 0.0), (math.pi / 2, math.pi / 2), (3 * math.pi / 2, -math.pi / 2),
                        (-3 * math.pi / 2, math.pi / 2), (5 * math.pi, -math.pi)):
        assert normalize_angle(angle) == pytest.approx(want, abs=1e-9)


@pytest.mark.parametrize('rotation', [0.0, 0.6, -2.0])
def test_a_point_cropped_and_projected_back_lands_where_it_was(rotation):
    image = np.zeros((480, 640, 3), np.uint8)
    cv2.circle(image, (400, 150), 3, (255, 255, 255), -1)
    roi = Rect(380 / 640, 170 / 480, 120 / 640, 120 / 480, rotation)
    tensor, used = crop(image, roi, 224, square=True)
    assert tensor.shape == (1, 224, 224, 3) and tensor.dtype == np.float32
    assert 0.0 <= tensor.min() and tensor.max() <= 1.0
    ys, xs = np.nonzero(tensor[0, :, :, 0] > 0.5)
    found = np.array([[(xs.mean() + 0.5) / 224, (ys.mean() + 0.5) / 224, 0.0]])
    back = project(found, used)[0] * (640, 480, 640)
    assert back[:2] == pytest.approx((400, 150), abs=1.0)


def test_hand_roi_points_from_the_wrist_to_the_knuckles():
    # An upright hand: wrist below, knuckles above (image y points down): no rotation.
    points = np.zeros((21, 3))
    points[:, 0], points[:, 1] = 0.5, np.linspace(0.7, 0.3, 21)
    points[0] = (0.5, 0.8, 0.0)
    upright = hand_roi(points, 640, 480)
    assert upright.rotation == pytest.approx(0.0, abs=1e-9)
    # Turned to point right (+x): a quarter turn clockwise on the image.
    turned = points.copy()
    turned[:, 0] = 0.5 + (0.8 - points[:, 1]) * 480 / 640
    turned[:, 1] = 0.5
    assert hand_roi(turned, 640, 480).rotation == pytest.approx(math.pi / 2, abs=1e-9)
    # Square in pixels, and larger than the palm's own box.
    assert upright.width * 640 == pytest.approx(upright.height * 480)


def test_palm_anchors_follow_mediapipes_ssd_layout():
    anchors = palm_anchors()
    assert anchors.shape == (2016, 2)
    np.testing.assert_allclose(anchors[0], (0.5 / 24, 0.5 / 24))
    np.testing.assert_allclose(anchors[1], anchors[0])          # 2 anchors a cell
    np.testing.assert_allclose(anchors[2], (1.5 / 24, 0.5 / 24))
    np.testing.assert_allclose(anchors[1152], (0.5 / 12, 0.5 / 12))
    np.testing.assert_allclose(anchors[-1], (11.5 / 12, 11.5 / 12))


def test_weighted_nms_merges_overlapping_boxes_and_keeps_apart_ones():
    values = np.array([[10.0, 10.0, 4.0, 4.0], [11.0, 10.0, 4.0, 4.0], [30.0, 30.0, 4.0, 4.0]])
    scores = np.array([0.9, 0.6, 0.8])
    out = weighted_nms(scores, values, limit=5)
    assert [round(s, 2) for s, _ in out] == [0.9, 0.8]
    assert out[0][1][0] == pytest.approx((10.0 * 0.9 + 11.0 * 0.6) / 1.5)
    np.testing.assert_allclose(out[1][1], values[2])
    assert len(weighted_nms(scores, values, limit=1)) == 1


@pytest.fixture
def frames(shared_data):
    """Real hand video frames (mirrored, as the node feeds them) beside a real face."""
    from matplotlib import cbook
    portrait = cv2.imread(str(cbook.get_sample_data('grace_hopper.jpg', asfileobj=False)))
    portrait = cv2.resize(cv2.cvtColor(portrait, cv2.COLOR_BGR2RGB), (368, 432))
    cap = cv2.VideoCapture(str(shared_data / 'hand_videos' / 'coderenko007_hand.mp4'))
    out = []
    for index in range(0, 480, 24):
        cap.set(cv2.CAP_PROP_POS_FRAMES, index)
        ok, bgr = cap.read()
        assert ok, 'cannot read the hand video'
        canvas = np.full((480, 640, 3), 90, np.uint8)
        canvas[24:456, :368] = portrait
        canvas[:, 368:] = cv2.resize(cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB), (272, 480))
        out.append(np.ascontiguousarray(cv2.flip(canvas, 1)))
    cap.release()
    return out


@pytest.mark.shared_data
@pytest.mark.parametrize('complexity', [0, 1])
def test_palms_match_mediapipes_palm_detection(frames, complexity):
    from rov_teleop_perception.face_tracker import detection_graph
    graph = solution(detection_graph('PalmDetectionCpu', 'PalmDetectionDetectionToRoi',
                                     'MODEL_COMPLEXITY:model_complexity'),
                     model_complexity=complexity, count=2)
    direct = PalmDetector(complexity, max_palms=2)
    try:
        palms = 0
        for image in frames:
            want = list(graph.process({'image': image}).rois or [])
            got = direct.process(image)
            assert len(got) == len(want)
            for a, b in zip(want, got):
                np.testing.assert_allclose(rect_px(b, 640, 480), rect_px(a, 640, 480), atol=3.0)
                assert b.rotation == pytest.approx(a.rotation, abs=0.03)
            palms += len(got)
        assert palms >= len(frames) - 2, 'the hand is in every frame'
    finally:
        graph.close()


@pytest.mark.shared_data
@pytest.mark.parametrize('complexity', [0, 1])
def test_hand_landmarks_match_mediapipes_landmark_graph(frames, complexity):
    from mediapipe.framework.formats import rect_pb2
    graph = solution(_HAND_GRAPH, model_complexity=complexity)
    direct = HandLandmarkModel(complexity)
    try:
        compared = 0
        for image in frames:
            for roi in PalmDetector(1).process(image)[:1]:
                proto = rect_pb2.NormalizedRect(x_center=roi.x_center, y_center=roi.y_center,
                                                width=roi.width, height=roi.height,
                                                rotation=roi.rotation)
                want = graph.process({'image': image, 'roi': proto})
                got = direct.process(image, roi)
                if want.landmarks is None:
                    assert got.presence < 0.5
                    continue
                pts = np.array([(p.x, p.y, p.z) for p in want.landmarks.landmark])
                np.testing.assert_allclose(got.points[:, :2] * (640, 480),
                                           pts[:, :2] * (640, 480), atol=0.5)
                np.testing.assert_allclose(got.points[:, 2] * 640, pts[:, 2] * 640, atol=0.5)
                label = want.handedness.classification[0]
                assert got.handedness == label.label
                assert got.handedness_score == pytest.approx(label.score, abs=0.01)
                np.testing.assert_allclose(rect_px(got.next_roi, 640, 480),
                                           rect_px(want.next_roi, 640, 480), atol=1.0)
                assert got.next_roi.rotation == pytest.approx(want.next_roi.rotation, abs=0.01)
                compared += 1
        assert compared >= len(frames) - 2
    finally:
        graph.close()


@pytest.mark.shared_data
def test_face_tracker_matches_the_legacy_face_mesh(frames):
    import mediapipe as mp
    from rov_teleop_perception.face_tracker import FaceTracker
    tracker = FaceTracker()
    legacy = mp.solutions.face_mesh.FaceMesh(max_num_faces=1)
    try:
        for image in frames:
            want = legacy.process(image).multi_face_landmarks
            got = tracker.process(image)
            assert want and got is not None
            pts = np.array([(p.x, p.y) for p in want[0].landmark]) * (640, 480)
            # Both track from their own previous mesh; they stay within a pixel or two.
            assert np.abs(got.points[:, :2] * (640, 480) - pts).max() < 3.0
        assert tracker.detections == 1, 'the face is detected once, then tracked'
    finally:
        tracker.close()
        legacy.close()


@pytest.mark.shared_data
def test_the_hands_are_handed_on_before_the_face_is_waited_for(frames):
    """The gripper's path never waits for the head's, and the search waits for both."""
    from rov_teleop_perception.hands import Perceiver, PerceptionConfig
    seen = []
    # A search is due on every frame (one hand in view, two allowed).
    with Perceiver(PerceptionConfig(hand_search_interval=1)) as perceiver:
        tracker = perceiver._hands

        def hands(p):
            seen.append(('hands', p.hand is not None, p.head, tracker.searches))

        def face(p):
            seen.append(('face', p.hand is not None, p.head is not None, tracker.searches))
        for index, image in enumerate(frames[:5]):
            rgb = np.ascontiguousarray(cv2.flip(image, 1))     # the camera's own view
            out = perceiver.process(rgb, hands, face)
            assert out.hand is not None and out.head is not None
            assert tracker.searches == index + 1, 'the search starts once both are out'
            if tracker._pending is not None:
                tracker._pending.result(timeout=30)
        # Named for the OS, so that top and bench_chain.py's run-queue figures tell them apart.
        face_tid = perceiver._pool.submit(threading.get_native_id).result(timeout=30)
        assert Path(f'/proc/self/task/{face_tid}/comm').read_text().strip() == 'face_mesh'
    assert seen == [item for i in range(5)
                    for item in (('hands', True, None, i), ('face', True, True, i))]
