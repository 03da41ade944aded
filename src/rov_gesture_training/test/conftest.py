# SPDX-License-Identifier: Apache-2.0
"""Fixtures of the training tests: the real keypoints, read once per run."""
import functools

import pytest
from rov_teleop_perception.datasets import read_keypoint_csv

KEYPOINTS_CSV = 'keypoints/kazuhito00_open_close.csv'


@functools.cache
def _read(path):
    return read_keypoint_csv(path)


@pytest.fixture
def real_rows(shared_data):
    """(features, labels) of the real open/closed keypoints in ../shared/data."""
    return _read(shared_data / KEYPOINTS_CSV)
