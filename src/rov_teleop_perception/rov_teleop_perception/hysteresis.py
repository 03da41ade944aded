# SPDX-License-Identifier: Apache-2.0
"""Debouncing of the open/closed decision and smoothing of the openness value.

The gripper must not toggle on a flicker: the classifier's P(open) passes through two
thresholds (a dead band between them holds the state) and a switch needs the new evidence
to last a minimum number of consecutive frames and a minimum time. Times are the source
stamps (seconds), so a replayed bag debounces exactly as the live run did.

The network alone never flips the state against the hand's geometry: a frame where the
network says closed while the raw geometric openness is at least ``veto_threshold`` (0.7),
or says open while the openness is at most ``1 - veto_threshold``, is vetoed. A vetoed
frame is no evidence at all: like a frame in the dead band, it neither counts toward a
switch nor breaks a run of evidence, so the state holds (docs/gesture.md).
"""
from __future__ import annotations

from dataclasses import dataclass
import math

# Stamps have nanosecond resolution; float seconds differ from the intended value by less.
_STAMP_EPS = 1e-9


@dataclass(frozen=True)
class HysteresisConfig:
    open_threshold: float = 0.7  # P(open) at or above: evidence for open
    close_threshold: float = 0.3  # P(open) at or below: evidence for closed
    min_dwell_frames: int = 3  # consecutive frames of evidence needed to switch
    min_dwell_time: float = 0.0  # s the evidence must have lasted to switch
    forget_after: float = 0.5  # s without a hand after which the state is unknown again
    openness_veto: bool = True  # the geometry may veto the network's evidence
    veto_threshold: float = 0.7  # openness at or above it vetoes "closed" (<= 1 - it: "open")

    def validate(self) -> str | None:
        """Return why this configuration is unusable, or None."""
        for name in ('open_threshold', 'close_threshold', 'min_dwell_time', 'forget_after',
                     'veto_threshold'):
            if not math.isfinite(getattr(self, name)):
                return f'{name} must be finite'
        if not 0.0 <= self.close_threshold <= self.open_threshold <= 1.0:
            return (f'need 0 <= close_threshold ({self.close_threshold}) <= open_threshold '
                    f'({self.open_threshold}) <= 1')
        if self.min_dwell_frames < 1:
            return 'min_dwell_frames must be >= 1'
        if self.min_dwell_time < 0.0 or self.forget_after < 0.0:
            return 'min_dwell_time and forget_after must be >= 0'
        if not 0.5 <= self.veto_threshold <= 1.0:
            return f'veto_threshold must be in [0.5, 1], got {self.veto_threshold}'
        return None


class HandStateDebouncer:
    """Hysteresis on P(open) with minimum dwell; state None (unknown), True open, False closed.

    From the unknown state the first decision needs the same dwell as a switch, so that a
    hand that appears already flickering does not move the gripper either.
    """

    def __init__(self, config: HysteresisConfig | None = None) -> None:
        config = config or HysteresisConfig()
        reason = config.validate()
        if reason:
            raise ValueError(reason)
        self.config = config
        self.reset()

    def reset(self) -> None:
        self.state: bool | None = None
        self.vetoed = False  # the last frame's network evidence was vetoed
        self._candidate: bool | None = None
        self._candidate_frames = 0
        self._candidate_since = 0.0
        self._last_time: float | None = None

    def reconfigure(self, config: HysteresisConfig) -> None:
        """Adopt new thresholds and dwell; the current state is kept."""
        reason = config.validate()
        if reason:
            raise ValueError(reason)
        self.config = config

    def _evidence(self, p_open: float, openness: float | None) -> bool | None:
        c = self.config
        evidence = True if p_open >= c.open_threshold else (
            False if p_open <= c.close_threshold else None)
        self.vetoed = False
        if evidence is not None and c.openness_veto and openness is not None:
            against = openness >= c.veto_threshold if evidence is False \
                else openness <= 1.0 - c.veto_threshold
            if against:
                self.vetoed = True
                return None
        return evidence

    def update(self, p_open: float, t: float, openness: float | None = None) -> bool | None:
        """Feed one frame's P(open) (and raw openness) at source time t (s).

        Returns the debounced state. Without an openness no veto applies.
        """
        if not math.isfinite(p_open):
            raise ValueError(f'P(open) must be finite, got {p_open}')
        if openness is not None and not math.isfinite(openness):
            openness = None
        if self._last_time is not None and t < self._last_time:
            # Time went backwards (a bag looped): earlier evidence no longer means anything.
            self.reset()
        self._last_time = t
        evidence = self._evidence(p_open, openness)
        if evidence is None or evidence == self.state:
            # Inside the dead band, or confirming the state: no switch pending.
            if evidence == self.state:
                self._candidate = None
                self._candidate_frames = 0
            return self.state
        if evidence != self._candidate:
            self._candidate = evidence
            self._candidate_frames = 0
            self._candidate_since = t
        self._candidate_frames += 1
        if (self._candidate_frames >= self.config.min_dwell_frames
                and t - self._candidate_since >= self.config.min_dwell_time - _STAMP_EPS):
            self.state = evidence
            self._candidate = None
            self._candidate_frames = 0
        return self.state

    def no_hand(self, t: float) -> None:
        """No hand in this frame: pending evidence is dropped; the state lasts forget_after."""
        self._candidate = None
        self._candidate_frames = 0
        if self._last_time is None or t < self._last_time \
                or t - self._last_time > self.config.forget_after:
            self.reset()


@dataclass(frozen=True)
class HandState:
    """One frame's published values; p_open None means no hand."""

    p_open: float | None = None
    is_open: bool | None = None  # debounced; None: no hand or not decided yet
    openness: float | None = None  # smoothed, 0 fist .. 1 open
    vetoed: bool = False  # this frame's network evidence contradicted the geometry

    @property
    def seen(self) -> bool:
        return self.p_open is not None

    def named_values(self) -> tuple[list[str], list[float]]:
        """hand/state names and positions (docs/interfaces.md); both empty for no hand."""
        p_open = self.p_open
        if p_open is None:     # not seen
            return [], []
        names, values = [], []
        if self.is_open is not None:
            names.append('hand_open')
            values.append(1.0 if self.is_open else 0.0)
        names.append('hand_open_probability')
        values.append(float(p_open))
        if self.openness is not None:
            names.append('hand_openness')
            values.append(float(self.openness))
        return names, values


class HandStateTracker:
    """Debounced open/closed plus smoothed openness, frame by frame (ROS-free node core)."""

    def __init__(self, config: HysteresisConfig | None = None, tau: float = 0.15) -> None:
        self.debouncer = HandStateDebouncer(config)
        self.smoother = LowPass(tau)

    def hand(self, p_open: float, openness: float, t: float) -> HandState:
        """Take a hand seen at source time t (s) with P(open) and raw openness."""
        is_open = self.debouncer.update(p_open, t, openness)
        return HandState(p_open, is_open, self.smoother.update(openness, t),
                         self.debouncer.vetoed)

    def no_hand(self, t: float) -> HandState:
        """No (usable) hand at time t: the neutral state; smoothing starts afresh."""
        self.debouncer.no_hand(t)
        self.smoother.reset()
        return HandState()


class LowPass:
    """First-order low-pass with time constant tau (s) on irregular samples.

    y += (1 - exp(-dt / tau)) * (x - y): the response to a step reaches 63 % after tau
    seconds whatever the frame rate. tau = 0 passes the input through.
    """

    def __init__(self, tau: float = 0.15) -> None:
        if not (math.isfinite(tau) and tau >= 0.0):
            raise ValueError(f'tau must be finite and >= 0, got {tau}')
        self.tau = tau
        self.reset()

    def reset(self) -> None:
        self.value: float | None = None
        self._last_time: float | None = None

    def update(self, x: float, t: float) -> float:
        """Feed a sample at time t (s); returns the smoothed value."""
        if self.value is None or self._last_time is None or t < self._last_time:
            self.value = float(x)
        else:
            dt = t - self._last_time
            alpha = 1.0 if self.tau == 0.0 else 1.0 - math.exp(-dt / self.tau)
            self.value += alpha * (float(x) - self.value)
        self._last_time = t
        return self.value
