# SPDX-License-Identifier: Apache-2.0
"""The Newton gripper (a PWM-driven motor with end stops) and the camera tilt servo.

The Newton is not a position servo: the PWM sets the motor's speed and direction,
1500 us stops it, and it stalls at its end stops or on an object held in its jaws.
"""
from __future__ import annotations

from dataclasses import dataclass
import math

PWM_NEUTRAL = 1500
PWM_MIN = 1100
PWM_MAX = 1900


@dataclass(frozen=True)
class GripperParams:
    stroke_time: float = 2.0       # s, closed to open at full PWM
    deadband_us: float = 25.0      # us around 1500
    max_opening: float = 0.1       # m, jaw gap when fully open
    grab_pwm: int = 1900           # PWM that closes (ArduPilot GRIP_GRAB)
    release_pwm: int = 1100        # PWM that opens (ArduPilot GRIP_RELEASE)


class NewtonGripper:
    """Jaw opening 0 (closed) .. 1 (open), driven by a motor PWM."""

    def __init__(self, params: GripperParams, opening: float = 1.0) -> None:
        self.params = params
        self.opening = min(1.0, max(0.0, opening))
        self.pwm = PWM_NEUTRAL
        self.stalled = False
        self.motion = 0.0  # last opening speed (1/s), + opens

    @property
    def closes_above_neutral(self) -> bool:
        return self.params.grab_pwm >= PWM_NEUTRAL

    @property
    def gap(self) -> float:
        """Jaw gap (m)."""
        return self.opening * self.params.max_opening

    def set_pwm(self, pwm: float) -> int:
        """Set the motor PWM, clamped to 1100..1900 (non-finite: stop); returns it."""
        if not math.isfinite(pwm):
            pwm = PWM_NEUTRAL
        self.pwm = int(round(min(PWM_MAX, max(PWM_MIN, pwm))))
        return self.pwm

    def speed(self) -> float:
        """Return the opening speed (stroke fraction per second) the PWM asks; + opens."""
        offset = self.pwm - PWM_NEUTRAL
        if abs(offset) <= self.params.deadband_us:
            return 0.0
        span = (PWM_MAX - PWM_NEUTRAL) - self.params.deadband_us
        magnitude = (abs(offset) - self.params.deadband_us) / span
        direction = 1.0 if offset > 0 else -1.0
        if self.closes_above_neutral:
            direction = -direction
        return direction * magnitude / self.params.stroke_time

    def step(self, dt: float, object_gap: float | None = None) -> None:
        """Move the jaws; object_gap (m) is the width of an object between them, if any.

        Closing stops where the jaws meet the object or the closed stop; opening stops at
        the open stop. A stalled motor (current limit) just holds.
        """
        rate = self.speed()
        lower = 0.0
        if object_gap is not None and self.gap + 1e-9 >= object_gap:
            # An object narrower than the gap sits between the jaws: they stop on it.
            lower = min(1.0, object_gap / self.params.max_opening)
        target = self.opening + rate * dt
        if rate < 0.0 and target <= lower:
            target, self.stalled = lower, True
        elif rate > 0.0 and target >= 1.0:
            target, self.stalled = 1.0, True
        else:
            self.stalled = False
        self.motion = (target - self.opening) / dt if dt > 0 else 0.0
        self.opening = target

    def closing_on(self, object_gap: float) -> bool:
        """Tell whether the jaws are squeezing an object of this width."""
        return (self.speed() < 0.0 or self.stalled) and \
            abs(self.gap - object_gap) < 1e-6 + 1e-3 * self.params.max_opening


@dataclass(frozen=True)
class TiltParams:
    limit_deg: float = 45.0
    rate_deg: float = 90.0


class CameraTilt:
    """Camera tilt servo: angle target clamped to +-limit, slewed at a limited rate."""

    def __init__(self, params: TiltParams) -> None:
        self.params = params
        self.angle_deg = 0.0
        self.target_deg = 0.0

    def set_target(self, pitch_deg: float) -> float:
        """Aim at pitch_deg (+ up), clamped to the range; returns the target used."""
        if not math.isfinite(pitch_deg):
            return self.target_deg
        limit = self.params.limit_deg
        self.target_deg = min(limit, max(-limit, pitch_deg))
        return self.target_deg

    def step(self, dt: float) -> None:
        max_move = self.params.rate_deg * dt
        error = self.target_deg - self.angle_deg
        self.angle_deg += max(-max_move, min(max_move, error))

    def pwm(self) -> int:
        """Servo PWM: 1100..1900 for -limit..+limit (1500 centred)."""
        limit = self.params.limit_deg
        return int(round(PWM_NEUTRAL + (PWM_MAX - PWM_NEUTRAL) * self.angle_deg / limit))
