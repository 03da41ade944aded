# SPDX-License-Identifier: Apache-2.0
"""Leave-one-recording-out (LORO) scores, the augmentation ablation, and the PNG.

A split of one recording measures memory: its rows are frames of the same person, camera
and session as the training rows. LORO trains on every recording but one and scores the
one left out, for each in turn: the figure for hands the model never saw. The ablation
repeats LORO with each augmentation switched on alone and with each one left out of the
full set, over a few seeds, so that an augmentation is kept only where it helps.
"""
from __future__ import annotations

from dataclasses import replace
import os
from pathlib import Path
from typing import Any

import numpy as np
from rov_teleop_perception.datasets import KeypointDataset

from rov_gesture_training.augment import AUGMENTATIONS, config_with
from rov_gesture_training.metrics import compute_metrics
from rov_gesture_training.training import merge, train_model


def recording_name(data: KeypointDataset) -> str:
    """Name a recording: its file name without the _open_close.csv suffix."""
    name = Path(data.sources[0]['path']).name if data.sources else 'recording'
    for suffix in ('.csv', '_open_close'):
        name = name.removesuffix(suffix)
    return name


def score_each(clf: Any, recordings: list[KeypointDataset]) -> list[dict[str, Any]]:
    """Metrics of one classifier on each recording, with the wrong rows' indices."""
    out = []
    for rec in recordings:
        predicted = clf.predict(rec.features)
        metrics = compute_metrics(rec.labels, predicted)
        metrics['recording'] = recording_name(rec)
        metrics['wrong_rows'] = np.flatnonzero(predicted != rec.labels).tolist()
        out.append(metrics)
    return out


def leave_one_recording_out(recordings: list[KeypointDataset], config: Any,
                            progress: bool = False,
                            held_out_names: tuple[str, ...] = ()) -> dict[str, Any]:
    """Train on all recordings but one, score the left-out one, for each in turn.

    ``held_out_names``: only the folds that leave out these recordings (all if empty).
    """
    folds = []
    for i, held_out in enumerate(recordings):
        if held_out_names and recording_name(held_out) not in held_out_names:
            continue
        rest = merge([r for j, r in enumerate(recordings) if j != i])
        result = train_model(rest.features, rest.labels, config,
                             validation=(held_out.features, held_out.labels),
                             progress=progress, desc=f'LORO without {recording_name(held_out)}')
        fold = score_each(result.classifier, [held_out])[0]
        fold['train_rows'] = len(rest)
        fold['train_seconds'] = round(result.seconds, 2)
        fold['curve'] = {'epochs': result.curve_epochs,
                         'held_out_accuracy': [round(a, 5) for a in
                                               result.validation_accuracy]}
        folds.append(fold)
    accuracies = [f['accuracy'] for f in folds]
    report = {'folds': folds, 'min_accuracy': min(accuracies),
              'mean_accuracy': float(np.mean(accuracies)),
              'recipe': config.to_dict()}
    report['table'] = format_loro(report)
    return report


def over_seeds(recordings: list[KeypointDataset], config: Any, seeds: tuple[int, ...],
               progress: bool = False, held_out_names: tuple[str, ...] = ()
               ) -> dict[str, Any]:
    """Run LORO once per seed and summarise each recording left out over the seeds.

    Per recording: its accuracy and wrong rows under each seed, the min and mean, and the
    rows wrong under every seed (what no seed of the recipe gets right).
    """
    runs = [leave_one_recording_out(recordings, replace(config, seed=seed), progress,
                                    held_out_names) for seed in seeds]
    summary = []
    for k, fold in enumerate(runs[0]['folds']):
        per_seed = [run['folds'][k] for run in runs]
        always = set(per_seed[0]['wrong_rows'])
        for other in per_seed[1:]:
            always &= set(other['wrong_rows'])
        accuracies = [f['accuracy'] for f in per_seed]
        summary.append({'recording': fold['recording'], 'samples': fold['samples'],
                        'accuracy': accuracies, 'wrong': [len(f['wrong_rows'])
                                                          for f in per_seed],
                        'min_accuracy': min(accuracies),
                        'mean_accuracy': float(np.mean(accuracies)),
                        'wrong_under_every_seed': sorted(always)})
    for run in runs:
        run.pop('table')
    return {'seeds': list(seeds), 'recipe': runs[0]['recipe'], 'summary': summary,
            'runs': runs}


def format_over_seeds(result: dict[str, Any]) -> str:
    seeds = result['seeds']
    head = ''.join(f'{"seed " + str(s):>15}' for s in seeds)
    lines = ['leave-one-recording-out over seeds (accuracy on the recording left out; '
             'wrong rows in brackets):',
             f'  {"left out":<14}{"rows":>6}{head}{"min":>9}{"mean":>9}{"always wrong":>14}']
    for row in result['summary']:
        cells = ''.join(f'{f"{a:.4f} ({w})":>15}'
                        for a, w in zip(row['accuracy'], row['wrong'], strict=True))
        lines.append(f'  {row["recording"]:<14}{row["samples"]:>6}{cells}'
                     f'{row["min_accuracy"]:>9.4f}{row["mean_accuracy"]:>9.4f}'
                     f'{len(row["wrong_under_every_seed"]):>14}')
    return '\n'.join(lines)


def format_loro(report: dict[str, Any]) -> str:
    lines = ['leave-one-recording-out (train on the others, score the one left out):',
             f'  {"left out":<14}{"rows":>6}{"accuracy":>10}{"open rec":>10}'
             f'{"closed rec":>12}{"wrong":>7}']
    for f in report['folds']:
        lines.append(f'  {f["recording"]:<14}{f["samples"]:>6}{f["accuracy"]:>10.4f}'
                     f'{f["per_class"]["open"]["recall"]:>10.4f}'
                     f'{f["per_class"]["closed"]["recall"]:>12.4f}'
                     f'{len(f["wrong_rows"]):>7}')
    lines.append(f'  {"min / mean":<20}{report["min_accuracy"]:>10.4f} / '
                 f'{report["mean_accuracy"]:.4f}')
    return '\n'.join(lines)


def format_per_recording(scores: list[dict[str, Any]]) -> str:
    lines = [f'  {"recording":<14}{"rows":>6}{"accuracy":>10}{"wrong":>7}']
    for s in scores:
        lines.append(f'  {s["recording"]:<14}{s["samples"]:>6}{s["accuracy"]:>10.4f}'
                     f'{len(s["wrong_rows"]):>7}')
    return '\n'.join(lines)


def ablation_configs(base: Any) -> dict[str, Any]:
    """none, each augmentation alone, all, and all but each one."""
    configs = {'none': replace(base, augment=config_with(()))}
    for name in AUGMENTATIONS:
        configs[f'+{name}'] = replace(base, augment=config_with((name,)))
    configs['all'] = replace(base, augment=config_with(AUGMENTATIONS))
    for name in AUGMENTATIONS:
        rest = tuple(n for n in AUGMENTATIONS if n != name)
        configs[f'all -{name}'] = replace(base, augment=config_with(rest))
    return configs


def ablation(recordings: list[KeypointDataset], base: Any, seeds: tuple[int, ...] = (1, 2),
             configs: dict[str, Any] | None = None, progress: bool = False
             ) -> dict[str, Any]:
    """LORO for each configuration and seed; per config the mean over seeds per fold."""
    configs = configs or ablation_configs(base)
    rows = {}
    for label, config in configs.items():
        per_seed = [leave_one_recording_out(recordings, replace(config, seed=s), progress)
                    for s in seeds]
        names = [f['recording'] for f in per_seed[0]['folds']]
        acc = np.array([[f['accuracy'] for f in r['folds']] for r in per_seed])
        rows[label] = {'augmentations': list(config.augment.active),
                       'accuracy': dict(zip(names, acc.mean(axis=0).round(5).tolist(),
                                            strict=True)),
                       'min': float(acc.min(axis=1).mean()),
                       'mean': float(acc.mean()),
                       'per_seed': acc.round(5).tolist()}
    return {'seeds': list(seeds), 'epochs': base.epochs, 'rows': rows}


def format_ablation(result: dict[str, Any]) -> str:
    rows = result['rows']
    names = list(next(iter(rows.values()))['accuracy'])
    head = ''.join(f'{n:>13}' for n in names)
    lines = [f'augmentation ablation, LORO accuracy, mean of seeds {result["seeds"]}, '
             f'{result["epochs"]} epochs:',
             f'  {"augmentation":<18}{head}{"min":>9}{"mean":>9}']
    for label, row in rows.items():
        cells = ''.join(f'{row["accuracy"][n]:>13.4f}' for n in names)
        lines.append(f'  {label:<18}{cells}{row["min"]:>9.4f}{row["mean"]:>9.4f}')
    return '\n'.join(lines)


def plot_training(png: Path, curves: dict[str, Any], loro: dict[str, Any] | None,
                  per_recording: list[dict[str, Any]]) -> Path:
    """Training loss and accuracy curves beside the LORO and per-recording table."""
    os.environ.setdefault('MPLBACKEND', 'Agg')
    import matplotlib
    matplotlib.use('Agg')
    from matplotlib import pyplot as plt

    fig, (ax_loss, ax_loro, ax_table) = plt.subplots(
        1, 3, figsize=(16, 4.5), gridspec_kw={'width_ratios': [1.2, 1.2, 1]})
    ax_loss.plot(curves['epochs'], curves['loss'], color='tab:blue', lw=1)
    ax_loss.set_xlabel('epoch')
    ax_loss.set_ylabel('training loss (cross-entropy)', color='tab:blue')
    ax_loss.set_yscale('log')
    ax_acc = ax_loss.twinx()
    ax_acc.plot(curves['curve_epochs'], curves['train_accuracy'], color='tab:green', lw=1)
    ax_acc.set_ylabel('accuracy on the training rows', color='tab:green')
    ax_acc.set_ylim(0.9, 1.0)
    ax_loss.set_title('final model, every row')
    for fold in (loro or {}).get('folds', []):
        curve = fold.get('curve') or {}
        if curve.get('held_out_accuracy'):
            ax_loro.plot(curve['epochs'], curve['held_out_accuracy'], lw=1,
                         label=fold['recording'])
    ax_loro.set_xlabel('epoch')
    ax_loro.set_ylabel('accuracy on the recording left out')
    ax_loro.set_ylim(0.9, 1.0)
    ax_loro.axhline(0.99, color='grey', lw=0.8, ls='--')
    ax_loro.set_title('leave-one-recording-out folds')
    if loro:
        ax_loro.legend(loc='lower right', fontsize=8)
    ax_table.axis('off')
    cells = []
    by_name = {s['recording']: s for s in per_recording}
    folds = {f['recording']: f for f in (loro or {}).get('folds', [])}
    for name in by_name:
        fold = folds.get(name)
        cells.append([name, str(by_name[name]['samples']),
                      f'{fold["accuracy"]:.4f}' if fold else '-',
                      f'{by_name[name]["accuracy"]:.4f}'])
    table = ax_table.table(cellText=cells, loc='center',
                           colLabels=['recording', 'rows', 'left out (LORO)',
                                      'trained on all'])
    table.scale(1.0, 1.6)
    ax_table.set_title('accuracy per recording')
    fig.tight_layout()
    fig.savefig(png, dpi=90)
    plt.close(fig)
    return png
