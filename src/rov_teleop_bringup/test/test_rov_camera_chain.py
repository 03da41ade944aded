# SPDX-License-Identifier: Apache-2.0
"""The main job's ROV camera: the simulator's RTP stream through video_node onto camera/*."""
import threading
import time

import pytest
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rov_common.qos import SENSOR
from rov_teleop_bringup.chain import ChainConfig, ChainRun, default_session
from sensor_msgs.msg import CameraInfo, CompressedImage

pytestmark = [pytest.mark.chain, pytest.mark.timeout(600)]


def test_main_job_rov_camera_reaches_camera_topics(tmp_path):
    context = Context()
    rclpy.init(context=context)
    node = Node('rov_camera_chain_test', context=context)
    infos: list[tuple[int, CameraInfo]] = []
    jpegs: list[CompressedImage] = []
    node.create_subscription(CameraInfo, 'camera/camera_info',
                             lambda m: infos.append((time.time_ns(), m)), SENSOR)
    node.create_subscription(CompressedImage, 'camera/image_raw/compressed', jpegs.append,
                             SENSOR)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    stop = threading.Event()
    playing = threading.Event()

    def spin() -> None:
        while not stop.is_set():
            executor.spin_once(timeout_sec=0.05)
    spinner = threading.Thread(target=spin, daemon=True)
    spinner.start()
    run = ChainRun(ChainConfig(session=default_session(), out_dir=tmp_path / 'chain',
                               rov_camera=True),
                   progress=lambda line: playing.set() if line.startswith('playing') else None)
    seen: dict[str, object] = {}

    def checker() -> None:
        try:
            playing.wait(300)
            deadline = time.monotonic() + 60
            while time.monotonic() < deadline and (len(infos) < 20 or len(jpegs) < 5):
                time.sleep(0.2)
            seen.update(infos=list(infos), jpegs=list(jpegs))
        finally:
            run.end_session()
    thread = threading.Thread(target=checker, daemon=True)
    thread.start()
    try:
        run.run()
        thread.join(120)
    finally:
        stop.set()
        spinner.join(5)
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=context)
    infos, jpegs = seen.get('infos', []), seen.get('jpegs', [])
    assert len(infos) >= 20 and len(jpegs) >= 5, (len(infos), len(jpegs))
    arrival, info = infos[-1]
    assert (info.width, info.height) == (640, 480)
    assert info.header.frame_id == 'camera_optical_frame'
    assert jpegs[-1].header.frame_id == 'camera_optical_frame'
    # Stamped with the simulator's render time (the capture time the RTP stream carries):
    # before it arrived here, and not long before.
    stamp = info.header.stamp.sec * 1_000_000_000 + info.header.stamp.nanosec
    assert 0 <= arrival - stamp < 5e9
    stamps = [m.header.stamp.sec * 1e9 + m.header.stamp.nanosec for _, m in infos]
    assert stamps == sorted(stamps)
