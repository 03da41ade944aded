# SPDX-License-Identifier: Apache-2.0
"""The simulator streams its camera as a BlueROV2 does: RTP/H.264 over UDP, decodable."""
import socket
import time

import pytest
from rov_video.decoder import H264Decoder
from rov_video.rtp_h264 import H264Depacketizer, parse_rtp, PAYLOAD_TYPE
import yaml

pytestmark = pytest.mark.e2e


def receive_frames(sock: socket.socket, count: int, timeout: float) -> tuple[list, list]:
    """Decode `count` frames from the RTP stream on `sock`: (frames, access units)."""
    depacketizer, decoder = H264Depacketizer(), H264Decoder()
    frames, units = [], []
    deadline = time.monotonic() + timeout
    sock.settimeout(0.5)
    while len(frames) < count and time.monotonic() < deadline:
        try:
            datagram = sock.recv(65536)
        except TimeoutError:
            continue
        assert parse_rtp(datagram).payload_type == PAYLOAD_TYPE
        for unit in depacketizer.push(datagram, time.time_ns()):
            units.append(unit)
            frames += decoder.decode(unit.data, unit.keyframe)
    return frames, units


@pytest.fixture
def udp_receiver():
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(('127.0.0.1', 0))
    yield sock, sock.getsockname()[1]
    sock.close()


@pytest.mark.timeout(120)
def test_sim_server_video_udp_streams_decodable_h264(ros_process, free_port, udp_receiver,
                                                      tmp_path):
    sock, port = udp_receiver
    config = tmp_path / 'camera.yaml'
    config.write_text(yaml.safe_dump({'camera_width': 320, 'camera_height': 240,
                                      'camera_fps': 15.0, 'sea_floor_depth': 2.0}))
    started = time.time_ns()
    proc = ros_process('rov_sim', 'sim_server', '--tcp-port', str(free_port('tcp')),
                       '--config', str(config), '--video-udp', f'127.0.0.1:{port}')
    frames, units = receive_frames(sock, 5, 60)
    assert len(frames) >= 5, proc.output()
    assert frames[-1].image.shape == (240, 320, 3)
    assert units[0].keyframe   # SPS/PPS and an IDR first: a receiver can join at once
    # The capture time travels with each frame (wall clock: sim_server has no ROS clock).
    assert all(u.capture_time_ns is not None for u in units)
    assert started <= units[-1].capture_time_ns <= time.time_ns()
    assert proc.alive()


@pytest.mark.timeout(120)
def test_sim_node_video_udp_parameter(ros_process, free_port, udp_receiver):
    sock, port = udp_receiver
    proc = ros_process('rov_sim', 'sim_node', params={
        'tcp_port': free_port('tcp'), 'video_udp': f'127.0.0.1:{port}', 'camera_width': 256,
        'camera_height': 144})
    frames, _ = receive_frames(sock, 3, 60)
    assert len(frames) >= 3, proc.output()
    assert frames[-1].image.shape == (144, 256, 3)


def test_sim_server_refuses_a_bad_video_endpoint(ros_process, free_port):
    import subprocess

    from rov_common.processes import executable
    run = subprocess.run([executable('rov_sim', 'sim_server'), '--tcp-port', '0',
                          '--video-udp', 'nowhere'], capture_output=True, text=True,
                         timeout=60)
    assert run.returncode == 2 and 'video_udp' in run.stderr
