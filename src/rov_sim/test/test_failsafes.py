# SPDX-License-Identifier: Apache-2.0
"""The simulator's pilot-input and GCS failsafes, step by step, against ArduSub's sequence.

ROS-free and socket-free: the Simulator core, driven in simulated time. The reference is
ArduSub/failsafe.cpp (Sub::failsafe_pilot_input_check, Sub::failsafe_gcs_check) and what
ArduSub SITL (ArduPilot 2598e9d4, defaults) did over a 10 s cut of the ground station
while armed in ALT_HOLD: "Disarming motors" about 5 s in, still ALT_HOLD, "GCS Failsafe
Cleared" when heartbeats came back, still disarmed (docs/rov_sim.md, Failsafes).
"""
import pytest
from rov_sim.simulator import ALT_HOLD, MANUAL, Simulator, SURFACE

from rov_sim.config import make_config

pytestmark = pytest.mark.unit

GCS_RATE = 25.0  # Hz of MANUAL_CONTROL and HEARTBEAT, as the bridge sends sticks


def run(sim: Simulator, seconds: float, gcs: bool, dt: float = 1.0 / GCS_RATE) -> None:
    """Step for `seconds`; with gcs, a HEARTBEAT and neutral MANUAL_CONTROL every dt."""
    end = sim.time + seconds
    while sim.time < end - 1e-9:
        if gcs:
            sim.gcs_heartbeat()
            sim.command_manual(0, 0, 500, 0)
        sim.step(dt)


def texts_since(sim: Simulator, start: float) -> list[tuple[float, str]]:
    out = []
    for line in sim.counters.events:
        t, text = line.split(' ', 1)
        if float(t) >= start - 1e-9:
            out.append((float(t), text))
    return out


def dive_armed(overrides: dict) -> Simulator:
    sim = Simulator(make_config(overrides))
    run(sim, 1.0, gcs=True)
    assert sim.set_mode(ALT_HOLD) == 0 and sim.arm() == 0
    run(sim, 2.0, gcs=True)
    assert sim.armed and not sim.failsafe_pilot and not sim.failsafe_gcs
    return sim


def test_a_gcs_cut_as_sitl_saw_it_disarms_keeps_the_mode_and_clears_on_return():
    # SITL compiles the pilot-input failsafe out (failsafe.cpp: #if CONFIG_HAL_BOARD !=
    # HAL_BOARD_SITL), so only the GCS failsafe acts: FS_GCS_ENABLE 2, FS_GCS_TIMEOUT 5 s.
    sim = dive_armed({'fs_pilot_input': 0})
    cut = sim.time
    run(sim, 10.0, gcs=False)
    assert not sim.armed and sim.mode == ALT_HOLD and sim.failsafe_gcs
    run(sim, 3.0, gcs=True)
    events = texts_since(sim, cut)
    assert [text for _, text in events] == [
        'MYGCS: 255, heartbeat lost', 'Disarming motors', 'GCS Failsafe Cleared']
    disarmed_at = events[1][0] - cut
    assert 4.9 <= disarmed_at <= 5.1, disarmed_at
    assert events[2][0] - cut == pytest.approx(10.0, abs=0.1)  # as soon as it is back
    # Nothing re-arms or changes the mode afterwards: the pilot does that.
    assert not sim.armed and sim.mode == ALT_HOLD and not sim.failsafe_gcs


def test_a_cut_on_the_real_vehicle_trips_the_pilot_input_failsafe_first():
    # ArduSub's defaults on hardware: FS_PILOT_INPUT 2 after FS_PILOT_TIMEOUT 3 s, then
    # the GCS one at 5 s only warns (the vehicle is disarmed already: no action, and so
    # nothing to clear when the link comes back).
    sim = dive_armed({})
    depth = sim.body.depth
    cut = sim.time
    run(sim, 10.0, gcs=False)
    run(sim, 2.0, gcs=True)
    events = texts_since(sim, cut)
    assert [text for _, text in events] == [
        'Lost manual control', 'Disarming motors', 'MYGCS: 255, heartbeat lost',
        'Pilot input restored']
    assert events[0][0] - cut == pytest.approx(3.0, abs=0.1)
    assert events[1][0] == events[0][0]  # the same check disarms
    assert events[2][0] - cut == pytest.approx(5.0, abs=0.1)
    assert not sim.armed and sim.mode == ALT_HOLD
    assert sim.body.depth == pytest.approx(depth, abs=0.05)  # neutral buoyancy: it stays


def test_the_bridge_timeout_of_1_s_disarms_a_second_into_the_cut():
    # The bridge lowers FS_PILOT_TIMEOUT to 1 s on connect (its pilot_timeout).
    sim = dive_armed({'fs_pilot_timeout': 1.0})
    cut = sim.time
    run(sim, 2.0, gcs=False)
    events = texts_since(sim, cut)
    assert [text for _, text in events[:2]] == ['Lost manual control', 'Disarming motors']
    assert events[0][0] - cut == pytest.approx(1.0, abs=0.1)
    assert sim.mode == ALT_HOLD


@pytest.mark.parametrize('action, mode_after, armed_after', [
    (1, MANUAL, True),  # warn only
    (3, ALT_HOLD, True),  # enter depth hold
    (4, SURFACE, True),  # enter surface mode
])
def test_gcs_failsafe_actions_act_once(action, mode_after, armed_after):
    sim = Simulator(make_config({'fs_pilot_input': 0, 'fs_gcs_enable': action}))
    run(sim, 1.0, gcs=True)
    sim.arm()
    run(sim, 1.0, gcs=True)
    cut = sim.time
    run(sim, 40.0, gcs=False)
    assert sim.mode == mode_after and sim.armed == armed_after
    texts = [text for _, text in texts_since(sim, cut)]
    # The warning every 30 s while the GCS stays away; the action once.
    assert texts == ['MYGCS: 255, heartbeat lost'] * 2
    sim.set_mode(MANUAL)
    run(sim, 1.0, gcs=False)
    assert sim.mode == MANUAL  # not re-applied while the same loss lasts
    run(sim, 1.0, gcs=True)
    assert texts_since(sim, cut)[-1][1] == 'GCS Failsafe Cleared'


def test_no_gcs_failsafe_before_a_gcs_was_seen_or_while_disarmed():
    sim = Simulator(make_config({'fs_pilot_input': 0}))
    run(sim, 10.0, gcs=False)
    assert sim.counters.events == []  # never seen a GCS: nothing to lose
    run(sim, 1.0, gcs=True)
    run(sim, 6.0, gcs=False)
    assert [text for _, text in texts_since(sim, 0.0)] == ['MYGCS: 255, heartbeat lost']
    assert not sim.failsafe_gcs  # disarmed: warned, not latched
    run(sim, 1.0, gcs=True)
    assert [text for _, text in texts_since(sim, 0.0)] == ['MYGCS: 255, heartbeat lost']


def test_fs_gcs_timeout_is_a_vehicle_parameter():
    sim = Simulator(make_config({'fs_gcs_timeout': 2.0}))
    assert sim.get_param('FS_GCS_TIMEOUT') == 2.0
