# SPDX-License-Identifier: Apache-2.0
"""perception_offline on the labelled video, the photos, bad input, and the record format."""
import io
import json
from pathlib import Path
import shutil

import numpy as np
import pytest
from rov_teleop_perception.hands import Hand, Perception
from rov_teleop_perception.head_pose import camera_matrix, project_model, solve_head_pose
from rov_teleop_perception.offline import check_labels, frame_record, read_labels, run

pytestmark = [pytest.mark.e2e, pytest.mark.timeout(300)]

KEYS = {'index', 'name', 'stamp', 'hand_found', 'handedness', 'hand_score', 'label',
        'probability', 'openness', 'hand_open', 'vetoed', 'face_found', 'head_yaw',
        'head_pitch', 'head_roll'}
LABELS = Path(__file__).resolve().parent / 'data' / 'coderenko007_hand_labels.csv'
VIDEO = 'hand_videos/coderenko007_hand.mp4'


class FixedClassifier:
    """A stand-in with the classifier's API for the record format only."""

    def __init__(self, p_open: float) -> None:
        self.p_open = p_open

    def predict_proba_open(self, pixels: np.ndarray) -> float:
        assert pixels.shape == (21, 2)
        return self.p_open


@pytest.mark.unit
def test_frame_record_fields():
    k = camera_matrix(640, 480)
    head = solve_head_pose(project_model(0.2, -0.1, 0.05, np.array([0, 0, 0.6]), k), k)
    rng = np.random.default_rng(2)
    hand = Hand(landmarks=np.column_stack([rng.uniform(0, 300, (21, 2)), np.zeros(21)]),
                handedness='left', score=0.93)
    perception = Perception(width=640, height=480, hands=[hand], hand=hand, head=head)
    rec = frame_record(4, 'a.jpg', 0.5, perception, FixedClassifier(0.8))
    assert set(rec) >= KEYS
    assert rec['label'] == 'open' and rec['probability'] == 0.8
    assert rec['head_yaw'] == pytest.approx(0.2, abs=1e-4)
    assert rec['head_pitch'] == pytest.approx(-0.1, abs=1e-4)
    assert 0.0 <= rec['openness'] <= 1.0
    json.dumps(rec)
    empty = frame_record(5, 'b.jpg', 0.0, Perception(width=10, height=10), FixedClassifier(1))
    assert not empty['hand_found'] and empty['label'] is None and empty['head_yaw'] is None


@pytest.mark.e2e
@pytest.mark.shared_data
def test_folder_of_photos(ros_process, shared_data, tmp_path):
    folder = tmp_path / 'photos'
    folder.mkdir()
    opened = sorted((shared_data / 'hand_images' / 'open').glob('*.jpg'))[:3]
    closed = sorted((shared_data / 'hand_images' / 'closed').glob('*.jpg'))[:3]
    for i, path in enumerate(opened + closed):
        shutil.copy(path, folder / f'{i:02d}_{"open" if path in opened else "closed"}.jpg')
    (folder / '99_broken.jpg').write_bytes(b'not an image')
    (folder / 'notes.txt').write_text('ignored')
    out = tmp_path / 'photos.jsonl'
    proc = ros_process('rov_teleop_perception', 'perception_offline', str(folder),
                       '--pad-fraction', '0.25', '-o', str(out))
    assert proc.proc.wait(timeout=120) == 0, proc.output()
    records = [json.loads(line) for line in out.read_text().splitlines()]
    assert [r['name'] for r in records] == sorted(p.name for p in folder.glob('0*.jpg'))
    right = sum(r['label'] == r['name'].split('_')[1][:-4] for r in records)
    assert right >= 5, records
    assert all(set(r) >= KEYS for r in records)
    assert 'skipped 99_broken.jpg' in proc.output()


@pytest.mark.e2e
def test_bad_arguments(ros_process, tmp_path):
    proc = ros_process('rov_teleop_perception', 'perception_offline', str(tmp_path / 'x.mp4'))
    assert proc.proc.wait(timeout=60) == 1
    assert 'source not found' in proc.output()
    proc = ros_process('rov_teleop_perception', 'perception_offline', str(tmp_path),
                       '--pad-fraction', '3')
    assert proc.proc.wait(timeout=60) == 2
    assert 'pad_fraction' in proc.output()
    proc = ros_process('rov_teleop_perception', 'perception_offline', str(tmp_path))
    assert proc.proc.wait(timeout=60) == 1
    assert 'no images' in proc.output()


def one_line(output: str) -> str:
    lines = [line for line in output.splitlines() if line.strip()]
    assert len(lines) == 1, output
    assert 'Traceback' not in output
    return lines[0]


@pytest.mark.e2e
def test_garbage_image_and_video_fail_with_one_line(ros_process, tmp_path):
    noise = np.random.default_rng(3).bytes(5000)
    for name in ('garbage.jpg', 'garbage.mp4'):
        (tmp_path / name).write_bytes(noise)
        proc = ros_process('rov_teleop_perception', 'perception_offline',
                           str(tmp_path / name), '-o', str(tmp_path / 'out.jsonl'))
        assert proc.proc.wait(timeout=60) == 1
        line = one_line(proc.output())
        assert line.startswith('perception_offline:') and 'garbage' in line, line
        assert '0 frames' not in line


@pytest.mark.e2e
def test_garbage_model_fails_with_one_line(ros_process, tmp_path, shared_data):
    model = tmp_path / 'garbage.npz'
    model.write_bytes(b'garbage' * 100)
    photo = sorted((shared_data / 'hand_images' / 'open').glob('*.jpg'))[0]
    proc = ros_process('rov_teleop_perception', 'perception_offline', str(photo),
                       '--model', str(model))
    assert proc.proc.wait(timeout=60) == 1
    line = one_line(proc.output())
    assert 'cannot load the gesture model' in line and 'garbage.npz' in line


@pytest.mark.e2e
@pytest.mark.shared_data
def test_single_image_is_named_by_its_file(ros_process, tmp_path, shared_data):
    photo = sorted((shared_data / 'hand_images' / 'closed').glob('*.jpg'))[0]
    out = tmp_path / 'one.jsonl'
    proc = ros_process('rov_teleop_perception', 'perception_offline', str(photo),
                       '--pad-fraction', '0.25', '--no-face', '-o', str(out))
    assert proc.proc.wait(timeout=120) == 0, proc.output()
    (rec,) = [json.loads(line) for line in out.read_text().splitlines()]
    assert rec['name'] == photo.name and rec['index'] == 0
    assert rec['hand_found'] and rec['hand_open'] is False
    assert '1 frames, hand in 1' in proc.output()


@pytest.mark.unit
def test_check_labels_counts_no_hand_as_wrong_and_other_ends_a_run():
    labels = {0: 'open', 1: 'open', 2: 'open', 3: 'other', 4: 'open', 5: 'closed'}
    recs = [{'index': 0, 'hand_found': True, 'hand_open': True},
            {'index': 1, 'hand_found': False, 'hand_open': None},
            {'index': 2, 'hand_found': True, 'hand_open': False},
            {'index': 3, 'hand_found': True, 'hand_open': False},
            {'index': 4, 'hand_found': True, 'hand_open': None},
            {'index': 5, 'hand_found': True, 'hand_open': False}]
    result = check_labels(recs, labels)
    assert (result['frames'], result['right']) == (5, 2)
    assert result['wrong_frames'] == [1, 2, 4] and result['no_hand'] == [1]
    assert result['longest_wrong_run'] == 2
    labels_csv = read_labels(LABELS)
    assert len(labels_csv) == 493 and set(labels_csv.values()) == {'open', 'closed', 'other'}


class _Tap:
    """The shipped default classifier, keeping the landmarks it was given (in order)."""

    def __init__(self, classifier) -> None:
        self.classifier = classifier
        self.pixels: list = []

    def predict_proba_open(self, pixels):
        self.pixels.append(pixels.copy())
        return self.classifier.predict_proba_open(pixels)


def _decide_again(records, pixels, classifier, config):
    """Decide the records' hand_open again with another classifier, same landmarks.

    MediaPipe is the slow part of these tests, so the second shipped model is scored on
    the landmarks the first run found, debounced and vetoed as the runner does.
    """
    from rov_teleop_perception.hysteresis import HandStateTracker
    tracker = HandStateTracker(config, tau=0.0)
    taken = iter(pixels)
    out = []
    for rec in records:
        if config.min_dwell_frames == 1:
            tracker = HandStateTracker(config, tau=0.0)
        if rec['hand_found'] and rec['openness'] is not None:
            p_open = classifier.predict_proba_open(next(taken))
            state = tracker.hand(p_open, rec['openness'], rec['stamp'])
            out.append({**rec, 'hand_open': state.is_open, 'probability': p_open,
                        'label': 'open' if p_open >= 0.5 else 'closed'})
        else:
            tracker.no_hand(rec['stamp'])
            out.append({**rec, 'hand_open': None})
    return out


@pytest.mark.unit
@pytest.mark.shared_data
@pytest.mark.timeout(600)
def test_video_labelled_by_eye(shared_data):
    """The decision the gripper sees, frame by frame, against the labels made by eye.

    Both shipped models: the default (paper) through the runner, distances on the same
    landmarks.
    """
    from rov_teleop_perception.gesture_model import GestureClassifier
    from rov_teleop_perception.hands import PerceptionConfig
    from rov_teleop_perception.hysteresis import HysteresisConfig
    labels = read_labels(LABELS)
    tap = _Tap(GestureClassifier.load())
    records = list(run(str(shared_data / VIDEO), PerceptionConfig(enable_face=False),
                       tap, io.StringIO()))
    assert [r['index'] for r in records] == list(range(493))
    assert len(tap.pixels) == sum(r['hand_found'] for r in records)
    other = _decide_again(records, tap.pixels, GestureClassifier.load('distances'),
                          HysteresisConfig())
    for name, recs in (('paper', records), ('distances', other)):
        result = check_labels(recs, labels)
        network = check_labels(recs, labels, key='label')
        print(f"{name}: hand_open right in {result['right']}/{result['frames']} labelled "
              f"frames (network alone {network['right']}); wrong {result['wrong_frames']}; "
              f"longest wrong run {result['longest_wrong_run']}")
        assert result['accuracy'] >= 0.97, (name, result)
        assert result['longest_wrong_run'] <= 3, (name, result)
    print(f"vetoed frames (paper) {sum(r['vetoed'] for r in records)}")


@pytest.mark.unit
@pytest.mark.shared_data
@pytest.mark.timeout(300)
def test_every_photo_right(shared_data):
    """All 24 photos, each decided alone, with the runner's 25 % border padding (both models)."""
    from dataclasses import replace

    from rov_teleop_perception.gesture_model import GestureClassifier
    from rov_teleop_perception.hands import PerceptionConfig
    from rov_teleop_perception.hysteresis import HysteresisConfig
    config = PerceptionConfig(enable_face=False, static_image_mode=True, pad_fraction=0.25)
    single = replace(HysteresisConfig(), min_dwell_frames=1, min_dwell_time=0.0)
    for label in ('open', 'closed'):
        tap = _Tap(GestureClassifier.load())
        records = list(run(str(shared_data / 'hand_images' / label), config, tap,
                           io.StringIO()))
        assert len(records) == 12
        other = _decide_again(records, tap.pixels, GestureClassifier.load('distances'),
                              single)
        for name, recs in (('paper', records), ('distances', other)):
            wrong = [(rec['name'], rec['probability'], rec['openness']) for rec in recs
                     if rec['hand_open'] is not (label == 'open')]
            assert not wrong, (name, label, wrong)
