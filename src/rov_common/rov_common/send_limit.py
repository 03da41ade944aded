# SPDX-License-Identifier: Apache-2.0
"""How often one kind of message may go out: a token bucket (the bridge, the mapping).

The bucket fills at `rate` tokens per second up to `burst`; a send takes one token. So over
any window of T seconds at most `rate * T + burst` messages leave, and after a quiet spell
two sends may be as close as (1 - (burst - 1)) / rate. With burst 1.5 that is half a
period: a command that comes a little early (a camera frame whose processing was quick)
leaves at once, and the long-run rate still never exceeds `rate`.
"""
from __future__ import annotations


class SendLimit:
    """Token bucket over the caller's clock in seconds; not thread-safe (the caller locks).

    A clock that steps back (simulated time started again) counts as no time passing.
    """

    def __init__(self, rate: float, burst: float = 1.5) -> None:
        if not rate > 0.0 or burst < 1.0:
            raise ValueError(f'rate {rate} must be > 0 and burst {burst} >= 1')
        self.rate = rate
        self.burst = burst
        self._tokens = burst
        self._time: float | None = None

    def _fill(self, now: float) -> None:
        if self._time is not None and now > self._time:
            self._tokens = min(self.burst, self._tokens + (now - self._time) * self.rate)
        self._time = now if self._time is None else max(self._time, now)

    def wait(self, now: float) -> float:
        """Seconds from now until a send is allowed (0.0: now)."""
        self._fill(now)
        return 0.0 if self._tokens >= 1.0 else (1.0 - self._tokens) / self.rate

    def take(self, now: float) -> None:
        """Count a send made at now (a forced one may overdraw: later sends then wait)."""
        self._fill(now)
        self._tokens -= 1.0

    def set_rate(self, rate: float) -> None:
        """Adopt a new rate (live parameter change), keeping the tokens saved so far."""
        if not rate > 0.0:
            raise ValueError(f'rate {rate} must be > 0')
        self.rate = rate
