# SPDX-License-Identifier: Apache-2.0
"""Scores of a classifier's predictions: accuracy, per-class precision and recall.

Plain numpy, shared by evaluate_gesture, train_gesture and the leave-one-recording-out
folds.
"""
from __future__ import annotations

from typing import Any

import numpy as np
from rov_teleop_perception.datasets import NUM_CLASSES

CLASS_LABELS = ('open', 'closed')


def confusion_matrix(labels: np.ndarray, predicted: np.ndarray,
                     num_classes: int = NUM_CLASSES) -> np.ndarray:
    """Counts[true, predicted]."""
    matrix = np.zeros((num_classes, num_classes), dtype=np.int64)
    np.add.at(matrix, (np.asarray(labels, dtype=np.int64),
                       np.asarray(predicted, dtype=np.int64)), 1)
    return matrix


def compute_metrics(labels: np.ndarray, predicted: np.ndarray) -> dict[str, Any]:
    """Accuracy, per-class precision/recall/support and the confusion matrix."""
    matrix = confusion_matrix(labels, predicted)
    total = int(matrix.sum())
    per_class = {}
    for cls, name in enumerate(CLASS_LABELS):
        tp = int(matrix[cls, cls])
        predicted_n = int(matrix[:, cls].sum())
        support = int(matrix[cls].sum())
        per_class[name] = {
            'precision': tp / predicted_n if predicted_n else 0.0,
            'recall': tp / support if support else 0.0,
            'support': support,
        }
    return {
        'samples': total,
        'accuracy': float(np.trace(matrix)) / total if total else 0.0,
        'per_class': per_class,
        'confusion_matrix': matrix.tolist(),
        'class_names': list(CLASS_LABELS),
    }


def format_metrics(metrics: dict[str, Any]) -> str:
    """Human-readable report of compute_metrics' result."""
    lines = [f"samples: {metrics['samples']}", f"accuracy: {metrics['accuracy']:.4f}"]
    for name, values in metrics['per_class'].items():
        lines.append(f"  {name:<7} precision {values['precision']:.4f}  "
                     f"recall {values['recall']:.4f}  support {values['support']}")
    lines.append('confusion matrix (rows true, columns predicted):')
    lines.append('          ' + ''.join(f'{n:>9}' for n in CLASS_LABELS))
    for name, row in zip(CLASS_LABELS, metrics['confusion_matrix'], strict=True):
        lines.append(f'  {name:<8}' + ''.join(f'{v:>9d}' for v in row))
    return '\n'.join(lines)
