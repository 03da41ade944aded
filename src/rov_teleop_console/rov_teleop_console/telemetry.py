# SPDX-License-Identifier: Apache-2.0
"""What the console knows, with the age of every piece of it (ROS-free).

Values arrive in groups (one group per topic, e.g. 'depth' or 'vehicle'), each stamped
with the monotonic time it arrived. A snapshot gives every group its age and whether it
is stale, so the page can grey out what has stopped arriving: a frozen console must
never look like a healthy one. Append-only series (the vehicle's STATUSTEXT log, the
simulator's track, the actions and what the vehicle answered) are read incrementally by
each client from the sequence number it has seen.
"""
from __future__ import annotations

from collections import deque
from collections.abc import Callable, Mapping
from dataclasses import dataclass
import math
import threading
import time
from typing import Any

# How long each group may go without a message before it is stale (s). Streams at 10 Hz
# or more get 1 s; what is republished once a second gets 3 s.
DEFAULT_STALE_AFTER = 1.0
STALE_AFTER: dict[str, float] = {'link': 3.0, 'battery': 5.0, 'latency': 3.0, 'grasp': 3.0}
# State published on change (latched, rov_common.qos.LATCHED): an unchanged value is not
# old, so these are stale only while no publisher is there; the age still says how long
# the value has held.
LATCHED_GROUPS = frozenset({'engaged', 'vehicle', 'sim_grasped', 'sim_objects', 'failsafes',
                            'grasp_event'})


def json_safe(value: Any) -> Any:
    """Return value with non-finite floats as None (JSON has no NaN), recursively."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, Mapping):
        return {str(k): json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_safe(v) for v in value]
    return value


@dataclass
class Group:
    """The newest values of one source and when they arrived (monotonic s)."""

    values: dict[str, Any]
    received: float
    count: int = 1


class Series:
    """An append-only record kept to its newest `maxlen` entries, read by sequence number."""

    def __init__(self, maxlen: int) -> None:
        self._items: deque[tuple[int, Any]] = deque(maxlen=maxlen)
        self._next = 0

    @property
    def next_seq(self) -> int:
        return self._next

    def append(self, item: Any) -> int:
        seq = self._next
        self._items.append((seq, item))
        self._next += 1
        return seq

    def since(self, seq: int) -> tuple[list[Any], int, bool]:
        """Return (entries with sequence >= seq, the next sequence, whether some were lost).

        Lost: the reader asked for entries already dropped from the record (it was away
        long, or is new and the record has wrapped), so what it gets starts later.
        """
        if not self._items or seq >= self._next:
            return [], self._next, False
        first = self._items[0][0]
        lost = seq < first and seq > 0
        start = max(seq, first) - first
        items = [item for _, item in list(self._items)[start:]]
        return items, self._next, lost


class TelemetryModel:
    """The console's state: groups with ages, plus the log, track and action series.

    Written from the ROS thread, read from the server thread: one lock guards it all,
    and every method holds it only for a copy.
    """

    def __init__(self, clock: Callable[[], float] = time.monotonic,
                 wall_clock: Callable[[], float] = time.time,
                 stale_after: Mapping[str, float] | None = None,
                 log_length: int = 200, track_length: int = 3000,
                 track_step: float = 0.05) -> None:
        self._clock = clock
        self._wall = wall_clock
        self._stale_after = {**STALE_AFTER, **(stale_after or {})}
        self._groups: dict[str, Group] = {}
        self._alive: dict[str, bool] = {}
        self._lock = threading.Lock()
        self.version = 0
        self.log = Series(log_length)
        self.track = Series(track_length)
        self.actions = Series(50)
        self.events = Series(100)  # the vehicle's events (VehicleEvents), with their times
        self._track_step = track_step
        self._last_track: tuple[float, float] | None = None

    def stale_after(self, group: str) -> float:
        return self._stale_after.get(group, DEFAULT_STALE_AFTER)

    def set(self, group: str, values: Mapping[str, Any]) -> None:
        """Replace a group's values (a new message arrived)."""
        now = self._clock()
        with self._lock:
            old = self._groups.get(group)
            self._groups[group] = Group(dict(values), now, (old.count + 1) if old else 1)
            self.version += 1

    def set_alive(self, group: str, alive: bool) -> None:
        """Say whether a latched group's publisher is there (it is stale while not)."""
        with self._lock:
            if self._alive.get(group) != alive:
                self._alive[group] = alive
                self.version += 1

    def get(self, group: str) -> dict[str, Any] | None:
        with self._lock:
            found = self._groups.get(group)
            return dict(found.values) if found else None

    def add_log(self, severity: str, text: str, source: str = '',
                t: float | None = None) -> None:
        """Record one line of the vehicle's STATUSTEXT (or another event for the pilot).

        t: when it was said (wall clock, s); None: now. A line the console learns late
        (the history of vehicle/status_text) keeps its own time.
        """
        with self._lock:
            self.log.append({'t': self._wall() if t is None else t, 'severity': severity,
                             'text': text,
                             'source': source})
            self.version += 1

    def add_event(self, text: str, t: float | None = None) -> None:
        """Record one vehicle event (armed, mode, link, failsafe); t: wall s, None: now."""
        with self._lock:
            self.events.append({'t': self._wall() if t is None else t, 'text': text})
            self.version += 1

    def add_action(self, action: str, ok: bool, message: str) -> None:
        """Record an action the pilot took and what the vehicle (or node) answered."""
        with self._lock:
            self.actions.append({'t': self._wall(), 'action': action, 'ok': ok,
                                 'message': message})
            self.version += 1

    def add_track_point(self, x: float, y: float) -> bool:
        """Add the vehicle's position to the track where it moved more than track_step."""
        if not (math.isfinite(x) and math.isfinite(y)):
            return False
        with self._lock:
            last = self._last_track
            if last is not None and math.hypot(x - last[0], y - last[1]) < self._track_step:
                return False
            self._last_track = (x, y)
            self.track.append((round(x, 3), round(y, 3)))
            self.version += 1
            return True

    def snapshot(self) -> dict[str, Any]:
        """Return every group with its age (s) and staleness, JSON-safe."""
        now = self._clock()
        with self._lock:
            groups = {name: self._describe(name, g, now) for name, g in self._groups.items()}
        return {'type': 'telemetry', 'now': self._wall(), 'groups': groups}

    def _describe(self, name: str, group: Group, now: float) -> dict[str, Any]:
        age = now - group.received
        if name in LATCHED_GROUPS:
            stale_after, stale = None, not self._alive.get(name, True)
        else:
            stale_after = self.stale_after(name)
            stale = age > stale_after
        return {'v': json_safe(group.values), 'age': round(age, 3),
                'stale_after': stale_after, 'stale': stale, 'n': group.count}

    def since(self, cursors: Mapping[str, int]) -> dict[str, Any]:
        """Return what each series gained since a client's cursors, and the new cursors."""
        out: dict[str, Any] = {}
        with self._lock:
            for name in ('log', 'track', 'actions', 'events'):
                items, nxt, lost = getattr(self, name).since(cursors.get(name, 0))
                out[name] = {'items': json_safe(items), 'next': nxt, 'lost': lost}
        return out


# ArduSub's failsafe STATUSTEXTs (and the simulator's, which speaks like it): the text
# that raises each one and the text that clears it, matched case-insensitively.
FAILSAFES = (
    ('pilot input', 'lost manual control', 'pilot input restored'),
    ('GCS heartbeat', 'heartbeat lost', 'gcs failsafe cleared'),
    ('battery', 'battery failsafe', 'battery failsafe cleared'),
    ('leak', 'leak detected', 'leak cleared'),
)


class FailsafeTracker:
    """Which failsafes the vehicle reported active, from its STATUSTEXT lines."""

    def __init__(self) -> None:
        self.active: dict[str, str] = {}

    def feed(self, text: str) -> bool:
        """Take one STATUSTEXT; returns True where the set of active failsafes changed."""
        low = text.lower()
        for name, raised, cleared in FAILSAFES:
            if cleared in low and name in self.active:
                del self.active[name]
                return True
            if raised in low and cleared not in low and name not in self.active:
                self.active[name] = text
                return True
        return False


class VehicleEvents:
    """The vehicle's events, as the run summary lists them (session_report.vehicle_events).

    From vehicle/state: the link lost and back, armed and disarmed, the mode; from the
    STATUSTEXTs: the failsafes raised and cleared (FAILSAFES' words, and ArduSub's
    'heartbeat lost'). A lost link tells nothing new about arming or the mode.
    """

    def __init__(self) -> None:
        self.last: dict[str, Any] = {}

    def state(self, connected: bool, armed: bool, mode: str) -> list[str]:
        """Take one vehicle/state; return the events it shows, in order."""
        out = []
        if connected != self.last.get('connected'):
            self.last['connected'] = connected
            out.append('vehicle connected' if connected else 'link lost')
        if not connected:
            return out
        if armed != self.last.get('armed'):
            self.last['armed'] = armed
            out.append('armed' if armed else 'disarmed')
        if mode != self.last.get('mode'):
            self.last['mode'] = mode
            out.append(f'mode {mode.upper()}')
        return out

    @staticmethod
    def failsafe_text(text: str) -> bool:
        """Whether a STATUSTEXT raises or clears a failsafe."""
        low = text.lower()
        return 'heartbeat lost' in low or 'failsafe' in low or any(
            raised in low or cleared in low for _, raised, cleared in FAILSAFES)
