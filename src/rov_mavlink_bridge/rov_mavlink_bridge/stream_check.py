# SPDX-License-Identifier: Apache-2.0
"""Check the vehicle's streams against what the bridge asked for; re-send what did not take.

The on-connect requests (REQUEST_DATA_STREAM stop-all, SET_MESSAGE_INTERVAL per message)
cross the same lossy link as everything else: one lost request leaves the vehicle
streaming its defaults, which on a thin tether fills the modem queue. The proof that a
request took is the vehicle's own stream, so the check counts what arrives per message
over a window and re-sends the requests whose stream is off by more than a factor of two
(or is missing, or was asked to stop and still flows). ROS-free; the link thread feeds
messages in, the control loop ticks it.
"""
from __future__ import annotations

from collections import Counter
from collections.abc import Callable
import threading

# Sent on events, not on a stream: never counted as an unwanted stream.
NOT_STREAMED = frozenset({
    'HEARTBEAT', 'STATUSTEXT', 'COMMAND_ACK', 'PARAM_VALUE', 'MESSAGE_INTERVAL',
    'TIMESYNC', 'AUTOPILOT_VERSION', 'HOME_POSITION', 'BAD_DATA', 'MISSION_ACK'})


class StreamCheck:
    """The streams one connect asked for, verified window by window."""

    def __init__(self, rates: dict[str, float], stop_others: bool, *,
                 send_stop: Callable[[], object], send_interval: Callable[[str, float], object],
                 window: float = 5.0, attempts: int = 5,
                 on_event: Callable[[str, str], None] | None = None) -> None:
        self.rates = dict(rates)
        self.stop_others = stop_others
        self.send_stop = send_stop
        self.send_interval = send_interval
        self.window = window
        self.max_attempts = attempts
        self.on_event = on_event or (lambda level, text: None)
        self.resends = 0  # re-sent request rounds since the last connect
        self.last_counts: dict[str, int] = {}  # what the last full window saw
        self._lock = threading.Lock()
        self._counts: Counter[str] = Counter()
        self._window_start: float | None = None
        self._gave_up = False

    @property
    def wanted(self) -> bool:
        return bool(self.rates) or self.stop_others

    def restart(self, now: float) -> None:
        """Send every request (a new connect); the first window starts one window later.

        The wait lets the answer cross the link: what the vehicle streamed before it read
        the requests is still in flight for up to a queue's worth of time.
        """
        with self._lock:
            self.resends = 0
            self._gave_up = False
            self._counts.clear()
            self._window_start = now + self.window if self.wanted else None
        self._send_all()

    def disconnect(self) -> None:
        with self._lock:
            self._window_start = None

    def on_message(self, mtype: str, now: float) -> None:
        with self._lock:
            if self._window_start is not None and now >= self._window_start:
                self._counts[mtype] += 1

    def tick(self, now: float) -> None:
        with self._lock:
            start = self._window_start
            if start is None or now < start + self.window:
                return
            counts = dict(self._counts)
            self._counts.clear()
            self._window_start = now
            self.last_counts = counts
        wrong = self.check(counts, now - start)
        if not wrong:
            return
        if self.resends >= self.max_attempts:
            if not self._gave_up:
                self._gave_up = True
                self.on_event('error', f'vehicle streams still not as requested after '
                              f'{self.resends} re-sends: {"; ".join(wrong)}')
            return
        self.resends += 1
        self.on_event('warn', f'vehicle streams not as requested ({"; ".join(wrong)}): '
                      f're-sending the requests ({self.resends}/{self.max_attempts})')
        self._send_all()

    def check(self, counts: dict[str, int], seconds: float) -> list[str]:
        """List what in one window's counts differs from the requests (empty: all as asked)."""
        wrong = []
        for name, rate in self.rates.items():
            seen = counts.get(name, 0)
            expected = rate * seconds
            if seen > 2 * expected + 2:
                wrong.append(f'{name} {seen / seconds:.2g} Hz, asked {rate:g}')
            elif expected >= 2 and seen == 0:
                wrong.append(f'{name} missing, asked {rate:g} Hz')
        if self.stop_others:
            for name, seen in sorted(counts.items()):
                if name not in self.rates and name not in NOT_STREAMED and seen > 2:
                    wrong.append(f'{name} {seen / seconds:.2g} Hz, asked to stop')
        return wrong

    def _send_all(self) -> None:
        # Stop-all first: on ArduPilot it also clears intervals, so they follow it.
        if self.stop_others:
            self.send_stop()
        for name, rate in self.rates.items():
            self.send_interval(name, rate)
