# SPDX-License-Identifier: Apache-2.0
"""The Newton gripper, the camera tilt servo and grasping objects in the world."""
import math

import pytest
from rov_sim.gripper import CameraTilt, GripperParams, NewtonGripper, TiltParams
from rov_sim.simulator import ACCEPTED, DENIED, FAILED, Simulator

from rov_sim.config import make_config

pytestmark = pytest.mark.unit


def gripper(opening=0.5):
    return NewtonGripper(GripperParams(stroke_time=2.0, deadband_us=25.0, max_opening=0.1),
                         opening)


@pytest.mark.parametrize('pwm', [1500, 1475, 1525, 1510])
def test_dead_band_stops_the_motor(pwm):
    g = gripper()
    g.set_pwm(pwm)
    g.step(1.0)
    assert g.opening == 0.5


def test_grab_side_closes_release_side_opens_proportionally():
    g = gripper()
    g.set_pwm(1900)
    g.step(0.5)
    assert g.opening == pytest.approx(0.25)  # full speed: whole stroke in 2 s
    g.set_pwm(1100)
    g.step(0.5)
    assert g.opening == pytest.approx(0.5)
    g.set_pwm(1325)  # 150 of the 375 us beyond the dead band: 40 % speed
    g.step(0.5)
    assert g.opening == pytest.approx(0.6)


def test_end_stops_stall_the_motor():
    g = gripper()
    g.set_pwm(1100)
    g.step(5.0)
    assert g.opening == 1.0 and g.stalled
    g.set_pwm(1900)
    g.step(5.0)
    assert g.opening == 0.0 and g.stalled


def test_closing_stops_on_an_object_between_the_jaws():
    g = gripper(opening=1.0)
    g.set_pwm(1900)
    for _ in range(300):
        g.step(0.01, object_gap=0.04)
    assert g.gap == pytest.approx(0.04)
    assert g.stalled and g.closing_on(0.04)


def test_object_wider_than_the_gap_does_not_stop_the_jaws():
    g = gripper(opening=0.2)  # 2 cm gap, object 4 cm
    g.set_pwm(1900)
    g.step(1.0, object_gap=0.04)
    assert g.opening == 0.0


def test_pwm_is_clamped_and_nan_stops():
    g = gripper()
    assert g.set_pwm(2500) == 1900
    assert g.set_pwm(float('nan')) == 1500


def test_camera_tilt_range_and_slew():
    tilt = CameraTilt(TiltParams(limit_deg=45.0, rate_deg=90.0))
    assert tilt.set_target(80.0) == 45.0
    tilt.step(0.25)
    assert tilt.angle_deg == pytest.approx(22.5)
    tilt.step(1.0)
    assert tilt.angle_deg == 45.0 and tilt.pwm() == 1900
    tilt.set_target(-45.0)
    tilt.step(2.0)
    assert tilt.pwm() == 1100
    assert tilt.set_target(float('nan')) == -45.0


def drive(sim, seconds, x=0, z=500, r=0):
    for _ in range(round(seconds * 100)):
        sim.command_manual(x, 0, z, r)
        sim.step(0.01)


def settle_on_floor(sim):
    drive(sim, 12.0, z=0)  # full down to the floor clearance


def test_pick_and_place_in_process():
    cfg = make_config({'sea_floor_depth': 3.0, 'object_x': [1.3], 'object_y': [0.0],
                       'drop_zone_x': 1.0, 'drop_zone_y': 2.0, 'drop_zone_radius': 0.5})
    sim = Simulator(cfg)
    assert sim.arm() == ACCEPTED
    settle_on_floor(sim)
    obj = sim.snapshot().objects[0]
    assert obj.depth == pytest.approx(3.0 - 0.025)
    # Jaws 0.3 m ahead: stop with them over the object (x = 1.0).
    while sim.body.x < 1.0 - 0.02:
        drive(sim, 0.02, x=150, z=500)
    drive(sim, 2.0)  # let the surge decay
    assert abs(sim.world.jaw_position(sim.body)[0] - 1.3) < 0.2
    assert sim.gripper_action(grab=True) == ACCEPTED
    drive(sim, 2.0)
    snap = sim.snapshot()
    assert snap.held_object == 'sample'
    assert snap.gripper_opening == pytest.approx(0.05 / 0.1)  # stopped on the 5 cm object
    # Carry it: rise, turn left 90 deg, drive 2 m north.
    drive(sim, 2.0, z=800)
    start_yaw = sim.body.yaw
    while sim.body.yaw - start_yaw < math.pi / 2 - 0.05:
        drive(sim, 0.02, r=-400)
    drive(sim, 1.0)
    while sim.world.jaw_position(sim.body)[1] < 2.0:
        drive(sim, 0.02, x=300)
    drive(sim, 2.0)
    held = sim.snapshot().objects[0]
    jaw = sim.world.jaw_position(sim.body)
    assert (held.x, held.y, held.depth) == pytest.approx(jaw)
    assert held.held
    assert sim.gripper_action(grab=False) == ACCEPTED
    drive(sim, 10.0)
    placed = sim.snapshot().objects[0]
    assert not placed.held and placed.delivered
    assert placed.depth == pytest.approx(3.0 - 0.025)
    assert any('delivered sample' in e for e in sim.counters.events)


def test_closing_away_from_objects_grasps_nothing():
    sim = Simulator(make_config({'fs_pilot_input': 0}))
    sim.gripper_action(grab=True)
    sim.step(3.0)
    assert sim.snapshot().held_object == '' and sim.gripper.opening == 0.0


def test_servo_channel_rules():
    sim = Simulator()
    assert sim.set_servo(11, 1900) == ACCEPTED and sim.gripper.pwm == 1900
    for channel in (1, 6, 8):
        assert sim.set_servo(channel, 1600) == DENIED
    assert sim.set_servo(17, 1500) == DENIED
    assert sim.set_servo(11, float('nan')) == DENIED
    assert sim.set_servo(12, 1234) == ACCEPTED and sim.snapshot().servo[11] == 1234
    sim.reconfigure('grip_enable', 0)
    assert sim.gripper_action(True) == FAILED
