# SPDX-License-Identifier: Apache-2.0
"""A stand-in ROV camera for tests and benchmarks: moving underwater-looking JPEG frames.

Until a simulator's camera or a video node runs, the console's main view is fed with
these: blue-green water darker with depth, a sandy seabed with stones sliding past (so
consecutive frames differ everywhere), a yellow sample, and the frame number. ROS-free:
`RovFrames(width, height).jpeg(n)` returns the n-th frame as JPEG bytes.
"""
from __future__ import annotations

import cv2
import numpy as np


class RovFrames:
    """Synthetic ROV camera frames; frame n is a pure function of n."""

    def __init__(self, width: int = 640, height: int = 480, quality: int = 80) -> None:
        self.width, self.height, self.quality = width, height, quality
        rng = np.random.default_rng(22)
        rows = np.linspace(0.0, 1.0, height)[:, None, None]
        water_top = np.array([120, 95, 25], float)     # BGR: teal, lit from above
        water_deep = np.array([70, 45, 8], float)
        self._water = (water_top * (1 - rows) + water_deep * rows).repeat(width, 1)
        self._horizon = int(height * 0.45)
        sand = rng.normal(0.0, 14.0, (height, width * 2)).astype(np.float32)
        self._sand = cv2.GaussianBlur(sand, (0, 0), 2.0)
        self._stones = [(rng.uniform(0, width * 2), rng.uniform(self._horizon + 20, height),
                         rng.uniform(8, 30)) for _ in range(28)]

    def frame(self, n: int) -> np.ndarray:
        """Return frame n (BGR): the seabed slides left 3 px a frame."""
        w, h, top = self.width, self.height, self._horizon
        img = self._water.copy()
        shift = (3 * n) % (2 * w)
        sand = np.roll(self._sand, -shift, axis=1)[:, :w]
        depth = np.linspace(0.35, 1.0, h - top)[:, None]          # nearer is brighter
        base = np.array([95, 130, 140], float)                    # sandy, in blue water
        seabed = base[None, None, :] * depth[:, :, None] + sand[top:, :, None]
        img[top:] = 0.25 * img[top:] + 0.75 * seabed
        out = np.clip(img, 0, 255).astype(np.uint8)
        for x, y, r in self._stones:
            sx = int((x - shift) % (2 * w))
            if sx < w + r:
                scale = 0.5 + 0.5 * (y - top) / (h - top)
                cv2.ellipse(out, (sx, int(y)), (int(r * scale * 1.6), int(r * scale)), 0, 0,
                            360, (60, 70, 72), -1, cv2.LINE_AA)
        cx = int((w * 0.6 - 2 * n) % (w + 80)) - 40
        cv2.ellipse(out, (cx, int(h * 0.72)), (26, 14), 0, 0, 360, (40, 200, 235), -1,
                    cv2.LINE_AA)
        cv2.putText(out, f'ROV {n}', (10, h - 12), cv2.FONT_HERSHEY_SIMPLEX, 0.6,
                    (230, 230, 230), 1, cv2.LINE_AA)
        return out

    def jpeg(self, n: int) -> bytes:
        ok, data = cv2.imencode('.jpg', self.frame(n), [cv2.IMWRITE_JPEG_QUALITY, self.quality])
        if not ok:
            raise RuntimeError('OpenCV refused to encode a frame')
        return data.tobytes()
