# SPDX-License-Identifier: Apache-2.0
"""video_node: the ROV's RTP/H.264 stream in, the camera topics out (docs/video.md).

A thin node around `RtpH264Receiver`: the receiver's thread reads UDP (5600 on every
interface by default, where QGroundControl listens), reassembles, decodes and publishes
(as the landmark node's worker does: no hop through the executor, which keeps only the
diagnostics timer and the parameter services, and works the same with either executor):
- camera/image_raw (sensor_msgs/Image, bgr8),
- camera/image_raw/compressed (sensor_msgs/CompressedImage, jpeg; rate-capped, or off),
- camera/camera_info (sensor_msgs/CameraInfo of the frame's size, from a camera_info
  YAML calibration, scaled when the stream's size differs),
- /diagnostics: fps, bitrate, decode errors, packets lost, the stream's age.
Stamps are the capture time the sender put in the RTP header extension, else the arrival
of the frame's first packet, by the node's clock.
"""
from __future__ import annotations

import os

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.node import Node
from rclpy.time import Time
from rov_common.entry import node_main
from rov_common.params import NodeParameters, Param, ParameterError
from rov_common.qos import QUIET_PUBLISHER, SENSOR
from sensor_msgs.msg import CameraInfo, CompressedImage, Image, RegionOfInterest
from std_msgs.msg import Header

from rov_video.calibration import Calibration, CalibrationError, load_calibration
from rov_video.receiver import DEFAULT_PORT, ReceivedFrame, RtpH264Receiver

FRAME_ID = 'camera_optical_frame'
DEFAULT_CALIBRATION = 'bluerov2_lowlight_camera.yaml'


def default_calibration_path() -> str:
    from ament_index_python.packages import get_package_share_directory
    return os.path.join(get_package_share_directory('rov_video'), 'config',
                        DEFAULT_CALIBRATION)


def _calibration_rule(value: str) -> str | None:
    if not value:
        return None
    try:
        load_calibration(value)
    except CalibrationError as exc:
        return str(exc)
    return None


def video_params() -> list[Param]:
    return [
        Param('port', DEFAULT_PORT, 'UDP port the RTP stream comes to (BlueOS sends its first '
              'camera to 5600 of the topside, the next to 5602); 0: one the kernel picks, '
              'given in the log and in /diagnostics (tests)', low=0, high=65535,
              read_only=True),
        Param('address', '0.0.0.0', 'address to listen on: 0.0.0.0 every interface, an '
              'interface address, or an IPv4 multicast group to join', read_only=True),
        Param('calibration_file', '', 'camera_info YAML (camera_calibration_parsers format) '
              "for camera/camera_info; empty: the package's nominal BlueROV2 low-light "
              'camera (80 deg horizontal field of view in water)', rule=_calibration_rule,
              rule_text='a readable camera_info YAML file'),
        Param('frame_id', FRAME_ID, 'header.frame_id of the camera topics (an optical frame: '
              'z forward, x right, y down)'),
        Param('publish_raw', True, 'publish camera/image_raw (bgr8), while something '
              'subscribes'),
        Param('jpeg_quality', 80, 'JPEG quality of camera/image_raw/compressed', low=1,
              high=100),
        Param('jpeg_max_fps', 30.0, 'camera/image_raw/compressed at most this often, and only '
              'while something subscribes; 0: not published', unit='Hz', low=0.0, high=240.0),
        Param('use_capture_time', True, 'stamp frames with the capture time the sender puts '
              'in the RTP header extension, where it comes; else (and always for a BlueROV2, '
              "whose BlueOS sends none) the arrival of the frame's first packet"),
        Param('capture_time_extension_id', 1, 'RFC 8285 one-byte header extension id of the '
              'capture time (abs-capture-time format); 0 ignores header extensions', low=0,
              high=14, read_only=True),
        Param('stale_warn', 1.0, '/diagnostics warns when no frame came for this long',
              unit='s', low=0.05, high=600.0),
        Param('stale_error', 3.0, '/diagnostics reports an error when no frame came for this '
              'long (or none ever came)', unit='s', low=0.05, high=600.0),
        Param('diagnostics_period', 1.0, 'period of /diagnostics', unit='s', low=0.1,
              high=60.0, read_only=True),
    ]


def _check(values) -> str | None:
    if values['stale_error'] < values['stale_warn']:
        return 'stale_error must be >= stale_warn'
    return None


def camera_info_msg(calibration: Calibration, header: Header) -> CameraInfo:
    return CameraInfo(header=header, width=calibration.width, height=calibration.height,
                      distortion_model=calibration.distortion_model, d=list(calibration.d),
                      k=list(calibration.k), r=list(calibration.r), p=list(calibration.p),
                      binning_x=0, binning_y=0, roi=RegionOfInterest())


class VideoNode(Node):
    """Receive the ROV's RTP/H.264 video and publish it as the camera topics."""

    def __init__(self, **kwargs) -> None:
        super().__init__('video_node', **kwargs)
        self._params = NodeParameters(self, video_params(), check=_check,
                                      on_change=self._on_change)
        p = self._params
        self._calibration_path = ''
        self._calibration = self._load_calibration(p['calibration_file'])
        self._scaled: tuple[Calibration, Calibration] | None = None
        self._pub_raw = self.create_publisher(Image, 'camera/image_raw', SENSOR,
                                              event_callbacks=QUIET_PUBLISHER)
        self._pub_jpeg = self.create_publisher(CompressedImage, 'camera/image_raw/compressed',
                                               SENSOR, event_callbacks=QUIET_PUBLISHER)
        self._pub_info = self.create_publisher(CameraInfo, 'camera/camera_info', SENSOR,
                                               event_callbacks=QUIET_PUBLISHER)
        self._pub_diag = self.create_publisher(DiagnosticArray, '/diagnostics', 10,
                                               event_callbacks=QUIET_PUBLISHER)
        try:
            self._receiver = RtpH264Receiver(
                p['port'], p['address'], clock_ns=lambda: self.get_clock().now().nanoseconds,
                notify=self._publish_frames,
                capture_time_extension_id=p['capture_time_extension_id'],
                use_capture_time=p['use_capture_time'], jpeg_quality=p['jpeg_quality'],
                jpeg_max_fps=0.0)
        except OSError as exc:
            raise ParameterError(f'{self.get_name()}: cannot listen on UDP '
                                 f'{p["address"]}:{p["port"]}: {exc.strerror}') from None
        self._published = 0
        self._started_ns = self.get_clock().now().nanoseconds
        self._receiver.start()
        self._diag_timer = self.create_timer(p['diagnostics_period'], self._diagnostics)
        host, port = self._receiver.address
        self.get_logger().info(
            f'listening for RTP/H.264 on UDP {host}:{port}; calibration '
            f'{self._calibration_path} ({self._calibration.width}x'
            f'{self._calibration.height})')

    @property
    def port(self) -> int:
        """The UDP port bound (the parameter's, or the one the kernel chose for 0)."""
        return self._receiver.address[1]

    def _load_calibration(self, path: str) -> Calibration:
        path = path or default_calibration_path()
        try:
            calibration = load_calibration(path)
        except CalibrationError as exc:
            raise ParameterError(f'{self.get_name()}: invalid parameter calibration_file: '
                                 f'{exc}') from None
        self._calibration_path = path
        return calibration

    def _on_change(self, changed: dict) -> None:
        if 'calibration_file' in changed:
            try:
                self._calibration = self._load_calibration(changed['calibration_file'])
            except ParameterError as exc:  # it loaded in the check a moment ago
                self.get_logger().error(f'{exc}; keeping {self._calibration_path}')
        if 'use_capture_time' in changed:
            self._receiver.use_capture_time = bool(changed['use_capture_time'])
        if 'jpeg_quality' in changed:
            self._receiver.jpeg_quality = int(changed['jpeg_quality'])

    def _publish_frames(self) -> None:
        # On the receiver's thread, after each decoded frame. JPEG only while someone
        # looks (the console); the setting applies from the next frame.
        wanted = self._params['jpeg_max_fps'] > 0 and self._pub_jpeg.get_subscription_count()
        self._receiver.jpeg_max_fps = self._params['jpeg_max_fps'] if wanted else 0.0
        for frame in self._receiver.frames():
            self._publish(frame)

    def _info_for(self, width: int, height: int) -> Calibration:
        # On the receiver's thread; the calibration may be replaced meanwhile by a
        # parameter change on the executor's: the cache names the one it scaled.
        calibration = self._calibration
        cached = self._scaled
        if cached is None or cached[0] is not calibration or \
                (cached[1].width, cached[1].height) != (width, height):
            cached = (calibration, calibration.scaled(width, height))
            self._scaled = cached
        return cached[1]

    def _publish(self, frame: ReceivedFrame) -> None:
        height, width = frame.image.shape[:2]
        header = Header(stamp=Time(nanoseconds=max(0, frame.stamp_ns)).to_msg(),
                        frame_id=self._params['frame_id'])
        # A 1280x720 Image is 2.8 MB copied twice on its way into DDS: not for nobody.
        if self._params['publish_raw'] and self._pub_raw.get_subscription_count():
            self._pub_raw.publish(Image(header=header, height=height, width=width,
                                        encoding='bgr8', is_bigendian=0, step=width * 3,
                                        data=frame.image.tobytes()))
        if frame.jpeg is not None:
            self._pub_jpeg.publish(CompressedImage(header=header, format='jpeg',
                                                   data=frame.jpeg))
        self._pub_info.publish(camera_info_msg(self._info_for(width, height), header))
        self._published += 1

    def _diagnostics(self) -> None:
        s = self._receiver.snapshot()
        p = self._params
        host, port = self._receiver.address
        status = DiagnosticStatus(name=f'{self.get_name()}: video stream',
                                  hardware_id=f'udp://{host}:{port}')
        age = s.frame_age_s
        since_start = (self.get_clock().now().nanoseconds - self._started_ns) / 1e9
        problems: list[tuple[int, str]] = []
        if age is None:
            level = DiagnosticStatus.ERROR if since_start >= p['stale_error'] \
                else DiagnosticStatus.WARN
            heard = 'packets come but no picture decodes yet' if s.packets else \
                'no stream yet'
            problems.append((level, f'{heard} on UDP {port}'))
        elif age >= p['stale_error']:
            problems.append((DiagnosticStatus.ERROR, f'stream stale: no frame for {age:.1f} s'))
        elif age >= p['stale_warn']:
            problems.append((DiagnosticStatus.WARN, f'stream stale: no frame for {age:.1f} s'))
        recent = s.recent
        for key, text in (('decode_errors', 'decode errors'), ('lost', 'packets lost'),
                          ('malformed', 'malformed packets'), ('restarts', 'stream restarts'),
                          ('internal_errors', 'internal errors')):
            if recent.get(key):
                problems.append((DiagnosticStatus.WARN, f'{recent[key]} {text}'))
        mismatch = ''
        if s.size is not None and s.size != (self._calibration.width,
                                             self._calibration.height):
            mismatch = (f"stream {s.size[0]}x{s.size[1]} differs from the calibration's "
                        f'{self._calibration.width}x{self._calibration.height}: K and P '
                        'scaled')
            problems.append((DiagnosticStatus.WARN, mismatch))
        if problems:
            status.level = max(level for level, _ in problems)
            status.message = '; '.join(text for _, text in problems)
        else:
            status.level, status.message = DiagnosticStatus.OK, 'receiving'
        values = {
            'port': port, 'fps': f'{s.fps:.1f}', 'bitrate_kbps': f'{s.bitrate_bps / 1000:.0f}',
            'frame_age_s': 'never' if age is None else f'{age:.3f}',
            'packet_age_s': 'never' if s.packet_age_s is None else f'{s.packet_age_s:.3f}',
            'size': 'none' if s.size is None else f'{s.size[0]}x{s.size[1]}',
            'ssrc': 'none' if s.ssrc is None else f'{s.ssrc:#010x}',
            'frames_decoded': s.frames_decoded, 'frames_published': self._published,
            'frames_dropped': s.frames_dropped, 'decode_errors': s.decode_errors,
            'packets': s.packets, 'packets_lost': s.lost, 'packets_late': s.late,
            'malformed_packets': s.malformed, 'units_dropped': s.dropped_units,
            'restarts': s.restarts, 'packets_stray': s.stray, 'size_changes': s.size_changes,
            'internal_errors': s.internal_errors,
            'decode_ms_p50': f'{s.decode_ms_p50:.2f}', 'decode_ms_p99': f'{s.decode_ms_p99:.2f}',
            'stamp_source': 'capture time (RTP header extension)'
            if s.capture_time and p['use_capture_time'] else 'arrival',
            'calibration': self._calibration_path, 'calibration_mismatch': mismatch or 'no',
            'receive_buffer_bytes': s.receive_buffer, 'last_error': s.last_error or 'none'}
        status.values = [KeyValue(key=k, value=str(v)) for k, v in values.items()]
        diag = DiagnosticArray(status=[status])
        diag.header.stamp = self.get_clock().now().to_msg()
        self._pub_diag.publish(diag)

    def destroy_node(self) -> None:
        receiver = getattr(self, '_receiver', None)
        if receiver is not None:
            receiver.close()
        super().destroy_node()


def main(args: list[str] | None = None) -> None:
    node_main(VideoNode, args, description=(
        'Receive the ROV camera as RTP/H.264 over UDP (as a BlueROV2 sends it; port 5600 by '
        'default) and publish camera/image_raw, camera/image_raw/compressed, '
        'camera/camera_info and /diagnostics. Parameters: docs/video.md (-p port:=5602, -p '
        'calibration_file:=...).'))


if __name__ == '__main__':
    main()
