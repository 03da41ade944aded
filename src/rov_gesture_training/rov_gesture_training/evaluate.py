# SPDX-License-Identifier: Apache-2.0
"""evaluate_gesture: score a gesture model file on keypoint CSVs, or the recipe by LORO.

Prints accuracy, per-class precision and recall and the confusion matrix (rows = true
class, columns = predicted), or the same as JSON with ``--json``. ``--split validation``
scores only the held-out rows of a model trained on a split (train_gesture
--val-fraction), recomputed from the seed and fraction in its metadata.

``--loro`` scores the training recipe instead of a model file: for each CSV (one per
recording) it trains on all the others and scores the one left out, then trains on all of
them and scores each; it prints the table and writes it as JSON (``--json-out``). With
several ``--seeds`` it runs the folds once per seed and reports each seed, the min and the
mean, and the rows wrong under every seed; ``--held-out NAME`` runs only the folds that
leave out the recordings named.
``--ablation`` repeats that with each augmentation alone and each one left out.
These two train (torch); scoring a model file needs numpy only.
"""
from __future__ import annotations

import argparse
from dataclasses import replace
import json
from pathlib import Path
import sys

from rov_teleop_perception.datasets import (
    DatasetError,
    KeypointDataset,
    load_keypoint_csvs,
    stratified_split,
)
from rov_teleop_perception.gesture_model import GestureClassifier, ModelError

from rov_gesture_training.augment import config_with
from rov_gesture_training.loro import (
    ablation,
    format_ablation,
    format_loro,
    format_over_seeds,
    format_per_recording,
    leave_one_recording_out,
    over_seeds,
    recording_name,
    score_each,
)
from rov_gesture_training.metrics import compute_metrics, format_metrics
from rov_gesture_training.training import merge, parse_list, train_model, TrainConfig


def select_split(data: KeypointDataset, split: str, seed: int,
                 val_fraction: float) -> KeypointDataset:
    if split == 'all':
        return data
    train_idx, val_idx = stratified_split(data.labels, val_fraction, seed)
    return data.subset(val_idx if split == 'validation' else train_idx)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog='evaluate_gesture', description=__doc__.splitlines()[0],
        epilog='Examples, from the repository root: evaluate_gesture '
               '../shared/data/keypoints/huyg1108_open_close.csv; evaluate_gesture --loro '
               '../shared/data/keypoints/{kazuhito00,huyg1108,bubupenguin}_open_close.csv')
    parser.add_argument('csv', nargs='+', type=Path,
                        help='keypoint CSV files (class, 42 values), concatenated in order; '
                             'one per recording for --loro and --ablation')
    parser.add_argument('--model', type=Path, default=None,
                        help='model file (.npz; default: the shipped model)')
    parser.add_argument('--split', choices=('all', 'validation', 'train'), default='all',
                        help='rows to score: all, or one side of the stratified split')
    parser.add_argument('--seed', type=int, default=None,
                        help='split seed (default: the one in the model metadata)')
    parser.add_argument('--val-fraction', type=float, default=None,
                        help='validation fraction (default: the one in the model metadata)')
    parser.add_argument('--json', action='store_true', help='print the metrics as JSON')
    parser.add_argument('--loro', action='store_true',
                        help='leave-one-recording-out scores of the training recipe')
    parser.add_argument('--ablation', action='store_true',
                        help='LORO for each augmentation alone and each one left out')
    parser.add_argument('--epochs', type=int, default=None,
                        help='training epochs for --loro (recipe: 400) / --ablation (200)')
    parser.add_argument('--seeds', default=None,
                        help='comma-separated seeds: --ablation averages them (1,2); --loro '
                             'runs once per seed and reports each, their min and mean and '
                             'the rows wrong under every seed (42)')
    parser.add_argument('--held-out', default=None, metavar='NAMES',
                        help='--loro: only the folds leaving out these recordings (comma-'
                             'separated names, e.g. kazuhito00), no model on every row')
    parser.add_argument('--augment', default=None,
                        help="augmentations for --loro (default: the recipe's)")
    parser.add_argument('--probability', type=float, default=None,
                        help="--loro: probability that a row is augmented (the recipe's 0.5)")
    parser.add_argument('--hidden', default='20,10', help='hidden layers for --loro (20,10)')
    parser.add_argument('--features', choices=('landmarks', 'distances'), default='landmarks',
                        help='network inputs for --loro / --ablation (landmarks)')
    parser.add_argument('--settle-fraction', type=float, default=None,
                        help="settling epochs as a fraction of --epochs (the recipe's 0.125)")
    parser.add_argument('--json-out', type=Path, default=None,
                        help='JSON file for --loro / --ablation (gesture_loro.json; '
                             'gesture_loro_seeds.json with several seeds or --held-out; '
                             'gesture_ablation.json)')
    parser.add_argument('--no-progress', action='store_true', help='no tqdm progress bars')
    return parser


def run_loro(args: argparse.Namespace) -> int:
    """--loro and --ablation: train per fold, print the table, write the JSON."""
    recordings = [load_keypoint_csvs([p]) for p in args.csv]
    if len(recordings) < 2:
        raise ValueError('--loro and --ablation need two or more CSV files (recordings)')
    seeds = tuple(int(s) for s in parse_list(args.seeds or ('1,2' if args.ablation
                                                              else '42')))
    if not seeds:
        raise ValueError('--seeds needs at least one seed')
    held_out = parse_list(args.held_out or '')
    if held_out and args.ablation:
        raise ValueError('--held-out goes with --loro, not --ablation')
    names = [recording_name(r) for r in recordings]
    unknown = [n for n in held_out if n not in names]
    if unknown:
        raise ValueError(f'--held-out {",".join(unknown)}: not among the recordings given '
                         f'({", ".join(names)})')
    config = TrainConfig(seed=seeds[0], hidden=tuple(int(v) for v in parse_list(args.hidden)),
                         features=args.features)
    if args.settle_fraction is not None:
        config = replace(config, settle_fraction=args.settle_fraction)
    if args.augment is not None or args.probability is not None:
        active = (parse_list(args.augment) if args.augment is not None
                  else config.augment.active)
        probability = (args.probability if args.probability is not None
                       else config.augment.probability)
        config = replace(config, augment=config_with(active, probability))
    progress = not args.no_progress
    if args.ablation:
        config = replace(config, epochs=args.epochs or 200)
        reason = config.validate()
        if reason:
            raise ValueError(reason)
        result = ablation(recordings, config, seeds, progress=progress)
        print(format_ablation(result))
        out = args.json_out or Path('gesture_ablation.json')
    elif len(seeds) > 1 or held_out:
        config = replace(config, epochs=args.epochs or config.epochs)
        reason = config.validate()
        if reason:
            raise ValueError(reason)
        result = over_seeds(recordings, config, seeds, progress, held_out)
        print(format_over_seeds(result))
        out = args.json_out or Path('gesture_loro_seeds.json')
    else:
        config = replace(config, epochs=args.epochs or config.epochs)
        reason = config.validate()
        if reason:
            raise ValueError(reason)
        result = leave_one_recording_out(recordings, config, progress=progress)
        print(format_loro(result))
        merged = merge(recordings)
        every = train_model(merged.features, merged.labels, config, progress=progress,
                            desc='all recordings').classifier
        result['trained_on_all'] = score_each(every, recordings)
        print('trained on every recording, scored on each:')
        print(format_per_recording(result['trained_on_all']))
        result.pop('table')
        out = args.json_out or Path('gesture_loro.json')
    result['csv'] = [s for r in recordings for s in r.sources]
    out.write_text(json.dumps(result, indent=1) + '\n', encoding='utf-8')
    print(f'wrote {out}')
    return 0


def main(argv: list[str] | None = None) -> int:
    if argv is None:
        from rov_common.entry import user_args  # rclpy: only where run as a program
        argv = user_args(sys.argv, 'evaluate_gesture')
    args = build_parser().parse_args(argv)
    if args.loro or args.ablation:
        try:
            return run_loro(args)
        except (DatasetError, ValueError, OSError) as exc:
            print(f'evaluate_gesture: error: {exc}', file=sys.stderr)
            return 2
    try:
        clf = GestureClassifier.load(args.model)
        data = load_keypoint_csvs(args.csv)
    except (FileNotFoundError, DatasetError, ModelError) as exc:
        print(f'evaluate_gesture: error: {exc}', file=sys.stderr)
        return 2
    split_meta = clf.metadata.get('split', {})
    seed = args.seed if args.seed is not None else split_meta.get('seed')
    fraction = (args.val_fraction if args.val_fraction is not None
                else split_meta.get('val_fraction'))
    if args.split != 'all':
        if seed is None or fraction is None:
            print('evaluate_gesture: error: the model was trained on every row (no split); '
                  'give --seed and --val-fraction, or score other recordings', file=sys.stderr)
            return 2
        trained_on = [s.get('sha256') for s in clf.metadata.get('data', [])]
        given = [s['sha256'] for s in data.sources]
        if trained_on and given != trained_on:
            print('evaluate_gesture: warning: these CSV files differ from the ones the '
                  'model was trained on, so the split is not its held-out set',
                  file=sys.stderr)
    data = select_split(data, args.split, seed, fraction) if args.split != 'all' else data
    metrics = compute_metrics(data.labels, clf.predict(data.features))
    metrics.update({'model': str(clf.path), 'split': args.split, 'seed': seed,
                    'val_fraction': fraction, 'csv': [str(p) for p in args.csv]})
    if args.json:
        print(json.dumps(metrics, indent=2))
    else:
        print(f'model: {clf.path}\nsplit: {args.split}'
              + (f' (seed {seed}, val_fraction {fraction})' if args.split != 'all' else ''))
        print(format_metrics(metrics))
    return 0


if __name__ == '__main__':
    sys.exit(main())
