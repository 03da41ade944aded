# SPDX-License-Identifier: Apache-2.0
"""Parallel runs: each pytest-xdist worker is a ROS graph of its own; narrowed runs stay serial.

./test.sh runs the suite with `-n auto --dist loadfile`; the root conftest.py gives the
whole suite its workers, leases a ROS domain per worker, and keeps the runs that must not
overlap (whole chain, tether) in one unit of work each. Most tests here run a synthetic
suite with the root conftest.py in a subprocess and look at what its workers saw.
"""
import json
import os
from pathlib import Path
import shutil
import subprocess
import sys

import pytest

pytestmark = [pytest.mark.e2e, pytest.mark.timeout(180)]

REPO = Path(__file__).resolve().parents[1]

TESTS = '''
import json
import os
from pathlib import Path

import pytest

pytestmark = pytest.mark.unit


def record(name):
    out = Path(__file__).parent / 'seen'
    out.mkdir(exist_ok=True)
    (out / f'{name}.json').write_text(json.dumps({
        'worker': os.environ.get('PYTEST_XDIST_WORKER'),
        'domain': os.environ.get('ROS_DOMAIN_ID')}))


def test_a():
    record(__name__ + 'a')


def test_b():
    record(__name__ + 'b')
'''


@pytest.fixture
def synthetic_suite(tmp_path: Path) -> Path:
    shutil.copy(REPO / 'conftest.py', tmp_path / 'conftest.py')
    (tmp_path / 'pytest.ini').write_text(
        (REPO / 'pytest.ini').read_text().replace('testpaths = test src', 'testpaths = .'))
    for name in ('one', 'two'):  # a file is a unit of work: two, for two workers
        (tmp_path / f'test_{name}.py').write_text(TESTS)
    return tmp_path


def run_pytest(folder: Path, *args: str, workers: str | None = None
               ) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items()
           if not k.startswith('PYTEST_') and k != 'ROV_TEST_WORKERS'}
    if workers is not None:
        env['ROV_TEST_WORKERS'] = workers
    return subprocess.run([sys.executable, '-m', 'pytest', '-p', 'no:cacheprovider',
                           '--rootdir', str(folder), '-n', 'auto', '--dist', 'loadfile',
                           *args], cwd=folder, capture_output=True, text=True, timeout=150,
                          env=env)


def seen(folder: Path) -> dict[str, dict]:
    return {p.stem: json.loads(p.read_text()) for p in (folder / 'seen').glob('*.json')}


def test_each_worker_leases_a_domain_of_its_own(synthetic_suite):
    # Even where the caller set one domain for the run: two workers in one domain would
    # see each other's nodes.
    done = run_pytest(synthetic_suite, '-q', workers='2')
    assert done.returncode == 0, done.stdout + done.stderr
    by_worker = {}
    for record in seen(synthetic_suite).values():
        by_worker.setdefault(record['worker'], set()).add(record['domain'])
    assert set(by_worker) == {'gw0', 'gw1'}, by_worker
    domains = [d for ds in by_worker.values() for d in ds]
    assert all(len(ds) == 1 for ds in by_worker.values()), by_worker
    assert len(set(domains)) == 2 and '0' not in domains, by_worker


def test_a_narrowed_run_stays_in_one_process(synthetic_suite):
    done = run_pytest(synthetic_suite, '-q', '-m', 'unit or node')
    assert done.returncode == 0, done.stdout + done.stderr
    assert {r['worker'] for r in seen(synthetic_suite).values()} == {None}
    assert '4 passed' in done.stdout, done.stdout


def test_the_unit_tier_runs_on_two_workers(synthetic_suite):
    # ROS-free, so it parallelises: ./test.sh -m unit within its 30 s (README, "Tests").
    done = run_pytest(synthetic_suite, '-q', '-m', 'unit')
    assert done.returncode == 0, done.stdout + done.stderr
    assert {r['worker'] for r in seen(synthetic_suite).values()} == {'gw0', 'gw1'}
    assert '4 passed' in done.stdout, done.stdout


def test_every_whole_chain_test_runs_in_the_chain_group(request):
    # The groups are named by file (the controller sees node ids only): a chain-tier test
    # in a file the group does not list would run beside the other whole-chain runs.
    conftest = request.config.pluginmanager.get_plugin(str(REPO / 'conftest.py'))
    for item in request.session.items:
        if getattr(item, 'rov_tier', None) == 'chain':
            assert conftest.serial_group(item.nodeid) in conftest.CHAIN_GROUPS, item.nodeid


ALONE = '''
import json
import time
from pathlib import Path

import pytest

pytestmark = pytest.mark.chain


@pytest.fixture(scope='module')
def runs(alone):
    with alone():
        start = time.time()
        time.sleep(2.0)
        end = time.time()
    out = Path(__file__).parent / 'seen'
    out.mkdir(exist_ok=True)
    (out / 'alone.json').write_text(json.dumps([start, end]))


def test_reads_the_runs(runs):
    pass
'''

TIMED = '''
import json
import os
import time
from pathlib import Path

import pytest

pytestmark = pytest.mark.{tier}


@pytest.mark.parametrize('n', range({count}))
def test_timed(n, request):
    start = time.time()
    time.sleep({seconds})
    out = Path(__file__).parent / 'seen'
    out.mkdir(exist_ok=True)
    (out / f'{{Path(__file__).stem}}_{{n}}.json').write_text(json.dumps(
        [start, time.time(), os.environ.get('PYTEST_XDIST_WORKER'),
         getattr(request.node, 'rov_beside_alone', False)]))
'''


def test_a_run_alone_has_no_heavy_test_and_one_light_worker_beside_it(tmp_path):
    # The golden jobs' barrier (root conftest.py, `alone`): while the run goes on, an e2e
    # test on another worker waits, and of the light tests one runs at a time.
    shutil.copy(REPO / 'conftest.py', tmp_path / 'conftest.py')
    (tmp_path / 'pytest.ini').write_text(
        (REPO / 'pytest.ini').read_text().replace('testpaths = test src', 'testpaths = .'))
    (tmp_path / 'test_alone.py').write_text(ALONE)
    (tmp_path / 'test_heavy.py').write_text(TIMED.format(tier='e2e', count=6, seconds=0.3))
    for name in ('one', 'two'):
        (tmp_path / f'test_light_{name}.py').write_text(
            TIMED.format(tier='unit', count=12, seconds=0.2))
    done = run_pytest(tmp_path, '-q', workers='3')
    assert done.returncode == 0, done.stdout + done.stderr
    records = {p.stem: json.loads(p.read_text()) for p in (tmp_path / 'seen').glob('*.json')}
    start, end = records.pop('alone')
    assert len(records) == 30, sorted(records)

    def during(record) -> bool:
        return record[0] < end and record[1] > start
    heavy = [r for name, r in records.items() if name.startswith('test_heavy')]
    # Not beside the run, and not before it either: they wait until it is done.
    assert not any(during(r) for r in heavy), (start, end, heavy)
    assert all(r[0] >= end for r in heavy), (start, end, heavy)
    # Light tests that found the run going on ran beside it one after another, never two
    # at once. (Those already through the barrier when the run began go on: on a loaded
    # machine their bodies may start well after it, so each test says which it was.)
    light = sorted(r for name, r in records.items() if name.startswith('test_light') and r[3])
    assert light, (start, end, records)
    assert all(a[1] <= b[0] + 0.01 for a, b in zip(light, light[1:])), (start, end, light)
