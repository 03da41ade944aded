# SPDX-License-Identifier: Apache-2.0
"""Hand landmarks in pixels -> the 42 classifier inputs, made as the training data was made.

The real keypoints (``../shared/data/README.md``) were produced by the recording app as:

1. mirror the frame, run MediaPipe Hands;
2. ``x = min(int(lm.x * W), W - 1)``, the same for y (pixel, truncated to an integer);
3. every point relative to landmark 0 (the wrist);
4. the 21 (x, y) pairs flattened, wrist first;
5. everything divided by the largest absolute value.

``hand/landmarks`` (docs/interfaces.md) carries ``lm.x * width`` and ``lm.y * height``
unfloored, so step 2 happens here. ``int()`` truncates toward zero (a landmark a little
outside the image on the left, x = -0.4 px, becomes 0, not -1), which ``np.trunc``
reproduces. The node does not know W and H, and the ``W - 1`` clamp only changes points
that MediaPipe placed on or beyond the right/bottom edge by at most one pixel, so it is
applied only when the caller passes the image size.
"""
from __future__ import annotations

import math

import numpy as np

NUM_LANDMARKS = 21
NUM_FEATURES = 2 * NUM_LANDMARKS


class LandmarkError(ValueError):
    """Landmarks that must not reach the classifier: wrong shape, NaN/inf or degenerate."""


def validate_landmarks(points: np.ndarray | list, min_dims: int = 2) -> np.ndarray:
    """Return the landmarks as a float64 (21, D) array, D in {2, 3}, or raise LandmarkError."""
    try:
        arr = np.asarray(points, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise LandmarkError(f'landmarks are not numeric: {exc}') from None
    if arr.ndim != 2 or arr.shape[0] != NUM_LANDMARKS or arr.shape[1] not in (2, 3) \
            or arr.shape[1] < min_dims:
        raise LandmarkError(
            f'landmarks must have shape (21, 2) or (21, 3), got {arr.shape}')
    if not np.all(np.isfinite(arr)):
        bad = np.unique(np.nonzero(~np.isfinite(arr))[0]).tolist()
        raise LandmarkError(f'landmarks contain NaN or inf (landmark indices {bad})')
    return arr


def normalise_relative(relative: np.ndarray) -> np.ndarray:
    """Do steps 3-5 on integer pixels: flatten wrist-relative values, divide by max |v|."""
    flat = relative.reshape(-1)
    scale = float(np.max(np.abs(flat)))
    if scale == 0.0:
        raise LandmarkError('all landmarks fall on the same pixel: no hand shape to classify')
    return flat / scale


def preprocess_landmarks(pixels: np.ndarray | list, width: int | None = None,
                         height: int | None = None) -> np.ndarray:
    """Turn (21, 2) landmark pixels (x right, y down, not floored) into the (42,) input.

    Only x and y are used; a (21, 3) array is accepted and its z ignored. ``width`` and
    ``height``, when given, apply the training app's ``min(int(v), size - 1)`` clamp.
    Raises LandmarkError for a wrong shape, NaN/inf or all points on one pixel.
    """
    relative, scale = wrist_relative(pixels, width, height)
    return relative.reshape(-1) / scale


def wrist_relative(pixels: np.ndarray | list, width: int | None = None,
                   height: int | None = None) -> tuple[np.ndarray, float]:
    """Do steps 2-3 and find the scale of step 5: (wrist-relative integer pixels, max |v|)."""
    out = np.empty(NUM_FEATURES)
    return out.reshape(NUM_LANDMARKS, 2), WristRelative(out)(pixels, width, height)


# Column j of the flattened pixels minus the wrist's x (j even) or y (j odd): step 3 as one
# product, which costs less than a broadcast subtraction (and its coefficients are 0 and
# +-1 on integers, so it is exact). NaN or inf still reaches its own column.
_MINUS_WRIST = np.eye(NUM_FEATURES)
_MINUS_WRIST[0, 0::2] -= 1.0
_MINUS_WRIST[1, 1::2] -= 1.0


class WristRelative:
    """Steps 2-3 and step 5's scale into an array of the caller's: the per-frame path.

    A handful of numpy calls on 42 values, where each call costs more than its arithmetic,
    so none allocates or broadcasts. NaN or inf anywhere reaches the scale (truncated,
    subtracted and taken the maximum of), so one finiteness test of it replaces a test of
    every value; only a bad input pays for validate_landmarks' detailed reason. One
    instance per thread: it keeps its work arrays.
    """

    def __init__(self, out: np.ndarray) -> None:
        """Write into `out`, a C-contiguous float64 array of 42 values (x, y per landmark)."""
        if out.dtype != np.float64 or out.size != NUM_FEATURES \
                or not out.flags.c_contiguous:
            raise ValueError('out must be a C-contiguous float64 array of 42 values')
        self.out = out.reshape(NUM_FEATURES)
        self._ints = np.empty(NUM_FEATURES)
        self._ints_xy = self._ints.reshape(NUM_LANDMARKS, 2)
        self._absolute = np.empty(NUM_FEATURES)

    def __call__(self, pixels: np.ndarray | list, width: int | None = None,
                 height: int | None = None) -> float:
        """Write the wrist-relative integer pixels of (21, 2) or (21, 3) landmarks; return scale.

        ``width`` and ``height``, when given, apply the training app's ``size - 1`` clamp.
        Raises LandmarkError for a wrong shape, NaN/inf or all points on one pixel.
        """
        arr = pixels if isinstance(pixels, np.ndarray) and pixels.dtype == np.float64 \
            else None
        if arr is None or arr.ndim != 2 or arr.shape[0] != NUM_LANDMARKS \
                or arr.shape[1] not in (2, 3):
            arr = validate_landmarks(pixels)
        ints = self._ints_xy
        np.trunc(arr if arr.shape[1] == 2 else arr[:, :2], out=ints)
        if width is not None:
            np.minimum(ints[:, 0], width - 1, out=ints[:, 0])
        if height is not None:
            np.minimum(ints[:, 1], height - 1, out=ints[:, 1])
        np.dot(self._ints, _MINUS_WRIST, out=self.out)
        absolute = np.abs(self.out, out=self._absolute)
        # argmax returns the first NaN where there is one, and costs less than max().
        scale = float(absolute[absolute.argmax()])
        if not math.isfinite(scale):
            validate_landmarks(arr)         # raises, naming the landmarks
            raise LandmarkError('landmarks contain NaN or inf')
        if scale == 0.0:
            raise LandmarkError(
                'all landmarks fall on the same pixel: no hand shape to classify')
        return scale


def preprocess_batch(pixels: np.ndarray, width: int | None = None,
                     height: int | None = None) -> np.ndarray:
    """Vectorised preprocess_landmarks for an (N, 21, 2) array; returns (N, 42) float64."""
    arr = np.asarray(pixels, dtype=np.float64)
    if arr.ndim != 3 or arr.shape[1] != NUM_LANDMARKS or arr.shape[2] not in (2, 3):
        raise LandmarkError(f'batch must have shape (N, 21, 2), got {arr.shape}')
    if not np.all(np.isfinite(arr)):
        raise LandmarkError('batch contains NaN or inf')
    ints = np.trunc(arr[:, :, :2])
    if width is not None:
        ints[:, :, 0] = np.minimum(ints[:, :, 0], width - 1)
    if height is not None:
        ints[:, :, 1] = np.minimum(ints[:, :, 1], height - 1)
    flat = (ints - ints[:, :1]).reshape(len(arr), -1)
    scale = np.max(np.abs(flat), axis=1, keepdims=True)
    if np.any(scale == 0.0):
        raise LandmarkError('a sample has all landmarks on the same pixel')
    return flat / scale


def validate_features(batch: np.ndarray | list) -> np.ndarray:
    """Return preprocessed inputs as a float (N, 42) array, or raise LandmarkError."""
    arr = np.asarray(batch, dtype=np.float64)
    if arr.ndim == 1:
        arr = arr[None, :]
    if arr.ndim != 2 or arr.shape[1] != NUM_FEATURES:
        raise LandmarkError(f'preprocessed inputs must have shape (N, 42), got {arr.shape}')
    if not np.all(np.isfinite(arr)):
        raise LandmarkError('preprocessed inputs contain NaN or inf')
    return arr
