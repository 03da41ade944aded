# SPDX-License-Identifier: Apache-2.0
"""Angles and quaternions, REP 103: quaternions as (x, y, z, w), Z-Y-X Euler angles.

Plain `math` on scalars, so the results are the same bit for bit on every CPU (numpy's
vectorised kernels differ in the last bit between machines).
"""
from __future__ import annotations

from collections.abc import Sequence
import math

Quaternion = tuple[float, float, float, float]


def wrap_angle(angle: float) -> float:
    """Wrap an angle to [-pi, pi)."""
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


def quaternion_from_euler(roll: float, pitch: float, yaw: float) -> Quaternion:
    """Return (x, y, z, w) of Rz(yaw) Ry(pitch) Rx(roll)."""
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return (sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy,
            cr * cp * cy + sr * sp * sy)


def euler_from_quaternion(x: float, y: float, z: float, w: float
                          ) -> tuple[float, float, float]:
    """Return (roll, pitch, yaw) of a unit quaternion (x, y, z, w), Z-Y-X convention."""
    roll = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    pitch = math.asin(max(-1.0, min(1.0, 2.0 * (w * y - z * x))))
    yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return roll, pitch, yaw


def yaw_from_quaternion(x: float, y: float, z: float, w: float) -> float:
    """Return the yaw (rad) of a quaternion (x, y, z, w)."""
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def quaternion_multiply(q1: Sequence[float], q2: Sequence[float]) -> Quaternion:
    """Return the Hamilton product q1 * q2 of quaternions (x, y, z, w)."""
    x1, y1, z1, w1 = q1
    x2, y2, z2, w2 = q2
    return (w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
            w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
            w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
            w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2)


def unit_quaternion(q: Sequence[float], tol: float = 0.1) -> Quaternion | None:
    """Return q normalised, or None for a non-finite one or one far from unit length."""
    if len(q) != 4 or not all(math.isfinite(c) for c in q):
        return None
    norm = math.sqrt(sum(c * c for c in q))
    if abs(norm - 1.0) > tol:
        return None
    return (q[0] / norm, q[1] / norm, q[2] / norm, q[3] / norm)
