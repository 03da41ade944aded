# SPDX-License-Identifier: Apache-2.0
"""Image decoding and validation: every supported encoding, and every rejection reason."""
import cv2
import numpy as np
import pytest
from rov_teleop_perception.images import (
    compressed_msg_to_rgb,
    image_msg_to_rgb,
    ImageError,
    pad_image,
    raw_to_rgb,
    rgb_to_image_msg,
)
from sensor_msgs.msg import CompressedImage, Image

pytestmark = pytest.mark.unit


@pytest.fixture
def rgb() -> np.ndarray:
    rng = np.random.default_rng(3)
    return rng.integers(0, 256, size=(7, 11, 3), dtype=np.uint8)


@pytest.mark.parametrize('encoding', ['rgb8', 'bgr8'])
def test_colour_round_trip(rgb, encoding):
    msg = rgb_to_image_msg(rgb, encoding=encoding)
    assert msg.encoding == encoding and msg.step == 33
    np.testing.assert_array_equal(image_msg_to_rgb(msg), rgb)


def test_mono_becomes_grey_rgb(rgb):
    msg = rgb_to_image_msg(rgb, encoding='mono8')
    out = image_msg_to_rgb(msg)
    grey = cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY)
    assert out.shape == (7, 11, 3)
    for c in range(3):
        np.testing.assert_array_equal(out[:, :, c], grey)


def test_alpha_encodings_and_row_padding(rgb):
    rgba = np.dstack([rgb, np.full(rgb.shape[:2], 9, np.uint8)])
    # step larger than width * 4: rows padded to 48 bytes, as some drivers do.
    rows = np.zeros((7, 48), np.uint8)
    rows[:, :44] = rgba.reshape(7, 44)
    np.testing.assert_array_equal(raw_to_rgb(7, 11, 'rgba8', 48, rows.tobytes()), rgb)
    bgra = rgba[:, :, [2, 1, 0, 3]]
    np.testing.assert_array_equal(raw_to_rgb(7, 11, 'bgra8', 44, bgra.tobytes()), rgb)


@pytest.mark.node
def test_data_as_rclpy_gives_it(rgb):
    """A message that went through rclpy holds data as array.array: decoding must accept it."""
    import array
    data = array.array('B', rgb.tobytes())
    np.testing.assert_array_equal(raw_to_rgb(7, 11, 'rgb8', 33, data), rgb)


@pytest.mark.parametrize('height, width, encoding, step, size, reason', [
    (0, 11, 'rgb8', 33, 0, 'zero-size'),
    (7, 0, 'rgb8', 0, 0, 'zero-size'),
    (7, 11, 'rgb8', 30, 210, 'step 30 smaller'),
    (7, 11, 'rgb8', 33, 200, 'data has 200 bytes'),
    (7, 11, 'yuv422', 22, 154, 'unsupported encoding'),
    (7, 11, '16UC1', 22, 154, 'unsupported encoding'),
    (9000, 11, 'mono8', 11, 99000, 'too large'),
])
def test_bad_raw_images_name_the_reason(height, width, encoding, step, size, reason):
    with pytest.raises(ImageError, match=reason):
        raw_to_rgb(height, width, encoding, step, bytes(size))


def test_compressed_jpeg_and_png(rgb):
    big = cv2.resize(rgb, (64, 48), interpolation=cv2.INTER_NEAREST)
    ok, png = cv2.imencode('.png', cv2.cvtColor(big, cv2.COLOR_RGB2BGR))
    assert ok
    msg = CompressedImage(format='png', data=png.tobytes())
    np.testing.assert_array_equal(compressed_msg_to_rgb(msg), big)
    flat = np.full((48, 64, 3), (200, 40, 90), np.uint8)
    ok, jpg = cv2.imencode('.jpg', cv2.cvtColor(flat, cv2.COLOR_RGB2BGR))
    msg = CompressedImage(format='rgb8; jpeg compressed bgr8', data=jpg.tobytes())
    out = compressed_msg_to_rgb(msg)
    assert out.shape == (48, 64, 3)
    assert np.abs(out.astype(int) - flat).max() <= 4    # lossy, but the same colour


def test_bad_compressed_images_name_the_reason():
    with pytest.raises(ImageError, match='corrupt'):
        compressed_msg_to_rgb(CompressedImage(format='jpeg', data=b'\xff\xd8 not a jpeg'))
    with pytest.raises(ImageError, match='empty'):
        compressed_msg_to_rgb(CompressedImage(format='jpeg', data=b''))
    with pytest.raises(ImageError, match='unsupported compressed format'):
        compressed_msg_to_rgb(CompressedImage(format='theora', data=b'abc'))


def test_image_message_fields(rgb):
    msg = rgb_to_image_msg(rgb)
    assert isinstance(msg, Image)
    assert (msg.height, msg.width, msg.is_bigendian) == (7, 11, 0)
    assert len(msg.data) == msg.step * msg.height


def test_pad_image_offsets(rgb):
    padded, off_x, off_y = pad_image(rgb, 0.25)
    assert (off_x, off_y) == (3, 2)
    assert padded.shape == (7 + 4, 11 + 6, 3)
    np.testing.assert_array_equal(padded[2:9, 3:14], rgb)
    assert padded[0].max() == 0 and padded[:, 0].max() == 0
    same, ox, oy = pad_image(rgb, 0.0)
    assert same is rgb and (ox, oy) == (0, 0)
