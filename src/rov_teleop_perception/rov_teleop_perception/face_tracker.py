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


def detection_graph(detector: str, to_roi: str, detector_side: str = '') -> str:
    """Return a graph's text: `detector` on "image", then each detection's "rois".

    At most "count" (a side packet) detections are kept, the best first; `to_roi` is the
    subgraph that turns one detection into the region its landmark model reads, and
    `detector_side` an optional side-packet line of the detector's node.
    """
    return f'''
input_stream: "image"
output_stream: "rois"
input_side_packet: "count"
{'input_side_packet: "' + detector_side.split(':')[1] + '"' if detector_side else ''}
node {{
  calculator: "{detector}"
  name: "{detector.lower()}"
  input_stream: "IMAGE:image"
  output_stream: "DETECTIONS:all"
  {'input_side_packet: "' + detector_side + '"' if detector_side else ''}
}}
node {{
  calculator: "ClipDetectionVectorSizeCalculator"
  input_stream: "all"
  output_stream: "kept"
  input_side_packet: "count"
}}
node {{
  calculator: "ImagePropertiesCalculator"
  input_stream: "IMAGE:image"
  output_stream: "SIZE:image_size"
}}
node {{
  calculator: "BeginLoopDetectionCalculator"
  input_stream: "ITERABLE:kept"
  input_stream: "CLONE:image_size"
  output_stream: "ITEM:one"
  output_stream: "CLONE:one_image_size"
  output_stream: "BATCH_END:batch_end"
}}
node {{
  calculator: "{to_roi}"
  input_stream: "DETECTION:one"
  input_stream: "IMAGE_SIZE:one_image_size"
  output_stream: "ROI:roi"
}}
node {{
  calculator: "EndLoopNormalizedRectCalculator"
  input_stream: "ITEM:roi"
  input_stream: "BATCH_END:batch_end"
  output_stream: "ITERABLE:rois"
}}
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
            graph_config=graph_config(detection_graph('FaceDetectionShortRangeCpu',
                                                      'FaceDetectionFrontDetectionToRoi')),
            side_inputs={'count': 1},
            calculator_params={_SCORE_PARAM: min_detection_confidence})
        self._model = FaceLandmarkModel()
        self._roi: Rect | None = None
        self.detections = 0             # frames that needed the detector

    def close(self) -> None:
        if self._detect is not None:
            self._detect.close()
            self._detect = None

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
