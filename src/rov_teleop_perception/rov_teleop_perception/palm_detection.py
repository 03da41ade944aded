# SPDX-License-Identifier: Apache-2.0
"""MediaPipe's palm detector run directly with LiteRT: a frame in, hand regions out.

Through MediaPipe's graph (PalmDetectionCpu) a search for palms took 11-17 ms of CPU on
the machine of 2026-12-24; the model itself takes 3.6 ms (lite) or 4.3 ms (full). The
steps of that graph, with its constants (MediaPipe 0.10.14, read from the expanded graph
config):

1. the whole frame, letterboxed (black bars) to 192 x 192, values 0..1;
2. 2016 SSD anchors of unit size: a 24 x 24 grid (stride 8) with 2 anchors a cell and a
   12 x 12 grid (strides 16, three layers) with 6;
3. each anchor's box (x, y, w, h) and 7 keypoints in input pixels, offset by the anchor's
   centre; its score the sigmoid of the logit (clipped to +-100), kept above the
   detection threshold;
4. weighted non-maximum suppression at an overlap (IoU) of 0.3: each group of boxes over
   the best one becomes their score-weighted mean;
5. the region of the hand: the palm's box turned so that wrist -> middle-finger knuckle
   (keypoints 0 -> 2) points up, moved half its height toward the fingers, squared and
   made 2.6 times larger.

ROS-free; one thread calls a detector.
"""
import math

import cv2
import numpy as np

from rov_teleop_perception.landmark_models import (
    crop,
    Model,
    normalize_angle,
    Rect,
    transformed,
)

PALM_MODELS = {0: 'palm_detection/palm_detection_lite.tflite',
               1: 'palm_detection/palm_detection_full.tflite'}
PALM_INPUT = 192
NMS_IOU = 0.3
PALM_ROI_SCALE = 2.6
PALM_ROI_SHIFT_Y = -0.5
WRIST_KEYPOINT, MIDDLE_KNUCKLE_KEYPOINT = 0, 2


def palm_anchors() -> np.ndarray:
    """Return the (2016, 2) anchor centres, normalised to the model input, in its order."""
    centres = []
    for grid, per_cell in ((24, 2), (12, 6)):
        cells = (np.arange(grid) + 0.5) / grid
        y, x = np.meshgrid(cells, cells, indexing='ij')
        xy = np.stack([x.ravel(), y.ravel()], axis=1)
        centres.append(np.repeat(xy, per_cell, axis=0))
    return np.concatenate(centres)


def _iou(box: np.ndarray, boxes: np.ndarray) -> np.ndarray:
    """IoU of one (x0, y0, x1, y1) box with each of several."""
    ix = np.clip(np.minimum(box[2], boxes[:, 2]) - np.maximum(box[0], boxes[:, 0]), 0, None)
    iy = np.clip(np.minimum(box[3], boxes[:, 3]) - np.maximum(box[1], boxes[:, 1]), 0, None)
    inter = ix * iy
    area = (box[2] - box[0]) * (box[3] - box[1])
    areas = (boxes[:, 2] - boxes[:, 0]) * (boxes[:, 3] - boxes[:, 1])
    union = area + areas - inter
    return np.where(union > 0.0, inter / np.where(union > 0.0, union, 1.0), 0.0)


def weighted_nms(scores: np.ndarray, values: np.ndarray, limit: int
                 ) -> list[tuple[float, np.ndarray]]:
    """Group candidates over the best one (IoU > NMS_IOU); each group's weighted mean.

    `values` rows are (x_center, y_center, w, h, keypoints...); returns (score, row) for at
    most `limit` groups, best first.
    """
    order = np.argsort(-scores)
    scores, values = scores[order], values[order]
    half = values[:, 2:4] / 2.0
    boxes = np.concatenate([values[:, :2] - half, values[:, :2] + half], axis=1)
    remaining = np.ones(len(scores), dtype=bool)
    out: list[tuple[float, np.ndarray]] = []
    for i in range(len(scores)):
        if len(out) >= limit:
            break
        if not remaining[i]:
            continue
        group = remaining & (_iou(boxes[i], boxes) > NMS_IOU)
        group[i] = True
        weights = scores[group]
        out.append((float(scores[i]), (values[group] * weights[:, None]).sum(axis=0)
                    / weights.sum()))
        remaining &= ~group
    return out


class PalmDetector:
    """Palms in a whole RGB frame, as the regions the hand landmark model then reads."""

    def __init__(self, model_complexity: int = 1, min_score: float = 0.5,
                 max_palms: int = 2) -> None:
        if model_complexity not in PALM_MODELS:
            raise ValueError('model_complexity must be 0 (lite) or 1 (full)')
        self._model = Model(PALM_MODELS[model_complexity])
        self._anchors = palm_anchors()
        self.min_score = float(min_score)
        self.max_palms = int(max_palms)

    def process(self, image: np.ndarray) -> list[Rect]:
        """Return the region of each palm found (best first), normalised to the frame."""
        height, width = image.shape[:2]
        side = max(width, height)
        # Letterboxed: the frame centred on a black square, then scaled to the input.
        tensor, _ = crop(image, Rect(0.5, 0.5, 1.0, 1.0), PALM_INPUT, square=True,
                         border=cv2.BORDER_CONSTANT)
        out = self._model.run(tensor)
        raw = out['Identity'].reshape(-1, 18).astype(np.float64)
        logits = np.clip(out['Identity_1'].reshape(-1).astype(np.float64), -100.0, 100.0)
        scores = 1.0 / (1.0 + np.exp(-logits))
        keep = scores >= self.min_score
        if not keep.any():
            return []
        raw, scores, anchors = raw[keep] / PALM_INPUT, scores[keep], self._anchors[keep]
        raw[:, 0:2] += anchors
        raw[:, 4::2] += anchors[:, :1]
        raw[:, 5::2] += anchors[:, 1:]
        # Input-normalised -> frame pixels (undo the letterbox).
        pad_x, pad_y = (side - width) / 2.0, (side - height) / 2.0
        raw[:, 0::2] *= side
        raw[:, 1::2] *= side
        raw[:, [0] + list(range(4, 18, 2))] -= pad_x
        raw[:, [1] + list(range(5, 18, 2))] -= pad_y
        return [self._roi(row, width, height)
                for _, row in weighted_nms(scores, raw, self.max_palms)]

    @staticmethod
    def _roi(row: np.ndarray, width: int, height: int) -> Rect:
        """Return the hand's region from a palm (centre, size, keypoints in frame pixels)."""
        kx, ky = row[4::2], row[5::2]
        dx = kx[MIDDLE_KNUCKLE_KEYPOINT] - kx[WRIST_KEYPOINT]
        dy = ky[MIDDLE_KNUCKLE_KEYPOINT] - ky[WRIST_KEYPOINT]
        rotation = normalize_angle(math.pi / 2.0 - math.atan2(-dy, dx))
        palm = Rect(row[0] / width, row[1] / height, row[2] / width, row[3] / height,
                    rotation)
        return transformed(palm, width, height, PALM_ROI_SCALE, PALM_ROI_SHIFT_Y)
