# SPDX-License-Identifier: Apache-2.0
"""video_node with real rclpy: the camera topics, CameraInfo, diagnostics, bad parameters."""
import os
import socket

import cv2
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
import numpy as np
import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rov_common.params import ParameterError
from rov_common.qos import SENSOR
from rov_video.calibration import Calibration
from rov_video.sender import RtpH264Sender
from rov_video.video_node import VideoNode
from sensor_msgs.msg import CameraInfo, CompressedImage, Image

pytestmark = [pytest.mark.node, pytest.mark.timeout(120)]


def picture(width: int, height: int, t: int) -> np.ndarray:
    y, x = np.mgrid[0:height, 0:width]
    img = np.zeros((height, width, 3), np.uint8)
    img[..., 0] = (x * 255 // max(1, width - 1)).astype(np.uint8)
    img[..., 1] = (y * 255 // max(1, height - 1)).astype(np.uint8)
    img[..., 2] = ((x // 8 + y // 8 + t) % 2 * 200).astype(np.uint8)
    return img


class Peer:
    """A subscriber to everything video_node publishes."""

    def __init__(self) -> None:
        self.node = Node('video_peer')
        self.images: list[Image] = []
        self.jpegs: list[CompressedImage] = []
        self.infos: list[CameraInfo] = []
        self.diags: list[DiagnosticStatus] = []
        self.node.create_subscription(Image, 'camera/image_raw', self.images.append, SENSOR)
        self.node.create_subscription(CompressedImage, 'camera/image_raw/compressed',
                                      self.jpegs.append, SENSOR)
        self.node.create_subscription(CameraInfo, 'camera/camera_info', self.infos.append,
                                      SENSOR)
        self.node.create_subscription(
            DiagnosticArray, '/diagnostics',
            lambda m: self.diags.extend(s for s in m.status if 'video' in s.name), 10)

    def diag(self) -> dict[str, str]:
        return {kv.key: kv.value for kv in self.diags[-1].values}


@pytest.fixture
def graph(rclpy_init, tmp_path, spin):
    spin_until = spin
    made = []

    def make(**params):
        params = {'port': 0, 'address': '127.0.0.1', 'diagnostics_period': 0.2, **params}
        node = VideoNode(parameter_overrides=[Parameter(k, value=v)
                                              for k, v in params.items()])
        port = node.port
        peer = Peer()
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        executor.add_node(peer.node)
        made.append((executor, node, peer))
        # Images go out only while someone subscribes: the peer is discovered first.
        assert spin_until(executor, lambda: node._pub_raw.get_subscription_count() > 0, 20)
        return executor, node, peer, port

    yield make
    for executor, node, peer in made:
        executor.shutdown()
        node.destroy_node()
        peer.node.destroy_node()


def send_until(spin, executor, sender, frame, stamp, done, timeout=20.0):
    sender.send(frame, stamp)
    assert spin(executor, done, timeout)


def test_frames_come_out_on_the_three_topics_stamped_with_their_capture_time(graph, spin):
    executor, node, peer, port = graph(jpeg_quality=90, jpeg_max_fps=240.0)
    # Discovery first: the JPEG is made only while someone subscribes.
    assert spin(executor, lambda: node._pub_jpeg.get_subscription_count() > 0
                and node._pub_raw.get_subscription_count() > 0, 20)
    with RtpH264Sender('127.0.0.1', port, fps=30) as tx:
        for t in range(4):
            send_until(spin, executor, tx, picture(320, 240, t), 1_700_000_000_000_000_000
                       + t * 33_333_333, lambda t=t: len(peer.images) > t)
    assert spin(executor, lambda: len(peer.infos) >= 4 and len(peer.jpegs) >= 2, 10)
    image = peer.images[-1]
    assert (image.width, image.height, image.encoding, image.step) == (320, 240, 'bgr8', 960)
    assert image.header.frame_id == 'camera_optical_frame'
    stamps = [m.header.stamp.sec * 10**9 + m.header.stamp.nanosec for m in peer.images]
    assert stamps == [1_700_000_000_000_000_000 + t * 33_333_333 for t in range(4)]
    pixels = np.frombuffer(bytes(image.data), np.uint8).reshape(240, 320, 3)
    assert np.abs(pixels.astype(int) - picture(320, 240, 3)).mean() < 6
    jpeg = peer.jpegs[-1]
    assert jpeg.format == 'jpeg'
    assert cv2.imdecode(np.frombuffer(bytes(jpeg.data), np.uint8), 1).shape == (240, 320, 3)
    info = peer.infos[-1]
    assert (info.width, info.height, info.distortion_model) == (320, 240, 'plumb_bob')
    # The nominal 640x480 calibration halved: fx, and the centre kept at the centre.
    nominal = Calibration.pinhole(640, 480, 80.0)
    assert info.k[0] == pytest.approx(nominal.k[0] / 2) and info.k[2] == pytest.approx(159.5)
    assert info.header == image.header
    assert spin(executor, lambda: peer.diags and 'calibration' in peer.diags[-1].message, 10)
    values = peer.diag()
    assert values['size'] == '320x240' and values['stamp_source'].startswith('capture')
    assert peer.diags[-1].level == DiagnosticStatus.WARN  # the size differs from the file


def test_without_capture_time_the_stamp_is_the_node_clock_at_arrival(graph, spin):
    executor, node, peer, port = graph()
    with RtpH264Sender('127.0.0.1', port, fps=30, capture_time_extension=False) as tx:
        before = node.get_clock().now().nanoseconds
        send_until(spin, executor, tx, picture(640, 480, 0), 0, lambda: peer.images)
        after = node.get_clock().now().nanoseconds
    stamp = peer.images[0].header.stamp
    assert before <= stamp.sec * 10**9 + stamp.nanosec <= after
    assert spin(executor, lambda: peer.diags and peer.diag()['frames_published'] == '1', 10)
    assert peer.diags[-1].level == DiagnosticStatus.OK, peer.diags[-1].message
    assert peer.diag()['stamp_source'] == 'arrival'


def test_a_stream_that_stops_goes_stale_then_error_and_comes_back(graph, spin):
    executor, node, peer, port = graph(stale_warn=0.3, stale_error=0.8)
    assert spin(executor, lambda: peer.diags and peer.diags[-1].level == DiagnosticStatus.ERROR,
                10)
    assert 'no stream yet' in peer.diags[-1].message
    with RtpH264Sender('127.0.0.1', port, fps=30) as tx:
        send_until(spin, executor, tx, picture(640, 480, 0), 1, lambda: peer.images)
        assert spin(executor, lambda: 'stale' in peer.diags[-1].message
                    and peer.diags[-1].level == DiagnosticStatus.WARN, 10)
        assert spin(executor, lambda: peer.diags[-1].level == DiagnosticStatus.ERROR, 10)
        assert 'stale' in peer.diags[-1].message
        send_until(spin, executor, tx, picture(640, 480, 1), 2, lambda: len(peer.images) > 1)
        # A P frame after the pause decodes: the stream itself was not damaged.
        assert spin(executor, lambda: peer.diags[-1].level == DiagnosticStatus.OK, 10)


def test_garbage_then_a_restarted_sender_in_portrait_recovers_in_the_same_node(graph, spin):
    executor, node, peer, port = graph()
    with RtpH264Sender('127.0.0.1', port, fps=30) as first:
        send_until(spin, executor, first, picture(640, 480, 0), 1, lambda: peer.images)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as raw:
        for size in (0, 3, 12, 13, 200, 1400, 9000):
            raw.sendto(b'\x80\x60' + os.urandom(size), ('127.0.0.1', port))
    with RtpH264Sender('127.0.0.1', port, fps=30) as second:
        for t in range(2):
            send_until(spin, executor, second, picture(360, 640, t), 10 + t,
                       lambda t=t: len(peer.images) > 1 + t)
    assert (peer.images[-1].width, peer.images[-1].height) == (360, 640)
    assert spin(executor, lambda: (peer.infos[-1].width, peer.infos[-1].height) == (360, 640),
                10)
    # (the size too: the restart counts at the new sender's second packet, before its
    # first picture is decoded)
    assert spin(executor, lambda: peer.diags and int(peer.diag()['restarts']) >= 1
                and peer.diag()['size'] == '360x640', 10)
    values = peer.diag()
    # Too short for RTP: malformed; parsed as RTP of another source: stray.
    assert int(values['malformed_packets']) >= 2, values
    assert int(values['malformed_packets']) + int(values['packets_stray']) >= 6, values
    assert values['internal_errors'] == '0'
    assert values['size'] == '360x640' and values['size_changes'] == '1'


def test_jpeg_off_and_raw_off(graph, spin):
    executor, node, peer, port = graph(jpeg_max_fps=0.0, publish_raw=False)
    with RtpH264Sender('127.0.0.1', port, fps=30) as tx:
        for t in range(3):
            send_until(spin, executor, tx, picture(64, 64, t), t + 1,
                       lambda t=t: len(peer.infos) > t)
    assert peer.images == [] and peer.jpegs == []


def test_a_calibration_file_of_the_stream_size_is_used_as_it_is(graph, spin, tmp_path):
    path = tmp_path / 'cam.yaml'
    cal = Calibration.pinhole(160, 120, 60.0, 'mine')
    path.write_text(cal.to_yaml())
    executor, node, peer, port = graph(calibration_file=str(path))
    with RtpH264Sender('127.0.0.1', port, fps=30) as tx:
        send_until(spin, executor, tx, picture(160, 120, 0), 1, lambda: peer.infos)
    assert list(peer.infos[0].k) == pytest.approx(list(cal.k))
    assert list(peer.infos[0].p) == pytest.approx(list(cal.p))
    assert spin(executor, lambda: peer.diags and peer.diag()['frames_published'] == '1', 10)
    assert peer.diag()['calibration_mismatch'] == 'no'
    # A live change to a file that does not load is refused, the old one kept.
    result = node.set_parameters([Parameter('calibration_file', value=str(tmp_path / 'x'))])
    assert not result[0].successful and 'cannot read' in result[0].reason
    assert not node.set_parameters([Parameter('port', value=5601)])[0].successful
    # A good one applies from the next frame.
    other = tmp_path / 'other.yaml'
    other.write_text(Calibration.pinhole(320, 240, 90.0, 'other').to_yaml())
    assert node.set_parameters([Parameter('calibration_file', value=str(other))])[0].successful
    with RtpH264Sender('127.0.0.1', port, fps=30) as tx:
        send_until(spin, executor, tx, picture(160, 120, 1), 2, lambda: len(peer.infos) > 1)
    assert list(peer.infos[-1].k) == pytest.approx(
        list(Calibration.pinhole(320, 240, 90.0).scaled(160, 120).k))


def test_bad_start_parameters_and_a_busy_port_are_one_line_errors(rclpy_init, tmp_path):
    with pytest.raises(ParameterError, match='calibration_file'):
        VideoNode(parameter_overrides=[Parameter('calibration_file',
                                                 value=str(tmp_path / 'none.yaml')),
                                       Parameter('port', value=0)])
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as busy:
        busy.bind(('127.0.0.1', 0))
        with pytest.raises(ParameterError, match='cannot listen on UDP'):
            VideoNode(parameter_overrides=[
                Parameter('port', value=busy.getsockname()[1]),
                Parameter('address', value='127.0.0.1')])
    with pytest.raises(ParameterError, match='stale_error'):
        VideoNode(parameter_overrides=[Parameter('stale_warn', value=5.0),
                                       Parameter('stale_error', value=1.0),
                                       Parameter('port', value=0)])


def test_started_with_no_parameters_it_listens_on_udp_5600_everywhere(rclpy_init):
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        try:
            probe.bind(('0.0.0.0', 5600))
        except OSError:
            pytest.skip('UDP 5600 is in use on this host (a QGroundControl?)')
    node = VideoNode()
    try:
        assert node._receiver.address == ('0.0.0.0', 5600)
    finally:
        node.destroy_node()
    assert rclpy.ok()
