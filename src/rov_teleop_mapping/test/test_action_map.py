# SPDX-License-Identifier: Apache-2.0
"""Hauser's principles for the core map, as properties (hypothesis)."""
import math

from hypothesis import given, settings
from hypothesis import strategies as st
import numpy as np
import pytest
from rov_common.angles import quaternion_from_euler, quaternion_multiply
from rov_teleop_mapping.action_map import (
    ChannelFilter,
    dead_band,
    DEFAULT_A_MAX,
    DEFAULT_A_MIN,
    DEFAULT_U_MAX,
    DEFAULT_U_MIN,
    intuitive_gain,
    LinearMap,
)
from rov_teleop_mapping.mapping_core import MappingConfig, MappingCore

pytestmark = [pytest.mark.unit, pytest.mark.timeout(120)]

A_MIN, A_MAX = np.array(DEFAULT_A_MIN), np.array(DEFAULT_A_MAX)
U_MIN, U_MAX = np.array(DEFAULT_U_MIN), np.array(DEFAULT_U_MAX)
unit = st.floats(-1.0, 1.0, allow_nan=False)
vec5 = st.lists(unit, min_size=5, max_size=5).map(np.array)
gains = st.lists(st.floats(-3.0, 3.0, allow_nan=False), min_size=25, max_size=25)


def in_a(x: np.ndarray) -> np.ndarray:
    """Map [-1, 1]^5 onto the operator box."""
    return A_MIN + (x + 1.0) / 2.0 * (A_MAX - A_MIN)


def default_map() -> LinearMap:
    return LinearMap(intuitive_gain(A_MIN, A_MAX, U_MIN, U_MAX))


@settings(max_examples=200, deadline=None, database=None)
@given(gains, vec5, vec5)
def test_continuity_lipschitz(gain, x1, x2):
    m = LinearMap(gain)
    a1, a2 = in_a(x1), in_a(x2)
    bound = np.abs(m.gain).sum(axis=1) * np.abs(a1 - a2).max()
    assert np.all(np.abs(m.apply(a1) - m.apply(a2)) <= bound + 1e-9)


@settings(max_examples=200, deadline=None, database=None)
@given(vec5, vec5, st.floats(-2.0, 2.0), st.floats(-2.0, 2.0))
def test_linearity_inside_the_box(x1, x2, s1, s2):
    m = default_map()
    a1, a2 = in_a(x1) * 0.3, in_a(x2) * 0.3
    combo = s1 * a1 + s2 * a2
    if np.any(combo < A_MIN) or np.any(combo > A_MAX):
        return   # outside A the map saturates by design
    assert np.allclose(m.apply(combo), s1 * m.apply(a1) + s2 * m.apply(a2), atol=1e-12)
    assert np.allclose(m.apply(combo), m.gain @ combo)


@settings(max_examples=200, deadline=None, database=None)
@given(vec5)
def test_reachability_every_u_has_an_a(x):
    m = default_map()
    u = U_MIN + (x + 1.0) / 2.0 * (U_MAX - U_MIN)
    a = m.preimage(u)
    assert np.all(a >= A_MIN - 1e-9) and np.all(a <= A_MAX + 1e-9)
    assert np.allclose(m.apply(a), u, atol=1e-9)


def test_reachability_check_finds_a_weak_gain():
    assert default_map().unreachable_corner() is None
    weak = intuitive_gain(A_MIN, A_MAX, U_MIN, U_MAX) * 0.5
    corner = LinearMap(weak).unreachable_corner()
    assert corner is not None and np.all(np.isin(corner, np.concatenate([U_MIN, U_MAX])))
    assert LinearMap(np.zeros(25)).unreachable_corner() is not None


@settings(max_examples=200, deadline=None, database=None)
@given(vec5)
def test_saturation_stays_in_u(x):
    u = default_map().apply(in_a(x) * 10.0)
    assert np.all(u >= U_MIN) and np.all(u <= U_MAX)


@settings(max_examples=300, deadline=None, database=None)
@given(st.floats(-2.0, 2.0), st.floats(-2.0, 2.0), st.floats(0.0, 0.4))
def test_dead_band_continuous_and_reaches_edges(x1, x2, width):
    lo, hi = -0.5, 0.5
    y1, y2 = dead_band(x1, width, lo, hi), dead_band(x2, width, lo, hi)
    lipschitz = hi / (hi - width)
    assert abs(y1 - y2) <= lipschitz * abs(x1 - x2) + 1e-12
    assert dead_band(hi, width, lo, hi) == pytest.approx(hi)
    assert dead_band(lo, width, lo, hi) == pytest.approx(lo)
    assert dead_band(width * 0.99, width, lo, hi) == 0.0


@settings(max_examples=100, deadline=None, database=None)
@given(st.lists(st.tuples(unit, unit), min_size=1, max_size=60), st.floats(0.0, 0.2))
def test_filter_is_non_expansive_and_rate_limited(pairs, eps):
    f1, f2 = ChannelFilter(0.2, 1.5), ChannelFilter(0.2, 1.5)
    worst = 0.0
    for x, noise in pairs:
        prev = f1.value
        y1 = f1.step(x, 0.04)
        y2 = f2.step(x + eps * noise, 0.04)
        worst = max(worst, abs(eps * noise))
        assert abs(y1 - y2) <= worst + 1e-12           # continuity through the filter
        assert abs(y1 - prev) <= 1.5 * 0.04 + 1e-12     # bounded change per step


def _drive(core: MappingCore, history):
    out = []
    for k, (pitch, yaw, fwd, depth, openness) in enumerate(history):
        t = 0.04 * k
        core.set_head(quaternion_from_euler(0.0, pitch, yaw), k + 1, t)
        core.set_joy([0.0, fwd, 0.0, 0.0, depth], [0, 0, 0, 0, 1], k + 1, t)
        core.set_hand(['hand_openness'], [openness], k + 1, t)
        cmd = core.step(t)
        out.append(np.array([cmd.camera_tilt, cmd.yaw_rate, cmd.forward, cmd.vertical_rate,
                             cmd.gripper, cmd.depth]))
    return np.array(out)


histories = st.lists(st.tuples(st.floats(-0.6, 0.6), st.floats(-0.7, 0.7), unit, unit,
                               st.floats(0.0, 1.0)), min_size=2, max_size=40)


@settings(max_examples=60, deadline=None, database=None)
@given(histories)
def test_consistency_same_history_same_output(history):
    assert np.array_equal(_drive(MappingCore(), history), _drive(MappingCore(), history))


@settings(max_examples=60, deadline=None, database=None)
@given(histories, st.floats(0.0, 0.05))
def test_continuity_through_the_whole_chain(history, eps):
    shifted = [(p + eps, y - eps, f, d, o) for p, y, f, d, o in history]
    out1, out2 = _drive(MappingCore(), history), _drive(MappingCore(), shifted)
    cfg = MappingConfig()
    # Head yaw and pitch change by eps: dead band stretch times gain bounds the output.
    g = np.abs(np.array(cfg.gain).reshape(5, 5))
    stretch = max(cfg.a_max[i] / (cfg.a_max[i] - cfg.dead_band[i]) for i in range(5))
    bound = g.sum(axis=1)[:5] * eps * stretch * 1.01 + 1e-9
    assert np.all(np.abs(out1[:, :5] - out2[:, :5]) <= bound)
    # And one step never jumps more than the rate limits allow.
    steps = np.abs(np.diff(out1[:, :5], axis=0))
    assert np.all(steps <= np.array(cfg.rate_limit) * 0.04 + 1e-9)


def test_head_angles_relative_to_neutral():
    # The angles come from rov_common.angles (ZYX, REP 103); the core takes them relative
    # to the neutral pose, and refuses a head quaternion that is no rotation.
    core = MappingCore()
    neutral = (0.0, math.sin(0.1), 0.0, math.cos(0.1))
    assert core.set_head(neutral, 1, 0.0)
    assert core.head_angles() == pytest.approx((0.2, 0.0))
    assert core.recalibrate()[0]
    relative = quaternion_from_euler(0.0, 0.3, -0.4)
    assert core.set_head(quaternion_multiply(neutral, relative), 2, 0.1)
    assert core.head_angles() == pytest.approx((0.3, -0.4), abs=1e-12)
    assert not core.set_head((0.0, 0.0, 0.0, 0.0), 3, 0.2)          # the "no face" message
    assert core.head_angles() is None
    assert not core.set_head((math.nan, 0.0, 0.0, 1.0), 4, 0.3)
    assert core.set_head((0.0, 0.0, 0.0, 1.02), 5, 0.4)             # inside the tolerance
    assert not core.set_head((0.0, 0.0, 0.0, 1.2), 6, 0.5)


def test_bad_gain_refused():
    with pytest.raises(ValueError, match='25'):
        LinearMap([1.0] * 24)
    with pytest.raises(ValueError, match='finite'):
        LinearMap([math.nan] + [0.0] * 24)
    with pytest.raises(ValueError, match=r'a_min\[0\] = 0.5 must be below a_max\[0\] = -0.5'):
        LinearMap(np.eye(5), a_min=A_MAX, a_max=A_MIN)
