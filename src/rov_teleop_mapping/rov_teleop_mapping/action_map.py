# SPDX-License-Identifier: Apache-2.0
"""The operator-to-robot action map u = sat_U(G clip_A(a)) and its signal conditioning.

Operator actions a = (a_pitch, a_yaw, v_o, a_z, a_hand) and robot actions
u = (u_tilt, u_yaw, v_r, u_z, u_gripper) follow Padrao et al.; every component has a
[min, max] box. Nothing here knows about ROS.
"""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
import math

import numpy as np

OPERATOR_ACTIONS = ('a_pitch', 'a_yaw', 'v_o', 'a_z', 'a_hand')
ROBOT_ACTIONS = ('u_tilt', 'u_yaw', 'v_r', 'u_z', 'u_gripper')
DIM = 5
TILT, YAW, FORWARD, DEPTH, GRIPPER = range(DIM)

# Default boxes. Operator side: head angles in rad (pitch positive = looking up, yaw
# positive = turning left), stick deflections in [-1, 1], hand openness centred on 0.5.
DEFAULT_A_MIN = (-0.5, -0.6, -1.0, -1.0, -0.5)
DEFAULT_A_MAX = (0.5, 0.6, 1.0, 1.0, 0.5)
# Robot side: camera tilt rad (+-45 deg), yaw rate rad/s, forward m/s, vertical rate m/s
# (z up), normalised gripper speed.
DEFAULT_U_MIN = (-math.pi / 4, -0.6, -0.5, -0.3, -1.0)
DEFAULT_U_MAX = (math.pi / 4, 0.6, 0.5, 0.3, 1.0)


def intuitive_gain(a_min: Sequence[float], a_max: Sequence[float],
                   u_min: Sequence[float], u_max: Sequence[float]) -> np.ndarray:
    """Return the paper's intuitive map: diagonal, each operator box onto its robot box.

    In coordinates normalised by the box half-widths this is the identity, which is the
    form the optimal-map solver works in.
    """
    a_half = (np.asarray(a_max, float) - np.asarray(a_min, float)) / 2.0
    u_half = (np.asarray(u_max, float) - np.asarray(u_min, float)) / 2.0
    return np.diag(u_half / a_half)


def check_box(lo: Sequence[float], hi: Sequence[float], lo_name: str = 'min',
              hi_name: str = 'max') -> str | None:
    """Return why (lo, hi) is not a valid 5-D box, or None when it is.

    The names are those the caller knows the bounds by (the node's parameter names), so
    that the reason points at what to fix.
    """
    if len(lo) != DIM or len(hi) != DIM:
        return (f'{lo_name} and {hi_name} need {DIM} values each, got {len(lo)} and '
                f'{len(hi)}')
    for i, (low, high) in enumerate(zip(lo, hi, strict=True)):
        if not (math.isfinite(low) and math.isfinite(high)):
            return f'{lo_name}[{i}] and {hi_name}[{i}] must be finite, got {low}, {high}'
        if not low < high:
            return f'{lo_name}[{i}] = {low:g} must be below {hi_name}[{i}] = {high:g}'
    return None


def check_gain(values: Sequence[float]) -> str | None:
    """Return why a row-major G is not acceptable (25 finite doubles), or None."""
    if len(values) != DIM * DIM:
        return (f'gain (G) must hold {DIM}x{DIM} = {DIM * DIM} numbers (row-major), '
                f'not {len(values)}')
    if not all(math.isfinite(v) for v in values):
        return 'gain (G) must hold finite numbers only'
    return None


class LinearMap:
    """u = sat_U(G clip_A(a)): continuous, linear inside the box, memoryless."""

    def __init__(self, gain: np.ndarray | Sequence[float],
                 a_min: Sequence[float] = DEFAULT_A_MIN, a_max: Sequence[float] = DEFAULT_A_MAX,
                 u_min: Sequence[float] = DEFAULT_U_MIN,
                 u_max: Sequence[float] = DEFAULT_U_MAX) -> None:
        g = np.asarray(gain, dtype=float).reshape(-1)
        for reason in (check_gain(list(g)),
                       check_box(list(a_min), list(a_max), 'a_min', 'a_max'),
                       check_box(list(u_min), list(u_max), 'u_min', 'u_max')):
            if reason:
                raise ValueError(reason)
        self.gain = g.reshape(DIM, DIM)
        self.a_min = np.asarray(a_min, dtype=float)
        self.a_max = np.asarray(a_max, dtype=float)
        self.u_min = np.asarray(u_min, dtype=float)
        self.u_max = np.asarray(u_max, dtype=float)

    def apply(self, a: np.ndarray | Sequence[float]) -> np.ndarray:
        """Map an operator action to a robot action, both 5-vectors."""
        a = np.clip(np.asarray(a, dtype=float), self.a_min, self.a_max)
        return np.clip(self.gain @ a, self.u_min, self.u_max)

    def apply_row(self, row: int, a: np.ndarray) -> float:
        """One component of apply(), for callers that need only one channel."""
        a = np.clip(a, self.a_min, self.a_max)
        return float(np.clip(self.gain[row] @ a, self.u_min[row], self.u_max[row]))

    def preimage(self, u: np.ndarray | Sequence[float]) -> np.ndarray:
        """Return the least-squares a with G a = u (exact when G is invertible)."""
        return np.linalg.lstsq(self.gain, np.asarray(u, dtype=float), rcond=None)[0]

    def unreachable_corner(self, tol: float = 1e-9) -> np.ndarray | None:
        """Return a corner of U that no a in A reaches, or None when all of U is reachable.

        U is convex and so is its preimage, so checking the 32 corners suffices when G is
        invertible; a singular G cannot reach a 5-D box at all.
        """
        if abs(np.linalg.det(self.gain)) < 1e-12:
            return self.u_min.copy()
        for mask in range(2 ** DIM):
            corner = np.where([(mask >> i) & 1 for i in range(DIM)], self.u_max, self.u_min)
            a = np.linalg.solve(self.gain, corner)
            if np.any(a < self.a_min - tol) or np.any(a > self.a_max + tol):
                return corner
        return None


def dead_band(x: float, width: float, lo: float, hi: float) -> float:
    """Continuous dead band that still reaches the box edges.

    Zero inside [-width, width]; outside it the remaining range is stretched so that lo
    and hi are still reached (Hauser's reachability survives the dead band).
    """
    if width <= 0.0:
        return x
    if x > width:
        return (x - width) * hi / (hi - width) if hi > width else 0.0
    if x < -width:
        return (x + width) * lo / (lo + width) if lo < -width else 0.0
    return 0.0


@dataclass
class ChannelFilter:
    """First-order low-pass (time constant tau, s) followed by a rate limit (units/s).

    Both stages are non-expansive, so a bounded change of the input history gives at most
    the same bounded change of the output (continuity through the filter).
    """

    tau: float
    rate_limit: float
    value: float = 0.0
    _smoothed: float = 0.0

    def reset(self, value: float) -> None:
        self.value = value
        self._smoothed = value

    def step(self, target: float, dt: float) -> float:
        if dt <= 0.0:
            return self.value
        alpha = 1.0 - math.exp(-dt / self.tau)
        self._smoothed += alpha * (target - self._smoothed)
        max_step = self.rate_limit * dt
        self.value += min(max(self._smoothed - self.value, -max_step), max_step)
        return self.value
