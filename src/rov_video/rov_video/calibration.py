# SPDX-License-Identifier: Apache-2.0
"""Camera calibration in the ROS camera_info YAML format, scaled to the stream's size: ROS-free.

The format is camera_calibration_parsers' (what `cameracalibrator` writes and
camera_info_manager reads): image_width, image_height, camera_name, camera_matrix,
distortion_model, distortion_coefficients, rectification_matrix, projection_matrix, each
matrix as {rows, cols, data}.

When the stream's size differs from the calibration's, K and P are scaled as for a
resized image (the whole calibrated view, resampled): fx and the first row of P by
sx = width / image_width, fy and the second row by sy = height / image_height, and the
principal point so that pixel centres map onto pixel centres (OpenCV's and CameraInfo's
convention: the centre of the top-left pixel is (0, 0)): c' = (c + 0.5) * s - 0.5. A
camera that crops instead of resizing (another sensor mode) needs its own calibration;
the distortion coefficients, being in normalized coordinates, stay as they are.
"""
from __future__ import annotations

from dataclasses import dataclass, replace
import math
from pathlib import Path

import yaml

IDENTITY3 = (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0)
MODELS = ('plumb_bob', 'rational_polynomial', 'equidistant')


class CalibrationError(ValueError):
    """A calibration file that cannot be used; the message names the file and the field."""


@dataclass(frozen=True)
class Calibration:
    """A monocular calibration of one image size (row-major matrices, as in CameraInfo)."""

    width: int
    height: int
    camera_name: str
    k: tuple[float, ...]  # 3x3
    distortion_model: str
    d: tuple[float, ...]
    r: tuple[float, ...]  # 3x3
    p: tuple[float, ...]  # 3x4

    @classmethod
    def pinhole(cls, width: int, height: int, hfov_deg: float,
                camera_name: str = 'camera') -> Calibration:
        """Return an ideal pinhole: square pixels, centred principal point, no distortion."""
        f = (width / 2.0) / math.tan(math.radians(hfov_deg) / 2.0)
        cx, cy = (width - 1) / 2.0, (height - 1) / 2.0
        return cls(width, height, camera_name, (f, 0.0, cx, 0.0, f, cy, 0.0, 0.0, 1.0),
                   'plumb_bob', (0.0,) * 5, IDENTITY3,
                   (f, 0.0, cx, 0.0, 0.0, f, cy, 0.0, 0.0, 0.0, 1.0, 0.0))

    def scaled(self, width: int, height: int) -> Calibration:
        """Return this calibration for the image resized to width x height."""
        if (width, height) == (self.width, self.height):
            return self
        sx, sy = width / self.width, height / self.height
        k, p = list(self.k), list(self.p)
        k[0], k[1], k[2] = k[0] * sx, k[1] * sx, (k[2] + 0.5) * sx - 0.5
        k[4], k[5] = k[4] * sy, (k[5] + 0.5) * sy - 0.5
        # P's third column is the principal point (times P[10]); its fourth, Tx and Ty
        # (-fx * baseline), scales with its row's focal length.
        p[0], p[1], p[2], p[3] = p[0] * sx, p[1] * sx, (p[2] + 0.5 * p[10]) * sx - \
            0.5 * p[10], p[3] * sx
        p[5], p[6], p[7] = p[5] * sy, (p[6] + 0.5 * p[10]) * sy - 0.5 * p[10], p[7] * sy
        return replace(self, width=width, height=height, k=tuple(k), p=tuple(p))

    def to_yaml(self) -> str:
        """Return the calibration in the camera_info YAML format."""
        def matrix(rows: int, cols: int, data: tuple[float, ...]) -> dict:
            return {'rows': rows, 'cols': cols, 'data': [float(v) for v in data]}
        return yaml.safe_dump({
            'image_width': self.width, 'image_height': self.height,
            'camera_name': self.camera_name, 'camera_matrix': matrix(3, 3, self.k),
            'distortion_model': self.distortion_model,
            'distortion_coefficients': matrix(1, len(self.d), self.d),
            'rectification_matrix': matrix(3, 3, self.r),
            'projection_matrix': matrix(3, 4, self.p)}, sort_keys=False)


def _matrix(data: dict, key: str, rows: int | None, cols: int | None, where: str
            ) -> tuple[float, ...]:
    value = data.get(key)
    if not isinstance(value, dict) or 'data' not in value:
        raise CalibrationError(f'{where}: {key} must be a mapping with rows, cols and data')
    values = value['data']
    if not isinstance(values, list) or not all(
            isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
            for v in values):
        raise CalibrationError(f'{where}: {key}.data must be a list of finite numbers')
    want_rows = value.get('rows', rows)
    want_cols = value.get('cols', cols)
    if (rows is not None and want_rows != rows) or (cols is not None and want_cols != cols):
        raise CalibrationError(f'{where}: {key} must be {rows}x{cols}, not '
                               f'{want_rows}x{want_cols}')
    if not isinstance(want_rows, int) or not isinstance(want_cols, int) or \
            len(values) != want_rows * want_cols:
        raise CalibrationError(f'{where}: {key} holds {len(values)} numbers, not '
                               f'{want_rows}x{want_cols}')
    return tuple(float(v) for v in values)


def parse_calibration(text: str, where: str = 'calibration') -> Calibration:
    """Parse camera_info YAML; raise CalibrationError naming what is wrong."""
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise CalibrationError(f'{where}: not valid YAML: {str(exc).splitlines()[0]}'
                               ) from None
    if not isinstance(data, dict):
        raise CalibrationError(f'{where}: must be a mapping (the camera_info YAML format)')
    width, height = data.get('image_width', 0), data.get('image_height', 0)
    if not all(isinstance(v, int) and not isinstance(v, bool) and v > 0
               for v in (width, height)):
        raise CalibrationError(f'{where}: image_width and image_height must be positive '
                               'integers')
    k = _matrix(data, 'camera_matrix', 3, 3, where)
    if k[0] <= 0 or k[4] <= 0 or k[8] != 1.0:
        raise CalibrationError(f'{where}: camera_matrix needs fx, fy > 0 and K[2][2] = 1')
    model = data.get('distortion_model', 'plumb_bob')
    if model not in MODELS:
        raise CalibrationError(f'{where}: distortion_model {model!r} is not one of '
                               f'{", ".join(MODELS)}')
    d = _matrix(data, 'distortion_coefficients', 1, None, where) \
        if 'distortion_coefficients' in data else (0.0,) * 5
    r = _matrix(data, 'rectification_matrix', 3, 3, where) \
        if 'rectification_matrix' in data else IDENTITY3
    if 'projection_matrix' in data:
        p = _matrix(data, 'projection_matrix', 3, 4, where)
    else:  # monocular: P = [K | 0]
        p = (k[0], k[1], k[2], 0.0, k[3], k[4], k[5], 0.0, k[6], k[7], k[8], 0.0)
    return Calibration(int(width), int(height), str(data.get('camera_name', 'camera')), k, model,
                       d, r, p)


def load_calibration(path: str | Path) -> Calibration:
    """Read a camera_info YAML file; raise CalibrationError with the reason."""
    try:
        text = Path(path).read_text(encoding='utf-8')
    except OSError as exc:
        raise CalibrationError(f'cannot read calibration file {path}: {exc.strerror}'
                               ) from None
    return parse_calibration(text, str(path))
