# SPDX-License-Identifier: Apache-2.0
"""Keypoint CSV files (``class, x0, y0, ..., x20, y20``) and the reproducible split.

The format is the real keypoints' (../shared/data/README.md) and the project's own
recordings': no header, 43 values a row, class 0 = open, 1 = closed, 42 preprocessed
values. A malformed row is an error naming the file and line, never silently dropped:
a training set that quietly loses rows is worse than one that refuses to load.
"""
from __future__ import annotations

from collections.abc import Iterable, Sequence
import csv
from dataclasses import dataclass, field
import hashlib
import os
from pathlib import Path

import numpy as np

from rov_teleop_perception.preprocess import NUM_FEATURES

NUM_CLASSES = 2


class DatasetError(ValueError):
    """A keypoint CSV that cannot be used: missing, malformed row, unknown class."""


@dataclass
class KeypointDataset:
    features: np.ndarray  # (N, 42) float64
    labels: np.ndarray  # (N,) int64
    sources: list[dict] = field(default_factory=list)  # path, rows, sha256 per file

    def __len__(self) -> int:
        return len(self.labels)

    def subset(self, indices: np.ndarray) -> KeypointDataset:
        return KeypointDataset(self.features[indices], self.labels[indices], self.sources)


def display_path(path: str | Path) -> str:
    """Return a path fit for metadata: relative to the working directory, never absolute.

    From the repository root the shared data reads ``../shared/data/keypoints/...``; a file
    further away than the working directory's parent is named by its file name alone (its
    SHA-256 identifies it), so no path of one machine's layout lands in a model file.
    """
    path = Path(path)
    try:
        rel = Path(os.path.relpath(os.path.abspath(path), os.getcwd()))
    except ValueError:
        return path.name
    return path.name if rel.parts[:2] == ('..', '..') else rel.as_posix()


def file_sha256(path: str | Path) -> str:
    digest = hashlib.sha256()
    with open(path, 'rb') as handle:
        for chunk in iter(lambda: handle.read(1 << 16), b''):
            digest.update(chunk)
    return digest.hexdigest()


def read_keypoint_csv(path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """Read one CSV; returns (features (N, 42), labels (N,)) or raises DatasetError."""
    path = Path(path)
    if not path.is_file():
        raise DatasetError(f'{path}: no such file')
    features: list[list[float]] = []
    labels: list[int] = []
    with open(path, newline='') as handle:
        for lineno, row in enumerate(csv.reader(handle), start=1):
            if not row or all(not cell.strip() for cell in row):
                continue
            if len(row) != NUM_FEATURES + 1:
                raise DatasetError(
                    f'{path}:{lineno}: expected {NUM_FEATURES + 1} values, got {len(row)}')
            try:
                label_f = float(row[0])
                values = [float(cell) for cell in row[1:]]
            except ValueError as exc:
                raise DatasetError(f'{path}:{lineno}: not a number ({exc})') from None
            if label_f not in (0.0, 1.0):
                raise DatasetError(
                    f'{path}:{lineno}: class must be 0 (open) or 1 (closed), got {row[0]}')
            if not all(np.isfinite(values)):
                raise DatasetError(f'{path}:{lineno}: NaN or inf among the 42 values')
            features.append(values)
            labels.append(int(label_f))
    if not labels:
        raise DatasetError(f'{path}: no rows')
    return np.asarray(features, dtype=np.float64), np.asarray(labels, dtype=np.int64)


def load_keypoint_csvs(paths: Iterable[str | Path]) -> KeypointDataset:
    """Concatenate one or several CSV files, in the order given."""
    feats, labs, sources = [], [], []
    for path in paths:
        x, y = read_keypoint_csv(path)
        feats.append(x)
        labs.append(y)
        sources.append({'path': display_path(path), 'rows': int(len(y)),
                        'sha256': file_sha256(path)})
    if not feats:
        raise DatasetError('no CSV files given')
    return KeypointDataset(np.concatenate(feats), np.concatenate(labs), sources)


def integer_scales(rows: np.ndarray, max_scale: int = 1000) -> np.ndarray:
    """Find, per CSV row, the integer M that turns it back into integer pixel offsets.

    The rows are integer pixel offsets divided by their largest absolute value M, so
    ``row * M`` is integral. Returns the smallest such M per row, 0 where there is none
    up to max_scale (a row not made from integer pixels).
    """
    rows = np.asarray(rows, dtype=np.float64).reshape(-1, 42)
    found = np.zeros(len(rows), dtype=np.int64)
    for m in range(1, max_scale + 1):
        todo = np.flatnonzero(found == 0)
        if not len(todo):
            break
        scaled = rows[todo] * m
        ok = np.all(np.abs(scaled - np.round(scaled)) < 1e-6, axis=1)
        found[todo[ok]] = m
    return found


def integer_scale(row: np.ndarray, max_scale: int = 1000) -> int | None:
    """Return integer_scales for one row, or None where there is none."""
    m = int(integer_scales(row, max_scale)[0])
    return m or None


def row_to_pixels(row: np.ndarray, origin: tuple[float, float] = (500.0, 500.0),
                  scale: float | None = None, fraction: np.ndarray | None = None
                  ) -> np.ndarray:
    """Rebuild (21, 2) landmark pixels, as hand/landmarks carries them, from a CSV row.

    The wrist lands on ``origin`` (integer part used), the other points at the row's
    integer offsets times ``scale / M`` (default: exactly the integer offsets), plus the
    sub-pixel ``fraction`` (21, 2) in [0, 1) that MediaPipe's unfloored output would have
    had. With the default scale, preprocess_landmarks gives the row back exactly as long
    as every pixel stays >= 0 (the real rows' offsets stay within 330 px, hence the
    default origin): int() truncates toward zero, so negative pixels floor differently.
    """
    row = np.asarray(row, dtype=np.float64).reshape(21, 2)
    if scale is None:
        m = integer_scale(row)
        if m is None:
            raise ValueError('row is not made of integer pixel offsets; give a scale')
        offsets = np.round(row * m)
    else:
        offsets = np.round(row * scale)
    pixels = offsets + np.floor(np.asarray(origin, dtype=np.float64))
    if fraction is not None:
        pixels = pixels + np.asarray(fraction, dtype=np.float64).reshape(21, 2)
    return pixels


def stratified_split(labels: Sequence[int] | np.ndarray, val_fraction: float,
                     seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Split indices into (train, validation), stratified by class, reproducible by seed.

    Each class is permuted with numpy's PCG64 seeded generator and its first
    ``round(n_class * val_fraction)`` indices go to validation; both arrays are sorted.
    """
    if not 0.0 <= val_fraction < 1.0:
        raise ValueError(f'val_fraction must be in [0, 1), got {val_fraction}')
    labels = np.asarray(labels)
    rng = np.random.default_rng(seed)
    train, val = [], []
    for cls in np.unique(labels):
        idx = np.flatnonzero(labels == cls)
        idx = idx[rng.permutation(len(idx))]
        n_val = int(round(len(idx) * val_fraction))
        val.append(idx[:n_val])
        train.append(idx[n_val:])
    return np.sort(np.concatenate(train)), np.sort(np.concatenate(val))
