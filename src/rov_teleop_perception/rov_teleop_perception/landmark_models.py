# SPDX-License-Identifier: Apache-2.0
"""MediaPipe's hand and face landmark models run directly with LiteRT (docs/perception.md).

MediaPipe's graph around a landmark model costs more than the model: on the machine of
2026-12-24 one hand's landmarks took 5.9 ms p50 through the graph against 4.0 ms for the
full model's inference alone. Here the same .tflite files (from the mediapipe wheel) run
in `ai_edge_litert`, with the pre- and post-processing of MediaPipe's subgraphs
(HandLandmarkCpu, FaceLandmarkCpu and their LandmarksToRoi) written in numpy and OpenCV:

- the region of interest is cropped, rotated upright, to the model's square input with
  one `cv2.warpAffine` (values 0..1, the edge pixels repeated outside the frame);
- the landmarks come back in the crop and are projected into the frame, normalised to
  its width and height as MediaPipe gives them;
- the next frame's region follows from the landmarks: for a hand, the box of its
  palm's landmarks (no fingertips) turned upright along wrist -> middle of the knuckles,
  doubled, moved 10 % toward the fingers and squared; for a face, the box of the mesh
  turned along the eye corners (33 -> 263), 1.5 times larger and squared.

These constants are the ones of MediaPipe 0.10.14's subgraphs, read from the graph
configs MediaPipe expands (`ValidatedGraphConfig`), and the parity test compares the
results with MediaPipe's own graph on real frames. ROS-free; no thread safety: each
thread owns its models.
"""
from dataclasses import dataclass
import math
from pathlib import Path

import cv2
import numpy as np

HAND_LANDMARK_MODELS = {0: 'hand_landmark/hand_landmark_lite.tflite',
                        1: 'hand_landmark/hand_landmark_full.tflite'}
FACE_LANDMARK_MODEL = 'face_landmark/face_landmark.tflite'
HAND_INPUT = 224
FACE_INPUT = 192
# HandLandmarkCpu's TensorsToLandmarksCalculator divides z by the input width and this.
HAND_Z_SCALE = 0.4
# HandLandmarkLandmarksToRoi's RectTransformation: scale, shift along the hand's axis.
HAND_ROI_SCALE = 2.0
HAND_ROI_SHIFT_Y = -0.1
FACE_ROI_SCALE = 1.5
FACE_EYE_CORNERS = (33, 263)
# The hand's direction: from the wrist to the middle of the index, middle and ring
# knuckles (MCP joints), the middle one counting twice.
WRIST, INDEX_MCP, MIDDLE_MCP, RING_MCP = 0, 5, 9, 13
# The landmarks whose box makes the hand's region: the wrist, the thumb's lower three and
# every finger's two lowest joints, not the fingertips (which move most in a grasp).
HAND_ROI_LANDMARKS = (0, 1, 2, 3, 5, 6, 9, 10, 13, 14, 17, 18)
# MediaPipe's handedness labels for its binary score (hand_landmark/handedness.txt).
HANDEDNESS_LABELS = ('Left', 'Right')


@dataclass
class Rect:
    """A rotated region, normalised to the frame like MediaPipe's NormalizedRect."""

    x_center: float
    y_center: float
    width: float
    height: float
    rotation: float = 0.0       # rad, clockwise on the image (y points down)


@dataclass
class Landmarks:
    """What a landmark model found in one region; points normalised to the frame."""

    points: np.ndarray          # (N, 3): x / width, y / height, z in units of width
    presence: float             # the model's confidence that its object is in the region
    next_roi: Rect              # the region to look in on the next frame
    handedness: str = ''        # hands: MediaPipe's label ('Left'/'Right', selfie view)
    handedness_score: float = 0.0


def models_dir() -> Path:
    """Return the folder of the models shipped in the mediapipe wheel."""
    import mediapipe
    return Path(mediapipe.__file__).parent / 'modules'


def normalize_angle(angle: float) -> float:
    """Return the angle in [-pi, pi)."""
    return angle - 2.0 * math.pi * math.floor((angle + math.pi) / (2.0 * math.pi))


def crop(image: np.ndarray, roi: Rect, size: int, square: bool,
         border: int = cv2.BORDER_REPLICATE) -> tuple[np.ndarray, Rect]:
    """Cut `roi` out of an RGB uint8 frame, upright, as a (1, size, size, 3) float32 0..1.

    With `square` the shorter side is widened to the longer one in pixels (where MediaPipe
    pads the model input, here the frame fills it); the returned rect is the one cut.
    Outside the frame: its edge pixels repeated, or black with cv2.BORDER_CONSTANT.
    """
    height, width = image.shape[:2]
    w, h = roi.width * width, roi.height * height
    if square:
        w = h = max(w, h)
    used = Rect(roi.x_center, roi.y_center, w / width, h / height, roi.rotation)
    c, s = math.cos(roi.rotation), math.sin(roi.rotation)
    cx, cy = roi.x_center * width, roi.y_center * height
    # Output pixel (u, v) -> frame: centre + R(rotation) (u / size - 1/2) * (w, h).
    to_frame = np.array([[c * w / size, -s * h / size, cx - (c * w - s * h) / 2.0],
                         [s * w / size, c * h / size, cy - (s * w + c * h) / 2.0]])
    patch = cv2.warpAffine(image, to_frame, (size, size),
                           flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
                           borderMode=border)
    tensor = np.multiply(patch, 1.0 / 255.0, dtype=np.float32)
    return tensor[np.newaxis], used


def project(points: np.ndarray, roi: Rect) -> np.ndarray:
    """Points normalised to the crop of `roi` -> normalised to the frame (z by its width)."""
    c, s = math.cos(roi.rotation), math.sin(roi.rotation)
    x, y = points[:, 0] - 0.5, points[:, 1] - 0.5
    out = np.empty_like(points, dtype=np.float64)
    out[:, 0] = (c * x - s * y) * roi.width + roi.x_center
    out[:, 1] = (s * x + c * y) * roi.height + roi.y_center
    out[:, 2] = points[:, 2] * roi.width
    return out


def transformed(rect: Rect, width: int, height: int, scale: float,
                 shift_y: float = 0.0) -> Rect:
    """MediaPipe's RectTransformation: shift along the rect's own y, square_long, scale."""
    w, h = rect.width * width, rect.height * height
    c, s = math.cos(rect.rotation), math.sin(rect.rotation)
    cx = rect.x_center * width - h * shift_y * s
    cy = rect.y_center * height + h * shift_y * c
    side = max(w, h) * scale
    return Rect(cx / width, cy / height, side / width, side / height, rect.rotation)


def hand_roi(points: np.ndarray, width: int, height: int) -> Rect:
    """Return the next region of a hand from its 21 landmarks (normalised to the frame)."""
    px = points[:, :2] * (width, height)
    wrist = px[WRIST]
    knuckles = ((px[INDEX_MCP] + px[RING_MCP]) / 2.0 + px[MIDDLE_MCP]) / 2.0
    rotation = normalize_angle(
        math.pi / 2.0 - math.atan2(-(knuckles[1] - wrist[1]), knuckles[0] - wrist[0]))
    c, s = math.cos(rotation), math.sin(rotation)
    # Coordinates along the hand's axes (R(-rotation)); the box there, centre back.
    along = px[list(HAND_ROI_LANDMARKS)] @ np.array([[c, -s], [s, c]])
    low, high = along.min(axis=0), along.max(axis=0)
    mid = (low + high) / 2.0
    centre = np.array([c * mid[0] - s * mid[1], s * mid[0] + c * mid[1]])
    size = high - low
    rect = Rect(centre[0] / width, centre[1] / height, size[0] / width, size[1] / height,
                rotation)
    return transformed(rect, width, height, HAND_ROI_SCALE, HAND_ROI_SHIFT_Y)


def face_roi(points: np.ndarray, width: int, height: int) -> Rect:
    """Return the next region of a face from its 468 landmarks (normalised to the frame)."""
    low, high = points[:, :2].min(axis=0), points[:, :2].max(axis=0)
    a, b = FACE_EYE_CORNERS
    dx = (points[b, 0] - points[a, 0]) * width
    dy = (points[b, 1] - points[a, 1]) * height
    rotation = normalize_angle(-math.atan2(-dy, dx))
    rect = Rect((low[0] + high[0]) / 2.0, (low[1] + high[1]) / 2.0,
                high[0] - low[0], high[1] - low[1], rotation)
    return transformed(rect, width, height, FACE_ROI_SCALE)


class Model:
    """One .tflite model on LiteRT's CPU interpreter (XNNPACK), one thread."""

    def __init__(self, relative: str) -> None:
        from ai_edge_litert.interpreter import Interpreter
        path = models_dir() / relative
        if not path.is_file():
            raise FileNotFoundError(f'{path}: the model is missing from the mediapipe wheel')
        # One thread: two made the chain slower on 2 cores (docs/benchmarks.md).
        self._interpreter = Interpreter(model_path=str(path), num_threads=1)
        self._interpreter.allocate_tensors()
        self._input = self._interpreter.get_input_details()[0]['index']
        self._outputs = {d['name']: d['index'] for d in self._interpreter.get_output_details()}

    def run(self, tensor: np.ndarray) -> dict[str, np.ndarray]:
        self._interpreter.set_tensor(self._input, tensor)
        self._interpreter.invoke()
        return {name: self._interpreter.get_tensor(index)
                for name, index in self._outputs.items()}


class HandLandmarkModel:
    """MediaPipe's hand landmark model (0 lite, 1 full) on a region of a frame."""

    def __init__(self, model_complexity: int = 1) -> None:
        if model_complexity not in HAND_LANDMARK_MODELS:
            raise ValueError('model_complexity must be 0 (lite) or 1 (full)')
        self._model = Model(HAND_LANDMARK_MODELS[model_complexity])

    def process(self, image: np.ndarray, roi: Rect) -> Landmarks:
        """Find the hand in `roi` of an RGB uint8 frame; `presence` says if there is one."""
        height, width = image.shape[:2]
        tensor, used = crop(image, roi, HAND_INPUT, square=True)
        out = self._model.run(tensor)
        # Identity: 21 x (x, y, z) in input pixels; Identity_1: hand presence (0..1);
        # Identity_2: the score of MediaPipe's first handedness label.
        raw = out['Identity'].reshape(21, 3).astype(np.float64) / HAND_INPUT
        raw[:, 2] /= HAND_Z_SCALE
        points = project(raw, used)
        score = float(out['Identity_2'].reshape(-1)[0])
        label, label_score = ((HANDEDNESS_LABELS[0], score) if score > 0.5
                              else (HANDEDNESS_LABELS[1], 1.0 - score))
        return Landmarks(points=points, presence=float(out['Identity_1'].reshape(-1)[0]),
                         next_roi=hand_roi(points, width, height), handedness=label,
                         handedness_score=label_score)


class FaceLandmarkModel:
    """MediaPipe's Face Mesh landmark model (468 points, no attention) on a region."""

    def __init__(self) -> None:
        self._model = Model(FACE_LANDMARK_MODEL)

    def process(self, image: np.ndarray, roi: Rect) -> Landmarks:
        """Find the face in `roi` of an RGB uint8 frame; `presence` says if there is one."""
        height, width = image.shape[:2]
        tensor, used = crop(image, roi, FACE_INPUT, square=False)
        out = self._model.run(tensor)
        raw = out['conv2d_21'].reshape(468, 3).astype(np.float64) / FACE_INPUT
        points = project(raw, used)
        logit = float(out['conv2d_31'].reshape(-1)[0])
        presence = 1.0 / (1.0 + math.exp(-max(-60.0, min(60.0, logit))))
        return Landmarks(points=points, presence=presence,
                         next_roi=face_roi(points, width, height))
