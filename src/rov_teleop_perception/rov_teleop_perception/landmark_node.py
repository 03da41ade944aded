# SPDX-License-Identifier: Apache-2.0
"""Landmark node: camera frames in, hand landmarks and head pose out (docs/perception.md).

The subscription callbacks only keep the newest frame; one worker thread runs MediaPipe
on it, so a slow model drops old frames (counted) instead of building a queue. Every
frame's time in each stage (capture, queue, decode, hands, face, publish) is measured
and summarised on /diagnostics.
"""
from dataclasses import asdict, fields, replace
import threading
import time

import cv2
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PoseArray, PoseStamped
from rclpy.node import Node
from rov_common.command_cdr import pose_stamped_bytes, Stamp
from rov_common.cpu_latency import CpuLatencyRequest, MAX_US
from rov_common.entry import node_main
from rov_common.params import NodeParameters, Param
from rov_common.processes import name_this_thread
from rov_common.qos import QUIET_PUBLISHER, QUIET_SUBSCRIPTION, SENSOR
from sensor_msgs.msg import CompressedImage, Image
from std_msgs.msg import Header

from rov_teleop_perception.budget import degraded, FrameBudget
from rov_teleop_perception.hands import HAND_CHOICES, Perceiver, Perception, PerceptionConfig
from rov_teleop_perception.image_cdr import CdrError, parse_image
from rov_teleop_perception.images import (
    compressed_msg_to_rgb,
    image_msg_to_rgb,
    ImageError,
    rgb_to_image_msg,
)
from rov_teleop_perception.landmarks_cdr import pose_array_bytes

CONFIG_FIELDS = tuple(f.name for f in fields(PerceptionConfig))
# Per-frame stages, in ms: camera stamp -> callback, callback -> worker, image decoding,
# the hand and face models (they run in parallel: `models` is their wall time), building
# and publishing the messages, and camera stamp -> last message published.
# JPEG quality of the source frames republished for viewers (source_image_rate).
SOURCE_IMAGE_QUALITY = 80
STAGES = ('capture', 'queue', 'decode', 'hands', 'face', 'models', 'publish', 'total')


def stage_summary(samples: dict[str, list[float]]) -> dict[str, str]:
    """p50, p99 and max of every stage's samples (ms), as diagnostic values."""
    out: dict[str, str] = {}
    for stage in STAGES:
        values = sorted(samples.get(stage, ()))
        if not values:
            continue
        last = len(values) - 1
        for name, q in (('p50', 0.5), ('p99', 0.99)):
            out[f'{stage}_ms_{name}'] = f'{values[min(last, round(q * last))]:.2f}'
        out[f'{stage}_ms_max'] = f'{values[-1]:.2f}'
    if samples.get('total'):
        out['latency_samples'] = str(len(samples['total']))
    return out


def hand_landmarks_bytes(perception: Perception, header: Header) -> bytes:
    """hand/landmarks for one frame, serialised: 21 poses, or none when no hand was followed.

    Written with numpy (landmarks_cdr), not built as 21 Pose objects: about a third of a
    millisecond a frame less with the interpreter lock held.
    """
    hand = perception.hand
    return pose_array_bytes(header.stamp.sec, header.stamp.nanosec, header.frame_id,
                            None if hand is None else hand.landmarks)


def head_pose_bytes(perception: Perception, header: Header) -> bytes:
    """head/pose for one frame, serialised; no face is the all-zero (invalid) quaternion.

    Written with struct (rov_common.command_cdr), not built by rclpy, as hand/landmarks.
    """
    stamp = Stamp(header.stamp.sec, header.stamp.nanosec)
    head = perception.head
    if head is None:
        return pose_stamped_bytes(stamp, header.frame_id, (0.0, 0.0, 0.0),
                                  (0.0, 0.0, 0.0, 0.0))
    return pose_stamped_bytes(stamp, header.frame_id, tuple(map(float, head.position)),
                              tuple(map(float, head.quaternion)))


def landmark_params() -> list[Param]:
    """Every landmark_node parameter, with the perception core's defaults."""
    d = PerceptionConfig()
    return [
        Param('source', '', 'where frames come from: empty = the image_raw and '
              'image_raw/compressed topics; camera:N = OpenCV camera N; otherwise a video '
              'file path', read_only=True),
        Param('source_rate', 0.0, "frames per second read from `source`; 0 uses the video "
              "file's own rate, or the camera's", unit='Hz', low=0.0, high=240.0,
              read_only=True),
        Param('source_loop', False, 'restart a video file source at its end', read_only=True),
        Param('frame_id', 'camera', 'header.frame_id of frames read from `source`',
              read_only=True),
        Param('hand_choice', d.hand_choice, 'hand followed when several are seen: largest '
              '(bounding box area), most_confident (handedness score), left or right (the '
              "operator's own hand; only that hand is followed)", choices=HAND_CHOICES),
        Param('mirror', d.mirror, 'mirror each frame horizontally before MediaPipe, as the '
              'gesture training data was made (a selfie view)'),
        Param('model_complexity', d.model_complexity, 'palm detector: 0 lite (with it 20 of '
              'the 24 real photos right instead of 24), 1 full', low=0, high=1),
        Param('landmark_complexity', d.landmark_complexity, 'hand landmark model, run on '
              'every frame: 0 lite (2 ms here; as right as the full one on the labelled '
              'video and the photos), 1 full (4 ms)', low=0, high=1),
        Param('min_detection_confidence', d.min_detection_confidence, 'palm and face '
              'detection threshold', low=0.0, high=1.0),
        Param('min_tracking_confidence', d.min_tracking_confidence, 'landmark tracking '
              'threshold; below it the hand or face is lost and looked for again',
              low=0.0, high=1.0),
        Param('static_image_mode', d.static_image_mode, 'detect in every frame independently '
              '(photos) instead of tracking (video streams)'),
        Param('max_num_hands', d.max_num_hands, 'most hands tracked; 2 keeps the hand on the '
              'gamepad tracked too, so that hand_choice can leave it alone', low=1, high=4),
        Param('hand_search_interval', d.hand_search_interval, 'while fewer than '
              'max_num_hands hands are tracked, look for the others every this many frames, '
              'on a background thread; with no hand tracked the palm detector runs on every '
              'frame', unit='frames', low=1, high=300),
        Param('hand_search_niceness', d.hand_search_niceness, 'how many steps nicer than '
              'the node (Linux niceness, at most 19) the background palm search runs, so '
              'that the frame in the models wins a shared core; '
              '0: the same priority', low=0, high=19),
        Param('enable_hands', d.enable_hands, 'run the hand models'),
        Param('enable_face', d.enable_face, 'run Face Mesh and publish head/pose'),
        Param('pad_fraction', d.pad_fraction, 'black border added on each side before '
              'MediaPipe, as a fraction of the image height/width; ~0.25 lets the palm '
              'detector find fists in tight crops. Published pixels stay in the unpadded '
              'image', low=0.0, high=1.0),
        Param('focal_length_px', d.focal_length_px, 'camera focal length for the head pose '
              'solver; 0 assumes the image width', unit='px', low=0.0, high=100000.0),
        Param('source_image_rate', 0.0, 'with `source`: publish the frames read as JPEG on '
              'image_raw/compressed, at most this often and only while something '
              'subscribes, for a viewer such as the operator console (the chain turns it on '
              'with --console); 0: never', unit='Hz', low=0.0, high=60.0, read_only=True),
        Param('face_interval', d.face_interval, 'run Face Mesh (and publish head/pose) on '
              'every this many frames; the head pose then lags by up to this many frames '
              'less one', unit='frames', low=1, high=30),
        Param('adapt_to_budget', True, 'when the frames come faster than the worker takes '
              'them, degrade in a fixed order (face every 2nd frame, every 3rd, then the lite '
              'hand models) instead of dropping frames, and step back once there is room '
              '(docs/perception.md); reported on /diagnostics'),
        Param('budget_window', 30, 'frames per judgement of the frame budget', unit='frames',
              low=2, high=1000, read_only=True),
        Param('publish_debug_image', False, 'publish an annotated image on ~/debug_image '
              '(landmarks, label, head axes)'),
        Param('cpu_wakeup_latency', 0, 'while the node runs, ask Linux (PM QoS, '
              '/dev/cpu_dma_latency) to keep every CPU able to wake within this many us; 0: '
              'the CPUs poll instead of halting between frames, which took the chain from '
              'camera to MAVLink several ms faster and 15 % less CPU here (docs/perception.md)'
              ', at the cost of power. Needs root or a udev rule; refused, the node runs on '
              'and says so in /diagnostics. -1: no request', unit='us', low=-1, high=MAX_US,
              read_only=True),
        Param('diagnostics_period', 1.0, 'period of /diagnostics and of the dropped-frames '
              'log', unit='s', low=0.1, high=60.0, read_only=True),
    ]


def _check_config(values) -> str | None:
    """Return what breaks the perception core's own rules over the whole set, or None."""
    try:
        PerceptionConfig(**{k: values[k] for k in CONFIG_FIELDS}).validate()
    except ValueError as exc:
        return str(exc)
    return None


class LandmarkNode(Node):
    """MediaPipe Hands + Face Mesh on the newest camera frame."""

    # What runs the models on a frame (a test may put a slow stand-in here).
    perceiver_class = Perceiver

    def __init__(self, **kwargs) -> None:
        super().__init__('landmark_node', **kwargs)
        self._params = NodeParameters(self, landmark_params(), check=_check_config,
                                      on_change=self._on_params_changed)
        self._config = PerceptionConfig(**{k: self._params[k] for k in CONFIG_FIELDS})
        self._config_version = 0
        self._debug = bool(self._params['publish_debug_image'])
        self._adapt = bool(self._params['adapt_to_budget'])
        self._budget = FrameBudget(int(self._params['budget_window']))
        self._cpu_latency = self._request_cpu_latency(int(self._params['cpu_wakeup_latency']))

        self._cv = threading.Condition()
        self._pending: tuple[str, object, Header, int] | None = None
        self._stop = False
        self._stats = {'frames_received': 0, 'frames_processed': 0, 'frames_dropped': 0,
                       'bad_images': 0, 'hands_found': 0, 'faces_found': 0}
        self._last_bad = ''
        self._last_bad_log = (0.0, '')
        self._period_start = dict(self._stats)
        self._proc_ms: list[float] = []
        self._stage_ms: dict[str, list[float]] = {stage: [] for stage in STAGES}
        self._source_error = ''
        self._classifier = None
        self._classifier_failed = False

        self._pub_hand = self.create_publisher(PoseArray, 'hand/landmarks',
                                               SENSOR, event_callbacks=QUIET_PUBLISHER)
        self._pub_head = self.create_publisher(PoseStamped, 'head/pose',
                                               SENSOR, event_callbacks=QUIET_PUBLISHER)
        self._pub_debug = self.create_publisher(Image, '~/debug_image',
                                                SENSOR, event_callbacks=QUIET_PUBLISHER)
        self._pub_diag = self.create_publisher(DiagnosticArray, '/diagnostics', 10,
                                               event_callbacks=QUIET_PUBLISHER)

        self._source = str(self._params['source']).strip()
        # The frames of a video or camera source for viewers: encoded in the source
        # thread, beside the timing path of the worker.
        self._pub_source_image = None
        self._source_image_period = 0.0
        self._next_source_image = 0.0
        if self._source and self._params['source_image_rate'] > 0.0:
            self._pub_source_image = self.create_publisher(
                CompressedImage, 'image_raw/compressed', SENSOR, event_callbacks=QUIET_PUBLISHER)
            self._source_image_period = 1.0 / float(self._params['source_image_rate'])
        self._source_thread: threading.Thread | None = None
        if self._source:
            self._source_thread = threading.Thread(target=self._read_source, daemon=True,
                                                   name='landmark_source')
        else:
            # Raw: the frame's bytes are read in place (image_cdr), not deserialised into
            # Python objects in the executor's thread.
            self.create_subscription(Image, 'image_raw', self._on_image,
                                     SENSOR, event_callbacks=QUIET_SUBSCRIPTION, raw=True)
            self.create_subscription(CompressedImage, 'image_raw/compressed',
                                     self._on_compressed, SENSOR,
                                     event_callbacks=QUIET_SUBSCRIPTION)
        self._worker = threading.Thread(target=self._work, daemon=True,
                                        name='landmark_worker')
        self._worker.start()
        if self._source_thread is not None:
            self._source_thread.start()
        period = float(self._params['diagnostics_period'])
        self._diag_timer = self.create_timer(period, self._publish_diagnostics)
        self.get_logger().info(
            f'landmark node: frames from {self._source or "image_raw(/compressed)"}, '
            f'mirror={self._config.mirror}, hand_choice={self._config.hand_choice}, '
            f'face={self._config.enable_face}')

    def _request_cpu_latency(self, max_us: int) -> CpuLatencyRequest | None:
        if max_us < 0:
            return None
        request = CpuLatencyRequest(max_us)
        if request.hold():
            self.get_logger().info(f'CPU wake-up latency {request.status()}')
        else:
            self.get_logger().warning(
                f'CPU wake-up latency request refused ({request.error}): every frame pays '
                'each wake-up from idle in full; grant write access to /dev/cpu_dma_latency, '
                'or set cpu_wakeup_latency to -1 to not ask')
        return request

    # --- parameters -------------------------------------------------------------
    def _on_params_changed(self, changed: dict) -> None:
        """Apply accepted live changes: model settings rebuild MediaPipe before a frame."""
        config_changes = {k: v for k, v in changed.items() if k in CONFIG_FIELDS}
        if config_changes:
            candidate = replace(self._config, **config_changes)
            if asdict(candidate) != asdict(self._config):
                with self._cv:
                    self._config = candidate
                    self._config_version += 1
        if 'publish_debug_image' in changed:
            self._debug = bool(changed['publish_debug_image'])
        if 'adapt_to_budget' in changed:
            with self._cv:
                self._adapt = bool(changed['adapt_to_budget'])
                self._budget = FrameBudget(int(self._params['budget_window']))
                self._config_version += 1   # back to the configuration as it is

    # --- input ------------------------------------------------------------------
    def _offer(self, kind: str, payload: object, header: Header) -> None:
        received_ns = self.get_clock().now().nanoseconds
        with self._cv:
            self._stats['frames_received'] += 1
            self._budget.arrived(time.monotonic())
            if self._pending is not None:
                self._stats['frames_dropped'] += 1
                self._budget.dropped()
            self._pending = (kind, payload, header, received_ns)
            self._cv.notify()

    def _on_image(self, data: bytes) -> None:
        try:
            msg = parse_image(data)
        except CdrError as exc:
            self._bad_image(f'image_raw: {exc}')
            return
        self._offer('raw', msg, msg.header)

    def _on_compressed(self, msg: CompressedImage) -> None:
        self._offer('compressed', msg, msg.header)

    def _read_source(self) -> None:
        from rov_teleop_perception.sources import FrameSource, is_camera, SourceError
        frame_id = str(self._params['frame_id'])
        rate = float(self._params['source_rate'])
        loop = bool(self._params['source_loop'])
        while not self._stop:
            try:
                source = FrameSource(self._source)
            except SourceError as exc:
                self._source_error = str(exc)
                self.get_logger().error(f'cannot read frames: {exc}')
                return
            if source.is_folder:
                self._source_error = 'source must be a camera or a video file, not a folder'
                self.get_logger().error(self._source_error +
                                        ' (perception_offline reads folders)')
                return
            camera = is_camera(self._source)
            fps = rate or (0.0 if camera else (source.fps or 30.0))
            period = 1.0 / fps if fps > 0.0 else 0.0
            next_t = time.monotonic()
            with source:
                while not self._stop:
                    rgb = source.read()
                    if rgb is None:
                        break
                    if camera and period > 0.0:
                        # A camera is read at its own pace (so its driver's buffer never
                        # holds stale frames); only every period's newest one is used.
                        now = time.monotonic()
                        if now < next_t:
                            continue
                        next_t = max(next_t + period, now)
                    header = Header(stamp=self.get_clock().now().to_msg(), frame_id=frame_id)
                    self._offer('rgb', rgb, header)
                    if self._pub_source_image is not None:
                        self._publish_source_image(rgb, header)
                    if period > 0.0 and not camera:
                        next_t += period
                        delay = next_t - time.monotonic()
                        if delay > 0.0:
                            time.sleep(delay)  # own thread: pacing a file like a camera
                        else:
                            next_t = time.monotonic()
            if self._stop:
                return
            if not loop or is_camera(self._source):
                msg = f'end of {self._source}'
                if is_camera(self._source):
                    self._source_error = f'camera {self._source} stopped giving frames'
                    self.get_logger().error(self._source_error)
                else:
                    self.get_logger().info(msg)
                return

    def _publish_source_image(self, rgb, header: Header) -> None:
        """Publish a frame read from `source` as JPEG, at most source_image_rate a second.

        With the frame's own header, so a viewer matches it with the landmarks and head
        pose of the same frame. Nothing is encoded while nobody subscribes.
        """
        now = time.monotonic()
        if now < self._next_source_image or \
                self._pub_source_image.get_subscription_count() == 0:
            return
        self._next_source_image = max(self._next_source_image + self._source_image_period,
                                      now)
        ok, jpeg = cv2.imencode('.jpg', cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR),
                                [cv2.IMWRITE_JPEG_QUALITY, SOURCE_IMAGE_QUALITY])
        if ok:
            self._pub_source_image.publish(CompressedImage(
                header=header, format='bgr8; jpeg compressed bgr8', data=jpeg.tobytes()))

    # --- processing -------------------------------------------------------------
    def _work(self) -> None:
        name_this_thread('landmark_worker')   # apart from the executor's in top and perf
        perceiver: Perceiver | None = None
        version = -1
        try:
            # Load the models before the first frame: that takes seconds, which the
            # first frame would otherwise wait for.
            with self._cv:
                config, version = self._config, self._config_version
            perceiver = self.perceiver_class(replace(config))
        except Exception as exc:  # noqa: BLE001 - retried with the first frame
            self.get_logger().error(f'models could not be loaded: {exc}')
            version = -1
        with self._cv:
            # Frames that replaced each other while the models loaded say nothing about
            # whether the node keeps up.
            self._budget.restart()
        while True:
            with self._cv:
                while self._pending is None and not self._stop:
                    self._cv.wait(0.5)
                if self._stop:
                    break
                item, self._pending = self._pending, None
                budget = self._budget
                level = budget.level if self._adapt else 0
                config, want = degraded(self._config, level), (self._config_version, level)
            try:
                if perceiver is not None and want != version and \
                        replace(perceiver.config, face_interval=config.face_interval) == config:
                    perceiver.config = replace(config)   # only the face rate: no rebuild
                    version = want
                if perceiver is None or want != version:
                    if perceiver is not None:
                        perceiver.close()
                    perceiver = None
                    perceiver = self.perceiver_class(replace(config))
                    version = want
                    with self._cv:
                        budget.restart()    # what it dropped meanwhile was the rebuild
                work_ms = self._process(perceiver, *item)
                if work_ms is not None and self._adapt:
                    with self._cv:
                        changed = budget.worked(work_ms)
                    if changed is not None:
                        self.get_logger().info(
                            f'frame budget {budget.budget_ms:.1f} ms, work '
                            f'{budget.work_ms or 0.0:.1f} ms: level {changed}, '
                            f'{budget.description}')
            except Exception as exc:  # noqa: BLE001 - one bad frame must not end the node
                self.get_logger().error(f'frame processing failed: {type(exc).__name__}: {exc}',
                                        throttle_duration_sec=1.0)
        if perceiver is not None:
            perceiver.close()

    def _bad_image(self, reason: str) -> None:
        with self._cv:
            self._stats['bad_images'] += 1
            self._last_bad = reason
        now = time.monotonic()
        last_t, last_reason = self._last_bad_log
        # Every new reason is logged; a repeated one at most once a second.
        if reason != last_reason or now - last_t >= 1.0:
            self.get_logger().warning(f'bad image skipped: {reason}')
            self._last_bad_log = (now, reason)

    def _process(self, perceiver: Perceiver, kind: str, payload, header: Header,
                 received_ns: int) -> float | None:
        """Decode, run the models, publish; return the work (ms), None for a bad image."""
        start_ns = self.get_clock().now().nanoseconds
        t0 = time.perf_counter()
        try:
            if kind == 'raw':
                rgb = image_msg_to_rgb(payload)
            elif kind == 'compressed':
                rgb = compressed_msg_to_rgb(payload)
            else:
                rgb = payload
        except ImageError as exc:
            self._bad_image(str(exc))
            return None
        t1 = time.perf_counter()
        publish_ms = [0.0]
        done_ns = [0]

        def published(t: float) -> None:
            publish_ms[0] += (time.perf_counter() - t) * 1e3
            done_ns[0] = self.get_clock().now().nanoseconds

        def publish_hands(found: Perception) -> None:
            t = time.perf_counter()
            self._pub_hand.publish(hand_landmarks_bytes(found, header))
            published(t)

        def publish_head(found: Perception) -> None:
            t = time.perf_counter()
            self._pub_head.publish(head_pose_bytes(found, header))
            published(t)
        perception = perceiver.process(rgb, publish_hands, publish_head)
        t2 = time.perf_counter()
        if self._debug:
            self._publish_debug(perceiver, rgb, perception, header)
        stamp_ns = header.stamp.sec * 1_000_000_000 + header.stamp.nanosec
        # The stamp is the camera's clock: on another machine capture/total show its offset.
        stages = {'capture': (received_ns - stamp_ns) * 1e-6,
                  'queue': (start_ns - received_ns) * 1e-6,
                  'decode': (t1 - t0) * 1e3, 'models': (t2 - t1) * 1e3 - publish_ms[0],
                  'publish': publish_ms[0], 'total': (done_ns[0] - stamp_ns) * 1e-6}
        if perceiver.config.enable_hands:
            stages['hands'] = perception.hands_ms
        if perception.face_ran:
            stages['face'] = perception.face_ms
        with self._cv:
            self._stats['frames_processed'] += 1
            self._stats['hands_found'] += perception.hand is not None
            self._stats['faces_found'] += perception.head is not None
            self._proc_ms.append((time.perf_counter() - t0) * 1e3)
            for stage, ms in stages.items():
                self._stage_ms[stage].append(ms)
        return (t2 - t0) * 1e3

    def _publish_debug(self, perceiver: Perceiver, rgb, perception: Perception,
                       header: Header) -> None:
        from rov_teleop_perception.annotate import annotate
        label = ''
        if perception.hand is not None:
            clf = self._load_classifier()
            if clf is not None:
                try:
                    p_open = clf.predict_proba_open(perception.hand.landmarks[:, :2])
                    label = f'{"open" if p_open >= 0.5 else "closed"} {p_open:.2f}'
                except ValueError:
                    label = ''
        image = annotate(perceiver.prepare(rgb), perception, label, perceiver.config.mirror)
        self._pub_debug.publish(rgb_to_image_msg(image, header))

    def _load_classifier(self):
        if self._classifier is None and not self._classifier_failed:
            try:
                from rov_teleop_perception.gesture_model import GestureClassifier
                self._classifier = GestureClassifier.load()
            except Exception as exc:  # noqa: BLE001 - the label is a debug nicety only
                self._classifier_failed = True
                self.get_logger().warning(f'debug image without open/closed label: {exc}')
        return self._classifier

    # --- diagnostics ------------------------------------------------------------
    def stats(self) -> dict[str, int]:
        """Return a copy of the counters since start (frames_received, ...)."""
        with self._cv:
            return dict(self._stats)

    def _publish_diagnostics(self) -> None:
        with self._cv:
            stats = dict(self._stats)
            recent = {k: stats[k] - self._period_start[k] for k in stats}
            self._period_start = dict(stats)
            proc_ms, self._proc_ms = self._proc_ms, []
            stage_ms, self._stage_ms = self._stage_ms, {stage: [] for stage in STAGES}
            last_bad = self._last_bad
            budget = self._budget
            adapt = self._adapt
            level, budget_ms, work_ms = budget.level, budget.budget_ms, budget.work_ms
        mean_ms = sum(proc_ms) / len(proc_ms) if proc_ms else 0.0
        if recent['frames_dropped']:
            self.get_logger().warning(
                f'dropped {recent["frames_dropped"]} of {recent["frames_received"]} frames '
                f'in the last period: processing ({mean_ms:.1f} ms/frame) is slower than '
                f'the input; always working on the newest frame '
                f'({stats["frames_dropped"]} dropped in total)')
        status = DiagnosticStatus(name=f'{self.get_name()}: perception',
                                  hardware_id=self._source or 'image_raw')
        if self._source_error:
            status.level, status.message = DiagnosticStatus.ERROR, self._source_error
        elif recent['bad_images']:
            status.level = DiagnosticStatus.WARN
            status.message = f'{recent["bad_images"]} bad images: {last_bad}'
        elif adapt and level:
            status.level = DiagnosticStatus.WARN
            status.message = f'degraded to keep up with the frames: {budget.description}'
            if recent['frames_dropped']:
                status.message += (f'; still dropping old frames ({recent["frames_dropped"]} '
                                   'this period)')
        elif recent['frames_dropped']:
            status.level = DiagnosticStatus.WARN
            status.message = f'dropping old frames ({recent["frames_dropped"]} this period)'
        elif stats['frames_received'] == 0:
            status.level, status.message = DiagnosticStatus.WARN, 'no frames yet'
        else:
            status.level, status.message = DiagnosticStatus.OK, 'ok'
        values = {**stats, 'frames_dropped_recent': recent['frames_dropped'],
                  'bad_images_recent': recent['bad_images'],
                  'processing_ms_mean': round(mean_ms, 2), 'last_bad_image': last_bad,
                  'cpu_wakeup_latency': (self._cpu_latency.status() if self._cpu_latency
                                         else 'not asked'),
                  'degradation_level': level if adapt else 0,
                  'degradation': budget.description if adapt else 'off (adapt_to_budget false)',
                  'degradation_changes': budget.changes,
                  'frame_budget_ms': '' if budget_ms is None else f'{budget_ms:.2f}',
                  'frame_work_ms': '' if work_ms is None else f'{work_ms:.2f}',
                  **stage_summary(stage_ms)}
        status.values = [KeyValue(key=k, value=str(v)) for k, v in values.items()]
        diag = DiagnosticArray(status=[status])
        diag.header.stamp = self.get_clock().now().to_msg()
        self._pub_diag.publish(diag)

    def destroy_node(self) -> None:
        with self._cv:
            self._stop = True
            self._cv.notify_all()
        self._worker.join(timeout=5.0)
        if self._source_thread is not None and self._source_thread.is_alive():
            self._source_thread.join(timeout=2.0)
        if self._cpu_latency is not None:
            self._cpu_latency.release()
        super().destroy_node()


def main(args: list[str] | None = None) -> None:
    node_main(LandmarkNode, args, description=(
        'MediaPipe hand landmarks and head pose from image_raw (or a local camera/video: '
        '-p source:=camera:0). Topics: hand/landmarks, head/pose, ~/debug_image, '
        '/diagnostics. Parameters: see docs/perception.md; hand_choice one of '
        f'{", ".join(HAND_CHOICES)}.'))


if __name__ == '__main__':
    main()
