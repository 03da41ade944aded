# SPDX-License-Identifier: Apache-2.0
"""SendLimit on synthetic times: the window bound and what a camera-rate stream gets."""
import random

import pytest
from rov_common.send_limit import SendLimit

pytestmark = pytest.mark.unit


def run(limit: SendLimit, arrivals: list[float]) -> tuple[list[float], int]:
    """Send each arrival at once when allowed, else the newest at the moment it is."""
    sends: list[float] = []
    waiting: float | None = None  # when the held command may leave
    immediate = 0
    for t in arrivals:
        if waiting is not None and waiting <= t:
            limit.take(waiting)
            sends.append(waiting)
            waiting = None
        delay = limit.wait(t)
        if delay == 0.0:
            limit.take(t)
            sends.append(t)
            immediate += 1
            waiting = None
        else:
            waiting = t + delay  # a newer command replaces one still held
    if waiting is not None:
        limit.take(waiting)
        sends.append(waiting)
    return sends, immediate


def most_in_window(sends: list[float], window: float) -> int:
    j = 0
    best = 0
    for i, t in enumerate(sends):
        while sends[j] <= t - window:
            j += 1
        best = max(best, i - j + 1)
    return best


def test_a_fast_stream_never_exceeds_the_rate_over_any_window():
    limit = SendLimit(30.0)
    arrivals = [i / 110.0 for i in range(110 * 5)]   # 110 Hz for 5 s
    sends, _ = run(limit, arrivals)
    for window in (0.1, 0.5, 1.0, 3.0):
        assert most_in_window(sends, window) <= 30.0 * window + 1.5 + 1e-9, window
    assert len(sends) == pytest.approx(5 * 30, abs=3)   # and it uses the rate it has
    gaps = [b - a for a, b in zip(sends, sends[1:])]
    assert min(gaps) >= 0.5 / 30.0 - 1e-9                # never closer than half a period


def test_every_frame_of_a_jittery_30fps_camera_leaves_at_once():
    # Stamps 1/30 s apart; each command leaves the chain after a processing time that
    # varies by up to 15 ms from frame to frame.
    rng = random.Random(13)
    arrivals = sorted(i / 30.0 + 0.020 + rng.uniform(-0.0075, 0.0075) for i in range(300))
    sends, immediate = run(SendLimit(30.0), arrivals)
    assert immediate == len(arrivals) and len(sends) == len(arrivals)
    # The strict limit (a whole period since the last send) held about half of them.
    held = sum(1 for a, b in zip(arrivals, arrivals[1:]) if b - a < 1.0 / 30.0)
    assert held > 100


def test_after_a_burst_the_held_command_leaves_when_allowed_not_a_period_later():
    limit = SendLimit(30.0)
    assert limit.wait(0.0) == 0.0
    limit.take(0.0)                       # 1.5 -> 0.5 tokens
    assert limit.wait(0.005) == pytest.approx(0.5 / 30.0 - 0.005)
    limit.take(0.5 / 30.0)                # the held one, at half a period
    assert limit.wait(0.5 / 30.0) == pytest.approx(1.0 / 30.0)


def test_forced_sends_overdraw_and_a_rate_change_applies():
    limit = SendLimit(10.0)
    for _ in range(3):                    # fail-safe neutrals go out whatever the limit
        limit.take(1.0)
    assert limit.wait(1.0) == pytest.approx(0.25)   # 1.5 - 3 = -1.5 tokens: 2.5 / 10
    limit.set_rate(50.0)
    assert limit.wait(1.0) == pytest.approx(2.5 / 50.0)
    with pytest.raises(ValueError):
        SendLimit(0.0)
    with pytest.raises(ValueError):
        SendLimit(10.0, burst=0.5)
