# SPDX-License-Identifier: Apache-2.0
"""The paper's kinematic vehicle with first-order response, plus sway and a sea floor.

x_dot = u cos(yaw) - v sin(yaw), y_dot = u sin(yaw) + v cos(yaw), yaw_dot = r and
depth_dot = w, where the body speeds (u surge, v sway, r yaw rate, w heave) follow their
commands through first-order lags. World frame ENU (x east, y north, yaw counter-clockwise
from east), body frame FLU (v positive to the left); depth is positive down.
"""
from __future__ import annotations

from dataclasses import dataclass, replace
import math

from rov_common.angles import wrap_angle


@dataclass(frozen=True)
class KinematicParams:
    """Speed limits, time constants and the water column."""

    max_forward_speed: float = 0.95
    max_lateral_speed: float = 0.7
    max_vertical_speed: float = 0.67
    max_yaw_rate: float = 1.41
    tau_linear: float = 0.5
    tau_vertical: float = 0.5
    tau_yaw: float = 0.3
    sea_floor_depth: float = 10.0
    floor_clearance: float = 0.2

    @property
    def max_depth(self) -> float:
        return max(0.0, self.sea_floor_depth - self.floor_clearance)


@dataclass(frozen=True)
class BodyCommand:
    """Commanded body speeds: surge, sway (left +), heave (down +) in m/s, yaw rate (CCW +)."""

    u: float = 0.0
    v: float = 0.0
    w: float = 0.0
    r: float = 0.0


@dataclass(frozen=True)
class BodyState:
    """Pose (ENU, depth down) and body speeds."""

    x: float = 0.0
    y: float = 0.0
    depth: float = 0.0
    yaw: float = 0.0
    u: float = 0.0
    v: float = 0.0
    w: float = 0.0
    r: float = 0.0

    @property
    def world_velocity(self) -> tuple[float, float]:
        """East and north speed (m/s)."""
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        return self.u * c - self.v * s, self.u * s + self.v * c


def _clamp(value: float, limit: float) -> float:
    return max(-limit, min(limit, value))


def _lag(current: float, target: float, tau: float, dt: float) -> tuple[float, float]:
    """Exact first-order step with the command held: (value at the end, mean over dt)."""
    decay = math.exp(-dt / tau)
    end = target + (current - target) * decay
    mean = target + (current - target) * tau * (1.0 - decay) / dt
    return end, mean


def saturate(cmd: BodyCommand, p: KinematicParams) -> BodyCommand:
    """Clamp a command to the vehicle's limits; non-finite components become 0."""
    def finite(value: float) -> float:
        return value if math.isfinite(value) else 0.0
    return BodyCommand(u=_clamp(finite(cmd.u), p.max_forward_speed),
                       v=_clamp(finite(cmd.v), p.max_lateral_speed),
                       w=_clamp(finite(cmd.w), p.max_vertical_speed),
                       r=_clamp(finite(cmd.r), p.max_yaw_rate))


def step(state: BodyState, cmd: BodyCommand, dt: float, p: KinematicParams) -> BodyState:
    """Advance the vehicle by dt seconds with the command held over the step.

    The speeds relax towards the command (exact first-order step), and the pose moves
    along the arc of the speeds' exact means over the step: a straight run and the depth
    match the closed form, and a steady turn is a circle of radius u/r with no drift.
    """
    if dt <= 0.0:
        return state
    cmd = saturate(cmd, p)
    u, u_mean = _lag(state.u, cmd.u, p.tau_linear, dt)
    v, v_mean = _lag(state.v, cmd.v, p.tau_linear, dt)
    w, w_mean = _lag(state.w, cmd.w, p.tau_vertical, dt)
    r, r_mean = _lag(state.r, cmd.r, p.tau_yaw, dt)
    yaw0 = state.yaw
    dyaw = r_mean * dt
    if abs(dyaw) < 1e-9:
        c, s = math.cos(yaw0), math.sin(yaw0)
        dx = (u_mean * c - v_mean * s) * dt
        dy = (u_mean * s + v_mean * c) * dt
    else:
        # Integral of the mean body velocity rotated by yaw0 + r_mean t over [0, dt].
        yaw1 = yaw0 + dyaw
        sin_d = math.sin(yaw1) - math.sin(yaw0)
        cos_d = math.cos(yaw1) - math.cos(yaw0)
        dx = (u_mean * sin_d + v_mean * cos_d) / r_mean
        dy = (-u_mean * cos_d + v_mean * sin_d) / r_mean
    depth = state.depth + w_mean * dt
    if depth <= 0.0:
        depth = 0.0
        w = max(w, 0.0)  # the surface stops an ascent
    elif depth >= p.max_depth:
        depth = p.max_depth
        w = min(w, 0.0)  # the floor stops a descent
    return replace(state, x=state.x + dx, y=state.y + dy, depth=depth,
                   yaw=wrap_angle(yaw0 + dyaw), u=u, v=v, w=w, r=r)
