# SPDX-License-Identifier: Apache-2.0
"""LagPacer: the --rate run's simulator slows while the chain lags, and recovers."""
import pytest
from rov_sim.pacing import ClockGate, LagPacer

pytestmark = pytest.mark.unit


def feed(pacer: LagPacer, latency: float, start: float, seconds: float, rate: float = 100.0):
    t = start
    while t < start + seconds:
        pacer.sample(latency, t)
        t += 1.0 / rate
    return t


def test_a_chain_that_keeps_up_runs_at_the_target():
    pacer = LagPacer(5.0, 0.2)
    feed(pacer, 0.05, 0.0, 10.0)
    assert pacer.speed == 5.0 and pacer.slowdowns == 0


def test_a_lagging_chain_slows_it_at_once_and_it_recovers_after():
    pacer = LagPacer(5.0, 0.2)
    assert pacer.sample(0.5, 0.0) == pytest.approx(3.0)  # the first late command
    assert pacer.sample(0.5, 0.05) is None  # at most once per period
    t = feed(pacer, 0.5, 0.1, 2.0)
    assert pacer.speed == pytest.approx(0.25)  # never below the floor
    t = feed(pacer, 0.15, t, 5.0)
    assert pacer.speed == pytest.approx(0.25)  # within the bound, not well within: held
    feed(pacer, 0.05, t, 12.0)
    assert pacer.speed == 5.0 and pacer.lowest == pytest.approx(0.25)


# ----- ClockGate: the clock no further than the chain has caught up with ------------------
def test_the_gate_is_open_until_a_part_reports_and_holds_within_its_lead():
    gate = ClockGate(0.15, max_hold=1.0)
    assert gate.allow(100.0, 0.0)  # start-up: nothing watched yet
    gate.report('player', 10.0)
    assert gate.allow(10.15, 0.0)
    assert not gate.allow(10.16, 0.0)  # a stalled player stops the clock
    gate.report('player', 10.05)
    assert gate.allow(10.16, 0.01)
    assert gate.holds == 1 and gate.binding == {'player': 1}


def test_the_slowest_part_decides_and_a_report_never_goes_back():
    gate = ClockGate(0.1)
    gate.report('player', 5.0)
    gate.report('pilot', 4.0)
    assert gate.allow(4.1, 0.0) and not gate.allow(4.2, 0.0)
    gate.report('pilot', 3.0)  # older news: ignored
    gate.report('pilot', 6.0)
    assert gate.allow(5.1, 0.1) and not gate.allow(5.2, 0.1)


def test_a_part_that_ends_or_stays_silent_for_max_hold_no_longer_holds_it():
    gate = ClockGate(0.1, max_hold=0.5, follows={'chain': 'player'})
    gate.report('chain', 1.0)  # before the player plays: not watched
    assert gate.active() == []
    gate.report('player', 1.0)
    gate.report('chain', 1.0)
    assert gate.active() == ['chain', 'player']
    gate.end('player')  # the session's end: its followers go with it
    assert gate.active() == [] and gate.allow(50.0, 0.0)
    gate.report('player', 2.0)
    gate.report('pilot', 2.0)
    assert not gate.allow(2.2, 10.0)
    assert not gate.allow(2.2, 10.4)  # a stall: held
    gate.report('player', 2.2)
    assert not gate.allow(2.2, 10.45)  # the player caught up; the pilot still silent
    assert gate.allow(2.2, 10.55)  # silent for over 0.5 s of holding: gone
    assert gate.dropped == {'pilot': 1} and gate.active() == ['player']
    gate.report('pilot', 2.25)  # it reports again (a respawned bridge): watched again
    assert gate.active() == ['pilot', 'player'] and not gate.allow(2.4, 10.6)
    assert gate.holds == 2 and gate.longest_hold == pytest.approx(0.55)
    assert 'clock held 2 times (pilot 2, player 2)' in gate.text()


def test_a_gate_needs_a_lead_and_a_hold():
    with pytest.raises(ValueError):
        ClockGate(0.0)


def test_a_dropped_part_is_watched_again_only_on_news():
    gate = ClockGate(0.1, max_hold=0.5)
    gate.report('pilot', 1.0)
    assert not gate.allow(1.2, 0.0)
    assert gate.allow(1.2, 0.6) and gate.active() == []
    gate.report('pilot', 1.0)  # the same old time, reported again each step: still gone
    assert gate.active() == [] and gate.allow(1.3, 0.7)
    gate.report('pilot', 1.25)
    assert gate.active() == ['pilot'] and not gate.allow(1.4, 0.8)
