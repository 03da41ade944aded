# SPDX-License-Identifier: Apache-2.0
"""The open/closed hand classifier at run time: numpy weights, no torch.

The paper's network (Padrao et al.): 42 inputs, Dropout 0.2, Dense 20 ReLU, Dropout 0.4,
Dense 10 ReLU, Dense 2 softmax; 1,092 parameters. Class 0 = open, 1 = closed, as in the
CSV. Training (rov_gesture_training, with torch) writes the weights as a plain
``.npz`` (``layer<i>.weight`` of shape (out, in) and ``layer<i>.bias``, no pickles) beside a
JSON of the training metadata (same stem, ``.json``). This module imports numpy only, so
the gesture node and the offline runner start without torch; dropout is the identity at
inference, so the forward pass is three affine maps with ReLU in between.

A model may read other inputs than the 42 values (features.py: ``distances``, the 210
pairwise landmark distances); the ``.npz`` then names them in an ``input`` array. Two
models ship: ``paper`` (the default, the paper's network on the 42 values) and
``distances`` (the same layer widths on the distances; docs/gesture.md).
"""
from __future__ import annotations

import hashlib
import json
import math
from pathlib import Path
import threading
from typing import Any
import zipfile
import zlib

import numpy as np

from rov_teleop_perception.features import (
    check_feature_set,
    FEATURE_SIZES,
    featurise,
    featurise_one,
    LANDMARKS,
)
from rov_teleop_perception.preprocess import (
    NUM_FEATURES,
    validate_features,
    wrist_relative,
    WristRelative,
)

CLASS_NAMES = ('open', 'closed')
OPEN, CLOSED = 0, 1
MODELS_DIR = Path(__file__).resolve().parent / 'models'
DEFAULT_MODEL_PATH = MODELS_DIR / 'gesture_mlp.npz'
# The models shipped in the package, by the name the node's `model` parameter takes.
SHIPPED_MODELS = {'paper': DEFAULT_MODEL_PATH, 'distances': MODELS_DIR / 'gesture_distances.npz'}
DEFAULT_MODEL = 'paper'
# The paper's layer sizes: input, hidden..., output.
PAPER_LAYERS = (NUM_FEATURES, 20, 10, 2)


class ModelError(ValueError):
    """A model file that cannot be used: missing, not an .npz of weights, wrong shapes."""


def metadata_path(model_path: str | Path) -> Path:
    """Return the metadata JSON path beside a model file: same stem, ``.json``."""
    return Path(model_path).with_suffix('.json')


def _check_layers(layers: list[tuple[np.ndarray, np.ndarray]],
                  inputs: int = NUM_FEATURES) -> str | None:
    """Why these (weight (out, in), bias (out,)) layers are not an inputs -> ... -> 2 MLP."""
    if not layers:
        return 'no layers'
    fan_in = inputs
    for i, (weight, bias) in enumerate(layers):
        if weight.ndim != 2 or weight.shape[1] != fan_in:
            return f'layer {i} weight has shape {weight.shape}, expected (n, {fan_in})'
        if bias.shape != (weight.shape[0],):
            return f'layer {i} bias has shape {bias.shape}, expected ({weight.shape[0]},)'
        if not (np.all(np.isfinite(weight)) and np.all(np.isfinite(bias))):
            return f'layer {i} holds NaN or inf'
        fan_in = weight.shape[0]
    if fan_in != len(CLASS_NAMES):
        return f'the last layer has {fan_in} outputs, expected {len(CLASS_NAMES)}'
    return None


class GestureClassifier:
    """A trained MLP (ReLU hidden layers, softmax output) as float64 numpy arrays."""

    def __init__(self, layers: list[tuple[np.ndarray, np.ndarray]],
                 metadata: dict[str, Any] | None = None, path: Path | None = None,
                 features: str = LANDMARKS) -> None:
        layers = [(np.asarray(w, dtype=np.float64), np.asarray(b, dtype=np.float64))
                  for w, b in layers]
        reason = check_feature_set(features) or _check_layers(layers, FEATURE_SIZES.get(
            features, NUM_FEATURES))
        if reason:
            raise ModelError(f'not a gesture model: {reason}')
        self.layers = layers
        self.features = features
        self.metadata = dict(metadata or {})
        self.path = path
        # Transposed, contiguous copies: x @ W + b with no per-call conversion.
        self._weights = [np.ascontiguousarray(w.T) for w, _ in layers]
        self._biases = [b.copy() for _, b in layers]
        # Two-class softmax is a logistic of the logit difference, so the last layer folds
        # into one dot product for the single-sample path.
        self._w_diff = np.ascontiguousarray(self._weights[-1][:, 1] - self._weights[-1][:, 0])
        self._b_diff = float(self._biases[-1][1] - self._biases[-1][0])
        # The per-frame path on landmarks (predict_proba_open): each hidden layer's bias as
        # a last row of its weights, times an input of [x, scale]. ReLU commutes with a
        # positive scale, so every layer runs on the unscaled values and the one division
        # by the scale is left to the final logit: relu(x/s W + b) = relu([x, s] [W; b]) / s.
        self._augmented = [np.ascontiguousarray(np.vstack([w, b]))
                           for w, b in zip(self._weights[:-1], self._biases[:-1], strict=True)]
        self._buffers = threading.local()     # each thread its own inputs of every layer

    @property
    def layer_sizes(self) -> tuple[int, ...]:
        """(inputs, hidden..., 2); the paper's model is (42, 20, 10, 2)."""
        return (self.layers[0][0].shape[1], *(w.shape[0] for w, _ in self.layers))

    @property
    def parameters(self) -> int:
        """Number of weights and biases (1,092 for the paper's network)."""
        return sum(w.size + b.size for w, b in self.layers)

    def digest(self) -> str:
        """SHA-256 over the weights as float32 (as trained) in layer order (and the inputs)."""
        h = hashlib.sha256()
        if self.features != LANDMARKS:
            h.update(self.features.encode())
        for w, b in self.layers:
            h.update(np.ascontiguousarray(w, dtype=np.float32).tobytes())
            h.update(np.ascontiguousarray(b, dtype=np.float32).tobytes())
        return h.hexdigest()

    @classmethod
    def load(cls, path: str | Path | None = None) -> GestureClassifier:
        """Load an .npz model file, or a shipped model by name (default: ``paper``).

        Raises FileNotFoundError for a missing file and ModelError (a ValueError) with one
        line for anything else that is not a model (a torch file, garbage, wrong shapes,
        a metadata JSON that does not parse).
        """
        if path is None or str(path) in SHIPPED_MODELS:
            path = SHIPPED_MODELS[str(path) if path is not None else DEFAULT_MODEL]
        path = Path(path)
        if not path.is_file():
            raise FileNotFoundError(f'gesture model file not found: {path}')
        hint = (' (a torch .pt file? convert it with train_gesture --convert)'
                if path.suffix == '.pt' else '')
        try:
            archive = np.load(path, allow_pickle=False)
            if not isinstance(archive, np.lib.npyio.NpzFile):
                raise ValueError('one bare array, not an .npz archive of layers')
            with archive:
                arrays = {name: archive[name] for name in archive.files}
        except (OSError, ValueError, EOFError, zipfile.BadZipFile, zlib.error) as exc:
            raise ModelError(f'{path}: not an .npz of gesture weights{hint}: '
                             f'{str(exc).splitlines()[0] if str(exc) else type(exc).__name__}'
                             ) from None
        features = LANDMARKS
        if 'input' in arrays:
            tag = arrays.pop('input')
            features = str(tag) if tag.dtype.kind == 'U' and tag.ndim == 0 else repr(tag)
        layers = []
        for i in range(len(arrays) // 2):
            try:
                layers.append((arrays[f'layer{i}.weight'], arrays[f'layer{i}.bias']))
            except KeyError:
                break
        if 2 * len(layers) != len(arrays):
            found = ', '.join(sorted(arrays)[:6]) or 'none'
            raise ModelError(f'{path}: not a gesture model{hint}: expected arrays '
                             f'layer<i>.weight and layer<i>.bias, found {found}')
        metadata: dict[str, Any] = {}
        meta_file = metadata_path(path)
        if meta_file.is_file():
            try:
                metadata = json.loads(meta_file.read_text(encoding='utf-8'))
            except (UnicodeDecodeError, json.JSONDecodeError) as exc:
                raise ModelError(f'{path}: its metadata {meta_file.name} is not JSON: {exc}'
                                 ) from None
            if not isinstance(metadata, dict):
                raise ModelError(f'{path}: its metadata {meta_file.name} is not a JSON object')
        try:
            return cls(layers, metadata, path, features)
        except ModelError as exc:
            raise ModelError(f'{path}: {exc}') from None

    def save(self, path: str | Path, metadata: dict[str, Any] | None = None) -> Path:
        """Write the weights (.npz, float32 as trained) and the metadata JSON; returns path."""
        path = Path(path)
        if path.suffix != '.npz':
            raise ModelError(f'{path}: a gesture model file must end in .npz')
        path.parent.mkdir(parents=True, exist_ok=True)
        arrays = {}
        for i, (w, b) in enumerate(self.layers):
            arrays[f'layer{i}.weight'] = w.astype(np.float32)
            arrays[f'layer{i}.bias'] = b.astype(np.float32)
        if self.features != LANDMARKS:
            arrays['input'] = np.array(self.features)
        with open(path, 'wb') as handle:
            np.savez(handle, **arrays)
        if metadata is not None:
            self.metadata = dict(metadata)
        metadata_path(path).write_text(json.dumps(self.metadata, indent=2, sort_keys=True)
                                       + '\n', encoding='utf-8')
        self.path = path
        return path

    def predict_proba(self, batch: np.ndarray) -> np.ndarray:
        """(N, 42) preprocessed -> (N, 2) [p_open, p_closed]."""
        arr = featurise(self.features, validate_features(batch))
        logits = self._logits(arr)
        logits -= logits.max(axis=1, keepdims=True)
        exp = np.exp(logits)
        return exp / exp.sum(axis=1, keepdims=True)

    def _logits(self, arr: np.ndarray) -> np.ndarray:
        h = arr
        for w, b in zip(self._weights[:-1], self._biases[:-1], strict=True):
            h = np.maximum(h @ w + b, 0.0)
        return h @ self._weights[-1] + self._biases[-1]

    def p_open_features(self, features: np.ndarray) -> float:
        """Probability of 'open' for one already-validated (42,) input (the fast path)."""
        h = featurise_one(self.features, features)
        for w, b in zip(self._weights[:-1], self._biases[:-1], strict=True):
            h = np.maximum(h @ w + b, 0.0)
        diff = float(h @ self._w_diff) + self._b_diff
        if diff > 700.0:
            return 0.0
        return 1.0 / (1.0 + math.exp(diff))

    def predict_proba_open(self, pixels: np.ndarray, width: int | None = None,
                           height: int | None = None) -> float:
        """P(open) for one hand: (21, 2) landmark pixels as published on hand/landmarks.

        Raises LandmarkError (a ValueError) for a wrong shape or NaN/inf, never predicts.
        """
        if self.features != LANDMARKS:
            relative, scale = wrist_relative(pixels, width, height)
            return self.p_open_features(relative.reshape(-1) / scale)
        # Ten numpy calls on 42 values, where each call costs more than its arithmetic: none
        # allocates, none broadcasts a Python scalar, none reads the array it writes (each
        # of those costs about a call more: 15 -> 8 µs on the slow host).
        plan = getattr(self._buffers, 'plan', None)
        if plan is None:
            plan = self._buffers.plan = self._plan()
        to_relative, steps, last = plan
        scale = to_relative(pixels, width, height)
        for inputs, w, relu, zeros in steps:
            inputs[-1] = scale
            np.dot(inputs, w, out=relu)
            np.maximum(relu, zeros, out=relu)
        diff = float(last.dot(self._w_diff)) / scale + self._b_diff
        if diff > 700.0:
            return 0.0
        return 1.0 / (1.0 + math.exp(diff))

    def _plan(self) -> tuple[WristRelative,
                             list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]],
                             np.ndarray]:
        """Return this thread's buffers: the preprocessing, the layers', the last ReLU out.

        A layer's buffers: its input, weights, ReLU out (a view of the next input) and zeros
        of that out's shape.
        """
        inputs = [np.empty(w.shape[0]) for w in self._augmented]
        last = np.empty(self._w_diff.shape[0])
        outs = [i[:-1] for i in inputs[1:]] + [last]
        steps = [(i, w, o, np.zeros_like(o))
                 for i, w, o in zip(inputs, self._augmented, outs, strict=True)]
        return WristRelative(inputs[0][:-1]), steps, last

    def predict(self, batch: np.ndarray) -> np.ndarray:
        """(N, 42) preprocessed -> (N,) class indices (0 open, 1 closed)."""
        return np.argmax(self.predict_proba(batch), axis=1)
