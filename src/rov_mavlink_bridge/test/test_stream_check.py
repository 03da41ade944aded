# SPDX-License-Identifier: Apache-2.0
"""StreamCheck: the vehicle's own stream decides whether the on-connect requests took."""
import pytest
from rov_mavlink_bridge.stream_check import StreamCheck

pytestmark = pytest.mark.unit


def make(rates=None, stop=True, attempts=3):
    sent: list[tuple] = []
    events: list[tuple[str, str]] = []
    check = StreamCheck(rates if rates is not None else {'ATTITUDE': 1.0, 'VFR_HUD': 1.0},
                        stop, send_stop=lambda: sent.append(('stop',)),
                        send_interval=lambda n, r: sent.append((n, r)), window=5.0,
                        attempts=attempts, on_event=lambda lvl, txt: events.append((lvl, txt)))
    return check, sent, events


def feed(check, start: float, rates: dict[str, float], seconds: float = 5.0) -> None:
    for name, rate in rates.items():
        n = int(rate * seconds)
        for k in range(n):
            check.on_message(name, start + k / rate)


def test_sends_stop_then_intervals_on_connect_and_nothing_when_streams_match():
    check, sent, _ = make()
    check.restart(0.0)
    assert sent == [('stop',), ('ATTITUDE', 1.0), ('VFR_HUD', 1.0)]
    feed(check, 2.0, {'ATTITUDE': 10.0, 'SYS_STATUS': 2.0}, 3.0)  # defaults, before the window
    feed(check, 5.0, {'ATTITUDE': 1.0, 'VFR_HUD': 1.0, 'HEARTBEAT': 1.0, 'STATUSTEXT': 4.0})
    check.tick(10.0)
    assert len(sent) == 3 and check.resends == 0


def test_a_lost_stop_leaves_default_streams_and_is_re_sent():
    check, sent, events = make()
    check.restart(0.0)
    sent.clear()
    feed(check, 5.0, {'ATTITUDE': 1.0, 'VFR_HUD': 1.0, 'SYS_STATUS': 2.0, 'GPS_RAW_INT': 2.0})
    check.tick(10.0)
    assert sent == [('stop',), ('ATTITUDE', 1.0), ('VFR_HUD', 1.0)]
    assert check.resends == 1 and 'SYS_STATUS' in events[-1][1]


def test_a_lost_interval_too_fast_or_missing_is_re_sent():
    check, sent, _ = make(stop=False)
    check.restart(0.0)
    feed(check, 5.0, {'ATTITUDE': 10.0})  # still at its default; VFR_HUD never came
    check.tick(10.0)
    wrong = check.check({'ATTITUDE': 50}, 5.0)
    assert check.resends == 1 and len(wrong) == 2


def test_gives_up_after_attempts_with_one_error():
    check, sent, events = make(attempts=2)
    check.restart(0.0)
    for k in range(4):
        feed(check, 5.0 * (k + 1), {'SYS_STATUS': 2.0})
        check.tick(5.0 * (k + 2))
    assert check.resends == 2
    assert [lvl for lvl, _ in events].count('error') == 1


def test_nothing_checked_while_disconnected():
    check, sent, _ = make()
    check.restart(0.0)
    check.disconnect()
    check.tick(100.0)
    assert check.resends == 0
