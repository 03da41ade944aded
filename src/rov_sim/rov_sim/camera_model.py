# SPDX-License-Identifier: Apache-2.0
"""The ROV camera as a pinhole: intrinsics, the tilt mount, and world-to-pixel projection.

Frames (REP 103 / REP 105):
- world: the simulator's odom frame, ENU (x east, y north, z up; depth = -z);
- body: base_link, FLU (x forward, y left, z up); the simulator turns it by yaw only;
- optical: camera_optical_frame, z forward, x right, y down. The camera sits on the tilt
  mount at `Mount` (body frame) and pitches about the body's y axis, tilt + up.

Pixel coordinates follow OpenCV and sensor_msgs/CameraInfo: the centre of the top-left
pixel is (0, 0), so a point projected through CameraInfo's K lands on the pixel the
renderer (render.py) draws it on.

Defaults are the Blue Robotics Low-Light HD USB camera's: 80 deg horizontal and 64 deg
vertical field of view in water (Blue Robotics' product page; docs/rov_sim.md), square
pixels, no distortion (the renderer draws an ideal pinhole).
"""
from __future__ import annotations

from dataclasses import dataclass
import math

import numpy as np

HFOV_DEG_DEFAULT = 80.0
WIDTH_DEFAULT = 640
HEIGHT_DEFAULT = 480
FRAME_ID = 'camera_optical_frame'
# Points closer than this along the optical axis are not drawn (m).
NEAR = 0.02


@dataclass(frozen=True)
class Intrinsics:
    """Pinhole intrinsics of one image size, in pixels."""

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float

    @classmethod
    def from_fov(cls, width: int, height: int, hfov_deg: float = HFOV_DEG_DEFAULT
                 ) -> Intrinsics:
        """Square pixels, principal point at the image centre, horizontal FOV given."""
        if width < 2 or height < 2:
            raise ValueError(f'image size {width}x{height} is too small')
        if not 1.0 <= hfov_deg <= 170.0:
            raise ValueError(f'horizontal field of view {hfov_deg} deg is outside 1..170')
        f = (width / 2.0) / math.tan(math.radians(hfov_deg) / 2.0)
        return cls(int(width), int(height), f, f, (width - 1) / 2.0, (height - 1) / 2.0)

    @property
    def vfov_deg(self) -> float:
        return math.degrees(2.0 * math.atan(self.height / 2.0 / self.fy))

    @property
    def hfov_deg(self) -> float:
        return math.degrees(2.0 * math.atan(self.width / 2.0 / self.fx))

    @property
    def k(self) -> list[float]:
        """Row-major 3x3 camera matrix, as CameraInfo.k."""
        return [self.fx, 0.0, self.cx, 0.0, self.fy, self.cy, 0.0, 0.0, 1.0]

    @property
    def p(self) -> list[float]:
        """Row-major 3x4 projection matrix (monocular: no translation), as CameraInfo.p."""
        return [self.fx, 0.0, self.cx, 0.0, 0.0, self.fy, self.cy, 0.0, 0.0, 0.0, 1.0, 0.0]

    def camera_info_fields(self) -> dict:
        """Everything a sensor_msgs/CameraInfo needs besides its header."""
        return {'width': self.width, 'height': self.height, 'distortion_model': 'plumb_bob',
                'd': [0.0] * 5, 'k': self.k,
                'r': [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0], 'p': self.p}

    def matrix(self) -> np.ndarray:
        return np.array(self.k, dtype=np.float64).reshape(3, 3)


@dataclass(frozen=True)
class Mount:
    """Where the camera sits on the vehicle, body frame (FLU, m from the vehicle centre).

    A BlueROV2's camera sits behind the front dome of the main enclosure, on the centre
    line, at about the height of the vehicle's centre: about 0.1 m ahead of it.
    """

    x: float = 0.10
    y: float = 0.0
    z: float = 0.0


@dataclass(frozen=True)
class CameraPose:
    """Camera centre in the world (ENU, m) and the rotation world -> optical frame."""

    position: np.ndarray   # (3,)
    rotation: np.ndarray   # (3, 3): p_optical = rotation @ (p_world - position)

    @property
    def depth(self) -> float:
        return -float(self.position[2])

    def to_optical(self, points_world: np.ndarray) -> np.ndarray:
        """Return Nx3 world points in the optical frame."""
        pts = np.asarray(points_world, dtype=np.float64).reshape(-1, 3)
        return (pts - self.position) @ self.rotation.T

    def ray_world(self, ray_optical: np.ndarray) -> np.ndarray:
        """Return directions given in the optical frame (..., 3) in the world frame."""
        return ray_optical @ self.rotation


def body_to_optical(tilt_rad: float) -> np.ndarray:
    """Rotation body (FLU) -> optical for a camera tilted by `tilt_rad` (+ up)."""
    c, s = math.cos(tilt_rad), math.sin(tilt_rad)
    forward = (c, 0.0, s)
    right = (0.0, -1.0, 0.0)
    down = (s, 0.0, -c)
    return np.array([right, down, forward])


def world_to_body(yaw: float) -> np.ndarray:
    """Rotation world (ENU) -> body (FLU) for a vehicle at `yaw` (no roll or pitch)."""
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])


def camera_pose(x: float, y: float, depth: float, yaw: float, tilt_rad: float,
                mount: Mount = Mount()) -> CameraPose:
    """Return the camera's pose for a vehicle at (x, y, depth, yaw) with the mount tilted."""
    w2b = world_to_body(yaw)
    centre = np.array([x, y, -depth]) + w2b.T @ np.array([mount.x, mount.y, mount.z])
    return CameraPose(centre, body_to_optical(tilt_rad) @ w2b)


def body_points_to_world(points_body: np.ndarray, x: float, y: float, depth: float,
                         yaw: float) -> np.ndarray:
    """Return Nx3 body-frame points (FLU, m) in the world frame (ENU)."""
    pts = np.asarray(points_body, dtype=np.float64).reshape(-1, 3)
    return pts @ world_to_body(yaw) + np.array([x, y, -depth])


def project(intrinsics: Intrinsics, pose: CameraPose, points_world: np.ndarray
            ) -> tuple[np.ndarray, np.ndarray]:
    """Project Nx3 world points: returns (Nx2 pixel coordinates, N optical depths z).

    Points with z <= NEAR are behind or at the camera; their pixels are NaN.
    """
    opt = pose.to_optical(points_world)
    z = opt[:, 2]
    with np.errstate(divide='ignore', invalid='ignore'):
        u = intrinsics.fx * opt[:, 0] / z + intrinsics.cx
        v = intrinsics.fy * opt[:, 1] / z + intrinsics.cy
    uv = np.stack([u, v], axis=1)
    uv[z <= NEAR] = np.nan
    return uv, z


def project_with_camera_info(k: list[float], pose: CameraPose, point_world) -> tuple[float,
                                                                                      float]:
    """Project one world point with a CameraInfo's K (row-major 3x3): pixel (u, v)."""
    opt = pose.to_optical(np.asarray(point_world))[0]
    homog = np.asarray(k, dtype=np.float64).reshape(3, 3) @ opt
    return float(homog[0] / homog[2]), float(homog[1] / homog[2])


__all__ = ['CameraPose', 'FRAME_ID', 'HFOV_DEG_DEFAULT', 'Intrinsics', 'Mount', 'NEAR',
           'body_points_to_world', 'body_to_optical', 'camera_pose', 'project',
           'project_with_camera_info', 'world_to_body']
