# SPDX-License-Identifier: Apache-2.0
"""train_gesture: the recipe on the real keypoints, deterministic, loadable without torch."""
import functools
import json

import numpy as np
import pytest
from rov_gesture_training.augment import config_with
from rov_gesture_training.train import main
from rov_gesture_training.training import train_classifier, train_model, TrainConfig
from rov_teleop_perception.datasets import (
    DatasetError,
    display_path,
    KeypointDataset,
    load_keypoint_csvs,
    read_keypoint_csv,
    stratified_split,
)
from rov_teleop_perception.gesture_model import GestureClassifier

pytestmark = [pytest.mark.unit, pytest.mark.timeout(240)]

CSV = 'keypoints/kazuhito00_open_close.csv'
SMALL = ('keypoints/huyg1108_open_close.csv', 'keypoints/bubupenguin_open_close.csv')


@functools.cache
def _data(path):
    return load_keypoint_csvs([path])


@pytest.fixture
def real_data(shared_data) -> KeypointDataset:
    return _data(shared_data / CSV)


def test_accuracy_rises_with_training(real_data):
    _, meta_short = train_classifier(real_data, epochs=1, progress=False)
    _, meta_long = train_classifier(real_data, epochs=25, progress=False)
    acc_short = meta_short['metrics']['validation']['accuracy']
    acc_long = meta_long['metrics']['validation']['accuracy']
    assert acc_long > acc_short
    assert acc_long > 0.9
    assert meta_long['final_train_loss'] < meta_short['final_train_loss']
    assert meta_long['split']['validation_rows'] == 773
    assert meta_long['recipe']['batch_size'] == 128


def test_one_seed_gives_the_same_weights_digest(real_data):
    """Two short runs with one seed (augmentation on): the same weights, bit for bit."""
    config = TrainConfig(epochs=3, seed=7)
    assert config.augment.active  # the recipe's augmentation draws random numbers too
    rows = real_data.features[::3], real_data.labels[::3]
    first = train_model(*rows, config).classifier.digest()
    second = train_model(*rows, config).classifier.digest()
    other = train_model(*rows, TrainConfig(epochs=3, seed=8)).classifier.digest()
    assert first == second
    assert first != other


def test_settling_phase_and_distance_features(real_data):
    """epochs/8 more epochs with dropout off; the distances inputs train and export."""
    config = TrainConfig(epochs=8, seed=5, features='distances')
    assert config.settle_epochs == 1 and TrainConfig().settle_epochs == 50
    rows = real_data.features[::4], real_data.labels[::4]
    result = train_model(*rows, config)
    assert len(result.loss) == 9 and result.curve_epochs[-1] == 9
    clf = result.classifier
    assert clf.features == 'distances' and clf.layer_sizes == (210, 20, 10, 2)
    assert 'unknown feature set' in TrainConfig(features='angles').validate()
    assert 'settle_fraction' in TrainConfig(settle_fraction=-1.0).validate()


def test_cli_writes_npz_json_and_png(shared_data, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    out = tmp_path / 'm.npz'
    code = main([*(str(shared_data / p) for p in SMALL), '--epochs', '3', '--seed', '3',
                 '--probability', '0.8', '--output', str(out), '--no-progress'])
    assert code == 0
    printed = capsys.readouterr().out
    assert 'leave-one-recording-out' in printed and 'trained on every file' in printed
    clf = GestureClassifier.load(out)
    meta = json.loads(out.with_suffix('.json').read_text())
    assert clf.metadata == meta and meta['weights_sha256'] == clf.digest()
    assert [s['rows'] for s in meta['data']] == [601, 657]
    assert meta['recipe']['epochs'] == 3 and meta['recipe']['seed'] == 3
    assert meta['recipe']['augmentations'] == list(TrainConfig().augment.active)
    assert meta['recipe']['augment']['probability'] == pytest.approx(0.8)
    folds = meta['leave_one_recording_out']['folds']
    assert [f['recording'] for f in folds] == ['huyg1108', 'bubupenguin']
    assert [r['recording'] for r in meta['metrics']['per_recording']] == \
        ['huyg1108', 'bubupenguin']
    png = out.with_suffix('.png')
    assert png.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n' and png.stat().st_size > 10_000
    text = out.with_suffix('.json').read_text()
    assert '/work/' not in text and '/root/' not in text and str(tmp_path) not in text


def test_split_mode_and_architecture_option(shared_data, tmp_path, capsys):
    out = tmp_path / 'split.npz'
    assert main([str(shared_data / CSV), '--epochs', '2', '--val-fraction', '0.25',
                 '--hidden', '32,16', '--augment', 'none', '-o', str(out),
                 '--no-progress']) == 0
    assert '--- validation ---' in capsys.readouterr().out
    clf = GestureClassifier.load(out)
    assert clf.layer_sizes == (42, 32, 16, 2)
    assert clf.metadata['split']['validation_rows'] == 773
    assert clf.metadata['recipe']['augmentations'] == []


def test_metadata_paths_are_relative_never_absolute(shared_data, tmp_path, monkeypatch):
    data = shared_data.resolve()
    monkeypatch.chdir(data.parent.parent)
    assert display_path(data / CSV) == f'{data.parent.name}/data/{CSV}'
    monkeypatch.chdir(data / 'keypoints')   # as ../shared/data from a repository
    assert display_path(data / 'README.md') == '../README.md'
    monkeypatch.chdir(tmp_path)      # far away: the file name alone
    assert display_path(data / CSV) == 'kazuhito00_open_close.csv'


def test_convert_an_older_torch_model(tmp_path, capsys):
    from rov_gesture_training.gesture_torch import GestureMLP
    import torch
    pt = tmp_path / 'old.pt'
    torch.save(GestureMLP().state_dict(), pt)
    assert main(['--convert', str(pt), '-o', str(tmp_path / 'new.npz')]) == 0
    assert GestureClassifier.load(tmp_path / 'new.npz').parameters == 1092
    (tmp_path / 'junk.pt').write_text('junk')
    assert main(['--convert', str(tmp_path / 'junk.pt'), '-o', str(tmp_path / 'x.npz')]) == 2
    err = capsys.readouterr().err
    assert err.count('\n') == 1 and 'not a torch state_dict' in err


def test_stratified_split_is_reproducible_and_stratified(shared_data):
    _, labels = read_keypoint_csv(shared_data / CSV)
    train, val = stratified_split(labels, 0.25, 42)
    again_train, again_val = stratified_split(labels, 0.25, 42)
    assert np.array_equal(val, again_val) and np.array_equal(train, again_train)
    assert len(np.intersect1d(train, val)) == 0 and len(train) + len(val) == len(labels)
    assert np.sum(labels[val] == 0) == round(1522 * 0.25)
    assert np.sum(labels[val] == 1) == round(1572 * 0.25)
    assert not np.array_equal(val, stratified_split(labels, 0.25, 43)[1])


@pytest.mark.parametrize('text, match', [
    ('0,1,2\n', r'bad\.csv:1: expected 43 values'),
    ('0' + ',0.5' * 42 + '\n2' + ',0.5' * 42 + '\n', r'bad\.csv:2: class must be 0'),
    ('0' + ',nan' * 42 + '\n', r'bad\.csv:1: NaN or inf'),
    ('0' + ',x' * 42 + '\n', r'bad\.csv:1: not a number'),
    ('\n', r'no rows'),
])
def test_malformed_csv_is_refused_with_its_line(tmp_path, text, match):
    bad = tmp_path / 'bad.csv'
    bad.write_text(text)
    with pytest.raises(DatasetError, match=match):
        read_keypoint_csv(bad)


def test_cli_reports_bad_input(tmp_path, capsys):
    assert main([str(tmp_path / 'missing.csv'), '--no-progress']) == 2
    assert 'no such file' in capsys.readouterr().err
    ok = tmp_path / 'ok.csv'
    ok.write_text('0' + ',0.5' * 42 + '\n')
    assert main([str(ok), '--epochs', '0', '--no-progress']) == 2
    assert main([str(ok), '--augment', 'warp', '--no-progress']) == 2
    assert 'unknown augmentation' in capsys.readouterr().err
    assert main([str(ok), '-o', str(tmp_path / 'm.pt'), '--no-progress']) == 2
    assert '.npz' in capsys.readouterr().err


def test_help_names_no_absolute_path(capsys):
    with pytest.raises(SystemExit):
        main(['--help'])
    text = capsys.readouterr().out
    assert '../shared/data/keypoints/' in text
    assert '/work/' not in text and '/root/' not in text


def test_augmentation_changes_rows_but_keeps_them_normalised(real_data):
    rows = real_data.features[:200]
    rng = np.random.default_rng(0)
    from rov_gesture_training.augment import augment_rows
    for names in (('mirror',), ('rotation',), ('aspect',), ('scale',), ('jitter',)):
        out = augment_rows(rows, config_with(names, probability=1.0), rng)
        assert out.shape == rows.shape and np.all(np.isfinite(out))
        assert np.allclose(np.abs(out).max(axis=1), 1.0), names
        assert np.allclose(out.reshape(-1, 21, 2)[:, 0], 0.0, atol=1e-9), names
        assert not np.allclose(out, rows), names
    mirrored = augment_rows(rows, config_with(('mirror',), probability=1.0),
                            np.random.default_rng(1))
    flipped = np.all(np.isclose(mirrored[:, 0::2], -rows[:, 0::2]), axis=1)
    assert 0.3 < flipped.mean() < 0.7 and np.allclose(mirrored[:, 1::2], rows[:, 1::2])
    assert np.array_equal(augment_rows(rows, config_with(()), rng), rows)
