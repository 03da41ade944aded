# SPDX-License-Identifier: Apache-2.0
"""The simulator's speed in a --rate run: as fast as asked, but no faster than the chain.

Two parts. `ClockGate` is the guarantee: simulated time never runs more than `lead`
ahead of what every watched part of the chain has shown it has caught up with, so a stall
anywhere stops the clock instead of firing a timeout. `LagPacer` is the economy: it lowers
the target speed while the chain lags, so the gate has less to hold.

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

from dataclasses import dataclass
import threading


@dataclass
class _Watch:
    time: float  # simulated s the part has shown it caught up with
    held_since: float | None = None  # wall s since which it holds the clock


class ClockGate:
    """Let simulated time advance only as far as the chain has demonstrably caught up.

    Each watched part of the chain reports the simulated time it has caught up with: the
    player the time up to which it sent everything due, the bridge the time of its last
    MANUAL_CONTROL at the vehicle, the chain as a whole the arrival of a new command
    latency (a new input reached MAVLink), the simulator's own executor the clock it has
    heard (in a composed run, one executor for every node: what they all heard). The
    simulator may step to `t` only while `t`
    is within `lead` of every active watch. The lead is well below the chain's smallest
    timeout (0.5 s of operator input), so however long a part stalls, its consumers see
    at most `lead` of simulated time without it: the timeout never fires on a stall.

    No deadlock: a watch counts from its first report (start-up, the chain before the
    session), `end()` removes it (the session's end), and one that holds the clock for
    `max_hold` s of wall time without a report is dropped until it reports progress again
    (a part that is gone, not stalled: a killed player, a bridge respawning; the timeouts
    then fire as they would at rate 1). `follows` ties a watch to another: it counts only while
    that one does (the chain's new commands only while the player plays). Thread-safe:
    reports come from ROS callbacks, `allow()` from the simulation thread. ROS-free.
    """

    def __init__(self, lead: float, max_hold: float = 1.0,
                 follows: dict[str, str] | None = None) -> None:
        if lead <= 0 or max_hold <= 0:
            raise ValueError(f'lead ({lead}) and max_hold ({max_hold}) must be > 0')
        self.lead = lead
        self.max_hold = max_hold
        self.follows = dict(follows or {})
        self._watches: dict[str, _Watch] = {}
        self._gone: dict[str, float] = {}  # dropped watch -> its time then
        self._lock = threading.Lock()
        self._held_since: float | None = None
        self.holds = 0  # times the clock was held
        self.held_wall = 0.0  # wall s it was held in all
        self.longest_hold = 0.0  # wall s
        self.dropped: dict[str, int] = {}  # watch -> times it was dropped after max_hold
        self.binding: dict[str, int] = {}  # watch -> holds it caused

    def report(self, name: str, sim_time: float) -> None:
        """Take a part's progress: it has caught up with `sim_time` (simulated s)."""
        with self._lock:
            leader = self.follows.get(name)
            if leader is not None and leader not in self._watches:
                return
            if name in self._gone:
                if sim_time <= self._gone[name]:
                    return  # dropped, and still no news
                del self._gone[name]
            watch = self._watches.get(name)
            if watch is None:
                self._watches[name] = _Watch(sim_time)
            elif sim_time > watch.time:
                watch.time, watch.held_since = sim_time, None

    def end(self, name: str) -> None:
        """Stop watching a part (it ended: nothing to wait for), and those that follow it."""
        with self._lock:
            self._watches.pop(name, None)
            self._drop_followers(name)

    def active(self) -> list[str]:
        with self._lock:
            return sorted(self._watches)

    def allow(self, sim_time: float, wall: float) -> bool:
        """Tell whether the simulator may step to `sim_time` now (wall: monotonic s)."""
        with self._lock:
            held = False
            for name, watch in list(self._watches.items()):
                if sim_time <= watch.time + self.lead + 1e-9:
                    watch.held_since = None
                    continue
                if watch.held_since is None:
                    watch.held_since = wall
                    self.binding[name] = self.binding.get(name, 0) + 1
                elif wall - watch.held_since > self.max_hold:
                    del self._watches[name]  # gone, not stalled
                    self._gone[name] = watch.time
                    self.dropped[name] = self.dropped.get(name, 0) + 1
                    self._drop_followers(name)
                    continue
                held = True
            if held and self._held_since is None:
                self._held_since = wall
                self.holds += 1
            elif not held and self._held_since is not None:
                took = wall - self._held_since
                self.held_wall += took
                self.longest_hold = max(self.longest_hold, took)
                self._held_since = None
            return not held

    def _drop_followers(self, name: str) -> None:
        """Stop watching the parts that follow `name` (with the lock held)."""
        for follower, leader in self.follows.items():
            if leader == name:
                self._watches.pop(follower, None)

    def text(self) -> str:
        """One line for the log: how often, how long and by which part it held the clock."""
        by = ', '.join(f'{name} {count}' for name, count in sorted(self.binding.items()))
        dropped = ', '.join(f'{name} {count}' for name, count in sorted(self.dropped.items()))
        return (f'clock held {self.holds} times ({by or "none"}), {self.held_wall:.2f} s of '
                f'wall time in all, {self.longest_hold * 1e3:.0f} ms at the longest; '
                f'dropped after {self.max_hold:g} s: {dropped or "none"}')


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
