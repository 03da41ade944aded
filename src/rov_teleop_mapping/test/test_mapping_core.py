# SPDX-License-Identifier: Apache-2.0
"""Engagement, fail-safes, recalibration and yaw modes of the ROS-free core."""
from dataclasses import replace
import math

import pytest
from rov_teleop_mapping.mapping_core import MappingConfig, MappingCore

pytestmark = [pytest.mark.unit, pytest.mark.timeout(60)]

ENABLE = [0, 0, 0, 0, 1]


def head_q(pitch=0.0, yaw=0.0):
    cy, sy, cp, sp = math.cos(yaw / 2), math.sin(yaw / 2), math.cos(pitch / 2), math.sin(pitch / 2)
    return (-sy * sp, cy * sp, sy * cp, cy * cp)   # yaw * pitch, (x, y, z, w)


def feed(core, t, pitch=0.0, yaw=0.0, fwd=0.0, depth=0.0, openness=0.5, buttons=ENABLE):
    core.set_head(head_q(pitch, yaw), 100, t)
    core.set_joy([0.0, fwd, 0.0, 0.0, depth], buttons, 200, t)
    core.set_hand(['hand_open', 'hand_openness'], [1.0, openness], 300, t)
    return core.step(t)


def settle(core, seconds=3.0, **kw):
    t0 = core._last_step or 0.0
    cmd = None
    for k in range(int(seconds / 0.04)):
        cmd = feed(core, t0 + 0.04 * (k + 1), **kw)
    return cmd


def test_expected_commands_at_steady_state():
    core = MappingCore()
    cmd = settle(core, pitch=-0.3, yaw=0.4, fwd=0.6, openness=1.0)
    assert cmd.engaged
    cfg = core.config
    # Looking up (negative REP 103 pitch) tilts the camera up (positive).
    expect_tilt = (0.3 - 0.05) * 0.5 / 0.45 * cfg.gain[0]
    assert cmd.camera_tilt == pytest.approx(expect_tilt, rel=1e-3)
    assert cmd.yaw_rate == pytest.approx((0.4 - 0.08) * 0.6 / 0.52 * cfg.gain[6], rel=1e-3)
    assert cmd.forward == pytest.approx((0.6 - 0.05) / 0.95 * 0.5, rel=1e-3)
    assert cmd.gripper == pytest.approx(1.0, rel=1e-3)    # open hand: full opening speed
    assert cmd.stamps == {'cmd_vel': 200, 'cmd_depth': 200, 'cmd_camera_tilt': 200,
                          'cmd_gripper': 300}


def test_deadman_release_goes_neutral_at_once_tilt_holds():
    core = MappingCore()
    engaged = settle(core, pitch=-0.3, yaw=0.4, fwd=0.6, openness=0.0)
    assert engaged.gripper == pytest.approx(-1.0, rel=1e-3)
    cmd = feed(core, core._last_step + 0.04, pitch=-0.3, yaw=0.4, fwd=0.6, buttons=[0] * 5)
    assert not cmd.engaged
    assert (cmd.forward, cmd.yaw_rate, cmd.gripper, cmd.vertical_rate) == (0, 0, 0, 0)
    assert cmd.camera_tilt == pytest.approx(engaged.camera_tilt)


def test_stale_joy_disengages_within_timeout():
    core = MappingCore()
    settle(core, fwd=1.0)
    t = core._last_step
    assert core.step(t + 0.4).engaged
    cmd = core.step(t + 0.51)
    assert not cmd.engaged and cmd.forward == 0.0


def test_no_face_stops_yaw_and_holds_tilt_without_moving():
    core = MappingCore()
    before = settle(core, pitch=-0.3, yaw=0.4, fwd=0.5)
    t = core._last_step + 0.04
    core.set_head((0.0, 0.0, 0.0, 0.0), 1, t)    # the "no face" message
    core.set_joy([0.0, 0.5, 0.0, 0.0, 0.0], ENABLE, 2, t)
    cmd = core.step(t)
    assert cmd.yaw_rate == 0.0 and cmd.camera_tilt == pytest.approx(before.camera_tilt)
    assert cmd.forward > 0.0 and cmd.engaged        # the stick still drives


def test_stale_head_and_nan_head_are_no_face():
    core = MappingCore()
    settle(core, yaw=0.4)
    t = core._last_step
    assert core.step(t + 0.45).yaw_rate != 0.0
    assert core.step(t + 0.55).yaw_rate == 0.0
    core.set_head((math.nan, 0.0, 0.0, 1.0), 5, t + 0.6)
    assert core.head_angles() is None


def test_no_hand_and_nan_hand_stop_the_gripper():
    core = MappingCore()
    settle(core, openness=1.0)
    t = core._last_step + 0.04
    assert core.set_hand([], [], 7, t) is None          # the "no hand" message
    assert core.step(t).gripper == 0.0
    settle(core, openness=1.0)
    error = core.set_hand(['hand_openness'], [math.nan], 8, core._last_step)
    assert error and core.step(core._last_step + 0.01).gripper == 0.0


def test_binary_hand_open_is_the_fallback():
    core = MappingCore()
    settle(core)
    for _ in range(80):
        t = core._last_step + 0.04
        core.set_joy([0.0] * 5, ENABLE, 200, t)
        core.set_hand(['hand_open'], [0.0], 9, t)
        cmd = core.step(t)
    assert cmd.gripper == pytest.approx(-1.0, rel=1e-3)


def test_nan_or_short_joy_disengages():
    core = MappingCore()
    settle(core, fwd=1.0)
    t = core._last_step + 0.04
    error, _ = core.set_joy([0.0, math.nan, 0.0, 0.0, 0.0], ENABLE, 1, t)
    assert error and not core.step(t).engaged
    error, _ = core.set_joy([0.0], ENABLE, 1, t)
    assert 'axes' in error and not core.step(t + 0.01).engaged


def test_depth_rate_integrates_into_a_clamped_setpoint():
    core = MappingCore(replace(MappingConfig(), initial_depth=2.0, max_depth=3.0,
                               wait_for_depth=False))
    cmd = settle(core, seconds=2.0, depth=-1.0)      # stick down: descend
    assert 2.0 < cmd.depth < 3.0
    cmd = settle(core, seconds=10.0, depth=-1.0)
    assert cmd.depth == pytest.approx(3.0)
    held = settle(core, seconds=1.0, depth=0.0).depth
    cmd = feed(core, core._last_step + 0.04, depth=-1.0, buttons=[0] * 5)
    assert cmd.depth == pytest.approx(held)           # disengaged: depth holds


def test_depth_waits_for_a_measurement_then_follows_it_while_disengaged():
    core = MappingCore()
    cmd = settle(core, seconds=1.0, depth=-1.0)
    assert not cmd.depth_known                        # nobody knows where to hold yet
    t = core._last_step + 0.04
    core.set_measured_depth(1.7, 1, t)
    cmd = feed(core, t, buttons=[0] * 5)
    assert cmd.depth_known and cmd.depth == pytest.approx(1.7)
    core.set_measured_depth(1.9, 1, t + 0.04)
    assert feed(core, t + 0.04, buttons=[0] * 5).depth == pytest.approx(1.9)
    cmd = settle(core, seconds=1.0, depth=-1.0)       # engaged: integrates from there
    assert 1.9 < cmd.depth < 2.3


def test_recalibration_takes_the_current_head_pose_as_neutral():
    core = MappingCore()
    assert not core.recalibrate()[0]                   # no face yet
    settle(core, pitch=0.2, yaw=0.3)
    ok, _ = core.recalibrate()
    assert ok
    cmd = settle(core, pitch=0.2, yaw=0.3)
    assert cmd.yaw_rate == pytest.approx(0.0, abs=1e-3)
    assert cmd.camera_tilt == pytest.approx(0.0, abs=1e-3)


def test_buttons_raise_edge_events():
    core = MappingCore()
    _, events = core.set_joy([0.0] * 5, [0, 0, 1, 1, 1], 1, 0.0)
    assert events == ['recalibrate', 'mode']
    _, events = core.set_joy([0.0] * 5, [0, 0, 1, 1, 1], 1, 0.04)
    assert events == []


def test_heading_mode_p_controller_on_odom():
    core = MappingCore(replace(MappingConfig(), yaw_mode='heading', heading_kp=1.0))
    core.set_odom_yaw(0.5, 1, 0.0)
    settle(core, seconds=0.1)                          # engaging takes the reference
    for _ in range(100):
        t = core._last_step + 0.04
        core.set_odom_yaw(0.5, 1, t)
        cmd = feed(core, t, yaw=0.4)
    expected = 1.0 * ((0.4 - 0.08) * 0.6 / 0.52)      # heading offset, vehicle still at ref
    assert cmd.yaw_rate == pytest.approx(min(expected, 0.6), rel=1e-3)
    for _ in range(50):                                # vehicle has reached the target
        t = core._last_step + 0.04
        core.set_odom_yaw(0.5 + expected, 1, t)
        cmd = feed(core, t, yaw=0.4)
    assert cmd.yaw_rate == pytest.approx(0.0, abs=1e-3)
    # Without odom the heading controller cannot work: the yaw rate is zero.
    t = core._last_step + 1.0
    assert feed(core, t, yaw=0.4).yaw_rate == 0.0


@pytest.mark.parametrize('change, reason', [
    ({'gain': [1.0] * 24}, '25'),
    ({'gain': [math.inf] + [0.0] * 24}, 'finite'),
    ({'u_min': [1.0] * 5, 'u_max': [0.0] * 5}, 'u_min[0] = 1 must be below u_max[0] = 0'),
    ({'dead_band': [0.6, 0.0, 0.0, 0.0, 0.0]}, 'dead_band[0] = 0.6 swallows'),
    ({'initial_depth': 5.0, 'max_depth': 2.0}, 'initial_depth = 5 must lie in'),
    ({'tau': [0.1, 0.1, 0.0, 0.1, 0.1]}, 'time constants'),
    ({'yaw_mode': 'absolute'}, 'yaw_mode'),
    ({'head_timeout': -1.0}, 'head_timeout'),
])
def test_reconfigure_refuses_bad_values_and_keeps_old(change, reason):
    core = MappingCore()
    old = core.config
    assert reason in core.reconfigure(replace(old, **change))
    assert core.config is old


def test_nothing_seen_stamps_the_commands_it_turns_neutral():
    # "No hand" and "no face" are frames too: the neutral gripper, yaw and tilt carry
    # their stamps, not the gamepad's (up to a period older).
    core = MappingCore()
    settle(core, pitch=-0.3, yaw=0.4, fwd=0.6, openness=1.0)
    now = core._last_step + 0.04
    core.set_joy([0.0, 0.6, 0.0, 0.0, 0.0], [0, 0, 0, 0, 1], 400, now)
    core.set_hand([], [], 500, now)
    core.set_head((0.0, 0.0, 0.0, 0.0), 500, now)
    cmd = core.step(now)
    assert cmd.gripper == 0.0 and cmd.yaw_rate == 0.0
    assert cmd.stamps == {'cmd_vel': 500, 'cmd_depth': 400, 'cmd_camera_tilt': 500,
                          'cmd_gripper': 500}
    # Once older than its timeout, a frame stamps nothing: the gamepad's stamp is left.
    later = now + max(core.config.hand_timeout, core.config.head_timeout) + 0.01
    core.set_joy([0.0, 0.6, 0.0, 0.0, 0.0], [0, 0, 0, 0, 1], 300, later)
    assert set(core.step(later).stamps.values()) == {300}
