# SPDX-License-Identifier: Apache-2.0
"""What the gesture network reads: the 42 preprocessed values, or features made from them.

- ``landmarks`` (the paper's): the 42 wrist-relative values of preprocess.py as they are.
- ``distances``: the 210 distances between every pair of the 21 landmarks, divided by the
  largest of them. They do not change when the hand turns in the image plane or is seen
  mirrored (the other hand), so the network need not learn either from augmentation;
  what is left for it to learn is the shape. Left-out recordings hold hands in
  orientations the training recordings lack (docs/gesture.md), which is where the
  landmark network's score varies most from seed to seed.

numpy only (the run-time path). Every function takes rows already validated by
``preprocess.validate_features`` and made by preprocess.py.
"""
from __future__ import annotations

import numpy as np

from rov_teleop_perception.preprocess import NUM_FEATURES, NUM_LANDMARKS

LANDMARKS = 'landmarks'
DISTANCES = 'distances'
# Feature set -> number of network inputs.
FEATURE_SIZES = {LANDMARKS: NUM_FEATURES,
                 DISTANCES: NUM_LANDMARKS * (NUM_LANDMARKS - 1) // 2}
_FIRST, _SECOND = np.triu_indices(NUM_LANDMARKS, 1)


def check_feature_set(name: str) -> str | None:
    """Return why name is not a known feature set, or None."""
    if name not in FEATURE_SIZES:
        return f'unknown feature set {name!r}; known: {", ".join(FEATURE_SIZES)}'
    return None


def featurise(name: str, rows: np.ndarray) -> np.ndarray:
    """(N, 42) preprocessed rows -> (N, FEATURE_SIZES[name]) network inputs (float64)."""
    if name == LANDMARKS:
        return rows
    points = rows.reshape(len(rows), NUM_LANDMARKS, 2)
    diff = points[:, _FIRST] - points[:, _SECOND]
    dist = np.hypot(diff[..., 0], diff[..., 1])
    # The rows of preprocess.py never have all points on one pixel; augmented rows that
    # collapse are replaced by augment.py, so the maximum is positive.
    return dist / np.maximum(dist.max(axis=1, keepdims=True), 1e-12)


def featurise_one(name: str, row: np.ndarray) -> np.ndarray:
    """(42,) preprocessed row -> (FEATURE_SIZES[name],) inputs: the single-sample path."""
    if name == LANDMARKS:
        return row
    # The (x, y) pairs read as 21 complex numbers x + iy: the distances are then one
    # subtraction and one abs, 2-3x faster per sample than the (N, 21, 2) path above.
    points = np.ascontiguousarray(row, dtype=np.float64).view(np.complex128)
    dist = np.abs(points[_FIRST] - points[_SECOND])
    return dist / max(float(dist.max()), 1e-12)
