# SPDX-License-Identifier: Apache-2.0
"""The shipped .npz models, the numpy pass, bad model files; the run-time path has no torch.

The torch side (the network as trained, numpy against torch) is rov_gesture_training's.
"""
import json
import subprocess
import sys

import numpy as np
import pytest
from rov_teleop_perception.datasets import integer_scales, row_to_pixels
from rov_teleop_perception.features import featurise, featurise_one
from rov_teleop_perception.gesture_model import (
    DEFAULT_MODEL_PATH,
    GestureClassifier,
    metadata_path,
    ModelError,
    SHIPPED_MODELS,
)
from rov_teleop_perception.preprocess import LandmarkError, preprocess_landmarks

pytestmark = [pytest.mark.unit, pytest.mark.timeout(120)]


@pytest.fixture(scope='module')
def clf():
    return GestureClassifier.load()


def test_shipped_model_is_the_papers_network_as_plain_arrays(clf):
    with np.load(DEFAULT_MODEL_PATH, allow_pickle=False) as archive:
        shapes = {name: archive[name].shape for name in archive.files}
    assert shapes == {'layer0.weight': (20, 42), 'layer0.bias': (20,),
                      'layer1.weight': (10, 20), 'layer1.bias': (10,),
                      'layer2.weight': (2, 10), 'layer2.bias': (2,)}
    assert clf.parameters == 1092 and clf.layer_sizes == (42, 20, 10, 2)
    meta = json.loads(metadata_path(DEFAULT_MODEL_PATH).read_text())
    assert clf.metadata == meta
    assert meta['parameters'] == 1092
    assert meta['weights_sha256'] == clf.digest()
    # Trained on the three recordings, named relative to the repository.
    assert [s['path'] for s in meta['data']] == [
        f'../shared/data/keypoints/{n}_open_close.csv'
        for n in ('kazuhito00', 'huyg1108', 'bubupenguin')]
    text = metadata_path(DEFAULT_MODEL_PATH).read_text()
    assert '/work/' not in text and '/root/' not in text


# Trained on all three: the goal is 0.99 on each, which the shipped model meets (0.9939 on
# kazuhito00, which holds about 1 % rows whose label contradicts the hand's geometry;
# docs/gesture.md). The floors hold the shipped model to the goal.
FLOORS = {'kazuhito00': 0.99, 'huyg1108': 0.995, 'bubupenguin': 0.995}


def test_shipped_model_on_each_recording(clf, recordings):
    for name, (features, labels) in recordings.items():
        accuracy = float(np.mean(clf.predict(features) == labels))
        print(f'{name}: {accuracy:.4f}')
        assert accuracy >= FLOORS[name], name


@pytest.fixture(scope='module')
def distances():
    return GestureClassifier.load('distances')


# The distances model, trained on all three by the same recipe (docs/gesture.md).
DISTANCE_FLOORS = {'kazuhito00': 0.99, 'huyg1108': 0.995, 'bubupenguin': 0.995}


def test_shipped_distances_model(distances, recordings):
    assert GestureClassifier.load().features == 'landmarks'   # the default stays the paper's
    assert distances.path == SHIPPED_MODELS['distances']
    assert distances.features == 'distances' and distances.layer_sizes == (210, 20, 10, 2)
    with np.load(SHIPPED_MODELS['distances'], allow_pickle=False) as archive:
        assert str(archive['input']) == 'distances'
    meta = distances.metadata
    assert meta['weights_sha256'] == distances.digest()
    assert meta['recipe']['features'] == 'distances'
    for name, (features, labels) in recordings.items():
        accuracy = float(np.mean(distances.predict(features) == labels))
        print(f'distances, {name}: {accuracy:.4f}')
        assert accuracy >= DISTANCE_FLOORS[name], name


def test_distance_features_ignore_rotation_and_mirror(distances, real_rows):
    features, _ = real_rows
    rows = features[::50]
    points = rows.reshape(-1, 21, 2)
    angle = np.radians(73.0)
    turn = np.array([[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]])
    turned = points @ turn.T * np.array([-1.0, 1.0])          # rotated, then mirrored
    turned = turned.reshape(len(rows), 42)
    turned /= np.abs(turned).max(axis=1, keepdims=True)
    assert np.allclose(featurise('distances', turned), featurise('distances', rows))
    assert np.allclose(distances.predict_proba(turned), distances.predict_proba(rows),
                       atol=1e-9)
    singles = np.array([featurise_one('distances', r) for r in rows])
    assert np.allclose(singles, featurise('distances', rows), atol=1e-15)


def test_predict_proba_open_on_pixels_of_real_rows(clf, real_rows):
    features, labels = real_rows
    idx = np.arange(0, len(labels), 7)
    rng = np.random.default_rng(5)
    scales = integer_scales(features[idx])
    p_open = np.array([
        clf.predict_proba_open(
            row_to_pixels(features[i], scale=m, fraction=rng.uniform(0, 0.99, (21, 2))))
        for i, m in zip(idx, scales, strict=True)])
    assert np.mean((p_open < 0.5).astype(int) == labels[idx]) >= 0.97
    # Same rows through the batch API give the same probabilities.
    assert np.allclose(p_open, clf.predict_proba(features[idx])[:, 0], atol=1e-12)


def test_predict_proba_open_matches_the_preprocessing_everywhere(clf):
    """The per-frame path agrees with preprocess_landmarks: z given, clamped, any wrist."""
    rng = np.random.default_rng(17)
    for _ in range(50):
        pixels = rng.uniform(-3.0, 643.0, (21, 3))
        for size in ((None, None), (640, 480), (600, 400)):
            want = clf.predict_proba(preprocess_landmarks(pixels, *size)[None])[0, 0]
            assert clf.predict_proba_open(pixels, *size) == pytest.approx(want, abs=1e-12)
            assert clf.predict_proba_open(np.ascontiguousarray(pixels[:, :2]), *size) \
                == pytest.approx(want, abs=1e-12)


def test_predict_proba_open_from_several_threads_at_once(clf):
    """Each thread has its own buffers: answers do not mix when callers overlap."""
    from concurrent.futures import ThreadPoolExecutor
    rng = np.random.default_rng(11)
    hands = [rng.uniform(50, 450, (21, 2)) for _ in range(64)]
    alone = [clf.predict_proba_open(h) for h in hands]
    with ThreadPoolExecutor(4) as pool:
        for _ in range(20):
            together = list(pool.map(clf.predict_proba_open, hands))
            assert together == alone


def test_bad_landmarks_never_get_a_prediction(clf):
    pixels = np.random.default_rng(2).uniform(0, 400, (21, 2))
    for bad in (np.nan, np.inf, -np.inf):
        pixels[3, 0] = bad
        with pytest.raises(LandmarkError, match='NaN or inf'):
            clf.predict_proba_open(pixels)
    pixels[:] = 7.2
    with pytest.raises(LandmarkError, match='same pixel'):
        clf.predict_proba_open(pixels)
    with pytest.raises(LandmarkError):
        clf.predict_proba_open(np.zeros((20, 2)))
    with pytest.raises(LandmarkError):
        clf.predict_proba(np.zeros((4, 40)))


def test_save_load_round_trip(tmp_path, clf, real_rows):
    features, _ = real_rows
    path = GestureClassifier(clf.layers).save(tmp_path / 'copy.npz', {'note': 'round trip'})
    again = GestureClassifier.load(path)
    assert again.metadata == {'note': 'round trip'}
    assert again.digest() == clf.digest()
    assert np.array_equal(again.predict_proba(features[:20]), clf.predict_proba(features[:20]))
    with pytest.raises(ModelError, match='.npz'):
        clf.save(tmp_path / 'copy.pt')


def test_missing_model_file(tmp_path):
    with pytest.raises(FileNotFoundError, match='not found'):
        GestureClassifier.load(tmp_path / 'none.npz')


def bad_model_files(tmp_path, clf):
    """(path, what the one-line message must say) for files that are not a model."""
    text = tmp_path / 'text.npz'
    text.write_text('not a model\n')
    noise = tmp_path / 'noise.npz'
    noise.write_bytes(np.random.default_rng(1).bytes(4000))
    bare = tmp_path / 'bare.npy'
    np.save(bare, np.zeros(3))
    other = tmp_path / 'other.npz'
    np.savez(other, weights=np.zeros((3, 3)))
    shapes = tmp_path / 'shapes.npz'
    np.savez(shapes, **{'layer0.weight': np.zeros((20, 41)), 'layer0.bias': np.zeros(20)})
    cut = tmp_path / 'cut.npz'
    cut.write_bytes(DEFAULT_MODEL_PATH.read_bytes()[:900])
    meta = tmp_path / 'meta.npz'
    meta.write_bytes(DEFAULT_MODEL_PATH.read_bytes())
    meta.with_suffix('.json').write_text('{not json')
    # (A torch .pt file: rov_gesture_training's test_gesture_torch.py, which has torch.)
    return [(text, 'not an .npz'), (noise, 'not an .npz'), (bare, 'not an .npz'),
            (other, 'layer<i>.weight'), (shapes, 'expected (n, 42)'),
            (cut, 'not an .npz'), (meta, 'not JSON')]


def test_garbage_model_files_give_one_clear_error(tmp_path, clf):
    for path, says in bad_model_files(tmp_path, clf):
        with pytest.raises(ModelError) as info:
            GestureClassifier.load(path)
        message = str(info.value)
        assert '\n' not in message and says in message and path.name in message, message


def test_run_time_path_does_not_import_torch():
    """The node's and the offline runner's classifier path: numpy only."""
    code = (
        'import sys, numpy as np\n'
        'from rov_teleop_perception.gesture_model import GestureClassifier\n'
        'from rov_teleop_perception.openness import hand_openness\n'
        'from rov_teleop_perception.hysteresis import HandStateTracker\n'
        'import rov_teleop_perception.gesture_node, rov_teleop_perception.offline\n'
        'clf = GestureClassifier.load()\n'
        'px = np.random.default_rng(0).uniform(100, 300, (21, 2))\n'
        'state = HandStateTracker().hand(clf.predict_proba_open(px), hand_openness(px), 0.0)\n'
        'assert state.p_open is not None\n'
        'print("torch" in sys.modules)\n')
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                         timeout=90)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip().splitlines()[-1] == 'False'
