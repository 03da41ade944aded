# SPDX-License-Identifier: Apache-2.0
"""One training run of the gesture network: the recipe (TrainConfig) and the torch loop.

The paper's recipe: cross-entropy on logits (Keras' sparse categorical cross-entropy),
Adam (lr 1e-3), batch 128, here with the training augmentation the leave-one-recording-out
ablation kept and a settling phase (dropout off, lr 1e-4, an eighth more epochs) that
fits the network as it runs at inference (docs/gesture.md). Deterministic: one seed
drives the initial weights, dropout, the batch order and the augmentation; torch runs
deterministic algorithms on a fixed number of threads, so one seed gives the same weights
digest. torch is imported when a run starts, so that the programs' --help stays quick.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from datetime import datetime, UTC
import sys
import time
from typing import Any

import numpy as np
from rov_teleop_perception.datasets import KeypointDataset, stratified_split
from rov_teleop_perception.features import check_feature_set, FEATURE_SIZES, featurise, LANDMARKS

from rov_gesture_training.augment import augment_rows, AugmentConfig, config_with
from rov_gesture_training.metrics import compute_metrics

# The augmentations the leave-one-recording-out ablation kept (docs/gesture.md).
RECIPE_AUGMENTATIONS: tuple[str, ...] = ('mirror', 'rotation', 'jitter')


@dataclass(frozen=True)
class TrainConfig:
    """One training run's recipe."""

    epochs: int = 400
    batch_size: int = 128
    lr: float = 1e-3
    seed: int = 42
    threads: int = 1
    hidden: tuple[int, ...] = (20, 10)
    augment: AugmentConfig = field(default_factory=lambda: config_with(RECIPE_AUGMENTATIONS))
    # After `epochs`, settle_fraction of them more with dropout off at settle_lr
    # (augmentation stays): the network trained with dropout is then fitted as it runs,
    # without it (docs/gesture.md). A fraction, so that short test runs stay short.
    settle_fraction: float = 0.125
    settle_lr: float = 1e-4
    features: str = LANDMARKS

    def validate(self) -> str | None:
        if self.epochs < 1 or self.batch_size < 1 or not self.lr > 0.0 or self.threads < 1:
            return 'epochs, batch_size and threads must be >= 1 and lr > 0'
        if not 0.0 <= self.settle_fraction <= 10.0 or not self.settle_lr > 0.0:
            return 'settle_fraction must be in 0..10 and settle_lr > 0'
        if not self.hidden or min(self.hidden) < 1:
            return f'hidden layer sizes must be >= 1, got {self.hidden}'
        return check_feature_set(self.features) or self.augment.validate()

    @property
    def settle_epochs(self) -> int:
        """Epochs of the settling phase after config.epochs (50 for the recipe's 400)."""
        return round(self.epochs * self.settle_fraction)

    def to_dict(self) -> dict[str, Any]:
        return {'loss': 'cross_entropy', 'optimiser': 'adam', 'lr': self.lr,
                'epochs': self.epochs, 'batch_size': self.batch_size, 'seed': self.seed,
                'threads': self.threads, 'hidden': list(self.hidden),
                'settle_fraction': self.settle_fraction, 'settle_epochs': self.settle_epochs,
                'settle_lr': self.settle_lr,
                'features': self.features, 'augment': self.augment.to_dict(),
                'augmentations': list(self.augment.active)}


@dataclass
class TrainResult:
    classifier: Any  # GestureClassifier
    loss: list[float]  # mean training loss per epoch
    curve_epochs: list[int]  # epochs at which the curves below were taken
    train_accuracy: list[float]
    validation_accuracy: list[float]  # empty without validation rows
    seconds: float


def train_model(features: np.ndarray, labels: np.ndarray, config: TrainConfig,
                validation: tuple[np.ndarray, np.ndarray] | None = None,
                progress: bool = False, desc: str = 'train_gesture',
                curve_every: int = 10) -> TrainResult:
    """Train one MLP on (N, 42) rows; the curves are taken every curve_every epochs.

    config.epochs with dropout at config.lr, then config.settle_epochs with dropout off at
    config.settle_lr; the curves and the loss run over both.
    """
    import torch
    from tqdm import tqdm

    from rov_gesture_training.gesture_torch import GestureMLP, to_classifier

    reason = config.validate()
    if reason:
        raise ValueError(reason)
    torch.set_num_threads(config.threads)
    torch.use_deterministic_algorithms(True)
    torch.manual_seed(config.seed)
    rng = np.random.default_rng(config.seed)
    generator = torch.Generator().manual_seed(config.seed)
    features = np.asarray(features, dtype=np.float64)
    y_all = torch.as_tensor(np.asarray(labels), dtype=torch.int64)
    x_eval = torch.as_tensor(featurise(config.features, features), dtype=torch.float32)
    val = None
    if validation is not None and len(validation[1]):
        val = (torch.as_tensor(featurise(config.features, np.asarray(validation[0], float)),
                               dtype=torch.float32),
               torch.as_tensor(np.asarray(validation[1]), dtype=torch.int64))
    model = GestureMLP(hidden=config.hidden, inputs=FEATURE_SIZES[config.features])
    optimiser = torch.optim.Adam(model.parameters(), lr=config.lr)
    loss_fn = torch.nn.CrossEntropyLoss()
    result = TrainResult(None, [], [], [], [], 0.0)

    def accuracy(x: torch.Tensor, y: torch.Tensor) -> float:
        model.eval()
        with torch.no_grad():
            return float((model(x).argmax(dim=1) == y).float().mean())

    started = time.monotonic()
    total_epochs = config.epochs + config.settle_epochs
    bar = tqdm(range(total_epochs), desc=desc, unit='epoch', disable=not progress,
               file=sys.stderr, leave=False)
    for epoch in bar:
        if epoch == config.epochs:
            model.set_dropout(False)
            for group in optimiser.param_groups:
                group['lr'] = config.settle_lr
        model.train()
        x_train = torch.as_tensor(
            featurise(config.features, augment_rows(features, config.augment, rng)),
            dtype=torch.float32)
        order = torch.randperm(len(y_all), generator=generator)
        total = 0.0
        for start in range(0, len(order), config.batch_size):
            batch = order[start:start + config.batch_size]
            optimiser.zero_grad()
            loss = loss_fn(model(x_train[batch]), y_all[batch])
            loss.backward()
            optimiser.step()
            total += loss.item() * len(batch)
        result.loss.append(total / len(order))
        if (epoch + 1) % curve_every == 0 or epoch + 1 == total_epochs:
            result.curve_epochs.append(epoch + 1)
            result.train_accuracy.append(accuracy(x_eval, y_all))
            if val is not None:
                result.validation_accuracy.append(accuracy(*val))
        bar.set_postfix(loss=f'{result.loss[-1]:.4f}', refresh=False)
    result.seconds = time.monotonic() - started
    model.eval()
    result.classifier = to_classifier(model, features=config.features)
    return result


def train_classifier(data: KeypointDataset, epochs: int = 400, batch_size: int = 128,
                     lr: float = 1e-3, seed: int = 42, val_fraction: float = 0.25,
                     threads: int = 1, progress: bool = True,
                     augment: AugmentConfig | None = None,
                     hidden: tuple[int, ...] = (20, 10),
                     config: TrainConfig | None = None) -> tuple[Any, dict[str, Any]]:
    """Train on a stratified split of data; returns (GestureClassifier, metadata).

    A ``config`` given replaces epochs, batch_size, lr, seed, threads, augment and hidden.
    """
    if config is None:
        config = TrainConfig(epochs=epochs, batch_size=batch_size, lr=lr, seed=seed,
                             threads=threads, hidden=hidden,
                             augment=augment if augment is not None else TrainConfig().augment)
    seed = config.seed
    reason = config.validate()
    if reason:
        raise ValueError(reason)
    train_idx, val_idx = stratified_split(data.labels, val_fraction, seed)
    result = train_model(data.features[train_idx], data.labels[train_idx], config,
                         (data.features[val_idx], data.labels[val_idx]), progress)
    clf = result.classifier
    metrics: dict[str, Any] = {
        'train': compute_metrics(data.labels[train_idx], clf.predict(data.features[train_idx]))}
    if len(val_idx):
        metrics['validation'] = compute_metrics(data.labels[val_idx],
                                                clf.predict(data.features[val_idx]))
    metadata = base_metadata(clf, config, data)
    metadata.update({
        'split': {'method': 'stratified', 'seed': seed, 'val_fraction': val_fraction,
                  'train_rows': int(len(train_idx)), 'validation_rows': int(len(val_idx))},
        'final_train_loss': result.loss[-1],
        'train_seconds': round(result.seconds, 2),
        'metrics': metrics,
    })
    clf.metadata = metadata
    return clf, metadata


def architecture(hidden: tuple[int, ...], features: str = LANDMARKS) -> str:
    parts = [f'Input({FEATURE_SIZES[features]}, {features})', 'Dropout(0.2)']
    for i, width in enumerate(hidden):
        parts.append(f'Dense({width}, relu)')
        if i == 0:
            parts.append('Dropout(0.4)')
    return ' '.join([*parts, 'Dense(2, softmax)'])


def base_metadata(clf: Any, config: TrainConfig, data: KeypointDataset) -> dict[str, Any]:
    import torch
    return {
        'architecture': architecture(config.hidden, config.features),
        'features': config.features,
        'parameters': clf.parameters,
        'classes': ['open', 'closed'],
        'format': 'npz: layer<i>.weight (out, in) float32, layer<i>.bias (out,)',
        'preprocessing': 'pixels truncated to int, relative to wrist, flattened wrist first, '
                         'divided by max |value| (../shared/data/README.md)',
        'recipe': {**config.to_dict(), 'torch': torch.__version__},
        'data': data.sources,
        'weights_sha256': clf.digest(),
        'created_utc': datetime.now(UTC).isoformat(timespec='seconds'),
    }


def merge(recordings: list[KeypointDataset]) -> KeypointDataset:
    return KeypointDataset(np.concatenate([r.features for r in recordings]),
                           np.concatenate([r.labels for r in recordings]),
                           [s for r in recordings for s in r.sources])


def parse_list(text: str) -> tuple[str, ...]:
    return tuple(p.strip() for p in text.split(',') if p.strip() and p.strip() != 'none')
