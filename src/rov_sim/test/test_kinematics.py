# SPDX-License-Identifier: Apache-2.0
"""The kinematic model against closed-form results, limits and determinism."""
import math

import pytest
from rov_sim.kinematics import BodyCommand, BodyState, KinematicParams, step, wrap_angle
from rov_sim.simulator import ALT_HOLD, Simulator

from rov_sim.config import make_config

pytestmark = pytest.mark.unit

P = KinematicParams()


def run(cmd: BodyCommand, seconds: float, dt: float = 0.01, state: BodyState | None = None,
        params: KinematicParams = P) -> BodyState:
    state = state or BodyState()
    for _ in range(round(seconds / dt)):
        state = step(state, cmd, dt, params)
    return state


def test_straight_run_matches_the_first_order_closed_form():
    v, tau, t = 0.8, P.tau_linear, 6.0
    end = run(BodyCommand(u=v), t)
    expected = v * (t - tau * (1.0 - math.exp(-t / tau)))
    assert end.x == pytest.approx(expected, rel=2e-3)
    assert end.y == pytest.approx(0.0, abs=1e-9)
    assert end.u == pytest.approx(v * (1.0 - math.exp(-t / tau)), rel=1e-9)


def test_heading_rotates_the_straight_run():
    end = run(BodyCommand(u=0.5), 4.0, state=BodyState(yaw=math.pi / 2))
    assert end.x == pytest.approx(0.0, abs=1e-9)
    assert end.y > 1.5


def test_steady_turn_is_a_circle_of_radius_v_over_omega():
    v, omega = 0.6, 0.4
    state = run(BodyCommand(u=v, r=omega), 30.0)  # settle to the steady speeds
    radius = v / omega
    # Centre of the circle: to the left of the vehicle, one radius away.
    cx = state.x - radius * math.sin(state.yaw)
    cy = state.y + radius * math.cos(state.yaw)
    points = []
    for _ in range(800):
        state = step(state, BodyCommand(u=v, r=omega), 0.02, P)
        points.append(math.hypot(state.x - cx, state.y - cy))
    assert min(points) == pytest.approx(radius, rel=1e-6)
    assert max(points) == pytest.approx(radius, rel=1e-6)


def test_depth_step_response_is_first_order_until_the_speed_limit():
    sim = Simulator(make_config({'fs_pilot_input': 0}))
    sim.arm()
    sim.set_mode(ALT_HOLD)
    gain = sim.config.depth_hold_gain
    # Small step: the hold controller stays below the speed limit, so with the heave lag
    # the depth follows the second-order closed form of two first-order stages.
    target = 0.3
    sim._pending = None
    sim.held_depth = target
    tau = sim.config.tau_vertical
    samples = []
    for _ in range(600):
        sim.step(0.01)
        samples.append((sim.time, sim.body.depth))
    a, b = gain, 1.0 / tau

    def closed(t: float) -> float:
        # Response of d'' + (1/tau) d' + (gain/tau) d = (gain/tau) target, d(0)=d'(0)=0.
        disc = b * b - 4 * a * b
        if disc >= 0:
            r1 = (-b + math.sqrt(disc)) / 2
            r2 = (-b - math.sqrt(disc)) / 2
            return target * (1 - (r2 * math.exp(r1 * t) - r1 * math.exp(r2 * t)) / (r2 - r1))
        wr, wi = -b / 2, math.sqrt(-disc) / 2
        return target * (1 - math.exp(wr * t) * (math.cos(wi * t) - wr / wi * math.sin(wi * t)))
    for t, depth in samples[::50]:
        assert depth == pytest.approx(closed(t), abs=0.01), t
    assert samples[-1][1] == pytest.approx(target, abs=0.005)


def test_direct_heave_command_follows_the_first_order_lag():
    w, tau, t = 0.3, P.tau_vertical, 2.0
    end = run(BodyCommand(w=w), t)
    assert end.w == pytest.approx(w * (1 - math.exp(-t / tau)), rel=1e-9)
    assert end.depth == pytest.approx(w * (t - tau * (1 - math.exp(-t / tau))), rel=2e-3)


def test_surface_and_floor_bound_the_depth():
    assert run(BodyCommand(w=-0.5), 5.0).depth == 0.0
    shallow = KinematicParams(sea_floor_depth=2.0, floor_clearance=0.2)
    bottom = run(BodyCommand(w=0.6), 20.0, params=shallow)
    assert bottom.depth == pytest.approx(1.8)
    assert bottom.w == 0.0


def test_commands_saturate_and_non_finite_is_zero():
    end = run(BodyCommand(u=50.0, v=float('nan'), w=float('inf'), r=-99.0), 10.0)
    assert end.u == pytest.approx(P.max_forward_speed, rel=1e-6)
    assert end.v == 0.0
    assert end.w == 0.0  # inf heave is not finite: treated as no command
    assert end.r == pytest.approx(-P.max_yaw_rate, rel=1e-6)


def test_same_inputs_give_the_same_trajectory():
    def trajectory():
        sim = Simulator(make_config({'fs_pilot_input': 0}))
        sim.arm()
        out = []
        for i in range(500):
            sim.command_manual(700 * math.sin(i / 50), 200, 400 + (i % 7) * 20, 300)
            sim.step(0.013)
            out.append((sim.body.x, sim.body.y, sim.body.depth, sim.body.yaw))
        return out
    assert trajectory() == trajectory()


def test_sitl_calibration_half_sticks():
    # DESIGN.md: on ArduSub SITL x=500 for 6 s moved about 2.6 m, r=500 for 4 s turned
    # about 150 deg, z=200 for 5 s dived to about 1.8 m.
    def drive(x=0, z=500, r=0, seconds=1.0):
        sim = Simulator(make_config({'fs_pilot_input': 0}))
        sim.arm()
        for _ in range(round(seconds * 100)):
            sim.command_manual(x, 0, z, r)
            sim.step(0.01)
        return sim.body
    assert drive(x=500, seconds=6).x == pytest.approx(2.6, abs=0.2)
    assert math.degrees(-wrap_angle(drive(r=500, seconds=4).yaw)) == pytest.approx(150, abs=12)
    assert drive(z=200, seconds=5).depth == pytest.approx(1.8, abs=0.15)
