# SPDX-License-Identifier: Apache-2.0
"""Link figures: packet loss from sequence numbers, byte rates, command latency.

Every class here is written from one thread (the link thread, the control thread or a
sender) and read from another (the executor publishing diagnostics), so each holds a
lock around its state and hands out copies, never a live container to iterate.
"""
from collections import deque
import math
import threading


class SequenceLoss:
    """Lost packets per (system, component) from the 8-bit MAVLink sequence numbers."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._last: dict[tuple[int, int], int] = {}
        self._received = 0
        self._lost = 0

    def update(self, system: int, component: int, seq: int) -> int:
        """Count one packet; returns how many were lost just before it."""
        key = (system, component)
        with self._lock:
            last = self._last.get(key)
            self._last[key] = seq
            self._received += 1
            if last is None:
                return 0
            gap = (seq - last - 1) % 256
            # A gap of 255 is a duplicate or a restarted sender, not 255 lost packets.
            if gap >= 128:
                return 0
            self._lost += gap
            return gap

    def reset(self) -> None:
        with self._lock:
            self._last.clear()

    def counts(self) -> tuple[int, int, float]:
        """Return (received, lost, loss percent), read together."""
        with self._lock:
            received, lost = self._received, self._lost
        total = received + lost
        return received, lost, 100.0 * lost / total if total else 0.0

    @property
    def received(self) -> int:
        return self.counts()[0]

    @property
    def lost(self) -> int:
        return self.counts()[1]

    @property
    def loss_percent(self) -> float:
        return self.counts()[2]


class ByteRate:
    """Bytes per second over a sliding window; a running sum, so a read is O(1) amortised."""

    def __init__(self, window: float = 5.0) -> None:
        self.window = window
        self._lock = threading.Lock()
        self._events: deque[tuple[float, int]] = deque()
        self._in_window = 0
        self._total = 0

    def add(self, now: float, nbytes: int) -> None:
        with self._lock:
            self._events.append((now, nbytes))
            self._in_window += nbytes
            self._total += nbytes
            self._trim(now)

    def _trim(self, now: float) -> None:
        # The caller holds the lock.
        events = self._events
        while events and events[0][0] < now - self.window:
            self._in_window -= events.popleft()[1]

    def rate(self, now: float) -> float:
        with self._lock:
            self._trim(now)
            return self._in_window / self.window

    @property
    def total(self) -> int:
        with self._lock:
            return self._total


def percentile(values: list[float], q: float) -> float:
    """Linear-interpolated percentile (q in 0..100); NaN for no values."""
    if not values:
        return math.nan
    ordered = sorted(values)
    pos = (len(ordered) - 1) * q / 100.0
    low = math.floor(pos)
    high = min(low + 1, len(ordered) - 1)
    return ordered[low] + (ordered[high] - ordered[low]) * (pos - low)


class Samples:
    """The most recent `size` values of a figure, safe to add and read across threads."""

    def __init__(self, size: int = 500) -> None:
        self.size = size
        self._lock = threading.Lock()
        self._samples: deque[float] = deque(maxlen=size)
        self._count = 0

    def add(self, value: float) -> None:
        with self._lock:
            self._samples.append(value)
            self._count += 1

    def values(self) -> list[float]:
        """Return a copy of the retained values, oldest first."""
        with self._lock:
            return list(self._samples)

    def p(self, q: float) -> float:
        return percentile(self.values(), q)

    @property
    def count(self) -> int:
        with self._lock:
            return self._count


class LatencyStats(Samples):
    """The most recent command latencies (s)."""


class Counts:
    """Named event counters (rejections, drops), safe to bump and read across threads."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._counts: dict[str, int] = {}

    def add(self, name: str, n: int = 1) -> None:
        with self._lock:
            self._counts[name] = self._counts.get(name, 0) + n

    def get(self, name: str, default: int = 0) -> int:
        with self._lock:
            return self._counts.get(name, default)

    def snapshot(self) -> dict[str, int]:
        with self._lock:
            return dict(self._counts)

    def items(self):
        return self.snapshot().items()

    def __getitem__(self, name: str) -> int:
        with self._lock:
            return self._counts[name]

    def __contains__(self, name: str) -> bool:
        with self._lock:
            return name in self._counts
