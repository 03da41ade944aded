# SPDX-License-Identifier: Apache-2.0
"""One face tracked as MediaPipe's Face Mesh tracks it, its landmark model on LiteRT.

Face Mesh looks for a face (the short-range face detector) only while it has none, and
otherwise runs its landmark model on the region that the previous frame's mesh gives.
This tracker keeps that rule and those thresholds. The detector still runs in MediaPipe's
graph: it runs once when a face appears. The landmark model, which runs every frame,
runs directly (landmark_models.py): 0.7 ms here, against 2.7 ms p50 for Face Mesh's whole
graph. ROS-free; one thread calls it.
"""
from typing import Any

import numpy as np

from rov_teleop_perception.landmark_models import FaceLandmarkModel, Landmarks, Rect

_DETECTION_GRAPH = '''
input_stream: "image"
output_stream: "rois"
input_side_packet: "num_faces"
node {
  calculator: "FaceDetectionShortRangeCpu"
  name: "facedetectionshortrangecpu"
  input_stream: "IMAGE:image"
  output_stream: "DETECTIONS:all_faces"
}
node {
  calculator: "ClipDetectionVectorSizeCalculator"
  input_stream: "all_faces"
  output_stream: "faces"
  input_side_packet: "num_faces"
}
node {
  calculator: "ImagePropertiesCalculator"
  input_stream: "IMAGE:image"
  output_stream: "SIZE:image_size"
}
node {
  calculator: "BeginLoopDetectionCalculator"
  input_stream: "ITERABLE:faces"
  input_stream: "CLONE:image_size"
  output_stream: "ITEM:face"
  output_stream: "CLONE:face_image_size"
  output_stream: "BATCH_END:faces_timestamp"
}
node {
  calculator: "FaceDetectionFrontDetectionToRoi"
  input_stream: "DETECTION:face"
  input_stream: "IMAGE_SIZE:face_image_size"
  output_stream: "ROI:roi"
}
node {
  calculator: "EndLoopNormalizedRectCalculator"
  input_stream: "ITEM:roi"
  input_stream: "BATCH_END:faces_timestamp"
  output_stream: "ITERABLE:rois"
}
'''
def graph_config(text: str) -> Any:
    """Parse a MediaPipe graph config from protobuf text."""
    from google.protobuf import text_format
    from mediapipe.framework import calculator_pb2
    config = calculator_pb2.CalculatorGraphConfig()
    text_format.Parse(text, config)
    return config


_SCORE_PARAM = ('facedetectionshortrangecpu__facedetectionshortrange__facedetection__'
                'TensorsToDetectionsCalculator.min_score_thresh')


class FaceTracker:
    """The landmarks of one face per frame; the detector runs only to find the face."""

    def __init__(self, min_detection_confidence: float = 0.5,
                 min_tracking_confidence: float = 0.5, static_image_mode: bool = False) -> None:
        from mediapipe.python.solution_base import SolutionBase
        self.static_image_mode = static_image_mode
        self.min_tracking_confidence = float(min_tracking_confidence)
        self._detect: Any = SolutionBase(
            graph_config=graph_config(_DETECTION_GRAPH), side_inputs={'num_faces': 1},
            calculator_params={_SCORE_PARAM: min_detection_confidence})
        self._model = FaceLandmarkModel()
        self._roi: Rect | None = None
        self.detections = 0             # frames that needed the detector

    def close(self) -> None:
        if self._detect is not None:
            self._detect.close()
            self._detect = None

    @property
    def tracked(self) -> bool:
        """A face is tracked into the next frame."""
        return self._roi is not None

    def process(self, image: np.ndarray) -> Landmarks | None:
        """Return the face's 468 landmarks in an RGB frame (normalised to it), or None."""
        roi = None if self.static_image_mode else self._roi
        if roi is None:
            self.detections += 1
            rois = self._detect.process({'image': image}).rois
            if not rois:
                self._roi = None
                return None
            r = rois[0]
            roi = Rect(r.x_center, r.y_center, r.width, r.height, r.rotation)
        out = self._model.process(image, roi)
        if not out.presence >= self.min_tracking_confidence:
            self._roi = None        # lost: the next frame looks for it again
            return None
        self._roi = out.next_roi
        return out
