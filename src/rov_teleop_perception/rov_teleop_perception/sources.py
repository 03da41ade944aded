# SPDX-License-Identifier: Apache-2.0
"""Frames from a local camera, a video file or a folder of images, through OpenCV.

Specs: 'camera:N' (device index N), a video file path, or a folder of images
(read in file-name order).
"""
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

IMAGE_SUFFIXES = ('.jpg', '.jpeg', '.png', '.bmp', '.webp', '.tif', '.tiff')


@dataclass
class Frame:
    """One frame: RGB pixels, its index, a name (file name or frame number), time (s)."""

    index: int
    name: str
    rgb: np.ndarray
    time_s: float


class SourceError(RuntimeError):
    """A source that cannot be opened or read."""


def is_camera(spec: str) -> bool:
    return spec.startswith('camera:')


class FrameSource:
    """Iterate Frames from a spec; a folder's unreadable files are reported and skipped."""

    def __init__(self, spec: str) -> None:
        self.spec = spec
        self.files: list[Path] = []
        self.capture: cv2.VideoCapture | None = None
        self.skipped: list[tuple[str, str]] = []
        if is_camera(spec):
            try:
                device = int(spec.split(':', 1)[1])
            except ValueError:
                raise SourceError(f'bad camera spec {spec!r}: use camera:N, N an integer'
                                  ) from None
            self.capture = cv2.VideoCapture(device)
        else:
            path = Path(spec).expanduser()
            if path.is_dir():
                self.files = sorted(p for p in path.iterdir()
                                    if p.suffix.lower() in IMAGE_SUFFIXES)
                if not self.files:
                    raise SourceError(f'no images ({", ".join(IMAGE_SUFFIXES)}) in {path}')
                return
            if not path.is_file():
                raise SourceError(f'source not found: {spec!r} (a video file, a folder of '
                                  'images or camera:N)')
            self.capture = cv2.VideoCapture(str(path))
        if self.capture is None or not self.capture.isOpened():
            raise SourceError(f'OpenCV cannot open {spec!r}')

    @property
    def is_folder(self) -> bool:
        return bool(self.files)

    @property
    def fps(self) -> float:
        """Frames per second the source reports (0 when unknown or a folder)."""
        if self.capture is None:
            return 0.0
        fps = float(self.capture.get(cv2.CAP_PROP_FPS))
        return fps if fps > 0.0 and np.isfinite(fps) else 0.0

    def close(self) -> None:
        if self.capture is not None:
            self.capture.release()
            self.capture = None

    def __enter__(self) -> 'FrameSource':
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def read(self) -> np.ndarray | None:
        """Next RGB frame of a camera or video, None at the end (or a camera error)."""
        if self.capture is None:
            return None
        ok, bgr = self.capture.read()
        if not ok or bgr is None:
            return None
        return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)

    def __iter__(self) -> Iterator[Frame]:
        if self.files:
            for i, path in enumerate(self.files):
                bgr = cv2.imread(str(path), cv2.IMREAD_COLOR)
                if bgr is None:
                    self.skipped.append((path.name, 'OpenCV cannot decode it'))
                    continue
                yield Frame(i, path.name, cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB), 0.0)
            return
        fps = self.fps
        index = 0
        while True:
            rgb = self.read()
            if rgb is None:
                return
            time_s = index / fps if fps > 0.0 else 0.0
            yield Frame(index, str(index), rgb, time_s)
            index += 1
