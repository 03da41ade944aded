# SPDX-License-Identifier: Apache-2.0
"""image_cdr reads what rclpy serialises: same fields and pixels, clear errors otherwise."""
import numpy as np
import pytest
from rclpy.serialization import serialize_message
from rov_teleop_perception.image_cdr import CdrError, parse_image, parse_stamp
from rov_teleop_perception.images import image_msg_to_rgb, ImageError
from sensor_msgs.msg import Image

pytestmark = [pytest.mark.unit, pytest.mark.timeout(30)]


def image(frame_id: str, encoding: str, height: int, width: int, channels: int,
          pad: int = 0) -> Image:
    rng = np.random.default_rng(len(frame_id) + height)
    step = width * channels + pad
    msg = Image(height=height, width=width, encoding=encoding, step=step,
                data=rng.integers(0, 256, step * height, dtype=np.uint8).tobytes())
    msg.header.stamp.sec, msg.header.stamp.nanosec = 1_797_400_000, 123_456_789
    msg.header.frame_id = frame_id
    return msg


# Frame ids of every length modulo 4 move the fields after them to each alignment.
@pytest.mark.parametrize('frame_id', ['', 'a', 'ab', 'abc', 'operator_camera', 'cam/é'])
@pytest.mark.parametrize('encoding, channels, pad', [('bgr8', 3, 0), ('mono8', 1, 3),
                                                     ('rgba8', 4, 0), ('rgb8', 3, 5)])
def test_fields_and_pixels_match_rclpy(frame_id, encoding, channels, pad):
    msg = image(frame_id, encoding, 7, 5, channels, pad)
    raw = parse_image(serialize_message(msg))
    assert (raw.header.stamp.sec, raw.header.stamp.nanosec) == (1_797_400_000, 123_456_789)
    assert raw.header.frame_id == frame_id
    assert (raw.height, raw.width, raw.encoding, raw.step, raw.is_bigendian) == (
        msg.height, msg.width, msg.encoding, msg.step, msg.is_bigendian)
    assert np.array_equal(image_msg_to_rgb(raw), image_msg_to_rgb(msg))
    assert parse_stamp(serialize_message(msg)).nanosec == 123_456_789


def test_a_full_camera_frame_is_a_view_not_a_copy():
    msg = image('operator_camera', 'bgr8', 480, 640, 3)
    buf = serialize_message(msg)
    raw = parse_image(buf)
    assert raw.data.obj is buf and raw.data.nbytes == 480 * 640 * 3


def test_truncated_or_foreign_bytes_are_refused():
    buf = serialize_message(image('operator_camera', 'bgr8', 4, 4, 3))
    with pytest.raises(CdrError, match='truncated'):
        parse_image(buf[:-1])
    with pytest.raises(CdrError, match='truncated'):
        parse_image(buf[:30])
    with pytest.raises(CdrError, match='encapsulation'):
        parse_image(b'\x07\x00' + buf[2:])


def test_header_fields_that_lie_about_the_data_are_still_caught_by_the_decode():
    msg = image('c', 'bgr8', 4, 4, 3)
    msg.height = 5      # data is 4 rows: the decode's own check refuses it
    with pytest.raises(ImageError, match='expected step\\*height'):
        image_msg_to_rgb(parse_image(serialize_message(msg)))
