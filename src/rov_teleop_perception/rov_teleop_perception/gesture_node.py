# SPDX-License-Identifier: Apache-2.0
"""gesture_node: hand landmarks -> debounced open/closed hand state and openness.

Subscribes ``hand/landmarks`` (geometry_msgs/PoseArray, best effort), publishes
``hand/state`` (sensor_msgs/JointState named values, reliable, the landmark message's
stamp) and ``/diagnostics``. See docs/gesture.md and docs/interfaces.md.
"""
from __future__ import annotations

from dataclasses import replace
import time
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PoseArray
import numpy as np
from rclpy.node import Node
from rov_common.command_cdr import joint_state_bytes, Stamp
from rov_common.entry import node_main
from rov_common.params import NodeParameters, Param, ParameterError
from rov_common.qos import QUIET_PUBLISHER, QUIET_SUBSCRIPTION, SENSOR
from sensor_msgs.msg import JointState
from std_msgs.msg import Header

from rov_teleop_perception.hysteresis import HandState, HandStateTracker, HysteresisConfig
from rov_teleop_perception.landmarks_cdr import CdrError, parse_pose_array
from rov_teleop_perception.openness import hand_openness
from rov_teleop_perception.preprocess import LandmarkError, NUM_LANDMARKS

# Live-changeable parameters that make up the HysteresisConfig.
_HYSTERESIS_PARAMS = ('open_threshold', 'close_threshold', 'min_dwell_frames',
                      'min_dwell_time', 'forget_after', 'openness_veto', 'veto_threshold')
_D = HysteresisConfig()
PARAMS = [
    Param('model', 'paper', "shipped gesture model: paper (the paper's 1,092-parameter net "
          'on the 42 landmark values) or distances (the same widths on the 210 pairwise '
          'landmark distances); docs/gesture.md', read_only=True,
          choices=('paper', 'distances')),
    Param('model_path', '', 'gesture model file (.npz weights, JSON beside it); empty: the '
          'shipped model named by `model`', read_only=True),
    Param('open_threshold', _D.open_threshold, 'P(open) at or above which a frame counts as '
          'open; must be >= close_threshold', 'probability', 0.0, 1.0),
    Param('close_threshold', _D.close_threshold, 'P(open) at or below which a frame counts '
          'as closed', 'probability', 0.0, 1.0),
    Param('min_dwell_frames', _D.min_dwell_frames, 'consecutive frames of new evidence '
          'needed to switch open/closed', 'frames', 1, 100),
    Param('min_dwell_time', _D.min_dwell_time, 'time (source stamps) the new evidence must '
          'last to switch', 's', 0.0, 5.0),
    Param('forget_after', _D.forget_after, 'time without a hand after which the debounced '
          'state is forgotten', 's', 0.0, 10.0),
    Param('openness_veto', _D.openness_veto, 'the geometric openness vetoes network '
          'evidence that contradicts it (docs/gesture.md)'),
    Param('veto_threshold', _D.veto_threshold, 'raw openness at or above which "closed" is '
          'vetoed (at or below 1 - it, "open")', 'openness', 0.5, 1.0),
    Param('openness_time_constant', 0.15, 'time constant of the first-order low-pass on '
          'hand_openness; 0: raw', 's', 0.0, 5.0),
    Param('diagnostics_period', 1.0, 'period of the /diagnostics status', 's', 0.1, 60.0,
          read_only=True),
]


def _thresholds_in_order(values: dict[str, Any]) -> str | None:
    return replace(HysteresisConfig(), **{k: values[k] for k in _HYSTERESIS_PARAMS}).validate()


class GestureNode(Node):
    """Thin ROS wrapper around GestureClassifier, hand_openness and HandStateTracker."""

    def __init__(self, **kwargs) -> None:
        super().__init__('gesture_node', **kwargs)
        self.params = NodeParameters(self, PARAMS, check=_thresholds_in_order,
                                     on_change=self._after_set_parameters)
        # numpy only: the weights are an .npz, so no torch at run time (docs/gesture.md).
        from rov_teleop_perception.gesture_model import GestureClassifier, ModelError
        model_path = self.params['model_path'] or None
        name = 'model_path' if model_path else 'model'
        try:
            self.classifier = GestureClassifier.load(model_path or self.params['model'])
        except (FileNotFoundError, ModelError) as exc:
            raise ParameterError(f'{self.get_name()}: invalid parameter {name}='
                                 f'{model_path or self.params["model"]!r}: {exc}') from None
        self.tracker = HandStateTracker(self._hysteresis_config(),
                                        self.params['openness_time_constant'])

        self.counts = {'messages': 0, 'hands': 0, 'no_hand': 0, 'invalid': 0, 'vetoed': 0}
        self.last_invalid = ''
        self._invalid_at_last_diag = 0
        self._inference_s = 0.0
        self._last = HandState()

        # Reliable: serves the mapping node's sensor-data subscription and a recorder alike.
        self.state_pub = self.create_publisher(JointState, 'hand/state', 10,
                                               event_callbacks=QUIET_PUBLISHER)
        self.diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', 10,
                                              event_callbacks=QUIET_PUBLISHER)
        self.create_subscription(PoseArray, 'hand/landmarks', self._on_landmarks, SENSOR,
                                 event_callbacks=QUIET_SUBSCRIPTION, raw=True)
        self.create_timer(self.params['diagnostics_period'], self._publish_diagnostics)
        self.get_logger().info(f'gesture model {self.classifier.path} loaded '
                               f'({self.classifier.parameters} parameters)')

    # Parameters ------------------------------------------------------------------------

    def _hysteresis_config(self) -> HysteresisConfig:
        return replace(HysteresisConfig(),
                       **{name: self.params[name] for name in _HYSTERESIS_PARAMS})

    def _after_set_parameters(self, changed: dict[str, Any]) -> None:
        if set(changed) & set(_HYSTERESIS_PARAMS):
            self.tracker.debouncer.reconfigure(self._hysteresis_config())
        if 'openness_time_constant' in changed:
            self.tracker.smoother.tau = self.params['openness_time_constant']

    # Landmarks -> state ----------------------------------------------------------------

    def _on_landmarks(self, data: bytes) -> None:
        self.counts['messages'] += 1
        try:
            # Raw: the 21 poses as one array (landmarks_cdr), not 21 Python objects.
            header, poses = parse_pose_array(data)
        except CdrError as exc:
            self._invalid(f'not a PoseArray: {exc}')
            header, poses = Header(), None
        stamp = header.stamp
        t = stamp.sec + stamp.nanosec * 1e-9
        if t == 0.0:
            # An unstamped source: dwell times then follow this node's clock.
            t = self.get_clock().now().nanoseconds * 1e-9
        state = None
        if poses is None:
            pass
        elif not len(poses):
            self.counts['no_hand'] += 1
        elif len(poses) != NUM_LANDMARKS:
            self._invalid(f'{len(poses)} landmarks instead of {NUM_LANDMARKS}')
        else:
            pixels = np.ascontiguousarray(poses[:, :2])
            try:
                started = time.perf_counter()
                p_open = self.classifier.predict_proba_open(pixels)
                openness = hand_openness(pixels)
                self._inference_s += time.perf_counter() - started
                state = self.tracker.hand(p_open, openness, t)
                self.counts['hands'] += 1
                self.counts['vetoed'] += state.vetoed
            except LandmarkError as exc:
                self._invalid(str(exc))
        if state is None:
            state = self.tracker.no_hand(t)
        self._last = state
        names, values = state.named_values()
        # As bytes (rov_common.command_cdr): rclpy's building cost more than the rest.
        self.state_pub.publish(joint_state_bytes(
            Stamp(header.stamp.sec, header.stamp.nanosec), header.frame_id, names,
            position=values))

    def _invalid(self, reason: str) -> None:
        self.counts['invalid'] += 1
        self.last_invalid = reason
        self.get_logger().warn(f'hand/landmarks rejected, treated as no hand: {reason}',
                               throttle_duration_sec=2.0)

    def _publish_diagnostics(self) -> None:
        status = DiagnosticStatus()
        status.name = f'{self.get_fully_qualified_name()}: hand state'
        status.hardware_id = 'gesture_classifier'
        new_invalid = self.counts['invalid'] - self._invalid_at_last_diag
        self._invalid_at_last_diag = self.counts['invalid']
        if new_invalid:
            status.level = DiagnosticStatus.WARN
            status.message = f'{new_invalid} invalid landmark messages since the last report'
        else:
            status.level = DiagnosticStatus.OK
            status.message = 'hand seen' if self._last.seen else 'no hand'
        mean_us = 1e6 * self._inference_s / self.counts['hands'] if self.counts['hands'] else 0
        values = {**{k: str(v) for k, v in self.counts.items()},
                  'last_invalid_reason': self.last_invalid,
                  'hand_open': '' if self._last.is_open is None else str(self._last.is_open),
                  'mean_inference_us': f'{mean_us:.1f}'}
        status.values = [KeyValue(key=k, value=v) for k, v in values.items()]
        diag = DiagnosticArray()
        diag.header.stamp = self.get_clock().now().to_msg()
        diag.status = [status]
        self.diag_pub.publish(diag)


def main(args: list[str] | None = None) -> None:
    node_main(GestureNode, args, description=__doc__.splitlines()[0],
               epilog='Parameters (--ros-args -p name:=value): '
                      + ', '.join(p.name for p in PARAMS) + '; see docs/gesture.md.')


if __name__ == '__main__':
    main()
