"""The run summary's figures that do not need a run."""
import pytest
from rov_teleop_bringup.golden import Series
from rov_teleop_bringup.session_report import engaged_share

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
