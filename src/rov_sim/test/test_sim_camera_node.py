# SPDX-License-Identifier: Apache-2.0
"""sim_node's ROV camera: three topics, one stamp per frame, the optical frame, the size."""
import cv2
import numpy as np
import pytest
import rclpy
from rclpy.parameter import Parameter
from rov_common.params import ParameterError
from rov_common.qos import SENSOR
from rov_sim.camera_model import Intrinsics
from sensor_msgs.msg import CameraInfo, CompressedImage, Image

pytestmark = pytest.mark.node

TOPICS = {'/camera/image_raw': Image, '/camera/image_raw/compressed': CompressedImage,
          '/camera/camera_info': CameraInfo}


def stamp_ns(msg) -> int:
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


def make_node(free_port, **params):
    from rov_sim.sim_node import SimNode
    overrides = [Parameter('tcp_port', value=free_port('tcp'))]
    overrides += [Parameter(k, value=v) for k, v in params.items()]
    return SimNode(parameter_overrides=overrides)


@pytest.mark.timeout(120)
def test_camera_topics_stamps_frames_and_sizes(rclpy_init, free_port, spin):
    node = make_node(free_port, camera_enabled=True, camera_width=320, camera_height=240,
                     camera_fps=15.0)
    listener = rclpy.create_node('camera_listener')
    got: dict[str, list] = {t: [] for t in TOPICS}
    for topic, kind in TOPICS.items():
        listener.create_subscription(kind, topic, lambda m, t=topic: got[t].append(m), SENSOR)
    executor = rclpy.executors.SingleThreadedExecutor()
    executor.add_node(node)
    executor.add_node(listener)
    try:
        def same_stamp_on_all() -> bool:
            stamps = [{stamp_ns(m) for m in msgs} for msgs in got.values()]
            return bool(stamps[0] & stamps[1] & stamps[2])
        assert spin(executor, same_stamp_on_all, 60), {t: len(m) for t, m in got.items()}
        image, jpeg, info = (got[t][-1] for t in TOPICS)
        for msg in (image, jpeg, info):
            assert msg.header.frame_id == 'camera_optical_frame'
        assert (image.width, image.height, image.encoding, image.step) == (320, 240, 'bgr8',
                                                                          960)
        assert len(image.data) == 320 * 240 * 3
        assert jpeg.format == 'jpeg'
        decoded = cv2.imdecode(np.frombuffer(bytes(jpeg.data), np.uint8), cv2.IMREAD_COLOR)
        assert decoded.shape == (240, 320, 3)
        expected = Intrinsics.from_fov(320, 240, 80.0)
        assert (info.width, info.height, info.distortion_model) == (320, 240, 'plumb_bob')
        assert list(info.k) == pytest.approx(expected.k)
        assert list(info.p) == pytest.approx(expected.p)
        # Stamped by the node's clock at the moment the frame shows.
        now = node.get_clock().now().nanoseconds
        assert 0 <= now - stamp_ns(info) < 5e9
        # A live size change: the next frames and CameraInfo follow it.
        node.set_parameters([Parameter('camera_width', value=160),
                             Parameter('camera_height', value=200)])
        assert spin(executor, lambda: got['/camera/camera_info'][-1].width == 160 and
                    got['/camera/image_raw'][-1].height == 200, 30)
        assert got['/camera/camera_info'][-1].k[2] == pytest.approx(79.5)
    finally:
        executor.shutdown()
        listener.destroy_node()
        node.destroy_node()


def test_camera_off_by_default_has_no_topics(rclpy_init, free_port):
    node = make_node(free_port)
    try:
        assert node.camera is None
        names = {name for name, _ in node.get_publisher_names_and_types_by_node(
            'sim_node', node.get_namespace())}
        assert not any('camera' in n for n in names), names
    finally:
        node.destroy_node()


@pytest.mark.parametrize('name, value', [('camera_width', 8), ('camera_fps', 0.0),
                                         ('camera_hfov_deg', 175.0),
                                         ('video_udp', 'no-port')])
def test_bad_camera_parameters_are_refused(rclpy_init, free_port, name, value):
    with pytest.raises(ParameterError, match=name):
        make_node(free_port, **{name: value})


def test_live_camera_changes_are_validated(rclpy_init, free_port):
    node = make_node(free_port, camera_enabled=True)
    try:
        result = node.set_parameters([Parameter('camera_jpeg_quality', value=0)])[0]
        assert not result.successful
        result = node.set_parameters([Parameter('video_udp', value='127.0.0.1:5600')])[0]
        assert not result.successful   # read only: the stream's socket is made once
        assert node.set_parameters([Parameter('camera_fps', value=10.0)])[0].successful
    finally:
        node.destroy_node()
