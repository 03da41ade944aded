# SPDX-License-Identifier: Apache-2.0
"""Feeling the grasp: grasp events inferred from the gripper command and the jaw (ROS-free).

The Newton gripper is a motor with end stops, not a servo with a sensor: the PWM sets
its speed and direction and it stalls at a current limit, on an object or at its ends.
It reports no force and no position. What a real vehicle offers is the command (what
the bridge sends, `cmd_gripper`, and the servo output the vehicle reports,
SERVO_OUTPUT_RAW, which the bridge republishes in `joint_states`) and, only where a jaw
sensor is fitted or a simulator says it, the jaw opening. So:

- With a jaw opening (measured): a jaw that stops moving before its closed end while
  the close command is still on has closed on an object (`grasp`); one that reaches the
  closed end has closed on nothing (`closed_empty`). A held object is `released` when
  the jaw opens under an open command, and has `slipped` when the jaw moves away from
  where it stopped on the object without one (it closes further: the object slid out).
- Without one (estimated): the jaw is dead-reckoned from the command and the stroke
  time. That cannot tell an object from the closed end, so a close command held for as
  long as the jaws can need to close gives `closed` (whether on an object is unknown),
  and an open command after it gives `release`. No slip can be seen.

`RumblePlayer` turns each event into a short pulse pattern of rumble intensities (0..1)
for the operator's gamepad.
"""
from __future__ import annotations

from collections import deque
from dataclasses import dataclass
import math

EVENT_KINDS = ('grasp', 'closed_empty', 'slip', 'release', 'closed')
# What the pilot feels: (intensity 0..1, seconds) steps, then the rumble stops. Distinct
# rhythms, so the kind can be told by feel alone: one firm pulse for a grasp, three
# quick ones for a slip, a soft fading one for a release, two light taps for nothing
# in the jaws.
PATTERNS: dict[str, tuple[tuple[float, float], ...]] = {
    'grasp': ((1.0, 0.3),),
    'closed': ((0.7, 0.3),),
    'closed_empty': ((0.4, 0.1), (0.0, 0.1), (0.4, 0.1)),
    'slip': ((0.9, 0.1), (0.0, 0.1), (0.9, 0.1), (0.0, 0.1), (0.9, 0.1)),
    'release': ((0.5, 0.2), (0.25, 0.2)),
}


@dataclass(frozen=True)
class GraspConfig:
    """How the gripper moves and what counts as stopped, closed and slipped."""

    stroke_time: float = 2.0      # s, closed to fully open at full command
    dead_band: float = 0.05       # |command| below this: the motor stands
    closed_end: float = 0.05      # jaw opening at or below this is the closed end stop
    stall_time: float = 0.3       # s the jaw must stand still, closing, to be 'stopped'
    # Standing still: over stall_time the jaw closed less than this share of what the
    # command would close it by (so a slow close is not taken for a stop).
    stall_fraction: float = 0.25
    slip_motion: float = 0.05     # a held jaw that moves this far has let go
    jaw_timeout: float = 1.0      # s without a jaw sample: estimate instead

    def problem(self) -> str | None:
        """Return what is wrong with the values, or None."""
        for name in ('stroke_time', 'stall_time', 'jaw_timeout', 'slip_motion'):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                return f'{name}={value} must be a positive number'
        if not 0.0 < self.stall_fraction < 1.0:
            return f'stall_fraction={self.stall_fraction} must be in (0, 1)'
        if not 0.0 <= self.dead_band < 1.0:
            return f'dead_band={self.dead_band} must be in [0, 1)'
        if not 0.0 <= self.closed_end < 1.0:
            return f'closed_end={self.closed_end} must be in [0, 1)'
        return None


@dataclass(frozen=True)
class GraspEvent:
    """One thing the operator should feel: its kind, when, and what was seen."""

    kind: str
    t: float
    opening: float
    text: str

    def message(self) -> str:
        """Return the event as grasp_feedback/events carries it: 'kind: what was seen'."""
        return f'{self.kind}: {self.text}'


class GraspDetector:
    """Infers grasp events from the gripper command and, where there is one, the jaw.

    Feed `command(t, velocity)` (normalised -1 close .. +1 open) and `jaw(t, opening)`
    (0 closed .. 1 open) as they arrive, and call `update(t)` regularly (a stall is the
    absence of motion, so time must pass); each returns the events it found.
    """

    def __init__(self, config: GraspConfig | None = None, opening: float = 1.0) -> None:
        self.config = config or GraspConfig()
        problem = self.config.problem()
        if problem:
            raise ValueError(problem)
        self.velocity = 0.0
        self.held: bool | None = False     # None: jaws closed, whether on something unknown
        self._estimate = min(1.0, max(0.0, opening))
        self._estimated_at: float | None = None
        self._jaw: float | None = None
        self._jaw_at = -math.inf
        self._samples: deque[tuple[float, float]] = deque()   # (t, opening) of the jaw
        self._closure_done = False         # this close command has had its event
        self._closing_since = math.inf     # when the close command began
        self._closing_from = math.nan      # the jaw opening then
        self._hold_opening = math.nan

    # ----- inputs ----------------------------------------------------------------------
    def command(self, t: float, velocity: float) -> list[GraspEvent]:
        """Take the gripper command (+ opens, - closes, 0 stops); returns events."""
        if not math.isfinite(velocity):
            raise ValueError(f'gripper command {velocity} is not a number')
        self._advance(t)
        was_closing = self.closing
        self.velocity = max(-1.0, min(1.0, velocity))
        if not self.closing:
            self._closure_done = False
        elif not was_closing:
            self._closing_since = t
            self._closing_from = self._jaw if self._jaw is not None else self._estimate
        return self.update(t)

    def jaw(self, t: float, opening: float) -> list[GraspEvent]:
        """Take a jaw opening (0 closed .. 1 open) from a sensor; returns events."""
        if not math.isfinite(opening):
            raise ValueError(f'jaw opening {opening} is not a number')
        opening = min(1.0, max(0.0, opening))
        self._advance(t)
        self._jaw, self._jaw_at = opening, t
        self._estimate, self._estimated_at = opening, t
        samples = self._samples
        samples.append((t, opening))
        # Keep one sample older than the stall window: the one the motion is judged from.
        while len(samples) > 2 and samples[1][0] <= t - self.config.stall_time:
            samples.popleft()
        return self.update(t)

    def _stalled(self, t: float, opening: float) -> bool:
        """Whether the jaw has stood (nearly) still over the last stall_time, closing."""
        c = self.config
        start = t - c.stall_time
        if self._closing_since > start or not self._samples or self._samples[0][0] > start:
            return False   # not closing for that long yet, or no sample that old
        then = next(o for ts, o in reversed(self._samples) if ts <= start)
        expected = abs(self.velocity) / c.stroke_time * c.stall_time
        return then - opening < c.stall_fraction * expected

    # ----- state -----------------------------------------------------------------------
    @property
    def closing(self) -> bool:
        return self.velocity < -self.config.dead_band

    @property
    def opening_command(self) -> bool:
        return self.velocity > self.config.dead_band

    def measured(self, t: float) -> bool:
        """Whether a jaw sample is fresh enough to judge by."""
        return t - self._jaw_at <= self.config.jaw_timeout

    def opening(self, t: float) -> float:
        """Return the jaw opening: measured where fresh, else dead-reckoned."""
        self._advance(t)
        return self._jaw if self.measured(t) and self._jaw is not None else self._estimate

    def _advance(self, t: float) -> None:
        """Dead-reckon the jaw from the command since the last step."""
        last = self._estimated_at
        self._estimated_at = t
        if last is None or t <= last or abs(self.velocity) <= self.config.dead_band:
            return
        rate = self.velocity / self.config.stroke_time
        self._estimate = min(1.0, max(0.0, self._estimate + rate * (t - last)))

    # ----- the events ------------------------------------------------------------------
    def update(self, t: float) -> list[GraspEvent]:
        """Look at the state at time t; returns the events that happened."""
        self._advance(t)
        if self.measured(t) and self._jaw is not None:
            return self._judge_measured(t, self._jaw)
        return self._judge_estimated(t)

    def _event(self, kind: str, t: float, opening: float, text: str) -> list[GraspEvent]:
        return [GraspEvent(kind, t, opening, text)]

    def _judge_measured(self, t: float, opening: float) -> list[GraspEvent]:
        c = self.config
        if self.held:
            moved = opening - self._hold_opening
            if moved > c.slip_motion:
                self.held = False
                if self.opening_command:
                    return self._event('release', t, opening,
                                       f'the jaw opened to {opening:.2f} under the open '
                                       'command')
                return self._event('slip', t, opening, f'the jaw opened from '
                                   f'{self._hold_opening:.2f} to {opening:.2f} without '
                                   'an open command')
            if moved < -c.slip_motion:
                self.held = False
                self._closure_done = True   # the jaws go on to the end: no second event
                return self._event('slip', t, opening, f'the jaw closed on from '
                                   f'{self._hold_opening:.2f} to {opening:.2f}: the '
                                   'object slid out')
            return []
        if self.held is None:   # closed while estimating; a sensor is back
            self.held = opening > c.closed_end
            self._hold_opening = opening
            return []
        # Standing still counts from when the close command began: jaws resting before it
        # have not stopped on anything yet, and jaws that never moved (a gripper that does
        # not answer) have not closed on anything either.
        # Judged at the newest sample's time, not now: a sensor that is merely late (a
        # starved process, a slow link) says nothing about the jaw, and read at `t` its
        # last reading would look like a jaw that has stopped.
        if not self.closing or self._closure_done or not self._stalled(self._jaw_at, opening):
            return []
        if not self._closing_from - opening >= c.slip_motion and opening > c.closed_end:
            return []
        self._closure_done = True
        if opening > c.closed_end:
            self.held = True
            self._hold_opening = opening
            return self._event('grasp', t, opening, f'the jaw stopped at {opening:.2f} '
                               'while closing')
        return self._event('closed_empty', t, opening, 'the jaw reached its closed end')

    def _judge_estimated(self, t: float) -> list[GraspEvent]:
        opening = self._estimate
        if self.held is not False and self.opening_command:
            self.held = False
            return self._event('release', t, opening, 'the open command after a closure '
                               '(jaw estimated from the command)')
        if self.held is False and self.closing and not self._closure_done and \
                opening <= 0.0:
            # The close command has run for as long as the jaws can take to close: they
            # have stopped, on something or at the end; nothing here says which.
            self.held = None
            self._closure_done = True
            return self._event('closed', t, opening, 'the close command ran for a full '
                               'stroke: the jaws have stopped (on an object or at the end: '
                               'not measured)')
        return []


class RumblePlayer:
    """Plays pulse patterns: say which intensity to send when (a newer event replaces)."""

    def __init__(self, patterns: dict[str, tuple[tuple[float, float], ...]] | None = None,
                 scale: float = 1.0) -> None:
        self.patterns = patterns or PATTERNS
        self.scale = scale
        self._steps: list[tuple[float, float]] = []   # (start time, intensity)
        self._sent: float | None = None

    def play(self, kind: str, t: float) -> None:
        """Start the pattern of an event kind at time t (replacing one that plays)."""
        steps, start = [], t
        for intensity, seconds in self.patterns[kind]:
            steps.append((start, min(1.0, max(0.0, intensity * self.scale))))
            start += seconds
        steps.append((start, 0.0))
        self._steps = steps
        self._sent = None

    @property
    def playing(self) -> bool:
        return bool(self._steps)

    def due(self, t: float) -> float | None:
        """Return the intensity to send now, or None where nothing changes.

        One step at a time, however late the call: a pattern is felt whole, with its
        pulses as long as written. A step sent late moves the rest of the pattern by as
        much (a stalled node once sent only the last of the steps it had missed, and a
        slip's three pulses became one).
        """
        if not self._steps or self._steps[0][0] > t:
            return None
        start, current = self._steps.pop(0)
        if t > start:
            self._steps = [(at + t - start, intensity) for at, intensity in self._steps]
        if current == self._sent:
            return None
        self._sent = current
        return current
