# SPDX-License-Identifier: Apache-2.0
"""preprocess_landmarks reproduces the real keypoints' preprocessing exactly."""

from hypothesis import given, settings
from hypothesis import strategies as st
import numpy as np
import pytest
from rov_teleop_perception.datasets import integer_scales, row_to_pixels
from rov_teleop_perception.preprocess import (
    LandmarkError,
    preprocess_batch,
    preprocess_landmarks,
    validate_features,
)

pytestmark = pytest.mark.unit


def test_every_real_row_is_reproduced_from_unfloored_pixels(real_rows):
    features, _ = real_rows
    rng = np.random.default_rng(3)
    scales = integer_scales(features)
    assert np.all(scales > 0)  # every real row is integer pixels over their max
    rebuilt = np.stack([
        preprocess_landmarks(row_to_pixels(row, scale=m, fraction=rng.uniform(0, 0.999, (21, 2))))
        for row, m in zip(features, scales, strict=True)])
    # Bit-for-bit: the classifier sees live hands exactly as it saw its training rows.
    assert np.array_equal(rebuilt, features)


def test_batch_matches_single(real_rows):
    features, _ = real_rows
    rows = features[:200]
    pixels = np.stack([row_to_pixels(row, scale=m) + 0.37
                       for row, m in zip(rows, integer_scales(rows), strict=True)])
    single = np.stack([preprocess_landmarks(p) for p in pixels])
    assert np.array_equal(preprocess_batch(pixels), single)


def test_flooring_truncates_like_int():
    pixels = np.zeros((21, 2))
    pixels[1] = (10.9, 5.99)
    pixels[2] = (-0.4, 3.0)  # int(-0.4) == 0: the app truncated toward zero
    out = preprocess_landmarks(pixels).reshape(21, 2)
    assert out[1].tolist() == [1.0, 0.5]
    assert out[2].tolist() == [0.0, 0.3]


def test_image_size_clamp_applies_when_known():
    pixels = np.zeros((21, 2))
    pixels[0] = (100.0, 100.0)
    pixels[1] = (960.2, 539.7)  # on the edge: min(int(x), W - 1)
    out = preprocess_landmarks(pixels, width=960, height=540).reshape(21, 2)
    assert out[1].tolist() == [1.0, 439.0 / 859.0]
    unclamped = preprocess_landmarks(pixels).reshape(21, 2)
    assert unclamped[1].tolist() == [1.0, 439.0 / 860.0]


def test_z_is_ignored():
    rng = np.random.default_rng(1)
    xy = rng.uniform(0, 500, (21, 2))
    xyz = np.hstack([xy, rng.uniform(-50, 50, (21, 1))])
    assert np.array_equal(preprocess_landmarks(xy), preprocess_landmarks(xyz))


@pytest.mark.parametrize('bad', [
    np.zeros((20, 2)), np.zeros((21, 4)), np.zeros(42), np.zeros((2, 21)),
    [['a', 'b']] * 21, None])
def test_wrong_shapes_are_refused(bad):
    with pytest.raises(LandmarkError):
        preprocess_landmarks(bad)


@pytest.mark.parametrize('value', [np.nan, np.inf, -np.inf])
def test_non_finite_landmarks_are_refused(value):
    pixels = np.random.default_rng(0).uniform(0, 500, (21, 2))
    pixels[7, 1] = value
    with pytest.raises(LandmarkError, match='NaN or inf'):
        preprocess_landmarks(pixels)


def test_degenerate_hand_is_refused():
    with pytest.raises(LandmarkError, match='same pixel'):
        preprocess_landmarks(np.full((21, 2), 123.4))


def test_validate_features():
    assert validate_features(np.zeros(42)).shape == (1, 42)
    with pytest.raises(LandmarkError):
        validate_features(np.zeros((3, 41)))
    with pytest.raises(LandmarkError):
        validate_features(np.full((2, 42), np.nan))


@settings(max_examples=60, deadline=None)
@given(st.integers(-200, 200), st.integers(-200, 200), st.integers(1, 5),
       st.integers(0, 2**31 - 1))
def test_invariant_to_integer_shift_and_scale(dx, dy, k, seed):
    ints = np.random.default_rng(seed).integers(0, 300, (21, 2)).astype(np.float64)
    ints[1] += 1  # never all on one pixel
    base = preprocess_landmarks(ints + 1000.0)
    moved = preprocess_landmarks(ints * k + 1000.0 + np.array([dx, dy]) + 0.5)
    assert np.allclose(base, moved, atol=1e-12)
    assert np.max(np.abs(base)) == 1.0
    assert base[0] == 0.0 and base[1] == 0.0
