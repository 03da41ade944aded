# SPDX-License-Identifier: Apache-2.0
"""Draw what perception saw on the operator camera: hand skeleton, decision, head axes.

ROS-free. The console draws this itself, from the camera frames and the landmark node's
small hand/landmarks and head/pose messages, instead of showing the landmark node's
annotated debug image: that image is raw RGB (0.9 MB a frame at 640x480), which best
effort DDS between processes loses most of (docs/console.md has the figures), and
drawing it costs the busiest node of the chain its time.

The hand landmarks are pixels of the processed image, which the landmark node mirrors
when its `mirror` parameter is true (the default): the console mirrors the frame the same
way before drawing, so the pilot sees the selfie view the gesture was classified in.
"""
from __future__ import annotations

from dataclasses import dataclass
import math

import cv2
import numpy as np

# MediaPipe's hand skeleton: thumb, fingers, palm.
HAND_CONNECTIONS: tuple[tuple[int, int], ...] = (
    (0, 1), (1, 2), (2, 3), (3, 4), (0, 5), (5, 6), (6, 7), (7, 8), (5, 9), (9, 10),
    (10, 11), (11, 12), (9, 13), (13, 14), (14, 15), (15, 16), (13, 17), (17, 18),
    (18, 19), (19, 20), (0, 17))
AXIS_LENGTH_M = 0.08
# Where the head is assumed to be when head/pose gives no position (m, optical frame).
DEFAULT_HEAD_POSITION = (0.0, 0.0, 0.6)
# Head frame at neutral (x out of the face, y the operator's left, z up) in the camera's
# optical frame (x right, y down, z forward): the operator faces the camera.
HEAD_TO_OPTICAL = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, -1.0], [-1.0, 0.0, 0.0]])
GREEN, GREY, WHITE, ORANGE = (0, 220, 0), (150, 150, 150), (255, 255, 255), (0, 140, 255)


@dataclass(frozen=True)
class Overlay:
    """What to draw on one frame (all optional; None: nothing seen or nothing known)."""

    landmarks: np.ndarray | None = None        # (21, 2) pixels of the processed image
    hand_seen: bool | None = None               # False: the landmark node saw no hand
    label: str = ''                             # the gesture decision, e.g. 'OPEN 0.93'
    head_quaternion: tuple[float, float, float, float] | None = None   # x, y, z, w
    head_position: tuple[float, float, float] | None = None           # optical frame, m
    face_seen: bool | None = None
    mirror: bool = True
    focal_length_px: float = 0.0                # 0: the image width


def rotation(q: tuple[float, float, float, float]) -> np.ndarray:
    """Return the rotation matrix of a unit quaternion (x, y, z, w)."""
    x, y, z, w = q
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def head_axes_pixels(overlay: Overlay, width: int, height: int) -> np.ndarray | None:
    """Return the pixels of the head's origin and x, y, z axis ends (4, 2), or None."""
    if overlay.head_quaternion is None:
        return None
    position = overlay.head_position
    if position is None or not all(math.isfinite(v) for v in position) or position[2] <= 0.05:
        position = DEFAULT_HEAD_POSITION
    r = HEAD_TO_OPTICAL @ rotation(overlay.head_quaternion)
    points = np.vstack([np.zeros(3), r.T * AXIS_LENGTH_M]) + np.asarray(position)
    if np.any(points[:, 2] <= 1e-3):
        return None
    f = overlay.focal_length_px or float(width)
    uv = np.column_stack([f * points[:, 0] / points[:, 2] + width / 2.0,
                          f * points[:, 1] / points[:, 2] + height / 2.0])
    if overlay.mirror:
        uv[:, 0] = width - uv[:, 0]
    return uv


def draw(bgr: np.ndarray, overlay: Overlay) -> np.ndarray:
    """Return the frame (BGR, as the camera gives it) mirrored as configured, annotated."""
    # cv2.flip writes a new array in one pass; numpy's reversed view made contiguous cost
    # more than the JPEG decode (1.8 ms a 640x480 frame).
    img = cv2.flip(bgr, 1) if overlay.mirror else bgr.copy()
    h, w = img.shape[:2]
    lm = overlay.landmarks
    if lm is not None and lm.shape == (21, 2) and np.all(np.isfinite(lm)):
        pts = [(int(round(x)), int(round(y))) for x, y in lm]
        for a, b in HAND_CONNECTIONS:
            cv2.line(img, pts[a], pts[b], GREEN, 2, cv2.LINE_AA)
        for p in pts:
            cv2.circle(img, p, 3, (255, 0, 0), -1, cv2.LINE_AA)
        if overlay.label:
            x0, y0 = lm.min(axis=0)
            cv2.putText(img, overlay.label, (int(x0), max(18, int(y0) - 10)),
                        cv2.FONT_HERSHEY_SIMPLEX, 0.7, GREEN, 2, cv2.LINE_AA)
    uv = head_axes_pixels(overlay, w, h)
    if uv is not None:
        o = tuple(int(v) for v in uv[0])
        # x (out of the face) red, y (left) green, z (up) blue; colours in BGR.
        for i, colour in enumerate(((0, 0, 255), (0, 255, 0), (255, 0, 0))):
            cv2.line(img, o, tuple(int(v) for v in uv[i + 1]), colour, 3, cv2.LINE_AA)
    notes = []
    if overlay.hand_seen is False:
        notes.append('NO HAND')
    if overlay.face_seen is False:
        notes.append('NO FACE')
    if notes:
        cv2.putText(img, '  '.join(notes), (10, 28), cv2.FONT_HERSHEY_SIMPLEX, 0.8, ORANGE,
                    2, cv2.LINE_AA)
    return img
