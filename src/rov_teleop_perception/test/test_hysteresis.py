# SPDX-License-Identifier: Apache-2.0
"""Debouncing: a flicker never toggles the state; a sustained change does."""
import math

from hypothesis import given, settings
from hypothesis import strategies as st
import numpy as np
import pytest
from rov_teleop_perception.hysteresis import (
    HandState,
    HandStateDebouncer,
    HandStateTracker,
    HysteresisConfig,
    LowPass,
)

pytestmark = [pytest.mark.unit, pytest.mark.timeout(60)]

DT = 1.0 / 30.0


def feed(debouncer, probabilities, t0=0.0):
    return [debouncer.update(p, t0 + i * DT) for i, p in enumerate(probabilities)]


def test_first_decision_needs_the_dwell_too():
    deb = HandStateDebouncer(HysteresisConfig(min_dwell_frames=3))
    assert feed(deb, [0.9, 0.9, 0.9, 0.9]) == [None, None, True, True]


def test_flicker_does_not_toggle():
    deb = HandStateDebouncer(HysteresisConfig(min_dwell_frames=3))
    feed(deb, [0.95] * 5)
    # Closed-looking frames one or two at a time, open frames between them.
    flicker = [0.05, 0.9, 0.02, 0.1, 0.95, 0.04, 0.5, 0.03, 0.97, 0.01, 0.02, 0.8] * 5
    assert set(feed(deb, flicker, t0=1.0)) == {True}


def test_sustained_change_switches_after_dwell_frames():
    deb = HandStateDebouncer(HysteresisConfig(min_dwell_frames=4))
    feed(deb, [0.9] * 6)
    states = feed(deb, [0.1] * 6, t0=1.0)
    assert states == [True, True, True, False, False, False]


def test_dead_band_holds_the_state_and_does_not_break_dwell():
    deb = HandStateDebouncer(HysteresisConfig(0.7, 0.3, min_dwell_frames=3))
    feed(deb, [0.1] * 5)
    assert set(feed(deb, [0.5, 0.6, 0.4, 0.69, 0.31] * 4, t0=1.0)) == {False}
    # Evidence for open separated by dead-band frames still counts as consecutive.
    assert feed(deb, [0.8, 0.5, 0.8, 0.5, 0.8], t0=2.0) == [False] * 4 + [True]


def test_dwell_time_is_required_as_well():
    deb = HandStateDebouncer(HysteresisConfig(min_dwell_frames=1, min_dwell_time=0.2))
    assert deb.update(0.9, 10.0) is None
    assert deb.update(0.9, 10.1) is None
    assert deb.update(0.9, 10.2) is True
    assert deb.update(0.1, 10.25) is True
    assert deb.update(0.1, 10.44) is True
    assert deb.update(0.1, 10.46) is False


def test_short_loss_keeps_the_state_long_loss_forgets_it():
    deb = HandStateDebouncer(HysteresisConfig(min_dwell_frames=3, forget_after=0.5))
    feed(deb, [0.9] * 3)
    deb.no_hand(0.2)
    assert deb.state is True
    assert deb.update(0.2, 0.3) is True  # pending evidence was dropped with the hand
    deb.no_hand(0.4)
    deb.no_hand(1.0)
    assert deb.state is None


def test_time_going_backwards_resets():
    deb = HandStateDebouncer(HysteresisConfig(min_dwell_frames=1))
    assert deb.update(0.9, 5.0) is True
    assert deb.update(0.1, 1.0) is False  # a looped bag: no stale evidence carried over


@pytest.mark.parametrize('kwargs', [
    {'open_threshold': 0.2, 'close_threshold': 0.6}, {'open_threshold': 1.2},
    {'close_threshold': -0.1}, {'min_dwell_frames': 0}, {'min_dwell_time': -1.0},
    {'forget_after': math.nan}])
def test_bad_configs_are_refused(kwargs):
    config = HysteresisConfig(**kwargs)
    assert config.validate()
    with pytest.raises(ValueError):
        HandStateDebouncer(config)
    deb = HandStateDebouncer()
    with pytest.raises(ValueError):
        deb.reconfigure(config)
    assert deb.config == HysteresisConfig()


def test_non_finite_probability_is_refused():
    with pytest.raises(ValueError):
        HandStateDebouncer().update(math.nan, 0.0)


@settings(max_examples=80, deadline=None)
@given(st.lists(st.floats(0.0, 1.0), min_size=1, max_size=60), st.integers(1, 6))
def test_no_switch_without_enough_consecutive_evidence(probs, dwell):
    deb = HandStateDebouncer(HysteresisConfig(0.7, 0.3, min_dwell_frames=dwell))
    states = feed(deb, probs)
    for i in range(1, len(states)):
        if states[i] != states[i - 1]:
            # The last `dwell` frames with evidence all pointed to the new state, and no
            # frame since the previous decision pointed back.
            evidence = [p for p in probs[:i + 1] if p >= 0.7 or p <= 0.3]
            recent = evidence[-dwell:]
            assert len(recent) == dwell
            assert all((p >= 0.7) == states[i] for p in recent)


def test_low_pass_time_constant():
    lp = LowPass(tau=0.2)
    assert lp.update(0.0, 0.0) == 0.0
    t, value = 0.0, 0.0
    while t < 0.2 - 1e-9:
        t += 0.01
        value = lp.update(1.0, t)
    assert value == pytest.approx(1.0 - math.exp(-1.0), abs=1e-6)
    # Independent of the frame rate.
    coarse = LowPass(tau=0.2)
    coarse.update(0.0, 0.0)
    assert coarse.update(1.0, 0.2) == pytest.approx(value, abs=1e-6)
    assert LowPass(0.0).update(0.7, 1.0) == 0.7
    with pytest.raises(ValueError):
        LowPass(-1.0)


def test_tracker_named_values_and_no_hand():
    tracker = HandStateTracker(HysteresisConfig(min_dwell_frames=2), tau=0.0)
    first = tracker.hand(0.9, 0.8, 0.0)
    assert first.named_values() == (['hand_open_probability', 'hand_openness'], [0.9, 0.8])
    second = tracker.hand(0.95, 0.9, DT)
    assert second.named_values() == (
        ['hand_open', 'hand_open_probability', 'hand_openness'], [1.0, 0.95, 0.9])
    none = tracker.no_hand(2 * DT)
    assert none == HandState() and none.named_values() == ([], [])
    assert tracker.smoother.value is None


def feed_fused(debouncer, pairs, t0=0.0):
    return [debouncer.update(p, t0 + i * DT, o) for i, (p, o) in enumerate(pairs)]


def test_network_alone_never_flips_against_the_geometry():
    deb = HandStateDebouncer(HysteresisConfig(min_dwell_frames=3))
    feed_fused(deb, [(0.95, 0.9)] * 4)
    # The network says closed for 20 frames while the hand is geometrically open: held.
    states = feed_fused(deb, [(0.02, 0.85)] * 20, t0=1.0)
    assert states == [True] * 20 and deb.vetoed
    # The same closed evidence with a closing geometry switches after the dwell.
    assert feed_fused(deb, [(0.02, 0.1)] * 3, t0=2.0) == [True, True, False]
    assert not deb.vetoed
    # The reverse: network open, geometry a fist (openness <= 1 - 0.7): held closed.
    assert set(feed_fused(deb, [(0.97, 0.2)] * 10, t0=3.0)) == {False}


def test_a_vetoed_frame_neither_counts_nor_breaks_the_evidence_run():
    deb = HandStateDebouncer(HysteresisConfig(min_dwell_frames=3))
    feed_fused(deb, [(0.95, 0.9)] * 4)
    states = feed_fused(deb, [(0.02, 0.1), (0.02, 0.9), (0.02, 0.1), (0.02, 0.1)], t0=1.0)
    assert states == [True, True, True, False]


def test_veto_threshold_and_switch_off():
    pairs = [(0.02, 0.75)] * 5
    strict = HandStateDebouncer(HysteresisConfig(min_dwell_frames=1, veto_threshold=0.8))
    assert feed_fused(strict, pairs)[-1] is False      # 0.75 < 0.8: no veto
    off = HandStateDebouncer(HysteresisConfig(min_dwell_frames=1, openness_veto=False))
    assert feed_fused(off, [(0.02, 1.0)])[-1] is False
    default = HandStateDebouncer(HysteresisConfig(min_dwell_frames=1))
    assert feed_fused(default, pairs)[-1] is None       # vetoed from the first frame on
    assert HysteresisConfig(veto_threshold=0.4).validate() is not None
    # Without an openness (or a NaN one) nothing is vetoed.
    assert HandStateDebouncer(HysteresisConfig(min_dwell_frames=1)).update(
        0.02, 0.0, math.nan) is False


def test_tracker_reports_the_veto():
    tracker = HandStateTracker(HysteresisConfig(min_dwell_frames=1), tau=0.0)
    assert tracker.hand(0.9, 0.95, 0.0).is_open is True
    state = tracker.hand(0.05, 0.95, DT)
    assert state.vetoed and state.is_open is True and state.openness == 0.95


def test_veto_on_the_real_rows(real_rows):
    """Where the trained network and the geometry disagree on real rows, and what holds."""
    from rov_teleop_perception.gesture_model import GestureClassifier
    from rov_teleop_perception.openness import openness_ratios, ratio_to_openness
    features, labels = real_rows
    p_open = GestureClassifier.load().predict_proba(features)[:, 0]
    openness = ratio_to_openness(openness_ratios(features))
    net_closed_geo_open = (p_open <= 0.3) & (openness >= 0.7)
    net_open_geo_closed = (p_open >= 0.7) & (openness <= 0.3)
    # Rare on rows the network was trained on, and a veto there is never worse than the
    # network: it only withholds evidence.
    assert np.mean(net_closed_geo_open | net_open_geo_closed) < 0.02
