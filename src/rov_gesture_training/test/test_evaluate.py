# SPDX-License-Identifier: Apache-2.0
"""evaluate_gesture as a real process: per-recording scores, the LORO report, bad input."""
import json

import numpy as np
import pytest
from rov_gesture_training.metrics import compute_metrics, confusion_matrix, format_metrics

pytestmark = [pytest.mark.e2e, pytest.mark.timeout(300)]

NAMES = ('kazuhito00', 'huyg1108', 'bubupenguin')


def csv(shared_data, name):
    return str(shared_data / 'keypoints' / f'{name}_open_close.csv')


def run_to_end(proc, timeout=240.0) -> str:
    proc.proc.wait(timeout)
    return proc.output()


def json_block(text: str) -> dict:
    start = text.index('{\n')
    end = text.rindex('\n}') + 2
    return json.loads(text[start:end])


def test_shipped_model_on_each_recording(shared_data, ros_process):
    for name in NAMES:
        proc = ros_process('rov_gesture_training', 'evaluate_gesture', csv(shared_data, name),
                           '--json')
        out = run_to_end(proc)
        assert proc.proc.returncode == 0, out
        metrics = json_block(out)
        matrix = np.array(metrics['confusion_matrix'])
        assert matrix.trace() / matrix.sum() == pytest.approx(metrics['accuracy'])
        print(f"{name}: accuracy {metrics['accuracy']:.4f}")
        # 0.99 is the goal; kazuhito00 reaches 0.986 (docs/gesture.md, label noise).
        assert metrics['accuracy'] >= (0.98 if name == 'kazuhito00' else 0.995), name
        assert metrics['csv'] == [csv(shared_data, name)]


def test_explicit_split_of_one_file(shared_data, ros_process):
    proc = ros_process('rov_gesture_training', 'evaluate_gesture', csv(shared_data, NAMES[0]),
                       '--split', 'train', '--seed', '42', '--val-fraction', '0.25')
    out = run_to_end(proc)
    assert proc.proc.returncode == 0, out
    assert 'samples: 2321' in out and 'confusion matrix (rows true, columns predicted):' in out
    # The shipped model trained on every row: no split of its own to rebuild.
    proc = ros_process('rov_gesture_training', 'evaluate_gesture', csv(shared_data, NAMES[1]),
                       '--split', 'validation')
    assert run_to_end(proc) and proc.proc.returncode == 2
    assert 'no split' in proc.output()


def test_loro_report_prints_the_table_and_writes_json(shared_data, ros_process, tmp_path):
    """A short LORO run (20 epochs): the report's shape, not the recipe's score."""
    out_json = tmp_path / 'loro.json'
    proc = ros_process('rov_gesture_training', 'evaluate_gesture', '--loro',
                       *(csv(shared_data, n) for n in NAMES), '--epochs', '20',
                       '--json-out', str(out_json), '--no-progress')
    out = run_to_end(proc)
    assert proc.proc.returncode == 0, out
    assert 'leave-one-recording-out' in out and 'trained on every recording' in out
    for name in NAMES:
        assert name in out
    report = json.loads(out_json.read_text())
    assert [f['recording'] for f in report['folds']] == list(NAMES)
    assert [f['samples'] for f in report['folds']] == [3094, 601, 657]
    assert [f['train_rows'] for f in report['folds']] == [601 + 657, 3094 + 657, 3094 + 601]
    assert report['min_accuracy'] == min(f['accuracy'] for f in report['folds'])
    assert [s['recording'] for s in report['trained_on_all']] == list(NAMES)
    assert report['recipe']['epochs'] == 20
    assert all(0.5 < f['accuracy'] <= 1.0 for f in report['folds'])
    # 20 epochs and 2 settling ones (an eighth): curves at epochs 10, 20 and 22.
    assert report['recipe']['settle_epochs'] == 2
    assert report['folds'][0]['curve']['epochs'] == [10, 20, 22]
    assert len(report['folds'][0]['curve']['held_out_accuracy']) == 3


def test_loro_needs_two_recordings(shared_data, ros_process):
    proc = ros_process('rov_gesture_training', 'evaluate_gesture', '--loro',
                       csv(shared_data, NAMES[1]))
    assert run_to_end(proc) and proc.proc.returncode == 2
    assert 'two or more CSV files' in proc.output()


def test_bad_input_exits_with_a_message(tmp_path, ros_process):
    bad = tmp_path / 'bad.csv'
    bad.write_text('0,1,2\n')
    proc = ros_process('rov_gesture_training', 'evaluate_gesture', str(bad))
    out = run_to_end(proc)
    assert proc.proc.returncode == 2
    assert 'bad.csv:1: expected 43 values' in out


def test_garbage_model_file_gives_one_line(tmp_path, ros_process):
    ok = tmp_path / 'ok.csv'
    ok.write_text('0' + ',0.5' * 42 + '\n')
    for name, content in (('garbage.npz', b'\x00garbage' * 50), ('old.pt', b'PK\x03\x04xx')):
        model = tmp_path / name
        model.write_bytes(content)
        proc = ros_process('rov_gesture_training', 'evaluate_gesture', str(ok),
                           '--model', str(model))
        out = run_to_end(proc)
        assert proc.proc.returncode == 2, out
        lines = [line for line in out.splitlines() if line.strip()]
        assert len(lines) == 1 and lines[0].startswith('evaluate_gesture: error:'), out
        assert 'Traceback' not in out and name in out


def test_help_names_no_absolute_path(ros_process):
    proc = ros_process('rov_gesture_training', 'evaluate_gesture', '--help')
    out = run_to_end(proc)
    assert proc.proc.returncode == 0
    assert '--loro' in out and '../shared/data/keypoints/' in out
    assert '/work/' not in out and '/root/' not in out


@pytest.mark.unit
def test_metrics():
    labels = np.array([0, 0, 0, 1, 1, 1, 1])
    predicted = np.array([0, 0, 1, 1, 1, 1, 0])
    assert confusion_matrix(labels, predicted).tolist() == [[2, 1], [1, 3]]
    metrics = compute_metrics(labels, predicted)
    assert metrics['accuracy'] == pytest.approx(5 / 7)
    assert metrics['per_class']['open'] == {'precision': 2 / 3, 'recall': 2 / 3, 'support': 3}
    assert metrics['per_class']['closed'] == {'precision': 0.75, 'recall': 0.75, 'support': 4}
    text = format_metrics(metrics)
    assert 'accuracy: 0.7143' in text and 'confusion matrix' in text


@pytest.mark.unit
@pytest.mark.timeout(120)
def test_loro_over_seeds_reports_the_rows_no_seed_gets_right(shared_data):
    """Two seeds of a short run, kazuhito00's fold only: per-seed scores and their overlap."""
    from rov_gesture_training.loro import format_over_seeds, over_seeds
    from rov_gesture_training.training import TrainConfig
    from rov_teleop_perception.datasets import load_keypoint_csvs
    recordings = [load_keypoint_csvs([csv(shared_data, n)]) for n in NAMES]
    result = over_seeds(recordings, TrainConfig(epochs=4), (1, 2),
                        held_out_names=('kazuhito00',))
    assert result['seeds'] == [1, 2] and len(result['runs']) == 2
    [row] = result['summary']
    assert row['recording'] == 'kazuhito00' and row['samples'] == 3094
    folds = [run['folds'][0] for run in result['runs']]
    assert [f['train_rows'] for f in folds] == [601 + 657] * 2
    assert row['accuracy'] == [f['accuracy'] for f in folds]
    assert row['wrong'] == [len(f['wrong_rows']) for f in folds]
    assert row['min_accuracy'] == min(row['accuracy'])
    assert row['mean_accuracy'] == pytest.approx(sum(row['accuracy']) / 2)
    both = set(folds[0]['wrong_rows']) & set(folds[1]['wrong_rows'])
    assert row['wrong_under_every_seed'] == sorted(both)
    text = format_over_seeds(result)
    assert 'seed 1' in text and 'seed 2' in text and 'kazuhito00' in text


def test_held_out_must_name_a_recording(shared_data, ros_process):
    proc = ros_process('rov_gesture_training', 'evaluate_gesture', '--loro',
                       *(csv(shared_data, n) for n in NAMES), '--held-out', 'nobody')
    out = run_to_end(proc)
    assert proc.proc.returncode == 2, out
    lines = [line for line in out.splitlines() if line.strip()]
    assert len(lines) == 1 and 'nobody' in lines[0] and 'kazuhito00' in lines[0], out
