# SPDX-License-Identifier: Apache-2.0
import math

from hypothesis import given
from hypothesis import strategies as st
import pytest

from rov_mavlink_bridge import commands as c

pytestmark = pytest.mark.unit


def test_rep103_signs_become_mavlink_signs():
    s = c.Scaling(max_forward_speed=1.0, max_lateral_speed=1.0, max_vertical_speed=0.5,
                  max_yaw_rate=1.0)
    mc = c.twist_to_manual_control(0.5, 0.25, 0.0, 0.5, s)
    assert (mc.x, mc.y, mc.z, mc.r) == (500, -250, 500, -500)  # left + -> right +, ccw -> cw
    assert c.twist_to_manual_control(0, 0, -0.25, 0, s).z == 250  # down: below 500
    assert c.twist_to_manual_control(0, 0, 0.5, 0, s).z == 1000


def test_saturates_to_the_mavlink_ranges():
    s = c.Scaling()
    mc = c.twist_to_manual_control(50.0, -50.0, -50.0, 50.0, s)
    assert (mc.x, mc.y, mc.z, mc.r) == (1000, 1000, 0, -1000)


@given(st.floats(-3, 3), st.floats(-3, 3), st.floats(-3, 3), st.floats(-3, 3))
def test_ranges_and_inverse(vx, vy, vz, wz):
    s = c.Scaling(2.0, 1.5, 0.7, 1.3)
    mc = c.twist_to_manual_control(vx, vy, vz, wz, s)
    assert -1000 <= mc.x <= 1000 and -1000 <= mc.y <= 1000 and -1000 <= mc.r <= 1000
    assert 0 <= mc.z <= 1000
    back = c.manual_control_to_twist(mc, s)
    for got, want, full in zip(back, (vx, vy, vz, wz), (2.0, 1.5, 0.7, 1.3), strict=True):
        assert got == pytest.approx(max(-full, min(full, want)), abs=full / 400)


@pytest.mark.parametrize('bad', [math.nan, math.inf, -math.inf])
def test_non_finite_is_refused(bad):
    with pytest.raises(c.CommandError):
        c.twist_to_manual_control(bad, 0, 0, 0, c.Scaling())
    with pytest.raises(c.CommandError):
        c.depth_target_fields(bad, 100)
    with pytest.raises(c.CommandError):
        c.tilt_command(bad, 'mount_control', 1.0)
    with pytest.raises(c.CommandError):
        c.gripper_pwm(bad, c.GripperConfig())


def test_scaling_must_be_positive():
    with pytest.raises(ValueError):
        c.Scaling(max_forward_speed=0.0)
    with pytest.raises(ValueError):
        c.Scaling(max_yaw_rate=math.nan)


def test_depth_target_is_altitude_only_global_int():
    f = c.depth_target_fields(-2.0, 100.0)
    assert f['alt'] == -2.0
    assert f['coordinate_frame'] == 5 and f['type_mask'] == 0b110111111011
    assert c.depth_target_fields(1.0, 100.0)['alt'] == 0.0  # no target above the surface
    assert c.depth_target_fields(-500.0, 100.0)['alt'] == -100.0


def test_tilt_commands():
    mount = c.tilt_command(math.radians(20), 'mount_control', math.radians(45))
    assert mount.command == 205
    assert mount.params[0] == pytest.approx(20.0) and mount.params[6] == 2.0
    assert c.tilt_command(3.0, 'mount_control', math.radians(45)).params[0] == pytest.approx(45)
    gimbal = c.tilt_command(math.radians(-10), 'gimbal_manager', 1.0)
    assert gimbal.command == 1000 and gimbal.params[0] == pytest.approx(-10)
    assert math.isnan(gimbal.params[1])  # yaw left alone
    with pytest.raises(c.CommandError):
        c.tilt_command(0.0, 'laser', 1.0)


def test_gripper_pwm_is_proportional_beyond_the_dead_band():
    g = c.GripperConfig()  # ArduPilot's wiring: below neutral opens, above closes
    assert c.gripper_pwm(0.0, g) == 1500
    assert c.gripper_pwm(1.0, g) == 1100
    assert c.gripper_pwm(-1.0, g) == 1900
    small = c.gripper_pwm(0.05, g)
    assert 1450 < small < 1475  # starts past the dead band, still slow
    half = c.gripper_pwm(0.5, g)
    assert 1100 < half < 1475 and abs(half - 1500) < abs(c.gripper_pwm(0.9, g) - 1500)
    assert c.gripper_pwm(5.0, g) == 1100
    flipped = c.GripperConfig(open_sign=1)
    assert c.gripper_pwm(1.0, flipped) == 1900
    for v in (-1.0, -0.5, 0.0, 0.5, 1.0):
        assert c.pwm_to_gripper(c.gripper_pwm(v, g), g) == pytest.approx(v, abs=0.07)


def test_gripper_commands():
    servo = c.gripper_servo_command(1.0, 11, c.GripperConfig())
    assert servo.command == 183 and servo.params[:2] == (11.0, 1100.0)
    assert c.gripper_binary_command(0.3).params[1] == 0.0  # release = open
    assert c.gripper_binary_command(-0.3).params[1] == 1.0  # grab = close
    assert c.gripper_binary_command(0.0) is None


def test_mode_arm_and_interval_commands():
    assert c.set_mode_command(2).params[:2] == (1.0, 2.0)
    assert c.arm_command(True).params[0] == 1.0 and c.arm_command(False).params[0] == 0.0
    interval = c.message_interval_command(30, 10.0)
    assert interval.command == 511 and interval.params[:2] == (30.0, 100000.0)
    assert c.message_interval_command(30, 0.0).params[1] == -1.0
