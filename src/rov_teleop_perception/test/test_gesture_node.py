# SPDX-License-Identifier: Apache-2.0
"""gesture_node in real rclpy: real keypoints in, debounced hand state out."""
import functools
import math

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import Pose, PoseArray
import numpy as np
import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.qos import qos_profile_sensor_data
from rov_common.params import ParameterError
from rov_common.processes import program_lines
from rov_teleop_perception.datasets import integer_scales, read_keypoint_csv, row_to_pixels
from rov_teleop_perception.gesture_model import GestureClassifier
from rov_teleop_perception.gesture_node import GestureNode
from sensor_msgs.msg import JointState

pytestmark = [pytest.mark.node, pytest.mark.timeout(180)]

CSV = 'keypoints/kazuhito00_open_close.csv'
DT_NS = 33_333_333


@functools.cache
def _hands(path):
    """Real rows rebuilt as published pixels (sub-pixel noise), keyed by class."""
    features, labels = read_keypoint_csv(path)
    rng = np.random.default_rng(11)
    pick = {0: np.flatnonzero(labels == 0)[::40], 1: np.flatnonzero(labels == 1)[::40]}
    out = {}
    for cls, idx in pick.items():
        scales = integer_scales(features[idx])
        out[cls] = [row_to_pixels(features[i], scale=m, fraction=rng.uniform(0, 0.99, (21, 2)))
                    for i, m in zip(idx, scales, strict=True)]
    return out


@functools.cache
def _classifier():
    return GestureClassifier.load()


@pytest.fixture
def hands(shared_data):
    """Real hands the shipped network is sure of (the tests here are about the node)."""
    clf = _classifier()
    sure = {0: lambda p: p >= 0.8, 1: lambda p: p <= 0.2}
    return {cls: [px for px in rows if sure[cls](clf.predict_proba_open(px))]
            for cls, rows in _hands(shared_data / CSV).items()}


def pose_array(pixels, stamp_ns: int, frame_id: str = 'camera') -> PoseArray:
    msg = PoseArray()
    msg.header.stamp = Time(sec=stamp_ns // 1_000_000_000, nanosec=stamp_ns % 1_000_000_000)
    msg.header.frame_id = frame_id
    for x, y in ([] if pixels is None else pixels):
        pose = Pose()
        pose.position.x, pose.position.y = float(x), float(y)
        pose.orientation.w = 1.0
        msg.poses.append(pose)
    return msg


class Harness:
    """The node under test and a test node, lock-stepped: one landmark message, one state."""

    def __init__(self, node: rclpy.node.Node, spin) -> None:
        self.node = node
        self.spin = spin
        self.peer = rclpy.create_node('gesture_test_peer')
        self.pub = self.peer.create_publisher(PoseArray, 'hand/landmarks',
                                              qos_profile_sensor_data)
        self.states: list[JointState] = []
        self.diags: list[DiagnosticArray] = []
        self.peer.create_subscription(JointState, 'hand/state', self.states.append, 100)
        self.peer.create_subscription(DiagnosticArray, '/diagnostics', self.diags.append, 100)
        self.executor = SingleThreadedExecutor()
        self.executor.add_node(self.peer)
        if node is not None:
            self.executor.add_node(node)
        self.stamp_ns = 1_700_000_000 * 1_000_000_000

    def connect(self, timeout: float = 30.0) -> None:
        """Send no-hand messages until the node answers (discovery done)."""
        def answered() -> bool:
            self.pub.publish(pose_array(None, self.stamp_ns))
            self.executor.spin_once(timeout_sec=0.1)
            return bool(self.states)
        assert self.spin(self.executor, answered, timeout), 'gesture node never answered'
        self.spin(self.executor, lambda: False, 0.3)
        self.states.clear()

    def send(self, pixels, timeout: float = 10.0) -> JointState:
        self.stamp_ns += DT_NS
        before = len(self.states)
        self.pub.publish(pose_array(pixels, self.stamp_ns))
        assert self.spin(self.executor, lambda: len(self.states) > before, timeout)
        reply = self.states[-1]
        got = reply.header.stamp.sec * 1_000_000_000 + reply.header.stamp.nanosec
        assert got == self.stamp_ns, 'hand/state must carry the landmark message stamp'
        assert reply.header.frame_id == 'camera'
        return reply

    def close(self) -> None:
        self.executor.shutdown()
        self.peer.destroy_node()
        if self.node is not None:
            self.node.destroy_node()


@pytest.fixture
def harness(rclpy_init, spin):
    node = GestureNode(parameter_overrides=[
        Parameter('min_dwell_frames', value=3), Parameter('diagnostics_period', value=0.2),
        Parameter('openness_time_constant', value=0.1)])
    h = Harness(node, spin)
    h.connect()
    yield h
    h.close()


def values(msg: JointState) -> dict[str, float]:
    return dict(zip(msg.name, msg.position, strict=True))


def test_real_hands_give_the_classifier_probability_and_debounced_state(harness, hands):
    clf = _classifier()
    states, openness = [], []
    for cls in (0, 1, 0):
        for pixels in hands[cls][:8]:
            got = values(harness.send(pixels))
            assert got['hand_open_probability'] == pytest.approx(
                clf.predict_proba_open(pixels), abs=1e-12)
            states.append(got.get('hand_open'))
            openness.append(got['hand_openness'])
    # Dwell of 3 frames: undecided, then open; closed 3 frames after the switch, etc.
    assert states[:2] == [None, None] and states[2:8] == [1.0] * 6
    assert states[8:10] == [1.0, 1.0] and states[10:16] == [0.0] * 6
    assert states[16:18] == [0.0, 0.0] and states[18:] == [1.0] * 6
    assert all(0.0 <= v <= 1.0 for v in openness)
    assert openness[7] > 0.8 and openness[15] < 0.2 and openness[23] > 0.8
    # Smoothed: the first closed frame does not jump straight to a fist's value.
    assert openness[8] > openness[15] + 0.2


def synthetic_hand(curl: float) -> np.ndarray:
    """Build a hand facing the camera, fingers up, folded by curl (0 straight, 1 fist)."""
    pts = np.zeros((21, 2))
    pts[0] = (320.0, 420.0)
    pts[1:5] = [(280.0, 390.0), (260.0, 360.0), (250.0, 335.0), (245.0, 315.0)]
    for finger, x in enumerate((-45.0, -15.0, 15.0, 45.0)):
        point = np.array([320.0 + x, 320.0])
        pts[5 + 4 * finger] = point
        angle = 0.0
        for seg, length in enumerate((55.0, 35.0, 28.0)):
            angle += curl * (1.6 if seg < 2 else 0.0)
            point = point + (0.0, -length * np.cos(angle))
            pts[6 + 4 * finger + seg] = point
    return pts + 0.3


def test_other_hand_sizes_and_synthetic_hands(harness, shared_data):
    features, labels = read_keypoint_csv(shared_data / CSV)
    # Real rows drawn as a smaller hand (about 120 px) elsewhere in the image: rounding
    # to other integer pixels changes a few, so the score is taken over many.
    picked = np.arange(0, len(labels), 12)
    p_open = np.array([
        values(harness.send(row_to_pixels(features[i], origin=(300.0, 300.0), scale=120.0)
                            + 0.5))['hand_open_probability'] for i in picked])
    assert np.mean((p_open > 0.5) == (labels[picked] == 0)) >= 0.97
    harness.node.set_parameters([Parameter('openness_time_constant', value=0.0)])
    flat = values(harness.send(synthetic_hand(0.0)))
    fist = values(harness.send(synthetic_hand(1.0)))
    assert flat['hand_openness'] > 0.9 and fist['hand_openness'] == 0.0
    assert flat['hand_open_probability'] > fist['hand_open_probability']


def test_flicker_does_not_toggle_the_gripper(harness, hands):
    open_, closed = hands[0], hands[1]
    for pixels in open_[:4]:
        harness.send(pixels)
    pattern = [closed[0], open_[4], closed[1], closed[2], open_[5], closed[3], open_[6]] * 3
    seen = [values(harness.send(p)).get('hand_open') for p in pattern]
    assert seen == [1.0] * len(pattern)


def test_no_hand_and_bad_landmarks_are_the_neutral_state(harness, hands):
    harness.send(hands[0][0])
    no_hand = harness.send(None)
    assert list(no_hand.name) == [] and list(no_hand.position) == []
    nan_hand = hands[0][1].copy()
    nan_hand[8, 0] = math.nan
    assert list(harness.send(nan_hand).name) == []
    assert list(harness.send(hands[0][1][:20]).name) == []
    inf_hand = hands[0][2].copy()
    inf_hand[0, 1] = math.inf
    assert list(harness.send(inf_hand).name) == []
    assert harness.node.counts['invalid'] == 3

    def warned() -> bool:
        for array in harness.diags:
            for status in array.status:
                kv = {v.key: v.value for v in status.values}
                if kv.get('invalid') == '3' and status.level == status.WARN:
                    return True
        return False
    assert harness.spin(harness.executor, warned, 10.0), 'invalid count not on /diagnostics'
    assert 'NaN or inf' in harness.node.last_invalid
    # The node carries on with good data.
    assert 'hand_open_probability' in values(harness.send(hands[0][3]))


def test_parameter_changes_are_validated(harness, hands):
    node = harness.node
    refused = node.set_parameters([Parameter('close_threshold', value=0.8)])[0]
    assert not refused.successful and 'close_threshold' in refused.reason
    assert node.get_parameter('close_threshold').value == 0.3
    assert not node.set_parameters([Parameter('open_threshold', value=1.5)])[0].successful
    assert not node.set_parameters([Parameter('min_dwell_frames', value=0)])[0].successful
    assert not node.set_parameters([Parameter('model_path', value='x.npz')])[0].successful
    assert node.get_parameter('open_threshold').value == 0.7
    # Both thresholds at once, each valid with the other's new value: accepted.
    together = node.set_parameters_atomically([Parameter('open_threshold', value=0.9),
                                               Parameter('close_threshold', value=0.8)])
    assert together.successful
    assert node.tracker.debouncer.config.close_threshold == 0.8
    back = node.set_parameters_atomically([Parameter('open_threshold', value=0.7),
                                           Parameter('close_threshold', value=0.3)])
    assert back.successful and node.tracker.debouncer.config.open_threshold == 0.7
    assert node.set_parameters([Parameter('min_dwell_frames', value=1)])[0].successful
    assert node.set_parameters([Parameter('openness_time_constant', value=0.0)])[0].successful
    assert node.tracker.smoother.tau == 0.0
    # Live: one frame is now enough to decide.
    assert values(harness.send(hands[1][0]))['hand_open'] == 0.0
    assert values(harness.send(hands[0][0]))['hand_open'] == 1.0


def test_bad_startup_parameters_are_refused(rclpy_init, tmp_path):
    with pytest.raises(ParameterError, match='close_threshold'):
        GestureNode(parameter_overrides=[Parameter('close_threshold', value=0.9)])
    with pytest.raises(ParameterError, match='model_path=.*not found'):
        GestureNode(parameter_overrides=[Parameter('model_path', value=str(tmp_path / 'x'))])
    with pytest.raises(ParameterError, match='open_threshold'):
        GestureNode(parameter_overrides=[Parameter('open_threshold', value=1.5)])
    with pytest.raises(ParameterError, match='veto_threshold'):
        GestureNode(parameter_overrides=[Parameter('veto_threshold', value=0.2)])
    with pytest.raises(ParameterError, match="open_threshold='high': must be of type float"):
        GestureNode(parameter_overrides=[Parameter('open_threshold', value='high')])


@pytest.mark.e2e
def test_executable_refuses_bad_parameters(ros_process):
    proc = ros_process('rov_teleop_perception', 'gesture_node',
                       params={'close_threshold': 0.9})
    assert proc.proc.wait(60) != 0
    assert 'close_threshold' in proc.output() and 'Traceback' not in proc.output()


@pytest.mark.e2e
def test_garbage_model_file_is_one_line_and_non_zero(ros_process, tmp_path):
    for name, content in (('garbage.npz', b'garbage' * 99), ('old.pt', b'\x80\x02junk')):
        model = tmp_path / name
        model.write_bytes(content)
        proc = ros_process('rov_teleop_perception', 'gesture_node',
                           params={'model_path': str(model)})
        assert proc.proc.wait(60) != 0
        out = proc.output()
        lines = program_lines(out)
        assert len(lines) == 1 and 'model_path' in lines[0] and name in lines[0], out
        assert 'Traceback' not in out


@pytest.mark.e2e
def test_ctrl_c_right_after_model_loaded_exits_cleanly(ros_process):
    """SIGINT at the moment the executor is built: exit 0, no '_sigint_gc' error."""
    import signal
    import time
    for delay in (0.0, 0.002, 0.01, 0.05):
        proc = ros_process('rov_teleop_perception', 'gesture_node')
        deadline = time.monotonic() + 60.0
        while 'loaded' not in proc.output() and time.monotonic() < deadline:
            time.sleep(0.001)
        assert 'loaded' in proc.output(), proc.output()
        time.sleep(delay)
        proc.proc.send_signal(signal.SIGINT)
        assert proc.proc.wait(30) == 0, proc.output()
        assert 'Traceback' not in proc.output() and '_sigint_gc' not in proc.output()


def test_geometry_vetoes_the_network(rclpy_init, spin, hands, tmp_path):
    """A network that says 'closed' to everything never closes on open hands."""
    layers = [(np.zeros((20, 42)), np.zeros(20)), (np.zeros((10, 20)), np.zeros(10)),
              (np.zeros((2, 10)), np.array([-5.0, 5.0]))]
    model = GestureClassifier(layers, {'note': 'always closed'}).save(tmp_path / 'closed.npz')
    node = GestureNode(parameter_overrides=[Parameter('model_path', value=str(model)),
                                            Parameter('min_dwell_frames', value=2)])
    h = Harness(node, spin)
    try:
        h.connect()
        opened = [values(h.send(p)) for p in hands[0][:8]]
        assert all(v['hand_open_probability'] < 0.01 for v in opened)
        assert all('hand_open' not in v for v in opened)   # vetoed: never decided closed
        assert node.counts['vetoed'] == 8
        fists = [values(h.send(p)).get('hand_open') for p in hands[1][:4]]
        assert fists == [None, 0.0, 0.0, 0.0]               # agreeing evidence decides
        node.set_parameters([Parameter('openness_veto', value=False)])
        assert node.tracker.debouncer.config.openness_veto is False
    finally:
        h.close()


def test_model_parameter_selects_the_distances_model(rclpy_init, spin, hands):
    """model:=distances runs the shipped pairwise-distance network; a wrong name is refused."""
    node = GestureNode(parameter_overrides=[Parameter('model', value='distances'),
                                            Parameter('min_dwell_frames', value=1)])
    h = Harness(node, spin)
    try:
        assert node.classifier.features == 'distances'
        assert node.classifier.layer_sizes == (210, 20, 10, 2)
        h.connect()
        assert values(h.send(hands[0][0]))['hand_open'] == 1.0
        assert values(h.send(hands[1][0]))['hand_open'] == 0.0
    finally:
        h.close()
    with pytest.raises(ParameterError, match="model='big'"):
        GestureNode(parameter_overrides=[Parameter('model', value='big')])


def test_executable_as_a_real_process(ros_process, rclpy_init, spin, hands):
    from ament_index_python.packages import get_package_share_directory
    config = f"{get_package_share_directory('rov_teleop_perception')}/config/gesture.yaml"
    # The installed config file, then an override: -p after --params-file wins.
    proc = ros_process('rov_teleop_perception', 'gesture_node',
                       ros_args=['--params-file', config, '-p', 'min_dwell_frames:=1',
                                 '-r', 'hand/landmarks:=cam/hand/landmarks',
                                 '-r', 'hand/state:=cam/hand/state'])
    h = Harness(None, spin)
    h.pub = h.peer.create_publisher(PoseArray, 'cam/hand/landmarks', qos_profile_sensor_data)
    h.peer.create_subscription(JointState, 'cam/hand/state', h.states.append, 100)
    try:
        h.connect(timeout=60.0)
        assert proc.alive(), proc.output()
        assert values(h.send(hands[0][0]))['hand_open'] == 1.0
        assert values(h.send(hands[1][0]))['hand_open'] == 0.0
        assert list(h.send(None).name) == []
    finally:
        h.close()
    assert proc.stop() == 0, proc.output()
