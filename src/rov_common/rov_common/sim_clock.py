# SPDX-License-Identifier: Apache-2.0
"""Seconds of a node's ROS clock, and wall-clock waits measured in them.

Under `use_sim_time` a node's clock follows `/clock` (the simulator's, in a `--rate R`
run: R simulated seconds per wall second). A thread that schedules its own work on that
clock (the bridge's control loop and heartbeat, the player's pacing) cannot sleep a
simulated interval on the wall clock: at R = 5 a 33 ms period would last 165 ms of
simulated time. `ClockPace` estimates the clock's rate against the wall clock and turns a
simulated interval into a wall wait, never longer than `max_wait`, so a wrong estimate (a
paused or restarted clock) costs one short extra wake-up, never a late deadline: the
caller re-reads the clock after every wait, as a scheduling loop does anyway.

ROS-free: the clock is anything with `now().nanoseconds` (rclpy's Clock).
"""
from __future__ import annotations

import threading
import time

# Wall seconds over which the rate is measured: long enough to average out the clock's
# steps (one physics step, 10 ms simulated), short enough to follow a change of speed.
RATE_WINDOW = 0.25


class ClockPace:
    """The seconds of a ROS clock, and waits for a number of them."""

    def __init__(self, clock, max_wait: float = 0.02) -> None:
        self.clock = clock
        self.max_wait = max_wait
        self.rate = 1.0  # clock seconds per wall second, measured
        self._lock = threading.Lock()
        self._ref: tuple[float, float] | None = None  # (wall, clock) at the window start

    def now(self) -> float:
        """Return the clock's time in seconds (0.0 while a sim clock has not started)."""
        seconds = self.clock.now().nanoseconds * 1e-9
        wall = time.monotonic()
        with self._lock:
            ref = self._ref
            if ref is None or seconds <= 0.0 or seconds < ref[1]:
                self._ref = (wall, seconds)  # first reading, or the clock went back
            elif wall - ref[0] >= RATE_WINDOW:
                if seconds > ref[1]:
                    self.rate = (seconds - ref[1]) / (wall - ref[0])
                self._ref = (wall, seconds)
        return seconds

    def started(self) -> bool:
        """Whether the clock has a time yet (a sim clock is 0 until its first /clock)."""
        return self.clock.now().nanoseconds > 0

    def wall(self, seconds: float) -> float:
        """Return the wall seconds to wait for `seconds` of the clock, at most max_wait."""
        return max(0.0, min(seconds / max(self.rate, 1e-3), self.max_wait))

    def wait(self, event: threading.Event, seconds: float) -> bool:
        """Wait on `event` for about `seconds` of the clock (at most max_wait of wall)."""
        return event.wait(self.wall(seconds))
