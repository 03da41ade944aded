# SPDX-License-Identifier: Apache-2.0
"""The simulator's speed in a --rate run: as fast as asked, but no faster than the chain.

On simulated time the chain's processing delays count R times: at speed 5 a node held
back 100 ms by a busy CPU answers half a simulated second late, past the operator-input
and stale-command timeouts (0.5 s), and the run is no longer the same run. The bridge
measures exactly that delay, in simulated seconds, for every command it sends (input
stamp to MAVLink send, ~/command_latency). `LagPacer` lowers the speed as soon as it
exceeds `max_lag` (multiplicatively, at most once per `period` of wall time) and raises
it back towards the target while it stays below half of it (additively, slowly: 2 % of
the target per period, so a speed that just fits is held rather than overshot). A
machine with the CPU for R times real time runs at R, a loaded one at what it can
afford, with the same physics and the same reactions. ROS-free.
"""
from __future__ import annotations


class LagPacer:
    """Speed = the target while the chain keeps up; lower while its latency exceeds max_lag."""

    def __init__(self, target: float, max_lag: float, *, floor: float = 0.25,
                 decrease: float = 0.6, increase: float = 0.02, period: float = 0.2) -> None:
        self.target = target
        self.max_lag = max_lag
        self.floor = min(floor, target)
        self.decrease = decrease
        self.increase = increase
        self.period = period
        self.speed = target
        self.lowest = target
        self.slowdowns = 0
        self._window_start: float | None = None
        self._worst = 0.0
        self._last_decrease = -1e9

    def sample(self, latency: float, wall: float) -> float | None:
        """Take one latency (simulated s) at a wall time (s); return a new speed, or None."""
        if self._window_start is None:
            self._window_start = wall
        self._worst = max(self._worst, latency)
        if latency > self.max_lag and wall - self._last_decrease >= self.period:
            self._last_decrease = wall
            self._window_start, self._worst = wall, 0.0
            speed = max(self.floor, self.speed * self.decrease)
            return self._set(speed)
        if wall - self._window_start >= self.period:
            worst, self._window_start, self._worst = self._worst, wall, 0.0
            # Back up only while well within the bound (half of it): a speed that just
            # fits is not raised into the next lag.
            if worst <= 0.5 * self.max_lag and self.speed < self.target:
                return self._set(min(self.target, self.speed + self.increase * self.target))
        return None

    def _set(self, speed: float) -> float | None:
        if speed == self.speed:
            return None
        if speed < self.speed:
            self.slowdowns += 1
        self.speed = speed
        self.lowest = min(self.lowest, speed)
        return speed
