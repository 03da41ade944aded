# SPDX-License-Identifier: Apache-2.0
"""The run summary's figures that do not need a run."""
import pytest
from rov_teleop_bringup.golden import Series
from rov_teleop_bringup.session_report import delivery_reason, engaged_share, RunSummary

pytestmark = [pytest.mark.unit, pytest.mark.timeout(10)]


def test_engaged_share_is_weighted_by_time_not_by_message():
    # engaged 0-60 s, a 2 s disengage, engaged again to the end at 72 s: three messages.
    series = Series('bool', times=[0.0, 60.0, 62.0], stamps=[None] * 3,
                    values=[{'engaged': 1.0}, {'engaged': 0.0}, {'engaged': 1.0}])
    assert engaged_share(series, 72.0) == pytest.approx(70.0 / 72.0)


def test_engaged_share_of_one_message():
    series = Series('bool', times=[5.0], stamps=[None], values=[{'engaged': 1.0}])
    assert engaged_share(series, 5.0) == pytest.approx(1.0)
    assert engaged_share(series, 10.0) == pytest.approx(1.0)


def test_engaged_share_counts_from_the_session_start_not_the_start_up():
    # Latched 'not engaged' from 18 s before the session (a --rate 5 run's start-up on
    # simulated time), engaged 2-66 s of a 72 s session.
    series = Series('bool', times=[-18.0, 2.0, 66.0], stamps=[None] * 3,
                    values=[{'engaged': 0.0}, {'engaged': 1.0}, {'engaged': 0.0}])
    assert engaged_share(series, 72.0) == pytest.approx(64.0 / 72.0)


def grasps(*changes: tuple[float, str]) -> Series:
    return Series('event', times=[t for t, _ in changes], stamps=[None] * len(changes),
                  values=[{'grasped': name} for _, name in changes])


def test_delivery_reason_names_the_grasp_and_the_release():
    summary = RunSummary(delivered=['sample'])
    line = delivery_reason(summary, grasps((-5.0, ''), (42.7, 'sample'), (56.2, '')), [])
    assert line == 'sample delivered: grasped at 42.7 s, released there at 56.2 s'


def test_delivery_reason_after_a_tether_outage_that_disarmed_the_vehicle():
    # The failsafe's STATUSTEXTs were sent into the dark link: the state tells.
    events = [(0.0, 'vehicle connected'), (0.0, 'mode ALT_HOLD'), (0.0, 'armed'),
              (33.1, 'link lost (link lost: no vehicle heartbeat for over 3 s)'),
              (40.4, 'vehicle connected'), (40.4, 'disarmed'), (40.5, '"Pilot input restored"')]
    line = delivery_reason(RunSummary(delivered=[]), grasps((-5.0, '')), events)
    assert line == ('not delivered: it came back disarmed at 40.4 s after the link was lost '
                    'at 33.1 s (its failsafes disarm it when pilot input and heartbeats '
                    'stop) and was not armed again, before anything was grasped')


def test_delivery_reason_for_a_failsafe_on_a_live_link_quotes_the_vehicle():
    events = [(0.0, 'armed'), (45.0, '"Lost manual control"'), (45.0, 'disarmed')]
    line = delivery_reason(RunSummary(delivered=[]), grasps((42.7, 'sample')), events)
    assert line == ('not delivered: the vehicle disarmed at 45.0 s ("Lost manual control") '
                    'and was not armed again, with sample still in the jaws')


def test_delivery_reason_without_ground_truth_or_a_grasp():
    assert delivery_reason(RunSummary(delivered=None), None, []).startswith('unknown')
    assert delivery_reason(RunSummary(delivered=[]), grasps((-1.0, '')), []) == \
        'not delivered: nothing was grasped'
