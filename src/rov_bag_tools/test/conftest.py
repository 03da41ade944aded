# SPDX-License-Identifier: Apache-2.0
"""Fixtures of rov_bag_tools' tests."""
from pathlib import Path

import pytest


@pytest.fixture
def quick_acks() -> dict[str, str]:
    """Give the environment for a bag_play whose wait for acknowledgements is short.

    A 100 ms writer heartbeat (fastdds_quick_acks.xml says why), so that bag_play's wait
    for its reliable subscribers' acknowledgements before it exits takes 0.1 s instead of
    Fast DDS's 3 s. test_loop_and_clock keeps the defaults.
    """
    return {'FASTRTPS_DEFAULT_PROFILES_FILE':
            str(Path(__file__).with_name('fastdds_quick_acks.xml'))}
