# SPDX-License-Identifier: Apache-2.0
"""The grasp feedback core: events from the gripper command and the jaw, rumble patterns."""
import pytest
from rov_teleop_mapping.grasp_feedback import (
    GraspConfig,
    GraspDetector,
    PATTERNS,
    RumblePlayer,
)

pytestmark = pytest.mark.unit
DT = 0.05  # s between jaw samples (the simulator's joint_states rate is 20-50 Hz)


class Jaws:
    """A Newton gripper's jaws as a jaw sensor (or the simulator) would report them.

    The command drives them at 1/stroke_time; an object stops them.
    """

    def __init__(self, opening: float = 1.0, stop_at: float | None = None,
                 stroke_time: float = 2.0) -> None:
        self.opening, self.stop_at, self.stroke_time = opening, stop_at, stroke_time
        self.velocity = 0.0

    def step(self, dt: float) -> None:
        target = self.opening + self.velocity / self.stroke_time * dt
        floor = self.stop_at if self.stop_at is not None and self.opening >= self.stop_at \
            else 0.0
        self.opening = min(1.0, max(floor, target))


def run(detector: GraspDetector, jaws: Jaws | None, t0: float, seconds: float,
        command: float | None = None, measured: bool = True) -> list:
    """Drive for `seconds` from t0: the command once at t0, jaw samples every DT."""
    events = []
    t = t0
    if command is not None:
        if jaws is not None:
            jaws.velocity = command
        events += detector.command(t, command)
    steps = round(seconds / DT)
    for _ in range(steps):
        t += DT
        if jaws is not None:
            jaws.step(DT)
        if measured and jaws is not None:
            events += detector.jaw(t, jaws.opening)
        else:
            events += detector.update(t)
    return events


def kinds(events) -> list[str]:
    return [e.kind for e in events]


def test_jaws_that_stop_before_the_closed_end_while_closing_have_closed_on_an_object():
    jaws = Jaws(stop_at=0.5)
    d = GraspDetector()
    # The jaws travel 1.0 -> 0.5 in 1 s; while they move there is no event.
    assert run(d, jaws, 0.0, 1.0, command=-1.0) == []
    events = run(d, jaws, 1.0, 1.0)
    assert kinds(events) == ['grasp']
    grasp = events[0]
    assert grasp.opening == pytest.approx(0.5, abs=0.01)
    # Felt within stall_time (+ a sample) of the jaws stopping, not before.
    assert 1.0 + 0.3 - 1e-6 <= grasp.t <= 1.0 + 0.3 + 2 * DT
    assert d.held is True and grasp.message().startswith('grasp: ')
    # Holding the close command on a held object says nothing more.
    assert run(d, jaws, 2.0, 3.0) == []


def test_a_slow_close_is_not_taken_for_a_stop():
    jaws = Jaws(stop_at=0.3)
    d = GraspDetector()
    events = run(d, jaws, 0.0, 6.0, command=-0.12)  # 0.06 of the stroke a second
    assert events == []
    assert jaws.opening > 0.6
    assert kinds(run(d, jaws, 6.0, 6.0)) == ['grasp']


def test_a_late_jaw_sensor_is_not_taken_for_a_stop():
    # A starved process or a slow link delivers no jaw sample for half a second while the
    # jaws close (within jaw_timeout): the silence says nothing about the jaws.
    jaws = Jaws(stop_at=0.2)
    d = GraspDetector()
    assert run(d, jaws, 0.0, 0.4, command=-1.0) == []
    assert run(d, jaws, 0.4, 0.5, measured=False) == []    # jaws move on, unseen
    # Samples again: the jaws were moving all along, no grasp; they stop at 0.2 later.
    events = run(d, jaws, 0.9, 2.0)
    assert kinds(events) == ['grasp']
    assert events[0].opening == pytest.approx(0.2, abs=0.01)


def test_jaws_that_reach_the_closed_end_closed_on_nothing():
    jaws = Jaws()
    d = GraspDetector()
    events = run(d, jaws, 0.0, 3.0, command=-1.0)
    assert kinds(events) == ['closed_empty'] and d.held is False
    assert events[0].t >= 2.0 + 0.3 - 1e-6


def test_an_open_command_that_opens_the_jaw_releases_the_object():
    jaws = Jaws(stop_at=0.5)
    d = GraspDetector()
    assert kinds(run(d, jaws, 0.0, 2.0, command=-1.0)) == ['grasp']
    jaws.stop_at = None
    events = run(d, jaws, 2.0, 1.0, command=1.0)
    assert kinds(events) == ['release'] and d.held is False
    # Felt once the jaw has opened by slip_motion (0.05 of the stroke: 0.1 s at full speed).
    assert events[0].t <= 2.0 + 0.1 + 2 * DT
    assert run(d, jaws, 3.0, 2.0) == []


def test_a_held_object_that_slides_out_is_a_slip_and_the_closed_end_is_not_reported_too():
    jaws = Jaws(stop_at=0.5)
    d = GraspDetector()
    assert kinds(run(d, jaws, 0.0, 2.0, command=-1.0)) == ['grasp']
    jaws.stop_at = None   # the object slips out of the jaws; the close command is on
    events = run(d, jaws, 2.0, 3.0)
    assert kinds(events) == ['slip'] and 'slid out' in events[0].text
    assert d.held is False


def test_a_jaw_pushed_open_without_an_open_command_is_a_slip():
    d = GraspDetector()
    jaws = Jaws(stop_at=0.5)
    assert kinds(run(d, jaws, 0.0, 2.0, command=-1.0)) == ['grasp']
    run(d, jaws, 2.0, 0.5, command=0.0)
    assert kinds(d.jaw(2.6, 0.6)) == ['slip']


def test_resting_jaws_and_a_gripper_that_does_not_answer_give_no_grasp():
    jaws = Jaws(opening=0.8)
    d = GraspDetector()
    assert run(d, jaws, 0.0, 5.0) == []            # resting, no command
    jaws.stroke_time = 1e9                          # the motor does not turn
    assert run(d, jaws, 5.0, 2.0, command=-1.0) == []


def test_without_a_jaw_sensor_only_the_end_of_a_full_close_is_inferred():
    d = GraspDetector()
    # Dead-reckoned: a full stroke at full speed takes stroke_time (2 s) from open.
    events = run(d, None, 0.0, 1.9, command=-1.0, measured=False)
    assert events == [] and d.opening(1.9) == pytest.approx(0.05, abs=0.03)
    events = run(d, None, 1.9, 0.3, measured=False)
    assert kinds(events) == ['closed'] and d.held is None
    assert 'not measured' in events[0].text
    events = run(d, None, 2.2, 2.5, command=1.0, measured=False)   # open all the way
    assert kinds(events) == ['release'] and d.held is False
    assert d.opening(4.7) == 1.0
    # A half-speed close takes twice as long.
    events = run(d, None, 4.7, 3.8, command=-0.5, measured=False)
    assert events == []
    assert kinds(run(d, None, 8.5, 0.5, measured=False)) == ['closed']


def test_a_jaw_sensor_that_goes_silent_falls_back_to_the_estimate():
    jaws = Jaws()
    d = GraspDetector(GraspConfig(jaw_timeout=0.5))
    run(d, jaws, 0.0, 0.5, command=-1.0)
    assert d.measured(0.5)
    assert d.opening(0.5) == pytest.approx(0.75, abs=0.03)
    # No more samples: from 1 s on it is an estimate, and it goes on closing.
    assert not d.measured(1.1)
    assert d.opening(1.1) == pytest.approx(0.45, abs=0.03)
    assert kinds(run(d, None, 1.1, 1.5, measured=False)) == ['closed']


def test_bad_values_are_refused():
    with pytest.raises(ValueError, match='stroke_time'):
        GraspDetector(GraspConfig(stroke_time=0.0))
    with pytest.raises(ValueError, match='stall_fraction'):
        GraspDetector(GraspConfig(stall_fraction=1.5))
    d = GraspDetector()
    with pytest.raises(ValueError, match='not a number'):
        d.command(0.0, float('nan'))
    with pytest.raises(ValueError, match='not a number'):
        d.jaw(0.0, float('inf'))
    assert d.held is False and d.velocity == 0.0   # nothing taken from the bad input


def test_each_event_plays_its_pulse_pattern_and_ends_in_silence():
    player = RumblePlayer()
    player.play('slip', 10.0)
    sent = []
    k = 0
    while player.playing:
        t = 10.0 + k * 0.01   # polled every 10 ms
        value = player.due(t)
        if value is not None:
            sent.append((t - 10.0, value))
        k += 1
    assert [v for _, v in sent] == [0.9, 0.0, 0.9, 0.0, 0.9, 0.0]
    assert [at for at, _ in sent] == pytest.approx([0.0, 0.1, 0.2, 0.3, 0.4, 0.5], abs=0.015)
    assert player.due(t + 1.0) is None
    # A new event replaces the one playing; the intensity is scaled and kept in 0..1.
    soft = RumblePlayer(scale=0.5)
    soft.play('grasp', 0.0)
    assert soft.due(0.0) == 0.5
    soft.play('release', 0.1)
    assert soft.due(0.1) == 0.25 and soft.due(0.35) == 0.125
    assert soft.due(0.5) is None and soft.due(0.55) == 0.0   # 0.2 s after the late step
    # Polled late (a stalled node), every step still goes out, each as long as written.
    late = RumblePlayer()
    late.play('slip', 0.0)
    sent = [(0.35, late.due(0.35))]
    t = 0.35
    while late.playing:
        t += 0.01
        value = late.due(t)
        if value is not None:
            sent.append((t, value))
    assert [v for _, v in sent] == [0.9, 0.0, 0.9, 0.0, 0.9, 0.0]
    assert [b - a for (a, _), (b, _) in zip(sent, sent[1:])] == \
        pytest.approx([0.1] * 5, abs=0.015)
    assert set(PATTERNS) == {'grasp', 'closed', 'closed_empty', 'slip', 'release'}
    assert all(0.0 <= i <= 1.0 and s > 0 for p in PATTERNS.values() for i, s in p)
