# SPDX-License-Identifier: Apache-2.0
"""The gesture network in torch: the paper's architecture, numpy against torch, .pt files."""
import zipfile

import numpy as np
import pytest
from rov_gesture_training.gesture_torch import (
    convert_state_dict,
    count_parameters,
    GestureMLP,
    to_classifier,
    to_module,
    torch_proba,
)
from rov_teleop_perception.gesture_model import GestureClassifier, ModelError
import torch
from torch import nn

pytestmark = [pytest.mark.unit, pytest.mark.timeout(120)]


@pytest.fixture(scope='module')
def clf():
    return GestureClassifier.load()


@pytest.fixture(scope='module')
def distances():
    return GestureClassifier.load('distances')


def test_architecture_is_the_papers():
    model = GestureMLP()
    assert count_parameters(model) == 1092
    layers = list(model.net)
    kinds = [type(m) for m in layers]
    assert kinds == [nn.Dropout, nn.Linear, nn.ReLU, nn.Dropout, nn.Linear, nn.ReLU,
                     nn.Linear]
    assert (layers[0].p, layers[3].p) == (0.2, 0.4)
    assert [(m.in_features, m.out_features) for m in layers if isinstance(m, nn.Linear)] \
        == [(42, 20), (20, 10), (10, 2)]


def test_distances_numpy_agrees_with_torch(distances, real_rows):
    features, _ = real_rows
    rows = features[::5]
    reference = torch_proba(distances, rows)
    assert np.allclose(distances.predict_proba(rows), reference, atol=1e-5)
    singles = np.array([distances.p_open_features(r) for r in rows[:200]])
    assert np.allclose(singles, reference[:200, 0], atol=1e-5)
    assert to_classifier(to_module(distances), features='distances').digest() == \
        distances.digest()


def test_numpy_pass_agrees_with_torch(clf, real_rows):
    features, _ = real_rows
    rng = np.random.default_rng(0)
    noisy = np.vstack([features, rng.uniform(-1, 1, (500, 42))])
    reference = torch_proba(clf, noisy)
    fast = clf.predict_proba(noisy)
    assert np.allclose(fast, reference, atol=1e-5)
    assert np.allclose(fast.sum(axis=1), 1.0)
    singles = np.array([clf.p_open_features(row) for row in noisy[:300]])
    assert np.allclose(singles, reference[:300, 0], atol=1e-5)


def test_torch_module_round_trip(clf):
    again = to_classifier(to_module(clf))
    assert again.digest() == clf.digest()


def test_a_torch_model_converts_to_the_same_classifier(tmp_path, clf):
    pt = tmp_path / 'old.pt'
    torch.save(to_module(clf).state_dict(), pt)
    pt.with_suffix('.json').write_text('{"note": "old"}')
    converted = GestureClassifier.load(convert_state_dict(pt, tmp_path / 'new.npz'))
    assert converted.digest() == clf.digest() and converted.metadata == {'note': 'old'}
    assert zipfile.is_zipfile(tmp_path / 'new.npz')


def test_a_torch_model_given_to_the_run_time_loader_says_to_convert_it(tmp_path, clf):
    pt = tmp_path / 'old.pt'
    torch.save(to_module(clf).state_dict(), pt)
    with pytest.raises(ModelError) as info:
        GestureClassifier.load(pt)
    message = str(info.value)
    assert '\n' not in message and 'train_gesture --convert' in message and 'old.pt' in message
