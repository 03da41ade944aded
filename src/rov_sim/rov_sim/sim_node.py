# SPDX-License-Identifier: Apache-2.0
"""ROS 2 node around the simulator: MAVLink on its sockets, ground truth on topics.

Commands reach the vehicle only over MAVLink, as they would reach a real one; the node
publishes what a test needs to check them: ~/odom, ~/joint_states, ~/objects, ~/grasped.
With camera_enabled it publishes the ROV camera (camera/image_raw, .../compressed,
camera/camera_info), and with video_udp it streams it as RTP/H.264, both rendered on the
camera's own thread (rov_sim.camera_stream).
"""
from __future__ import annotations

import math
import threading
import time
from typing import Any

from builtin_interfaces.msg import Time
import cv2
from geometry_msgs.msg import Pose, PoseArray
from nav_msgs.msg import Odometry
from rclpy.node import Node
from rov_common.angles import quaternion_from_euler
from rov_common.entry import node_main
from rov_common.params import (
    NodeParameters,
    Param,
    ParameterError,
)
from rov_common.qos import EVENTS, LATCHED, SENSOR
from sensor_msgs.msg import CameraInfo, CompressedImage, Image, JointState
from std_msgs.msg import Header, String

from rov_sim.camera_model import FRAME_ID
from rov_sim.camera_stream import CameraFrame, CameraStream, RENDER_KEYS, VideoUdpSink
from rov_sim.config import check_value, make_config, SPECS
from rov_sim.pacing import ClockGate, LagPacer
from rov_sim.sim_server import SimServer
from rov_sim.simulator import Snapshot

PUBLISH_RATE_DEFAULT = 20.0


def _rule(key: str):
    def rule(value: Any) -> str | None:
        return check_value(key, value)[1]
    return rule


def sim_params() -> list[Param]:
    """Return the simulator's settings (rov_sim.config.SPECS) as ROS parameters."""
    params = [Param(key, spec.default, spec.description, low=spec.low, high=spec.high,
                    read_only=spec.read_only, rule=_rule(key))
              for key, spec in SPECS.items()]
    params.append(Param('publish_rate', PUBLISH_RATE_DEFAULT, 'ground truth publishing '
                        "rate (on the node's clock: simulated time under use_sim_time)", 'Hz',
                        1.0, 200.0, read_only=True))
    params.append(Param('pace_max_lag', 0.0, 'with publish_clock: lower the speed while the '
                        "chain's command latency (pace_topic, simulated s) exceeds this, and "
                        'raise it back to `speed` while it stays below (rov_sim.pacing); '
                        '0: a fixed speed', 's', 0.0, 10.0, read_only=True))
    params.append(Param('pace_topic', '/mavlink_bridge/command_latency', 'the latency '
                        '(std_msgs/Float64, s) pace_max_lag watches', read_only=True))
    params.append(Param('gate_lead', 0.0, 'with publish_clock: simulated time never runs '
                        'more than this ahead of what the chain has caught up with (the '
                        "player's progress on gate_topic, the bridge's last MANUAL_CONTROL, "
                        'the last new command latency on pace_topic, the /clock this node '
                        'heard; rov_sim.pacing.ClockGate); 0: no gate', 's', 0.0, 0.5,
                        read_only=True))
    params.append(Param('gate_max_hold', 1.0, 'wall seconds a silent part of the chain may '
                        'hold the clock before it counts as gone', 's', 0.1, 10.0,
                        read_only=True))
    params.append(Param('gate_topic', '/bag_play/progress', "the player's progress "
                        '(std_msgs/Header: stamp = everything due up to it was sent; '
                        "frame_id 'end' at its end)", read_only=True))
    params.append(Param('clock_rate', 0.0, 'with publish_clock: publish /clock at most this '
                        'often (Hz of simulated time; 0: after every physics step). Every '
                        'node takes every /clock message: in a composed process that is most '
                        'of its executor', 'Hz', 0.0, 1000.0, read_only=True))
    params.append(Param('publish_clock', False, 'publish /clock (rosgraph_msgs/Clock) after '
                        'every physics step (or at clock_rate): the wall time at start plus '
                        'the simulated time, for use_sim_time nodes (a --rate run)',
                        read_only=True))
    return params


def _check_objects(values: dict[str, Any]) -> str | None:
    try:
        make_config({k: v for k, v in values.items() if k in SPECS})
    except ValueError as exc:
        return str(exc)
    return None


class SimNode(Node):
    """The simulated ArduSub vehicle; ground truth publisher."""

    def __init__(self, **kwargs) -> None:
        super().__init__('sim_node', **kwargs)
        self.params = NodeParameters(self, sim_params(), check=_check_objects,
                                     on_change=self._apply)
        config = make_config({k: v for k, v in self.params.values.items() if k in SPECS})
        self.server = SimServer(config)
        try:
            self.server.open()
        except OSError as exc:
            raise ParameterError(f'sim_node: cannot listen on {config.bind_address} '
                                 f'(tcp_port={config.tcp_port}, udp_port={config.udp_port})'
                                 f': {exc.strerror or exc}') from None
        # Ground truth streams: the sensor-data profile. grasped is state: latched, on change.
        self.odom_pub = self.create_publisher(Odometry, '~/odom', SENSOR)
        self.joint_pub = self.create_publisher(JointState, '~/joint_states', SENSOR)
        self.objects_pub = self.create_publisher(PoseArray, '~/objects', SENSOR)
        self.grasped_pub = self.create_publisher(String, '~/grasped', LATCHED)
        self._last_grasped: str | None = None
        if self.params['publish_clock']:
            from rosgraph_msgs.msg import Clock
            # Simulated time from now on: a stamp reads like a date, and at speed 1 it
            # keeps pace with the wall clock.
            self._clock_epoch_ns = time.time_ns()
            self._clock_msg = Clock()
            rate = self.params['clock_rate']
            self._clock_period = 1.0 / rate - 1e-9 if rate > 0 else 0.0
            self._clock_last = -1e9
            self.clock_pub = self.create_publisher(Clock, '/clock', SENSOR)
            self.server.on_time = self._publish_clock
            self.pacer = None
            self.gate = None
            if self.params['gate_lead'] > 0:
                # The chain's new commands count only while the player plays: between
                # sessions (and after one) no new input means nothing to wait for.
                self.gate = ClockGate(self.params['gate_lead'], self.params['gate_max_hold'],
                                      follows={'chain': 'player'})
                self.server.gate = self.gate
                self.server.heard = self._heard
                self.create_subscription(Header, self.params['gate_topic'], self._on_progress,
                                         EVENTS)
            if self.params['pace_max_lag'] > 0 or self.gate is not None:
                from std_msgs.msg import Float64
                if self.params['pace_max_lag'] > 0:
                    self.pacer = LagPacer(float(config.speed), self.params['pace_max_lag'])
                # Never a burst to catch up: a stalled simulator holds the clock.
                self.server.max_catch_up = 2.0 / float(config.physics_rate)
                self.create_subscription(Float64, self.params['pace_topic'], self._on_lag,
                                         EVENTS)
        self.camera: CameraStream | None = None
        self.video: VideoUdpSink | None = None
        self._camera_pubs: tuple | None = None
        if config.camera_enabled or config.video_udp:
            self._start_camera()
        rate = float(self.params['publish_rate'])
        self.create_timer(1.0 / rate, self._publish)
        self._thread = threading.Thread(target=self._run, name='sim_loop', daemon=True)
        self._thread.start()
        line = self.server.ready_line()
        print(line, flush=True)
        self.get_logger().info(line)

    def _on_lag(self, msg) -> None:
        if self.gate is not None:
            # A new command latency: a new input reached MAVLink at about this time.
            self.gate.report('chain', self.server.sim_time())
        if self.pacer is None:
            return
        speed = self.pacer.sample(msg.data, time.monotonic())
        if speed is not None:
            self.server.set_speed(speed)

    def _heard(self) -> float | None:
        """Return the simulated time this node's executor has taken of /clock (None: none)."""
        ns = self.get_clock().now().nanoseconds
        return (ns - self._clock_epoch_ns) * 1e-9 if ns >= self._clock_epoch_ns else None

    def _on_progress(self, msg) -> None:
        """Take the player's progress (gate_topic) into the gate."""
        if msg.frame_id == 'end':
            self.gate.end('player')
            return
        stamp_ns = msg.stamp.sec * 1_000_000_000 + msg.stamp.nanosec
        self.gate.report('player', (stamp_ns - self._clock_epoch_ns) * 1e-9)

    def _publish_clock(self, sim_time: float) -> None:
        """Publish the simulated time (called on the simulation thread after each step)."""
        if sim_time - self._clock_last < self._clock_period:
            return
        self._clock_last = sim_time
        msg = self._clock_msg
        msg.clock.sec, msg.clock.nanosec = divmod(
            self._clock_epoch_ns + round(sim_time * 1e9), 1_000_000_000)
        try:
            self.clock_pub.publish(msg)
        except Exception:  # noqa: BLE001 - the context is shutting down
            self.server.on_time = None

    def _run(self) -> None:
        try:
            self.server.run()
        except Exception as exc:  # noqa: BLE001 - report, do not die silently
            self.get_logger().fatal(f'simulation loop stopped: {exc!r}')

    def _apply(self, changed: dict[str, Any]) -> None:
        """Apply live changes rclpy accepted (validated by NodeParameters)."""
        for key, value in changed.items():
            if key == 'speed':
                self.server.set_speed(value)
            elif key in SPECS:
                checked, _ = check_value(key, value)
                with self.server.lock:
                    self.server.sim.reconfigure(key, checked)
        if self.camera is None and self.server.config.camera_enabled:
            self._start_camera()
        elif self.camera is not None and any(k in RENDER_KEYS for k in changed):
            self.camera.reconfigure(self.server.config)

    # ----- the ROV camera ------------------------------------------------------------
    def _start_camera(self) -> None:
        config = self.server.config
        sinks = []
        if config.video_udp:
            try:
                self.video = VideoUdpSink(config.video_udp, float(config.camera_fps))
            except (OSError, ValueError) as exc:
                raise ParameterError(f'sim_node: video_udp={config.video_udp!r}: {exc}'
                                     ) from None
            sinks.append(self.video)
        # Created on the first use only: a headless run has no camera topics at all.
        self._camera_pubs = (
            self.create_publisher(Image, 'camera/image_raw', SENSOR),
            self.create_publisher(CompressedImage, 'camera/image_raw/compressed', SENSOR),
            self.create_publisher(CameraInfo, 'camera/camera_info', SENSOR))
        sinks.append(self._publish_frame)
        self.camera = CameraStream(self.server.snapshot, config, sinks,
                                   clock_ns=lambda: self.get_clock().now().nanoseconds,
                                   wanted=self._camera_wanted)
        self.camera.start()
        self.get_logger().info(
            f'ROV camera {config.camera_width}x{config.camera_height} at '
            f'{config.camera_fps:g} fps' + (f', RTP/H.264 to {self.video.endpoint}'
                                             if self.video else ''))

    def _camera_wanted(self) -> bool:
        if self.video is not None:
            return True
        return bool(self.server.config.camera_enabled) and any(
            pub.get_subscription_count() for pub in self._camera_pubs)

    def _publish_frame(self, frame: CameraFrame) -> None:
        """Publish one frame on the camera topics (the camera's thread, never the executor)."""
        config = self.server.config
        if not config.camera_enabled:
            return
        image_pub, compressed_pub, info_pub = self._camera_pubs
        header = Header(frame_id=FRAME_ID, stamp=Time(sec=frame.stamp_ns // 1_000_000_000,
                                                      nanosec=frame.stamp_ns % 1_000_000_000))
        img = frame.image
        if image_pub.get_subscription_count():
            msg = Image(header=header, height=img.shape[0], width=img.shape[1],
                        encoding='bgr8', is_bigendian=0, step=img.shape[1] * 3)
            msg.data = img.tobytes()
            image_pub.publish(msg)
        if compressed_pub.get_subscription_count():
            ok, jpeg = cv2.imencode('.jpg', img, [cv2.IMWRITE_JPEG_QUALITY,
                                                  int(config.camera_jpeg_quality)])
            if ok:
                compressed_pub.publish(CompressedImage(header=header, format='jpeg',
                                                       data=jpeg.tobytes()))
        info = CameraInfo(header=header)
        for name, value in frame.intrinsics.camera_info_fields().items():
            setattr(info, name, value)
        info_pub.publish(info)

    def _publish(self) -> None:
        snap: Snapshot = self.server.snapshot()
        stamp = self.get_clock().now().to_msg()
        b = snap.body
        odom = Odometry()
        odom.header.stamp = stamp
        odom.header.frame_id = 'odom'
        odom.child_frame_id = 'base_link'
        odom.pose.pose.position.x = b.x
        odom.pose.pose.position.y = b.y
        odom.pose.pose.position.z = -b.depth
        q = odom.pose.pose.orientation
        q.x, q.y, q.z, q.w = quaternion_from_euler(0.0, 0.0, b.yaw)
        odom.twist.twist.linear.x = b.u
        odom.twist.twist.linear.y = b.v
        odom.twist.twist.linear.z = -b.w
        odom.twist.twist.angular.z = b.r
        self.odom_pub.publish(odom)

        joints = JointState()
        joints.header.stamp = stamp
        joints.name = ['camera_tilt', 'gripper']
        joints.position = [math.radians(snap.tilt_deg), snap.gripper_opening]
        self.joint_pub.publish(joints)

        objects = PoseArray()
        objects.header.stamp = stamp
        objects.header.frame_id = 'odom'
        for obj in snap.objects:
            pose = Pose()
            pose.position.x, pose.position.y, pose.position.z = obj.x, obj.y, -obj.depth
            pose.orientation.w = 1.0
            objects.poses.append(pose)
        self.objects_pub.publish(objects)

        # On change only: the publisher is latched, a late subscriber gets the last value.
        if snap.held_object != self._last_grasped:
            self.grasped_pub.publish(String(data=snap.held_object))
            self._last_grasped = snap.held_object

    def destroy_node(self) -> None:
        gate = getattr(self, 'gate', None)
        if gate is not None:
            self.get_logger().info(gate.text())
        pacer = getattr(self, 'pacer', None)
        if pacer is not None:
            self.get_logger().info(
                f'speed {pacer.target:g} asked, {pacer.lowest:.2f} at the lowest, '
                f'{pacer.slowdowns} slowdowns for a lagging chain')
        if self.camera is not None:
            self.camera.stop()
        if self.video is not None:
            self.video.close()
        self.server.stop()
        self._thread.join(timeout=5.0)
        self.server.close()
        super().destroy_node()




def main(args: list[str] | None = None) -> None:
    node_main(SimNode, args, description=(
        'Simulated BlueROV2 (ArduSub over MAVLink) with ROS ground truth. Settings are ROS '
        'parameters (--ros-args -p tcp_port:=5760 ...); see docs/rov_sim.md.'))


if __name__ == '__main__':
    main()
