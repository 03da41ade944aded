# SPDX-License-Identifier: Apache-2.0
"""camera_info YAML calibration files: parsed, refused with a reason, scaled to a size."""
from pathlib import Path

import numpy as np
import pytest
from rov_video.calibration import (
    Calibration,
    CalibrationError,
    load_calibration,
    parse_calibration,
)

pytestmark = pytest.mark.unit

CONFIG = Path(__file__).resolve().parents[1] / 'config' / 'bluerov2_lowlight_camera.yaml'

# As camera_calibration's cameracalibrator writes one (a real-looking calibration).
WRITTEN = '''image_width: 1280
image_height: 720
camera_name: narrow_stereo
camera_matrix:
  rows: 3
  cols: 3
  data: [905.1, 0, 641.3, 0, 903.7, 358.2, 0, 0, 1]
distortion_model: plumb_bob
distortion_coefficients:
  rows: 1
  cols: 5
  data: [-0.31, 0.09, 0.001, -0.002, 0]
rectification_matrix:
  rows: 3
  cols: 3
  data: [1, 0, 0, 0, 1, 0, 0, 0, 1]
projection_matrix:
  rows: 3
  cols: 4
  data: [850.2, 0, 640.9, 0, 0, 880.4, 357.5, 0, 0, 0, 1, 0]
'''


def test_the_installed_nominal_calibration_is_the_80_degree_pinhole():
    cal = load_calibration(CONFIG)
    assert (cal.width, cal.height) == (640, 480)
    assert cal == Calibration.pinhole(640, 480, 80.0, 'bluerov2_lowlight')


def test_a_written_calibration_round_trips():
    cal = parse_calibration(WRITTEN)
    assert cal.camera_name == 'narrow_stereo' and cal.d[0] == pytest.approx(-0.31)
    assert parse_calibration(cal.to_yaml()) == cal


@pytest.mark.parametrize('text, reason', [
    ('[1, 2]', 'mapping'),
    ('image_width: 0\nimage_height: 4', 'positive'),
    (WRITTEN.replace('data: [905.1, 0, 641.3, 0, 903.7, 358.2, 0, 0, 1]', 'data: [1, 2]'),
     'camera_matrix'),
    (WRITTEN.replace('rows: 3\n  cols: 4', 'rows: 4\n  cols: 3'), 'projection_matrix'),
    (WRITTEN.replace('plumb_bob', 'fisheye9'), 'distortion_model'),
    (WRITTEN.replace('905.1', '.nan'), 'finite'),
    ('a: [', 'YAML'),
])
def test_bad_files_are_refused_naming_the_field(text, reason):
    with pytest.raises(CalibrationError, match=reason):
        parse_calibration(text)


def test_a_missing_file_names_itself(tmp_path):
    with pytest.raises(CalibrationError, match='cannot read'):
        load_calibration(tmp_path / 'none.yaml')


def project(k, point):
    x, y, z = point
    return k[0] * x / z + k[1] * y / z + k[2], k[4] * y / z + k[5]


@pytest.mark.parametrize('width, height', [(1280, 720), (320, 180), (1920, 1080),
                                           (640, 480), (360, 640)])
def test_scaling_keeps_rays_on_the_same_place_of_the_picture(width, height):
    cal = parse_calibration(WRITTEN)
    scaled = cal.scaled(width, height)
    assert (scaled.width, scaled.height) == (width, height)
    sx, sy = width / cal.width, height / cal.height
    for point in [(0.3, -0.2, 2.0), (-1.0, 0.5, 3.0), (0.0, 0.0, 1.0)]:
        u, v = project(cal.k, point)
        us, vs = project(scaled.k, point)
        # Pixel centres map to pixel centres: (u + 0.5) * s - 0.5.
        assert us == pytest.approx((u + 0.5) * sx - 0.5)
        assert vs == pytest.approx((v + 0.5) * sy - 0.5)
        p = np.array(scaled.p).reshape(3, 4) @ np.array([*point, 1.0])
        p0 = np.array(cal.p).reshape(3, 4) @ np.array([*point, 1.0])
        assert p[0] / p[2] == pytest.approx((p0[0] / p0[2] + 0.5) * sx - 0.5)
        assert p[1] / p[2] == pytest.approx((p0[1] / p0[2] + 0.5) * sy - 0.5)
    assert scaled.d == cal.d and scaled.r == cal.r


def test_a_centred_pinhole_stays_centred_at_any_size():
    scaled = Calibration.pinhole(640, 480, 80.0).scaled(641, 361)
    assert scaled.k[2] == pytest.approx(320.0) and scaled.k[5] == pytest.approx(180.0)
    assert cal_hfov(scaled) == pytest.approx(80.0)


def cal_hfov(cal: Calibration) -> float:
    return float(np.degrees(2 * np.arctan(cal.width / 2 / cal.k[0])))
