# SPDX-License-Identifier: Apache-2.0
"""Head orientation from face landmarks: a generic 3-D face model and cv2.solvePnP.

Frames (REP 103 and docs/interfaces.md):
- camera optical frame C: x right, y down, z out of the lens (what solvePnP uses);
- head frame H: origin at the head centre, x out of the face, y to the operator's
  left, z up;
- neutral frame N: the head frame of an operator looking straight into the lens from
  where the head is: x_N points from the head centre to the camera, z_N is as close to
  the camera's up (-y_C) as that allows, y_N = z_N x x_N. On the optical axis this is
  x_N = -z_C, y_N = +x_C, z_N = -y_C (the operator's left appears on the image's right);
  off the axis it turns with the line of sight, so an operator sitting to one side who
  looks into the lens reads zero yaw, not the bearing of their seat.

The reported orientation is R_NH = R_CN^T R_CH and its yaw, pitch, roll are the
REP 103 fixed-axis x-y-z angles (R = Rz(yaw) Ry(pitch) Rx(roll)): yaw > 0 turns the
face to the operator's left, pitch > 0 nods it down, roll > 0 tilts the head toward
the operator's right shoulder (left ear up).
"""
from dataclasses import dataclass
import math

import cv2
import numpy as np

# MediaPipe Face Mesh landmark index -> point of a generic adult face in the head
# frame H (m). The proportions are average ones; a particular face differs by a few
# degrees of constant offset, which the mapping node's recalibration removes.
FACE_MODEL: dict[int, tuple[float, float, float]] = {
    1: (0.100, 0.000, 0.000),      # nose tip
    168: (0.080, 0.000, 0.040),    # nose bridge between the eyes
    152: (0.078, 0.000, -0.075),   # chin
    263: (0.060, 0.045, 0.035),    # left eye, outer corner (operator's left)
    33: (0.060, -0.045, 0.035),    # right eye, outer corner
    362: (0.073, 0.014, 0.035),    # left eye, inner corner
    133: (0.073, -0.014, 0.035),   # right eye, inner corner
    291: (0.075, 0.026, -0.037),   # left mouth corner
    61: (0.075, -0.026, -0.037),   # right mouth corner
    10: (0.075, 0.000, 0.095),     # forehead, top of the face oval
}
FACE_INDICES: tuple[int, ...] = tuple(FACE_MODEL)
# Left-right counterparts: in a mirrored image Face Mesh calls the real right eye 'left'.
_SYMMETRIC = {263: 33, 33: 263, 362: 133, 133: 362, 291: 61, 61: 291}
MIRRORED_INDICES: tuple[int, ...] = tuple(_SYMMETRIC.get(i, i) for i in FACE_INDICES)
MODEL_POINTS = np.array([FACE_MODEL[i] for i in FACE_INDICES], dtype=np.float64)

# Columns: the neutral head axes x, y, z in the camera optical frame, on the optical axis.
R_CN = np.array([[0.0, 1.0, 0.0],
                 [0.0, 0.0, -1.0],
                 [-1.0, 0.0, 0.0]])


def neutral_frame(position_c: np.ndarray) -> np.ndarray:
    """R_CN for a head at `position_c` (camera optical frame) looking into the lens."""
    t = np.asarray(position_c, dtype=np.float64).reshape(3)
    norm = float(np.linalg.norm(t))
    if norm < 1e-9:
        return R_CN.copy()
    x = -t / norm
    y = np.cross(np.array([0.0, -1.0, 0.0]), x)
    if np.linalg.norm(y) < 1e-6:    # straight above or below the camera: no 'up' left
        return R_CN.copy()
    y /= np.linalg.norm(y)
    return np.column_stack([x, y, np.cross(x, y)])


@dataclass
class HeadPose:
    """One solved head pose."""

    yaw: float                  # rad, + turns to the operator's left
    pitch: float                # rad, + nods down
    roll: float                 # rad
    quaternion: tuple[float, float, float, float]   # x, y, z, w of R_NH
    position: tuple[float, float, float]            # head centre in C (m)
    rvec: np.ndarray            # solvePnP's rotation (model H to C), for drawing
    tvec: np.ndarray
    camera_matrix: np.ndarray
    reprojection_error_px: float


def camera_matrix(width: int, height: int, focal_px: float = 0.0) -> np.ndarray:
    """Pinhole intrinsics; without a calibration the focal length is the image width."""
    f = focal_px if focal_px > 0.0 else float(width)
    return np.array([[f, 0.0, width / 2.0], [0.0, f, height / 2.0], [0.0, 0.0, 1.0]])


def euler_to_matrix(yaw: float, pitch: float, roll: float) -> np.ndarray:
    """R = Rz(yaw) Ry(pitch) Rx(roll) (REP 103 roll-pitch-yaw about fixed axes)."""
    cy, sy = math.cos(yaw), math.sin(yaw)
    cp, sp = math.cos(pitch), math.sin(pitch)
    cr, sr = math.cos(roll), math.sin(roll)
    rz = np.array([[cy, -sy, 0.0], [sy, cy, 0.0], [0.0, 0.0, 1.0]])
    ry = np.array([[cp, 0.0, sp], [0.0, 1.0, 0.0], [-sp, 0.0, cp]])
    rx = np.array([[1.0, 0.0, 0.0], [0.0, cr, -sr], [0.0, sr, cr]])
    return rz @ ry @ rx


def matrix_to_euler(r: np.ndarray) -> tuple[float, float, float]:
    """Inverse of euler_to_matrix: (yaw, pitch, roll) in rad."""
    pitch = math.asin(max(-1.0, min(1.0, -r[2, 0])))
    yaw = math.atan2(r[1, 0], r[0, 0])
    roll = math.atan2(r[2, 1], r[2, 2])
    return yaw, pitch, roll


def matrix_to_quaternion(r: np.ndarray) -> tuple[float, float, float, float]:
    """Return the unit quaternion (x, y, z, w) of a rotation matrix, w >= 0."""
    q = np.empty(4)
    tr = np.trace(r)
    if tr > 0.0:
        s = math.sqrt(tr + 1.0) * 2.0
        q[:] = [(r[2, 1] - r[1, 2]) / s, (r[0, 2] - r[2, 0]) / s,
                (r[1, 0] - r[0, 1]) / s, 0.25 * s]
    else:
        i = int(np.argmax(np.diag(r)))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = math.sqrt(1.0 + r[i, i] - r[j, j] - r[k, k]) * 2.0
        q[i] = 0.25 * s
        q[j] = (r[j, i] + r[i, j]) / s
        q[k] = (r[k, i] + r[i, k]) / s
        q[3] = (r[k, j] - r[j, k]) / s
    if q[3] < 0.0:
        q = -q
    q /= np.linalg.norm(q)
    return float(q[0]), float(q[1]), float(q[2]), float(q[3])


def project_model(yaw: float, pitch: float, roll: float, position_c: np.ndarray,
                  k: np.ndarray) -> np.ndarray:
    """Image points (N, 2) of FACE_MODEL for a head at a pose; used by tests and checks.

    The angles are relative to looking into the lens from `position_c` (neutral_frame).
    """
    r_ch = neutral_frame(position_c) @ euler_to_matrix(yaw, pitch, roll)
    pts_c = MODEL_POINTS @ r_ch.T + np.asarray(position_c, dtype=np.float64)
    uvw = pts_c @ k.T
    return uvw[:, :2] / uvw[:, 2:3]


def solve_head_pose(image_points: np.ndarray, k: np.ndarray) -> HeadPose | None:
    """Solve the head pose from the image points of FACE_INDICES (N, 2) in pixels.

    The points must be in the camera's own (unmirrored) geometry. Returns None when the
    solver fails or the result is implausible (behind the camera, non-finite).
    """
    pts = np.ascontiguousarray(image_points, dtype=np.float64).reshape(-1, 1, 2)
    if pts.shape[0] != MODEL_POINTS.shape[0] or not np.all(np.isfinite(pts)):
        return None
    dist = np.zeros(4)
    # SQPnP is global (no initial guess needed); a Levenberg-Marquardt pass refines it.
    ok, rvec, tvec = cv2.solvePnP(MODEL_POINTS, pts, k, dist, flags=cv2.SOLVEPNP_SQPNP)
    if not ok:
        return None
    rvec, tvec = cv2.solvePnPRefineLM(MODEL_POINTS, pts, k, dist, rvec, tvec)
    if not (np.all(np.isfinite(rvec)) and np.all(np.isfinite(tvec))) or tvec[2, 0] <= 0.0:
        return None
    r_ch, _ = cv2.Rodrigues(rvec)
    r_nh = neutral_frame(tvec).T @ r_ch
    yaw, pitch, roll = matrix_to_euler(r_nh)
    projected, _ = cv2.projectPoints(MODEL_POINTS, rvec, tvec, k, dist)
    err = float(np.sqrt(np.mean(np.sum((projected - pts) ** 2, axis=2))))
    return HeadPose(yaw=yaw, pitch=pitch, roll=roll, quaternion=matrix_to_quaternion(r_nh),
                    position=(float(tvec[0, 0]), float(tvec[1, 0]), float(tvec[2, 0])),
                    rvec=rvec, tvec=tvec, camera_matrix=k, reprojection_error_px=err)


def head_pose_from_face(face_px: np.ndarray, width: int, height: int, mirrored: bool,
                        focal_px: float = 0.0) -> HeadPose | None:
    """Head pose from all Face Mesh landmarks in pixels of the processed image.

    When the processed image was mirrored, the points are mirrored back first so that
    the pose is the camera's (a mirror would flip the sign of yaw and roll), and left and
    right landmarks trade places: what Face Mesh saw as the left eye in the mirrored
    image is the operator's right eye.
    """
    face = np.asarray(face_px, dtype=np.float64)
    if mirrored:
        pts = face[list(MIRRORED_INDICES), :2].copy()
        pts[:, 0] = width - pts[:, 0]
    else:
        pts = face[list(FACE_INDICES), :2].copy()
    return solve_head_pose(pts, camera_matrix(width, height, focal_px))
