"""train_gesture: train the open/closed classifier on keypoint CSVs (one per recording).

The paper's recipe: cross-entropy on logits (Keras' sparse categorical cross-entropy),
Adam (lr 1e-3), batch 128, here with the training augmentation the leave-one-recording-out
ablation kept and a settling phase (dropout off, lr 1e-4, an eighth more epochs) that
fits the network as it runs at inference (docs/gesture.md). Before the final model it
trains once per recording with that recording left out and scores it (the
leave-one-recording-out table), then trains on every row and scores each file. Writes
the weights as .npz (no torch needed to run them), the metadata JSON beside it (recipe,
SHA-256 of every CSV, the tables) and a PNG of the training curves and the table.
Deterministic: one seed drives the initial weights, dropout, the batch order and the
augmentation; torch runs deterministic algorithms on a fixed number of threads, so one
seed gives the same weights digest.
"""
from __future__ import annotations

import argparse
from collections.abc import Callable
from dataclasses import dataclass, field
from datetime import datetime, UTC
from pathlib import Path
import sys
import time
from typing import Any

import numpy as np

from rov_teleop_perception.augment import augment_rows, AugmentConfig, config_with
from rov_teleop_perception.datasets import (
    DatasetError,
    KeypointDataset,
    load_keypoint_csvs,
    stratified_split,
)
from rov_teleop_perception.evaluate import compute_metrics, format_metrics
from rov_teleop_perception.features import check_feature_set, FEATURE_SIZES, featurise, LANDMARKS

# The augmentations the leave-one-recording-out ablation kept (docs/gesture.md).
RECIPE_AUGMENTATIONS: tuple[str, ...] = ('mirror', 'rotation', 'jitter')
EXAMPLE_CSVS = ' '.join(f'../shared/data/keypoints/{name}_open_close.csv'
                        for name in ('kazuhito00', 'huyg1108', 'bubupenguin'))
SHIPPED_MODEL = 'src/rov_teleop_perception/rov_teleop_perception/models/gesture_mlp.npz'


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

    from rov_teleop_perception.gesture_torch import GestureMLP, to_classifier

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


def train_final(recordings: list[KeypointDataset], config: TrainConfig,
                progress: bool = True, with_loro: bool = True,
                report: Callable[[str], None] = print) -> tuple[Any, dict[str, Any],
                                                                  dict[str, Any]]:
    """Run the leave-one-recording-out folds, then train on every row and score each file.

    Returns (classifier, metadata, curves) where curves holds the final run's loss and
    accuracy per epoch for the PNG.
    """
    from rov_teleop_perception.loro import leave_one_recording_out, score_each
    merged = merge(recordings)
    loro = None
    if with_loro and len(recordings) >= 2:
        loro = leave_one_recording_out(recordings, config, progress=progress)
        report(loro['table'])
    result = train_model(merged.features, merged.labels, config, progress=progress,
                         desc='train_gesture (all rows)')
    clf = result.classifier
    metadata = base_metadata(clf, config, merged)
    metadata.update({
        'split': {'method': 'none: every row trains; scores are per recording and '
                            'leave-one-recording-out', 'train_rows': len(merged)},
        'final_train_loss': result.loss[-1],
        'train_seconds': round(result.seconds, 2),
        'metrics': {'train': compute_metrics(merged.labels, clf.predict(merged.features)),
                    'per_recording': score_each(clf, recordings)},
    })
    if loro is not None:
        metadata['leave_one_recording_out'] = {k: v for k, v in loro.items() if k != 'table'}
    clf.metadata = metadata
    curves = {'epochs': list(range(1, len(result.loss) + 1)), 'loss': result.loss,
              'curve_epochs': result.curve_epochs, 'train_accuracy': result.train_accuracy}
    return clf, metadata, curves


def merge(recordings: list[KeypointDataset]) -> KeypointDataset:
    return KeypointDataset(np.concatenate([r.features for r in recordings]),
                           np.concatenate([r.labels for r in recordings]),
                           [s for r in recordings for s in r.sources])


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog='train_gesture', description=__doc__.splitlines()[0],
        epilog=f'Example (the shipped model, from the repository root): train_gesture '
               f'{EXAMPLE_CSVS} --output {SHIPPED_MODEL}')
    parser.add_argument('csv', nargs='*', type=Path,
                        help='keypoint CSV files (class, 42 values), one per recording')
    parser.add_argument('--output', '-o', type=Path, default=Path('gesture_mlp.npz'),
                        help='model file to write (.npz; metadata .json and curves .png '
                             'beside it)')
    defaults = TrainConfig()
    parser.add_argument('--epochs', type=int, default=defaults.epochs,
                        help=f'training epochs ({defaults.epochs})')
    parser.add_argument('--batch-size', type=int, default=defaults.batch_size,
                        help=f'batch size ({defaults.batch_size})')
    parser.add_argument('--lr', type=float, default=defaults.lr,
                        help=f'Adam learning rate ({defaults.lr})')
    parser.add_argument('--seed', type=int, default=defaults.seed,
                        help='seed for initial weights, dropout, batch order, augmentation (42)')
    parser.add_argument('--augment', default=','.join(RECIPE_AUGMENTATIONS),
                        help='comma-separated augmentations among mirror, rotation, aspect, '
                             f'scale, jitter; "none" for none ({",".join(RECIPE_AUGMENTATIONS)})')
    parser.add_argument('--probability', type=float, default=defaults.augment.probability,
                        help='probability that a row is augmented in an epoch '
                             f'({defaults.augment.probability})')
    parser.add_argument('--hidden', default='20,10',
                        help="hidden layer sizes (20,10: the paper's 1,092-parameter net)")
    parser.add_argument('--features', choices=tuple(FEATURE_SIZES), default=defaults.features,
                        help="network inputs: landmarks (the 42 values, the paper's) or "
                             'distances (210 pairwise distances; features.py) (landmarks)')
    parser.add_argument('--settle-fraction', type=float, default=defaults.settle_fraction,
                        help='after --epochs, this fraction of them more with dropout off at '
                             f'--settle-lr ({defaults.settle_fraction}; 0: none)')
    parser.add_argument('--settle-lr', type=float, default=defaults.settle_lr,
                        help=f'learning rate of the settling epochs ({defaults.settle_lr})')
    parser.add_argument('--val-fraction', type=float, default=None,
                        help='train on a stratified split of the rows instead and report its '
                             'held-out part (the older single-split figure); no LORO table')
    parser.add_argument('--no-loro', action='store_true',
                        help='skip the leave-one-recording-out folds')
    parser.add_argument('--threads', type=int, default=1,
                        help='torch CPU threads; the same number gives the same model (1)')
    parser.add_argument('--no-progress', action='store_true', help='no tqdm progress bar')
    parser.add_argument('--convert', type=Path, default=None, metavar='MODEL.pt',
                        help='convert an older torch state_dict model to --output (.npz) '
                             'and stop')
    return parser


def parse_list(text: str) -> tuple[str, ...]:
    return tuple(p.strip() for p in text.split(',') if p.strip() and p.strip() != 'none')


def main(argv: list[str] | None = None) -> int:
    if argv is None:
        from rclpy.utilities import remove_ros_args
        argv = remove_ros_args(sys.argv)[1:]
    parser = build_parser()
    args = parser.parse_args(argv)
    from rov_teleop_perception.gesture_model import ModelError
    if args.convert is not None:
        from rov_teleop_perception.gesture_torch import convert_state_dict
        try:
            path = convert_state_dict(args.convert, args.output)
        except (ModelError, OSError) as exc:
            print(f'train_gesture: error: {exc}', file=sys.stderr)
            return 2
        print(f'wrote {path} and {path.with_suffix(".json")}')
        return 0
    if not args.csv:
        parser.error('give at least one keypoint CSV (or --convert)')
    try:
        hidden = tuple(int(v) for v in parse_list(args.hidden))
        config = TrainConfig(epochs=args.epochs, batch_size=args.batch_size, lr=args.lr,
                             seed=args.seed, threads=args.threads, hidden=hidden,
                             augment=config_with(parse_list(args.augment),
                                                 args.probability),
                             features=args.features, settle_fraction=args.settle_fraction,
                             settle_lr=args.settle_lr)
        reason = config.validate()
        if reason:
            raise ValueError(reason)
        if args.output.suffix != '.npz':
            raise ValueError(f'--output must end in .npz, got {args.output}')
        recordings = [load_keypoint_csvs([p]) for p in args.csv]
        merged = merge(recordings)
        print(f'{len(merged)} rows from {len(recordings)} file(s): '
              f'{int(np.sum(merged.labels == 0))} open, {int(np.sum(merged.labels == 1))} '
              f'closed; augmentation: {", ".join(config.augment.active) or "none"}')
        if args.val_fraction is not None:
            clf, metadata = train_classifier(merged, val_fraction=args.val_fraction,
                                             progress=not args.no_progress, config=config)
            curves = None
        else:
            clf, metadata, curves = train_final(recordings, config,
                                                progress=not args.no_progress,
                                                with_loro=not args.no_loro)
    except (DatasetError, ValueError) as exc:
        print(f'train_gesture: error: {exc}', file=sys.stderr)
        return 2
    for part in ('train', 'validation'):
        if part in metadata['metrics']:
            print(f'--- {part} ---')
            print(format_metrics(metadata['metrics'][part]))
    if 'per_recording' in metadata['metrics']:
        from rov_teleop_perception.loro import format_per_recording
        print('--- trained on every file, scored on each ---')
        print(format_per_recording(metadata['metrics']['per_recording']))
    path = clf.save(args.output)
    written = [str(path), str(path.with_suffix('.json'))]
    if curves is not None:
        from rov_teleop_perception.loro import plot_training
        png = path.with_suffix('.png')
        plot_training(png, curves, metadata.get('leave_one_recording_out'),
                      metadata['metrics']['per_recording'])
        written.append(str(png))
    print(f'wrote {", ".join(written)} ({metadata["train_seconds"]} s of final training; '
          f'weights sha256 {metadata["weights_sha256"][:16]})')
    return 0


if __name__ == '__main__':
    sys.exit(main())
