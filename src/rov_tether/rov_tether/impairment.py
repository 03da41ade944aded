# SPDX-License-Identifier: Apache-2.0
"""The impairment model of one direction of a tether, without sockets or clocks.

`Link.submit(size, now)` decides what happens to a packet arriving at time `now` (s, any
monotonic clock) and returns the times at which its copies leave the relay; the relay
calls `Link.deliver(size, due)` when a copy falls due, which drops it if the link went
dark meanwhile. Every decision is counted in `Counters`. The random numbers come from a
`random.Random` the caller seeds, so a profile and a seed give the same decisions for the
same sequence of packets.

Order of the checks for a datagram: outage, random loss, the Gilbert-Elliott burst chain,
duplication, then the bandwidth queue (tail drop when full), propagation delay and
jitter, reordering. Without reordering a direction stays FIFO, as a cable does: jitter
never lets a later packet overtake an earlier one.

A stream (TCP) has no loss, duplication or reordering (TCP repairs or forbids them); an
outage stalls it and its bytes leave when the link is back, as TCP's retransmissions
deliver them.
"""
from __future__ import annotations

from collections import deque
from dataclasses import asdict, dataclass, field
import random

from rov_tether.profile import Impairment, Outage


@dataclass
class Counters:
    """What one direction did; `delays` holds the delay added to each forwarded copy (s)."""

    received: int = 0
    forwarded: int = 0
    dropped_loss: int = 0
    dropped_burst: int = 0
    dropped_outage: int = 0
    dropped_queue: int = 0
    duplicated: int = 0
    reordered: int = 0
    delayed: int = 0
    stalled_outage: int = 0
    bytes_in: int = 0
    bytes_out: int = 0
    bytes_dropped: int = 0
    delays: list[float] = field(default_factory=list, repr=False)

    @property
    def dropped(self) -> int:
        return self.dropped_loss + self.dropped_burst + self.dropped_outage + self.dropped_queue

    def to_dict(self) -> dict:
        out = {k: v for k, v in asdict(self).items() if k != 'delays'}
        out['dropped'] = self.dropped
        ordered = sorted(self.delays)
        for name, q in (('p50', 0.5), ('p99', 0.99)):
            out[f'delay_ms_{name}'] = (round(percentile(ordered, q) * 1e3, 3)
                                       if ordered else None)
        out['delay_ms_max'] = round(ordered[-1] * 1e3, 3) if ordered else None
        return out


def percentile(ordered: list[float], q: float) -> float:
    """Return the q-quantile of sorted values, linear between ranks."""
    if not ordered:
        raise ValueError('no values')
    pos = q * (len(ordered) - 1)
    low = int(pos)
    high = min(low + 1, len(ordered) - 1)
    return ordered[low] + (ordered[high] - ordered[low]) * (pos - low)


class Schedule:
    """Outages relative to an epoch on the caller's clock; restart() moves the epoch."""

    def __init__(self, outages: tuple[Outage, ...], epoch: float) -> None:
        self.outages = outages
        self.epoch = epoch

    def restart(self, epoch: float) -> None:
        self.epoch = epoch

    def dark_until(self, now: float) -> float | None:
        """Return the end of the outage `now` falls in, or None when the link is up."""
        t = now - self.epoch
        for outage in self.outages:
            if outage.start <= t < outage.end:
                return self.epoch + outage.end
        return None

    def intervals(self) -> list[tuple[float, float]]:
        return [(self.epoch + o.start, self.epoch + o.end) for o in self.outages]


# Keep at most this many delay samples per direction (a long run keeps the newest).
MAX_DELAY_SAMPLES = 50_000


class Link:
    """One direction: the impairment, its random state, its queue and its counters."""

    def __init__(self, impairment: Impairment, schedule: Schedule, rng: random.Random,
                 stream: bool = False) -> None:
        self.imp = impairment
        self.schedule = schedule
        self.rng = rng
        self.stream = stream
        self.counters = Counters()
        self._bad = False  # Gilbert-Elliott state
        self._busy_until = 0.0  # when the bandwidth cap has serialised what it holds
        self._in_queue: deque[tuple[float, int]] = deque()  # (leaves the queue at, bytes)
        self._queued_bytes = 0
        self.last_due = 0.0  # FIFO: no copy leaves before the one submitted before it
        self.last_drop = ''  # why the last packet was dropped ('' when it was not)

    def queued_bytes(self, now: float) -> int:
        """Bytes still waiting for the bandwidth cap at `now`."""
        while self._in_queue and self._in_queue[0][0] <= now:
            self._queued_bytes -= self._in_queue.popleft()[1]
        return self._queued_bytes

    def _lost(self) -> str | None:
        imp = self.imp
        if imp.loss > 0 and self.rng.random() < imp.loss:
            return 'loss'
        if imp.burst is not None:
            b = imp.burst
            if self._bad:
                if self.rng.random() < b.p_leave:
                    self._bad = False
            elif self.rng.random() < b.p_enter:
                self._bad = True
            if self.rng.random() < (b.loss_bad if self._bad else b.loss_good):
                return 'burst'
        return None

    def _jitter(self) -> float:
        imp = self.imp
        if imp.jitter <= 0:
            return 0.0
        if imp.jitter_kind == 'normal':
            return self.rng.gauss(0.0, imp.jitter)
        return self.rng.uniform(-imp.jitter, imp.jitter)

    def _drop(self, reason: str, size: int) -> list[float]:
        self.last_drop = reason
        setattr(self.counters, f'dropped_{reason}',
                getattr(self.counters, f'dropped_{reason}') + 1)
        self.counters.bytes_dropped += size
        return []

    def submit(self, size: int, now: float) -> list[float]:
        """Take a packet (or stream chunk) of `size` bytes; return when its copies leave."""
        c = self.counters
        c.received += 1
        c.bytes_in += size
        imp = self.imp
        dark = self.schedule.dark_until(now)
        if dark is not None and not self.stream:
            return self._drop('outage', size)
        copies = 1
        if not self.stream:
            reason = self._lost()
            if reason:
                return self._drop(reason, size)
            if imp.duplicate > 0 and self.rng.random() < imp.duplicate:
                copies = 2
                c.duplicated += 1
        dues = []
        for copy in range(copies):
            start = now
            if imp.bandwidth > 0:
                if not self.stream and self.queued_bytes(now) + size > imp.queue_bytes:
                    if copy == 0:
                        return self._drop('queue', size)
                    c.duplicated -= 1  # the second copy did not fit: no duplicate after all
                    break
                start = max(now, self._busy_until)
                self._busy_until = start + (size + imp.overhead_bytes) * 8.0 / imp.bandwidth
                self._in_queue.append((self._busy_until, size))
                self._queued_bytes += size
                start = self._busy_until
            due = start + max(0.0, imp.delay + self._jitter())
            if not self.stream and imp.reorder > 0 and self.rng.random() < imp.reorder:
                due += imp.reorder_delay  # held back; later packets overtake it
                c.reordered += 1
            else:
                due = max(due, self.last_due)
                self.last_due = due
            if self.stream:
                # A dark link holds the stream; it resumes when the link is back.
                for _ in range(len(self.schedule.outages) + 1):
                    end = self.schedule.dark_until(due)
                    if end is None:
                        break
                    due = end
                    c.stalled_outage += 1
                self.last_due = max(self.last_due, due)
            dues.append(due)
        return dues

    def deliver(self, size: int, due: float, submitted: float) -> bool:
        """Release a copy due at `due`; return whether it leaves (not lost to an outage)."""
        if not self.stream and self.schedule.dark_until(due) is not None:
            self._drop('outage', size)
            return False
        c = self.counters
        c.forwarded += 1
        c.bytes_out += size
        delay = due - submitted
        if delay > 1e-4:
            c.delayed += 1
        if len(c.delays) >= MAX_DELAY_SAMPLES:
            del c.delays[:MAX_DELAY_SAMPLES // 10]
        c.delays.append(delay)
        return True
