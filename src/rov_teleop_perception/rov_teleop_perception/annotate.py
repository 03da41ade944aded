# SPDX-License-Identifier: Apache-2.0
"""Draw what perception saw on a frame: hand skeleton, label, face points, head axes."""
import math

import cv2
import numpy as np

from rov_teleop_perception.hands import Perception

# MediaPipe's hand skeleton: thumb, fingers, palm.
HAND_CONNECTIONS: tuple[tuple[int, int], ...] = (
    (0, 1), (1, 2), (2, 3), (3, 4), (0, 5), (5, 6), (6, 7), (7, 8), (5, 9), (9, 10),
    (10, 11), (11, 12), (9, 13), (13, 14), (14, 15), (15, 16), (13, 17), (17, 18),
    (18, 19), (19, 20), (0, 17))
AXIS_LENGTH_M = 0.08


def annotate(rgb: np.ndarray, perception: Perception, label: str = '',
             mirrored: bool = True) -> np.ndarray:
    """Return an annotated RGB copy of the processed image (mirrored when `mirrored`).

    `rgb` is the processed image the pixels refer to. The followed hand is green, other
    hands grey; the head axes are x (out of the face) red, y (left) green, z (up) blue.
    """
    img = np.ascontiguousarray(rgb).copy()
    for hand in perception.hands:
        colour = (0, 220, 0) if hand is perception.hand else (150, 150, 150)
        pts = [(int(round(x)), int(round(y))) for x, y in hand.landmarks[:, :2]]
        for a, b in HAND_CONNECTIONS:
            cv2.line(img, pts[a], pts[b], colour, 2, cv2.LINE_AA)
        for p in pts:
            cv2.circle(img, p, 3, (255, 0, 0), -1, cv2.LINE_AA)
        text = f'{hand.handedness} {hand.score:.2f}'
        if hand is perception.hand and label:
            text = f'{label} ({text})'
        x0, y0 = hand.landmarks[:, :2].min(axis=0)
        cv2.putText(img, text, (int(x0), max(15, int(y0) - 8)), cv2.FONT_HERSHEY_SIMPLEX,
                    0.6, colour, 2, cv2.LINE_AA)
    if perception.face is not None:
        for x, y in perception.face[::8, :2]:
            cv2.circle(img, (int(round(x)), int(round(y))), 1, (255, 255, 0), -1)
    head = perception.head
    if head is not None:
        # Axes of the head frame, projected with the camera's (unmirrored) geometry.
        r_ch, _ = cv2.Rodrigues(head.rvec)
        axes = np.vstack([np.zeros(3), np.eye(3) * AXIS_LENGTH_M]) @ r_ch.T
        pts_c = axes + head.tvec.reshape(1, 3)
        if np.all(pts_c[:, 2] > 1e-3):
            uv = pts_c @ head.camera_matrix.T
            uv = uv[:, :2] / uv[:, 2:3]
            if mirrored:
                uv[:, 0] = perception.width - uv[:, 0]
            o = tuple(int(v) for v in uv[0])
            for i, colour in enumerate(((255, 0, 0), (0, 255, 0), (0, 0, 255))):
                cv2.line(img, o, tuple(int(v) for v in uv[i + 1]), colour, 3, cv2.LINE_AA)
        text = (f'yaw {math.degrees(head.yaw):+.0f} pitch {math.degrees(head.pitch):+.0f} '
                f'roll {math.degrees(head.roll):+.0f} deg')
        cv2.putText(img, text, (10, img.shape[0] - 12), cv2.FONT_HERSHEY_SIMPLEX, 0.6,
                    (255, 255, 255), 2, cv2.LINE_AA)
    return img
