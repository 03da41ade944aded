# SPDX-License-Identifier: Apache-2.0
"""LagPacer: the --rate run's simulator slows while the chain lags, and recovers."""
import pytest
from rov_sim.pacing import LagPacer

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
