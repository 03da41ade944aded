# SPDX-License-Identifier: Apache-2.0
"""Head pose solver core on synthetic faces: known angles recovered, REP 103 signs."""
import math

import numpy as np
import pytest
from rov_teleop_perception.head_pose import (
    camera_matrix,
    euler_to_matrix,
    FACE_INDICES,
    head_pose_from_face,
    matrix_to_euler,
    matrix_to_quaternion,
    MIRRORED_INDICES,
    MODEL_POINTS,
    neutral_frame,
    project_model,
    R_CN,
    solve_head_pose,
)

pytestmark = pytest.mark.unit

K = camera_matrix(640, 480)
AT = np.array([0.04, -0.02, 0.65])     # head centre, camera optical frame (m)


@pytest.mark.parametrize('yaw_deg', [-40, -25, -10, 0, 10, 25, 40])
@pytest.mark.parametrize('pitch_deg', [-30, -15, 0, 15, 30])
def test_known_pitch_and_yaw_recovered_within_2_degrees(yaw_deg, pitch_deg):
    yaw, pitch = math.radians(yaw_deg), math.radians(pitch_deg)
    pts = project_model(yaw, pitch, 0.0, AT, K)
    pose = solve_head_pose(pts, K)
    assert pose is not None
    assert abs(math.degrees(pose.yaw) - yaw_deg) < 2.0
    assert abs(math.degrees(pose.pitch) - pitch_deg) < 2.0
    assert abs(math.degrees(pose.roll)) < 2.0
    np.testing.assert_allclose(pose.position, AT, atol=0.01)


def test_recovered_with_landmark_noise_and_roll():
    """Half-pixel landmark noise, as Face Mesh jitters, still stays within 2 degrees."""
    rng = np.random.default_rng(7)
    worst = 0.0
    for _ in range(200):
        yaw, pitch, roll = np.radians(rng.uniform([-35, -25, -15], [35, 25, 15]))
        pts = project_model(yaw, pitch, roll, AT, K) + rng.normal(0.0, 0.5, (len(FACE_INDICES), 2))
        pose = solve_head_pose(pts, K)
        assert pose is not None
        worst = max(worst, abs(pose.yaw - yaw), abs(pose.pitch - pitch), abs(pose.roll - roll))
    assert math.degrees(worst) < 2.0, f'worst error {math.degrees(worst):.2f} deg'


def test_sign_conventions_follow_rep103():
    neutral = project_model(0.0, 0.0, 0.0, AT, K)
    nose = FACE_INDICES.index(1)
    # Operator turns to their own left: facing the camera, their left is the image's
    # right (unmirrored), so the nose moves right in the image and yaw is positive.
    left = project_model(math.radians(20), 0.0, 0.0, AT, K)
    assert left[nose, 0] > neutral[nose, 0] + 10
    assert solve_head_pose(left, K).yaw > 0.0
    # Nodding down moves the nose down the image (y grows) and is positive pitch.
    down = project_model(0.0, math.radians(20), 0.0, AT, K)
    assert down[nose, 1] > neutral[nose, 1] + 10
    assert solve_head_pose(down, K).pitch > 0.0
    # Looking straight into the camera is the identity rotation.
    q = solve_head_pose(neutral, K).quaternion
    np.testing.assert_allclose(q, (0.0, 0.0, 0.0, 1.0), atol=1e-6)


def test_neutral_frame_axes():
    """X out of the face toward the camera, y to the operator's left (image right), z up."""
    np.testing.assert_allclose(R_CN[:, 0], [0, 0, -1])
    np.testing.assert_allclose(R_CN[:, 1], [1, 0, 0])
    np.testing.assert_allclose(R_CN[:, 2], [0, -1, 0])
    assert np.isclose(np.linalg.det(R_CN), 1.0)


def test_mirrored_points_give_the_camera_pose():
    """A mirrored frame shows a mirrored face: Face Mesh's 'left eye' is the real right one.

    Landmarks are mirrored back and left/right swapped, so yaw and roll keep their real sign.
    """
    pts = project_model(math.radians(15), math.radians(-10), math.radians(5), AT, K)
    face = np.zeros((468, 3))
    for i, j in zip(FACE_INDICES, MIRRORED_INDICES, strict=True):
        # In the mirrored image, landmark j sits where the real landmark i shows, mirrored.
        face[j, 0] = 640 - pts[FACE_INDICES.index(i), 0]
        face[j, 1] = pts[FACE_INDICES.index(i), 1]
    pose = head_pose_from_face(face, 640, 480, mirrored=True)
    assert abs(math.degrees(pose.yaw) - 15) < 0.1
    assert abs(math.degrees(pose.pitch) + 10) < 0.1
    assert abs(math.degrees(pose.roll) - 5) < 0.1
    unmirrored = np.zeros((468, 3))
    unmirrored[list(FACE_INDICES), :2] = pts
    same = head_pose_from_face(unmirrored, 640, 480, mirrored=False)
    np.testing.assert_allclose(same.quaternion, pose.quaternion, atol=1e-6)


def test_euler_and_quaternion_helpers_agree():
    rng = np.random.default_rng(1)
    for yaw, pitch, roll in rng.uniform(-1.2, 1.2, (50, 3)):
        r = euler_to_matrix(yaw, pitch, roll)
        np.testing.assert_allclose(matrix_to_euler(r), (yaw, pitch, roll), atol=1e-9)
        x, y, z, w = matrix_to_quaternion(r)
        assert w >= 0 and abs(x * x + y * y + z * z + w * w - 1) < 1e-12
        # Rotating the x axis with the quaternion gives the matrix's first column.
        qv = np.array([x, y, z])
        v = np.array([1.0, 0, 0])
        rotated = v + 2 * w * np.cross(qv, v) + 2 * np.cross(qv, np.cross(qv, v))
        np.testing.assert_allclose(rotated, r[:, 0], atol=1e-9)


def test_bad_points_give_no_pose():
    assert solve_head_pose(np.full((len(FACE_INDICES), 2), np.nan), K) is None
    assert solve_head_pose(np.zeros((3, 2)), K) is None


def test_neutral_is_looking_into_the_lens_from_where_the_head_is():
    """Off the optical axis, facing the lens reads zero; facing along the axis does not."""
    at = np.array([0.30, 0.0, 0.60])        # to the image's right (operator's left)
    facing_lens = solve_head_pose(project_model(0.0, 0.0, 0.0, at, K), K)
    assert abs(facing_lens.yaw) < 1e-6 and abs(facing_lens.pitch) < 1e-6
    np.testing.assert_allclose(neutral_frame(np.array([0, 0, 1.0])), R_CN, atol=1e-12)
    # The camera is to that operator's right, so a face pointing along -z_C (parallel to
    # the axis) is turned to their left of the lens by the bearing: positive yaw.
    r_ch = R_CN
    pts_c = MODEL_POINTS @ r_ch.T + at
    uv = pts_c @ K.T
    parallel = solve_head_pose(uv[:, :2] / uv[:, 2:3], K)
    assert parallel.yaw == pytest.approx(math.atan2(0.3, 0.6), abs=1e-4)
