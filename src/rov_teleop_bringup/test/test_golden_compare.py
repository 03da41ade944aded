# SPDX-License-Identifier: Apache-2.0
"""The golden comparison core: what counts as the same behaviour, and how it reports."""
import copy

import pytest
from rov_teleop_bringup.golden import compare, report, Series, Tolerances

pytestmark = pytest.mark.unit


def stamped(values, dt=0.033):
    s = Series('stamped')
    for i, v in enumerate(values):
        s.times.append(i * dt + 0.01)
        s.stamps.append(round(i * dt, 6))
        s.values.append({'linear_x': v, 'angular_z': -v})
    return s


def resampled(xs, dt=0.1):
    s = Series('resampled')
    for i, x in enumerate(xs):
        s.times.append(i * dt)
        s.stamps.append(None)
        s.values.append({'x': x, 'y': 0.0, 'z': -1.0, 'yaw': 3.1})
    return s


def events(seq):
    s = Series('events')
    for t, v in seq:
        s.times.append(t)
        s.stamps.append(None)
        s.values.append({'grasped': v})
    return s


def test_identical_runs_pass():
    golden = {'cmd_vel': stamped([0.1 * i for i in range(50)]),
              'sim_node/odom': resampled([0.05 * i for i in range(100)]),
              'sim_node/grasped': events([(0, ''), (3.0, 'crate'), (7.0, '')])}
    results = compare(golden, copy.deepcopy(golden))
    assert [r.passed for r in results] == [True, True, True]
    assert 'PASS' in report(results) and 'FAIL' not in report(results)


def test_a_changed_command_fails_and_names_the_stamp():
    golden = {'cmd_vel': stamped([0.1] * 100)}
    run = copy.deepcopy(golden)
    for i in range(40, 50):
        run['cmd_vel'].values[i] = {'linear_x': 0.5, 'angular_z': -0.1}
    (result,) = compare(golden, run)
    assert not result.passed
    text = report([result])
    assert 'FAIL' in text and 'linear_x +0.5000 vs golden +0.1000' in text
    assert 'run stamp +1.320 s' in text  # the spike, found from the run's side


def test_small_noise_and_timer_duplicates_pass():
    golden = {'cmd_vel': stamped([0.1] * 100)}
    run = copy.deepcopy(golden)
    run['cmd_vel'].values = [{'linear_x': v['linear_x'] + 0.005, 'angular_z': v['angular_z']}
                             for v in run['cmd_vel'].values]
    # A timer republishing the same stamp: the last message per stamp is the one compared.
    run['cmd_vel'].times.insert(10, 0.3)
    run['cmd_vel'].stamps.insert(10, run['cmd_vel'].stamps[9])
    run['cmd_vel'].values.insert(10, {'linear_x': 9.0, 'angular_z': 0.0})
    assert compare(golden, run)[0].passed is True


def test_a_late_reaction_within_the_timing_tolerance_passes():
    # The run does the same thing 0.1 s later (a busy machine): values and timing both
    # within tolerance. 0.4 s later is beyond the 0.25 s timing tolerance.
    steps = [0.0] * 30 + [0.5] * 30
    golden = {'cmd_vel': stamped(steps, dt=0.033)}
    assert compare(golden, {'cmd_vel': stamped([0.0] * 3 + steps[:-3], dt=0.033)})[0].passed
    late = compare(golden, {'cmd_vel': stamped([0.0] * 12 + steps[:-12], dt=0.033)})[0]
    assert not late.passed and 'not met within +-0.25 s' in late.detail


def test_lost_stamps_fail():
    # The run stopped commanding half way: later golden stamps have nothing near them.
    golden = {'cmd_vel': stamped([0.1] * 100)}
    run = {'cmd_vel': stamped([0.1] * 50)}
    (result,) = compare(golden, run)
    assert not result.passed
    assert '57/100 golden stamps have a run command within 250 ms' in result.detail


def test_commands_are_held_between_stamps():
    # The run's stamps fell on other inputs (e.g. the gamepad instead of the camera):
    # each golden command is compared with the newest run command before it.
    golden = {'cmd_vel': stamped([0.1] * 60, dt=0.033)}
    run = {'cmd_vel': stamped([0.1] * 50, dt=0.04)}
    (result,) = compare(golden, run)
    assert result.passed, result.detail
    for i in range(30, 50):
        run['cmd_vel'].values[i] = {'linear_x': 0.9, 'angular_z': -0.1}
    (result,) = compare(golden, run)
    assert not result.passed and 'linear_x +0.9000' in report([result])


def test_trajectory_drift_fails_with_time_and_error():
    golden = {'sim_node/odom': resampled([0.05 * i for i in range(100)])}
    run = {'sim_node/odom': resampled([0.08 * i for i in range(100)])}
    (result,) = compare(golden, run, Tolerances(resample_period=1.0))
    assert not result.passed
    assert any('x ' in f and 'golden' in f for f in result.failures)


def test_a_run_that_ends_early_fails():
    golden = {'sim_node/odom': resampled([0.0] * 100)}
    run = {'sim_node/odom': resampled([0.0] * 40)}
    (result,) = compare(golden, run)
    assert not result.passed and 'run ended early' in result.detail


def test_yaw_wraps_around():
    golden = {'sim_node/odom': resampled([0.0] * 30)}
    run = copy.deepcopy(golden)
    for v in run['sim_node/odom'].values:
        v['yaw'] = 3.1 - 6.283185307179586 + 0.01
    assert compare(golden, run)[0].passed is True


def test_start_up_state_is_compared_by_value_only():
    golden = {'sim_node/grasped': events([(-3.0, ''), (30.0, 'crate'), (50.0, '')])}
    run = {'sim_node/grasped': events([(-5.5, ''), (30.5, 'crate'), (50.2, '')])}
    assert compare(golden, run)[0].passed


def test_events_order_and_timing():
    golden = {'sim_node/grasped': events([(0, ''), (30.0, 'crate'), (50.0, '')])}
    late = {'sim_node/grasped': events([(0, ''), (35.0, 'crate'), (50.0, '')])}
    never = {'sim_node/grasped': events([(0, '')])}
    assert not compare(golden, late)[0].passed
    assert 'crate' in compare(golden, late)[0].failures[0]
    assert not compare(golden, never)[0].passed


def test_a_topic_missing_from_the_run_fails():
    golden = {'cmd_vel': stamped([0.1] * 10)}
    (result,) = compare(golden, {})
    assert not result.passed and 'missing from the run' in result.detail


def test_ground_truth_passing_through_a_value_between_samples_meets_it():
    golden = {'sim_node/odom': resampled([0.1 * i for i in range(100)])}   # 1 m/s
    sparse = resampled([0.1 * i for i in range(0, 100, 4)], dt=0.4)       # 2.5 Hz samples
    sparse.times = [t + 0.05 for t in sparse.times]
    assert compare(golden, {'sim_node/odom': sparse})[0].passed
    stuck = resampled([min(0.1 * i, 5.0) for i in range(100)])            # stops at 5 m
    assert not compare(golden, {'sim_node/odom': stuck})[0].passed


def session(frames, first=0, dt=0.033):
    """Head poses (the reference) and the commands they caused, as load_series gives them.

    With first > 0 the recorder missed the first head poses (it subscribed late) but not
    the commands, and its clock starts at the first head pose it caught.
    """
    head, cmd = Series('reference'), Series('stamped')
    for i in range(len(frames)):
        t = round((i - first) * dt, 6)
        if i >= first:
            head.times.append(t)
            head.stamps.append(t)
            head.values.append({'qz': frames[i], 'qw': 1.0})
        cmd.times.append(t + 0.01)
        cmd.stamps.append(t)
        cmd.values.append({'linear_x': 0.0 if i < 60 else 0.5, 'angular_z': 0.0})
    return {'head/pose': head, 'cmd_vel': cmd}


FRAMES = [0.001 * i for i in range(120)]


def test_a_run_that_missed_its_first_inputs_is_aligned_on_their_content():
    golden = session(FRAMES)
    run = session(FRAMES, first=45)   # 1.5 s of inputs never reached the recorder
    # Aligned on its first message the run looks 1.5 s early and fails ...
    unaligned = {'cmd_vel': run['cmd_vel']}
    assert not compare({'cmd_vel': golden['cmd_vel']}, unaligned)[0].passed
    # ... found in the golden by content it lines up and passes.
    results = compare(golden, run)
    assert [r.topic for r in results] == ['head/pose', 'cmd_vel']
    assert all(r.passed for r in results), report(results)
    assert 'run clock shifted by +1.485 s' in results[0].detail


def test_identical_clocks_are_reported_as_agreeing():
    results = compare(session(FRAMES), session(FRAMES))
    assert results[0].passed and 'the session clocks agree' in results[0].detail


def test_a_run_of_another_session_fails_the_alignment():
    other = session([1.0 + f for f in FRAMES])
    results = compare(session(FRAMES), other)
    assert not results[0].passed and 'not the same session' in results[0].detail


def test_the_session_zero_ignores_a_late_first_message():
    from rov_teleop_bringup.golden import session_zero
    # 30 Hz inputs received 5 ms after their stamps; the first ten arrive late, in a burst.
    receipts = [(100.0 + i / 30 + 0.005 + (max(0.0, 1.8 - i / 30) if i < 10 else 0.0),
                 50.0 + i / 30) for i in range(300)]
    assert session_zero(receipts) == pytest.approx(100.005, abs=1e-6)
    on_time = [(100.0 + i / 30, 50.0 + i / 30) for i in range(300)]
    assert session_zero(on_time) == pytest.approx(100.0, abs=1e-9)
