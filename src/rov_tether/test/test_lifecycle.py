# SPDX-License-Identifier: Apache-2.0
"""StartsOrCleansUp: a failed or interrupted start is cleaned up, then the error goes on."""
import pytest
from rov_tether.lifecycle import StartsOrCleansUp
from rov_tether.main_job import MainJobTether
from rov_tether.rig import TetherRig

pytestmark = pytest.mark.unit


class Rig(StartsOrCleansUp):
    def __init__(self, error: BaseException | None) -> None:
        self.error = error
        self.made: list[str] = []
        self.stopped = 0

    def _start(self) -> None:
        self.made.append('namespaces')
        if self.error is not None:
            raise self.error
        self.made.append('relay')

    def stop(self) -> None:
        self.stopped += 1
        self.made.clear()


def test_a_good_start_returns_the_rig_and_cleans_nothing():
    rig = Rig(None)
    assert rig.start() is rig
    assert rig.made == ['namespaces', 'relay'] and rig.stopped == 0


@pytest.mark.parametrize('error', [RuntimeError('relay did not start'), KeyboardInterrupt()])
def test_a_failed_or_interrupted_start_is_undone_before_the_error(error):
    rig = Rig(error)
    with pytest.raises(type(error)):
        rig.start()
    assert rig.made == [] and rig.stopped == 1


def test_both_tether_rigs_use_it():
    for cls in (MainJobTether, TetherRig):
        assert issubclass(cls, StartsOrCleansUp)
        assert 'start' not in vars(cls)
