# SPDX-License-Identifier: Apache-2.0
"""Where the test suite's wall time goes: each test's span and CPU, per xdist worker.

As a pytest plugin it writes one JSON line per test (node id, start and end wall time,
the test process's CPU and its reaped children's) to a file per worker; run as a
script it reads them back and prints, per worker, its span and busy time and the files
that took longest, then the files with the most wall time and the least CPU (the ones
that wait on real time):

    PYTHONPATH=benchmarks:$PYTHONPATH SUITE_TIMELINE=out/timeline ./test.sh -p suite_timeline
    python benchmarks/suite_timeline.py out/timeline

(`. tools/env.sh` first sets PYTHONPATH to the workspace; keep it.) The CPU of processes
a test starts in sessions of their own and does not reap itself (the chain's nodes) is
not counted: read the CPU figures as a lower bound.
"""
from __future__ import annotations

import argparse
from collections import Counter
import json
import os
from pathlib import Path
import time

import pytest

OUT_VARIABLE = 'SUITE_TIMELINE'


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_protocol(item, nextitem):
    out = os.environ.get(OUT_VARIABLE)
    start, before = time.time(), os.times()
    yield
    if not out:
        return
    after = os.times()
    Path(out).mkdir(parents=True, exist_ok=True)
    worker = os.environ.get('PYTEST_XDIST_WORKER', 'main')
    with open(Path(out) / f'{worker}.jsonl', 'a') as log:
        log.write(json.dumps({
            'id': item.nodeid, 't0': start, 't1': time.time(),
            'cpu': after.user - before.user + after.system - before.system,
            'children_cpu': (after.children_user - before.children_user
                             + after.children_system - before.children_system)}) + '\n')


def report(folder: Path, longest: float, top: int) -> None:
    """Print the timeline written into folder."""
    records = []
    for path in sorted(folder.glob('*.jsonl')):
        for line in path.read_text().splitlines():
            records.append({**json.loads(line), 'worker': path.stem})
    if not records:
        raise SystemExit(f'no timeline in {folder}')
    origin = min(r['t0'] for r in records)
    end = max(r['t1'] for r in records)
    print(f'{len(records)} tests over {end - origin:.0f} s')
    wall: Counter = Counter()
    cpu: Counter = Counter()
    for worker in sorted({r['worker'] for r in records}):
        mine = sorted((r for r in records if r['worker'] == worker), key=lambda r: r['t0'])
        busy = sum(r['t1'] - r['t0'] for r in mine)
        print(f'{worker}: {len(mine)} tests, {mine[0]["t0"] - origin:.0f}-'
              f'{mine[-1]["t1"] - origin:.0f} s, busy {busy:.0f} s')
        spans: dict[str, list[float]] = {}
        for r in mine:
            name = r['id'].split('::', 1)[0]
            span = spans.setdefault(name, [r['t0'], r['t1'], 0.0])
            span[1] = r['t1']
            span[2] += r['cpu'] + r['children_cpu']
            wall[name] += r['t1'] - r['t0']
            cpu[name] += r['cpu'] + r['children_cpu']
        for name, (first, last, used) in spans.items():
            if last - first >= longest:
                print(f'  {first - origin:5.0f}-{last - origin:5.0f} s  {last - first:5.0f} s '
                      f'wall {used:5.1f} s CPU  {name}')
    print(f'\nfiles by wall time (top {top}): wall s, CPU s, CPU share')
    for name, seconds in wall.most_common(top):
        print(f'{seconds:7.1f} {cpu[name]:7.1f} {cpu[name] / max(seconds, 1e-9):5.0%}  {name}')


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('folder', type=Path, help='the folder SUITE_TIMELINE named')
    parser.add_argument('--longest', type=float, default=10.0,
                        help="list a worker's files that span at least this many s")
    parser.add_argument('--top', type=int, default=20, help='files in the wall-time list')
    opts = parser.parse_args()
    report(opts.folder, opts.longest, opts.top)


if __name__ == '__main__':
    main()
