# SPDX-License-Identifier: Apache-2.0
"""Continuous openness: calibrated on the real keypoints, fist ~0, open ~1."""

import numpy as np
import pytest
from rov_teleop_perception.datasets import row_to_pixels
from rov_teleop_perception.openness import (
    calibrate,
    FIST_RATIO,
    hand_openness,
    OPEN_RATIO,
    openness_ratios,
    ratio_to_openness,
)
from rov_teleop_perception.preprocess import LandmarkError

pytestmark = pytest.mark.unit


def synthetic_hand(curl: float) -> np.ndarray:
    """Build a hand facing the camera, fingers up, each folded by curl (0 straight, 1 fist).

    A finger bends toward the palm, away from the image plane, so in the image its
    segments only shorten: segment k's projected length is length * cos(sum of the
    bends up to it), which brings the tip down toward the knuckle and then the wrist.
    """
    pts = np.zeros((21, 2))
    pts[0] = (300.0, 400.0)
    pts[1:5] = [(260.0, 370.0), (240.0, 340.0), (230.0, 315.0), (225.0, 295.0)]
    for finger, x in enumerate((-45.0, -15.0, 15.0, 45.0)):
        base = 5 + 4 * finger
        point = np.array([300.0 + x, 300.0])
        pts[base] = point
        angle = 0.0
        for seg, (length, bend) in enumerate(((45.0, 1.6), (30.0, 1.6), (25.0, 0.0))):
            angle += curl * bend
            point = point + (0.0, -length * np.cos(angle))
            pts[base + 1 + seg] = point
    return pts


def test_calibration_constants_match_the_real_keypoints(real_rows):
    features, labels = real_rows
    fist, open_ = calibrate(features, labels)
    assert fist == pytest.approx(FIST_RATIO, abs=0.01)
    assert open_ == pytest.approx(OPEN_RATIO, abs=0.01)


def test_fists_near_zero_open_hands_near_one(real_rows):
    features, labels = real_rows
    values = ratio_to_openness(openness_ratios(features))
    assert np.median(values[labels == 1]) == pytest.approx(0.0, abs=0.01)
    assert np.median(values[labels == 0]) == pytest.approx(1.0, abs=0.01)
    assert np.mean(values[labels == 1] < 0.35) > 0.9
    assert np.mean(values[labels == 0] > 0.7) > 0.9
    # As a classifier on its own it would already separate most rows.
    assert np.mean((values > 0.5) == (labels == 0)) > 0.97


def test_pixels_and_rows_agree(real_rows):
    features, _ = real_rows
    for row in features[::150]:
        pixels = row_to_pixels(row)
        assert hand_openness(pixels) == pytest.approx(
            float(ratio_to_openness(openness_ratios(row[None])[0])), abs=1e-9)


def test_monotonic_in_finger_curl():
    values = [hand_openness(synthetic_hand(c)) for c in np.linspace(0.0, 1.0, 11)]
    assert values[0] > 0.85  # straight fingers (short ones: real open hands reach 1)
    assert values[-1] == 0.0
    assert all(a > b or b == 0.0 for a, b in zip(values, values[1:], strict=False))


def test_scale_and_z_invariant():
    hand = synthetic_hand(0.4)
    value = hand_openness(hand)
    assert 0.0 < value < 1.0
    assert hand_openness(hand * 2.5 + 40.0) == pytest.approx(value)
    with_z = np.hstack([hand, np.random.default_rng(0).normal(0, 30, (21, 1))])
    assert hand_openness(with_z) == pytest.approx(value)


def test_bad_input_is_refused():
    hand = synthetic_hand(0.0)
    hand[12, 0] = np.nan
    with pytest.raises(LandmarkError):
        hand_openness(hand)
    with pytest.raises(LandmarkError):
        hand_openness(np.zeros((5, 2)))
    with pytest.raises(LandmarkError, match='palm'):
        hand_openness(np.zeros((21, 2)))
