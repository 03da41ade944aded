# SPDX-License-Identifier: Apache-2.0
"""train_gesture: train the open/closed classifier on keypoint CSVs (one per recording).

The paper's recipe: cross-entropy on logits (Keras' sparse categorical cross-entropy),
Adam (lr 1e-3), batch 128, here with the training augmentation the leave-one-recording-out
ablation kept and a settling phase (dropout off, lr 1e-4, an eighth more epochs) that
fits the network as it runs at inference (docs/gesture.md). Before the final model it
trains once per recording with that recording left out and scores it (the
leave-one-recording-out table), then trains on every row and scores each file. Writes
the weights as .npz (no torch needed to run them), the metadata JSON beside it (recipe,
SHA-256 of every CSV, the tables) and a PNG of the training curves and the table.
Deterministic (training.py): one seed gives the same weights digest.
"""
from __future__ import annotations

import argparse
from collections.abc import Callable
from pathlib import Path
import sys
from typing import Any

import numpy as np
from rov_teleop_perception.datasets import DatasetError, KeypointDataset, load_keypoint_csvs
from rov_teleop_perception.features import FEATURE_SIZES
from rov_teleop_perception.gesture_model import ModelError

from rov_gesture_training.augment import config_with
from rov_gesture_training.loro import (
    format_per_recording,
    leave_one_recording_out,
    plot_training,
    score_each,
)
from rov_gesture_training.metrics import compute_metrics, format_metrics
from rov_gesture_training.training import (
    base_metadata,
    merge,
    parse_list,
    RECIPE_AUGMENTATIONS,
    train_classifier,
    train_model,
    TrainConfig,
)

EXAMPLE_CSVS = ' '.join(f'../shared/data/keypoints/{name}_open_close.csv'
                        for name in ('kazuhito00', 'huyg1108', 'bubupenguin'))
SHIPPED_MODEL = 'src/rov_teleop_perception/rov_teleop_perception/models/gesture_mlp.npz'


def train_final(recordings: list[KeypointDataset], config: TrainConfig,
                progress: bool = True, with_loro: bool = True,
                report: Callable[[str], None] = print) -> tuple[Any, dict[str, Any],
                                                                  dict[str, Any]]:
    """Run the leave-one-recording-out folds, then train on every row and score each file.

    Returns (classifier, metadata, curves) where curves holds the final run's loss and
    accuracy per epoch for the PNG.
    """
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


def main(argv: list[str] | None = None) -> int:
    if argv is None:
        from rov_common.entry import user_args  # rclpy: only where run as a program
        argv = user_args(sys.argv, 'train_gesture')
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.convert is not None:
        from rov_gesture_training.gesture_torch import convert_state_dict  # imports torch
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
        print('--- trained on every file, scored on each ---')
        print(format_per_recording(metadata['metrics']['per_recording']))
    path = clf.save(args.output)
    written = [str(path), str(path.with_suffix('.json'))]
    if curves is not None:
        png = path.with_suffix('.png')
        plot_training(png, curves, metadata.get('leave_one_recording_out'),
                      metadata['metrics']['per_recording'])
        written.append(str(png))
    print(f'wrote {", ".join(written)} ({metadata["train_seconds"]} s of final training; '
          f'weights sha256 {metadata["weights_sha256"][:16]})')
    return 0


if __name__ == '__main__':
    sys.exit(main())
