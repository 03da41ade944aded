# SPDX-License-Identifier: Apache-2.0
"""End to end over real UDP: video_send (a process) -> video_node (a process) -> rclpy here.

Real footage (../shared/data/rov_videos/kazuhito00_fish.mp4) is encoded and sent the way
a BlueROV2 sends its camera; the frames that come out are compared with the file's by
PSNR. A sender that stops and another that starts in portrait are followed by the same
video_node.
"""
from pathlib import Path
import time

from ament_index_python.packages import get_package_share_directory
import cv2
from diagnostic_msgs.msg import DiagnosticArray
import numpy as np
import pytest
import rclpy
from rclpy.node import Node
from rov_common.qos import SENSOR
from sensor_msgs.msg import CameraInfo, Image

pytestmark = [pytest.mark.e2e, pytest.mark.timeout(240)]

FOOTAGE = Path('rov_videos') / 'kazuhito00_fish.mp4'
# x264 ultrafast at crf 23 on this footage gives 33-36 dB against the file's frames; a
# wrong frame (another instant, a shifted or mis-sized picture) is below 22 dB.
MIN_PSNR_DB = 30.0
LARGE_IMAGES = str(Path(get_package_share_directory('rov_teleop_perception')) / 'config' /
                   'fastdds_large_images.xml')


def psnr(a: np.ndarray, b: np.ndarray) -> float:
    mse = np.mean((a.astype(np.float64) - b.astype(np.float64)) ** 2)
    return 99.0 if mse == 0 else float(10 * np.log10(255.0 ** 2 / mse))


def read_frames(path: Path, count: int) -> list[np.ndarray]:
    capture = cv2.VideoCapture(str(path))
    frames = []
    while len(frames) < count:
        ok, frame = capture.read()
        if not ok:
            break
        frames.append(frame)
    capture.release()
    return frames


class Viewer:
    def __init__(self) -> None:
        self.node = Node('video_viewer')
        self.images: list[tuple[float, Image]] = []
        self.infos: list[CameraInfo] = []
        self.diags: list[dict[str, str]] = []
        self.node.create_subscription(Image, 'camera/image_raw',
                                      lambda m: self.images.append((time.monotonic(), m)),
                                      SENSOR)
        self.node.create_subscription(CameraInfo, 'camera/camera_info', self.infos.append,
                                      SENSOR)
        self.node.create_subscription(DiagnosticArray, '/diagnostics', self._diag, 10)

    def _diag(self, msg: DiagnosticArray) -> None:
        for status in msg.status:
            if status.name.startswith('video_node'):
                self.diags.append({kv.key: kv.value for kv in status.values})


def image_array(msg: Image) -> np.ndarray:
    return np.frombuffer(bytes(msg.data), np.uint8).reshape(msg.height, msg.width, 3)


@pytest.fixture
def viewer(rclpy_init):
    v = Viewer()
    yield v
    v.node.destroy_node()


def start_node(ros_process, spin, viewer):
    # Port 0: the kernel picks one and the node says which (no race for a free port with
    # the DDS sockets of every other test on the host). The test reads raw pixels from
    # another process: with the profile for large images the publisher's shared-memory
    # segment holds a whole frame (docs/video.md, "Raw images across processes").
    node = ros_process('rov_video', 'video_node',
                       params={'port': 0, 'address': '127.0.0.1',
                               'diagnostics_period': 0.5},
                       env={'FASTRTPS_DEFAULT_PROFILES_FILE': LARGE_IMAGES})
    # Up and discovered: its diagnostics arrive.
    assert spin(viewer.node, lambda: viewer.diags or not node.alive(), 60), node.tail()
    assert node.alive(), node.tail()
    port = int(viewer.diags[-1]['port'])
    assert spin(viewer.node, lambda: viewer.node.count_publishers('camera/image_raw') > 0, 30)
    return node, port


@pytest.mark.shared_data
def test_real_footage_sent_as_a_bluerov2_sends_it_comes_out_frame_for_frame(
        shared_data, ros_process, spin, viewer):
    footage = shared_data / FOOTAGE
    if not footage.is_file():
        pytest.skip(f'{footage} is absent')
    count = 90
    sources = read_frames(footage, count)
    assert len(sources) == count
    node, port = start_node(ros_process, spin, viewer)
    sender = ros_process('rov_video', 'video_send', str(footage), '--to', f'127.0.0.1:{port}',
                         '--frames', str(count))
    assert spin(viewer.node, lambda: sender.proc.poll() is not None, 120), sender.tail()
    assert sender.proc.returncode == 0, sender.tail()
    # Every frame sent was decoded and published by the node...
    assert spin(viewer.node, lambda: viewer.diags
                and viewer.diags[-1]['frames_published'] == str(count), 20), viewer.diags[-1:]
    # ...and a 640x360 bgr8 Image is 691 kB: with the default profile Fast DDS sends it
    # as fragmented best-effort UDP and a busy host loses most (2 of 90 once in a suite
    # run); with the large-image profile all 90 came, a CPU hog beside them too. Best
    # effort all the same: the ones that arrive must be right.
    images = [image_array(m) for _, m in viewer.images]
    assert len(images) >= 5, f'{len(images)} of {count} frames arrived over DDS'
    # Which source frame each one is: the nearest at a quarter size, then PSNR at full.
    small = np.stack([cv2.resize(s, (160, 90), interpolation=cv2.INTER_AREA)
                      for s in sources]).astype(np.float32)
    matches = []
    for image in images:
        assert image.shape == (360, 640, 3)
        thumb = cv2.resize(image, (160, 90), interpolation=cv2.INTER_AREA).astype(np.float32)
        best = int(np.argmin(((small - thumb) ** 2).mean(axis=(1, 2, 3))))
        matches.append((best, psnr(image, sources[best])))
    print(f'{len(images)} frames over DDS, PSNR {min(m[1] for m in matches):.1f}-'
          f'{max(m[1] for m in matches):.1f} dB')
    indices = [m[0] for m in matches]
    assert indices == sorted(set(indices)), 'frames out of order or repeated'
    worst = min(m[1] for m in matches)
    assert worst >= MIN_PSNR_DB, f'worst PSNR {worst:.1f} dB'
    assert node.alive()
    last = viewer.diags[-1]
    assert last['packets_lost'] == last['decode_errors'] == last['frames_dropped'] == '0'
    assert last['frames_decoded'] == str(count)
    assert viewer.infos[-1].width == 640 and viewer.infos[-1].height == 360


def test_a_sender_that_restarts_in_portrait_is_followed_by_the_same_node(
        tmp_path, ros_process, spin, viewer):
    # A synthetic clip (no shared data needed): moving bars, 320x240.
    clip = tmp_path / 'bars.avi'
    writer = cv2.VideoWriter(str(clip), cv2.VideoWriter_fourcc(*'MJPG'), 30, (320, 240))
    for t in range(40):
        frame = np.zeros((240, 320, 3), np.uint8)
        frame[:, (4 * t) % 320:(4 * t) % 320 + 40] = (40, 200, 250)
        writer.write(frame)
    writer.release()
    node, port = start_node(ros_process, spin, viewer)
    first = ros_process('rov_video', 'video_send', str(clip), '--to', f'127.0.0.1:{port}')
    assert spin(viewer.node, lambda: first.proc.poll() is not None, 60), first.tail()
    assert spin(viewer.node, lambda: viewer.images, 10)
    landscape = len(viewer.images)
    second = ros_process('rov_video', 'video_send', str(clip), '--to', f'127.0.0.1:{port}',
                         '--size', '180x320')
    assert spin(viewer.node, lambda: second.proc.poll() is not None, 60), second.tail()
    assert spin(viewer.node, lambda: len(viewer.images) > landscape
                and viewer.images[-1][1].width == 180, 10)
    sizes = [(m.width, m.height) for _, m in viewer.images]
    assert sizes[0] == (320, 240) and sizes[-1] == (180, 320)
    assert spin(viewer.node, lambda: viewer.diags[-1]['size'] == '180x320'
                and int(viewer.diags[-1]['restarts']) >= 1, 10)
    assert viewer.diags[-1]['internal_errors'] == '0'
    assert (viewer.infos[-1].width, viewer.infos[-1].height) == (180, 320)
    assert node.alive() and rclpy.ok()


def _sim_streams_video() -> bool:
    """Whether this build's sim_server has --video-udp (rov_sim's camera, issue 22)."""
    import subprocess

    from rov_common.processes import executable
    try:
        out = subprocess.run([executable('rov_sim', 'sim_server'), '--help'],
                             capture_output=True, text=True, timeout=120).stdout
    except (OSError, subprocess.TimeoutExpired):
        return False
    return '--video-udp' in out


def test_the_simulator_camera_streamed_over_rtp_comes_out_of_video_node(
        ros_process, spin, viewer):
    if not _sim_streams_video():
        pytest.skip('sim_server of this build has no --video-udp (rov_sim without its camera)')
    node, port = start_node(ros_process, spin, viewer)
    sim = ros_process('rov_sim', 'sim_server', '--tcp-port', '0',
                      '--video-udp', f'127.0.0.1:{port}')
    assert spin(viewer.node, lambda: len(viewer.images) >= 3 or not sim.alive(), 90), \
        sim.tail()
    assert sim.alive(), sim.tail()
    _, image = viewer.images[-1]
    assert (image.width, image.height, image.encoding) == (640, 480, 'bgr8')
    assert image.header.frame_id == 'camera_optical_frame'
    pixels = image_array(image)
    assert pixels.std() > 5, 'a blank picture'
    # The nominal calibration is the simulator's camera: K without scaling.
    from rov_video.calibration import Calibration
    info = viewer.infos[-1]
    assert list(info.k) == pytest.approx(list(Calibration.pinhole(640, 480, 80.0).k))
    # Stamped with the time the simulator rendered the frame (the header extension).
    assert spin(viewer.node, lambda: viewer.diags[-1]['size'] == '640x480', 10)
    last = viewer.diags[-1]
    assert last['stamp_source'].startswith('capture time'), last
    assert last['calibration_mismatch'] == 'no' and last['decode_errors'] == '0'
    stamps = [m.header.stamp.sec + m.header.stamp.nanosec * 1e-9 for _, m in viewer.images]
    assert stamps == sorted(stamps) and len(set(stamps)) == len(stamps)
