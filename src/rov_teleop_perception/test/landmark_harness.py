# SPDX-License-Identifier: Apache-2.0
"""In-process harness for landmark_node tests: the node plus a probe node in one executor."""
from collections.abc import Callable
import time

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseArray, PoseStamped
import numpy as np
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.qos import qos_profile_sensor_data
from rov_teleop_perception.images import rgb_to_image_msg
from rov_teleop_perception.landmark_node import LandmarkNode
from sensor_msgs.msg import CompressedImage, Image


def stamp_key(stamp) -> tuple[int, int]:
    return (stamp.sec, stamp.nanosec)


class Harness:
    """A LandmarkNode and a probe that publishes images and records every output."""

    def __init__(self, spin: Callable[..., bool], **params) -> None:
        overrides = [Parameter(k, value=v) for k, v in params.items()]
        self.node = LandmarkNode(parameter_overrides=overrides)
        self.probe = rclpy.create_node('landmark_probe')
        self.executor = SingleThreadedExecutor()
        self.executor.add_node(self.node)
        self.executor.add_node(self.probe)
        self._spin = spin
        self._closed = False
        self.hands: list[PoseArray] = []
        self.heads: list[PoseStamped] = []
        self.debug: list[Image] = []
        self.diags: list[DiagnosticArray] = []
        sd = qos_profile_sensor_data
        self.probe.create_subscription(PoseArray, 'hand/landmarks', self.hands.append, sd)
        self.probe.create_subscription(PoseStamped, 'head/pose', self.heads.append, sd)
        self.probe.create_subscription(Image, 'landmark_node/debug_image', self.debug.append,
                                       sd)
        self.probe.create_subscription(DiagnosticArray, '/diagnostics', self.diags.append, 10)
        self.pub_raw = self.probe.create_publisher(Image, 'image_raw', sd)
        self.pub_jpeg = self.probe.create_publisher(CompressedImage, 'image_raw/compressed', sd)
        self.connect()

    def connect(self, timeout: float = 10.0) -> None:
        # With a `source`, the node reads frames itself and has no image subscriptions.
        needs_inputs = not self.node.get_parameter('source').value

        def ready() -> bool:
            inputs = (self.pub_raw.get_subscription_count() > 0
                      and self.pub_jpeg.get_subscription_count() > 0)
            return (inputs or not needs_inputs) and \
                self.node.count_subscribers('hand/landmarks') > 0
        ok = self.spin(ready, timeout)
        assert ok, 'probe and node did not discover each other'

    def spin(self, predicate: Callable[[], bool], timeout: float) -> bool:
        return self._spin(self.executor, predicate, timeout)

    def publish_rgb(self, rgb: np.ndarray, sec: int, nanosec: int = 0,
                    encoding: str = 'bgr8', frame_id: str = 'camera') -> Image:
        msg = rgb_to_image_msg(rgb, encoding=encoding)
        msg.header.stamp = Time(sec=sec, nanosec=nanosec)
        msg.header.frame_id = frame_id
        self.pub_raw.publish(msg)
        return msg

    def hand_for(self, sec: int, nanosec: int = 0, timeout: float = 20.0,
                 resend: Image | None = None) -> PoseArray | None:
        """Wait for the hand/landmarks message that carries this stamp.

        Images travel best effort (as from a camera driver), so one can be lost on a busy
        machine; with `resend` the image is published again every 3 s until answered.
        """
        key = (sec, nanosec)
        found: list[PoseArray] = []

        def seen() -> bool:
            found[:] = [m for m in self.hands if stamp_key(m.header.stamp) == key]
            return bool(found)
        deadline = time.monotonic() + timeout
        while not found and time.monotonic() < deadline:
            self.spin(seen, min(3.0, max(0.0, deadline - time.monotonic())))
            if not found and resend is not None:
                self.pub_raw.publish(resend)
        return found[0] if found else None

    def latest_diag_values(self) -> dict[str, str]:
        for diag in reversed(self.diags):
            for status in diag.status:
                if status.name.startswith('landmark_node'):
                    return {kv.key: kv.value for kv in status.values}
        return {}

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        self.executor.remove_node(self.node)
        self.executor.remove_node(self.probe)
        self.node.destroy_node()
        self.probe.destroy_node()
        self.executor.shutdown()
