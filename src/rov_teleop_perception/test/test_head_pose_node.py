# SPDX-License-Identifier: Apache-2.0
"""A real face (matplotlib's Grace Hopper portrait) through the node: head/pose and signs."""
import math
from pathlib import Path
import sys

import cv2
import numpy as np
import pytest

pytestmark = pytest.mark.node

sys.path.insert(0, str(Path(__file__).resolve().parent))
from landmark_harness import Harness, stamp_key  # noqa: E402
from rov_teleop_perception.head_pose import matrix_to_euler  # noqa: E402


@pytest.fixture
def portrait() -> np.ndarray:
    from matplotlib import cbook
    path = Path(cbook.get_sample_data('grace_hopper.jpg', asfileobj=False))
    if not path.is_file():
        pytest.skip('matplotlib sample portrait not installed')
    return cv2.cvtColor(cv2.imread(str(path)), cv2.COLOR_BGR2RGB)


def euler(msg) -> tuple[float, float, float]:
    q = msg.pose.orientation
    x, y, z, w = q.x, q.y, q.z, q.w
    r = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                  [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                  [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])
    return tuple(math.degrees(a) for a in matrix_to_euler(r))


@pytest.mark.parametrize('mirror', [True, False])
def test_real_face_pose_and_roll_sign(rclpy_init, spin, portrait, mirror):
    h = Harness(spin, static_image_mode=True, enable_hands=False, mirror=mirror)
    try:
        h.publish_rgb(portrait, sec=1, nanosec=500)
        # Tilt the image content counter-clockwise (as seen): the top of the head goes
        # to the image's left, which is the operator's right: positive roll (REP 103).
        height, width = portrait.shape[:2]
        rot = cv2.getRotationMatrix2D((width / 2, height / 2), 20.0, 1.0)
        tilted = cv2.warpAffine(portrait, rot, (width, height), borderMode=cv2.BORDER_REPLICATE)
        assert h.spin(lambda: any(stamp_key(m.header.stamp) == (1, 500) for m in h.heads), 30)
        h.publish_rgb(tilted, sec=2)
        assert h.spin(lambda: any(m.header.stamp.sec == 2 for m in h.heads), 30)
    finally:
        h.close()
    upright = next(m for m in h.heads if m.header.stamp.sec == 1)
    rolled = next(m for m in h.heads if m.header.stamp.sec == 2)
    q = upright.pose.orientation
    assert abs(q.x * q.x + q.y * q.y + q.z * q.z + q.w * q.w - 1.0) < 1e-6
    yaw, pitch, roll = euler(upright)
    print(f'mirror={mirror}: portrait yaw {yaw:.1f} pitch {pitch:.1f} roll {roll:.1f} deg')
    # She looks into the lens, head slightly down (the average face model adds a bias).
    assert abs(yaw) < 10.0 and abs(roll) < 10.0 and -5.0 < pitch < 30.0
    assert 0.15 < upright.pose.position.z < 1.5     # metres in front of the camera
    _, _, roll2 = euler(rolled)
    assert 15.0 < roll2 - roll < 25.0, f'roll went {roll:.1f} -> {roll2:.1f} deg'
