# SPDX-License-Identifier: Apache-2.0
"""Continuous hand openness, 0 for a fist to 1 for a flat open hand, from the landmarks.

Geometric, not learned: the mean fingertip-to-wrist distance of the four fingers (tips 8,
12, 16, 20) divided by the palm size (mean wrist-to-knuckle distance, knuckles 5, 9, 13,
17). The ratio does not depend on the hand's distance to the camera or on pixel scale, so
it works on raw pixels and on the preprocessed CSV rows alike. The thumb is left out: in
the image plane it moves little between a fist and an open hand (on the real keypoints
its ratio overlaps between the classes), and it would only add noise.

Calibrated on the real keypoints (../shared/data/keypoints/kazuhito00_open_close.csv,
3,094 rows): the median ratio of the fists is 0.85 and that of the open hands 2.05
(5th-95th percentiles 0.47-1.25 and 1.70-2.76, no overlap). Those medians map to 0 and
1, linearly in between, clipped to [0, 1]. Only x and y are used, since the calibration
data has no z.
"""
from __future__ import annotations

import math

import numpy as np

from rov_teleop_perception.preprocess import LandmarkError, validate_landmarks

FINGERTIPS = (8, 12, 16, 20)
KNUCKLES = (5, 9, 13, 17)
_POINTS = np.array(FINGERTIPS + KNUCKLES)
# Medians of openness_ratio() over the closed and the open rows of the real keypoints;
# test_openness.py recomputes them from the CSV.
FIST_RATIO = 0.85
OPEN_RATIO = 2.05


def openness_ratio(points: np.ndarray) -> float:
    """Mean fingertip-to-wrist distance over palm size for (21, 2) or (21, 3) landmarks."""
    arr = points if isinstance(points, np.ndarray) and points.dtype == np.float64 \
        and points.shape == (21, 2) and points.flags.c_contiguous else None
    if arr is None:
        arr = np.ascontiguousarray(validate_landmarks(points)[:, :2])
    # (x, y) pairs read as complex numbers: the distances are one subtraction and one
    # abs (the per-frame path; each numpy call costs more than its arithmetic here).
    z = arr.view(np.complex128)[:, 0]
    dist = np.abs(z[_POINTS] - z[0])
    tips = float(dist[:4].sum())
    palm = float(dist[4:].sum())
    if not (math.isfinite(tips) and math.isfinite(palm)):
        validate_landmarks(points)      # raises, naming the landmarks
    if palm <= 1e-9:
        raise LandmarkError('palm size is zero: knuckles on the wrist')
    return float(tips / palm)


def openness_ratios(batch: np.ndarray) -> np.ndarray:
    """openness_ratio for an (N, 21, 2) array or (N, 42) CSV rows."""
    arr = np.asarray(batch, dtype=np.float64).reshape(len(batch), 21, -1)[:, :, :2]
    wrist = arr[:, :1]
    tips = np.linalg.norm(arr[:, list(FINGERTIPS)] - wrist, axis=2).mean(axis=1)
    palm = np.linalg.norm(arr[:, list(KNUCKLES)] - wrist, axis=2).mean(axis=1)
    return tips / np.maximum(palm, 1e-9)


def ratio_to_openness(ratio: float | np.ndarray, fist_ratio: float = FIST_RATIO,
                      open_ratio: float = OPEN_RATIO) -> float | np.ndarray:
    """Map a ratio linearly so that fist_ratio -> 0 and open_ratio -> 1, clipped."""
    if isinstance(ratio, float):        # one hand: plain floats, no array calls
        return min(1.0, max(0.0, (ratio - fist_ratio) / (open_ratio - fist_ratio)))
    scaled = (np.asarray(ratio, dtype=np.float64) - fist_ratio) / (open_ratio - fist_ratio)
    clipped = np.clip(scaled, 0.0, 1.0)
    return float(clipped) if clipped.ndim == 0 else clipped


def hand_openness(points: np.ndarray) -> float:
    """Return the openness of one hand, 0 fist .. 1 open, from (21, 2) or (21, 3) points.

    Raises LandmarkError (a ValueError) for a wrong shape, NaN/inf or a degenerate palm.
    """
    return float(ratio_to_openness(openness_ratio(points)))


def calibrate(features: np.ndarray, labels: np.ndarray) -> tuple[float, float]:
    """(fist_ratio, open_ratio): the class medians of the ratio on labelled rows."""
    ratios = openness_ratios(features)
    labels = np.asarray(labels)
    return float(np.median(ratios[labels == 1])), float(np.median(ratios[labels == 0]))
