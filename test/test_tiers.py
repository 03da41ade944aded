# SPDX-License-Identifier: Apache-2.0
"""Test tiers: every module states its tier, and the unit tier refuses ROS.

The root conftest.py fails the collection of a test module that states no tier
(`pytestmark = pytest.mark.unit`, or node, e2e, chain); a test's own tier mark wins over
its module's, and it is then in that tier only. A unit-tier test runs with rclpy
initialisation and workspace executables refused. These tests prove each rule on
synthetic test files, and check the tiers of the suite's own tests in this very run.
"""
from pathlib import Path
import shutil
import subprocess
import sys

import pytest

pytestmark = [pytest.mark.e2e, pytest.mark.timeout(120)]

REPO = Path(__file__).resolve().parents[1]

HELPER = '''
import rclpy


def bring_up_ros():
    rclpy.init()
    rclpy.shutdown()
'''

# A unit module whose tests use ROS anyway, and one test that says it is a node test.
TESTS = '''
import subprocess

import pytest
import rclpy

from hidden_ros import bring_up_ros
from rov_common.processes import executable

pytestmark = pytest.mark.unit


def test_plain_arithmetic():
    assert 1 + 1 == 2


def test_uses_rclpy_directly():
    rclpy.init()
    rclpy.shutdown()


def test_uses_the_rclpy_init_fixture(rclpy_init):
    pass


def test_starts_a_workspace_executable():
    subprocess.run([executable('rov_sim', 'sim_server'), '--help'], check=True)


def test_hides_ros_in_another_module():
    bring_up_ros()


@pytest.mark.node
def test_says_node(rclpy_init):
    pass
'''


def run_pytest(folder: Path, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, '-m', 'pytest', '-p', 'no:cacheprovider',
                           '-o', 'addopts=', '--rootdir', str(folder), *args],
                          cwd=folder, capture_output=True, text=True, timeout=100)


def listed(done: subprocess.CompletedProcess) -> set[str]:
    return {line.split('::')[1] for line in done.stdout.splitlines() if '::' in line}


@pytest.fixture
def synthetic_suite(tmp_path: Path) -> Path:
    shutil.copy(REPO / 'conftest.py', tmp_path / 'conftest.py')
    (tmp_path / 'pytest.ini').write_text(
        (REPO / 'pytest.ini').read_text().replace('testpaths = test src', 'testpaths = .'))
    (tmp_path / 'hidden_ros.py').write_text(HELPER)
    (tmp_path / 'test_synthetic.py').write_text(TESTS)
    return tmp_path


def test_a_module_that_states_no_tier_fails_its_collection(synthetic_suite):
    (synthetic_suite / 'test_unsaid.py').write_text(
        'import rclpy\n\n\ndef test_something():\n    assert rclpy\n')
    # A test's own mark does not make up for the module's silence (one collection for
    # both modules: each is named).
    (synthetic_suite / 'test_unsaid_but_marked.py').write_text(
        'import pytest\n\n\n@pytest.mark.node\ndef test_something():\n    pass\n')
    done = run_pytest(synthetic_suite, '--collect-only', '-q')
    assert done.returncode != 0, done.stdout + done.stderr
    assert 'test_unsaid.py states no test tier: put `pytestmark = pytest.mark.unit`' in \
        done.stdout, done.stdout
    assert 'test_unsaid_but_marked.py states no test tier' in done.stdout, done.stdout
    assert 'test_synthetic.py states no test tier' not in done.stdout, done.stdout


def test_a_tests_own_mark_wins_and_it_is_in_that_tier_only(synthetic_suite):
    unit = run_pytest(synthetic_suite, '--collect-only', '-q', '-m', 'unit')
    assert unit.returncode == 0, unit.stdout + unit.stderr
    assert listed(unit) == {'test_plain_arithmetic', 'test_uses_rclpy_directly',
                            'test_uses_the_rclpy_init_fixture',
                            'test_starts_a_workspace_executable',
                            'test_hides_ros_in_another_module'}
    node = run_pytest(synthetic_suite, '--collect-only', '-q', '-m', 'node')
    assert listed(node) == {'test_says_node'}, node.stdout


def test_a_unit_test_that_starts_ros_fails_with_a_clear_message(synthetic_suite):
    done = run_pytest(synthetic_suite, '-q', '-m', 'unit', '-rfE')
    assert done.returncode == 1, done.stdout + done.stderr
    # The fixture's rclpy.init() is refused in its setup: an error rather than a failure.
    assert '3 failed, 1 passed, 1 deselected, 1 error' in done.stdout, done.stdout
    for name in ('test_uses_rclpy_directly', 'test_starts_a_workspace_executable',
                 'test_hides_ros_in_another_module'):
        assert f'FAILED test_synthetic.py::{name}' in done.stdout
    assert 'ERROR test_synthetic.py::test_uses_the_rclpy_init_fixture' in done.stdout
    assert 'rclpy initialised by a test of the unit tier: mark it node' in done.stdout
    assert 'a test of the unit tier started' in done.stdout and 'mark it e2e' in done.stdout
    # The node test the module holds runs rclpy as it says.
    node = run_pytest(synthetic_suite, '-q', '-m', 'node')
    assert node.returncode == 0 and '1 passed' in node.stdout, node.stdout + node.stderr


def test_every_test_of_this_run_has_one_tier(request):
    # Over the tests this run selected (all of them under ./test.sh): exactly one tier
    # each, and no unit test asks for an rclpy or process fixture.
    tiers = ('unit', 'node', 'e2e', 'chain')
    for item in request.session.items:
        marks = {m.name for m in item.iter_markers()} & set(tiers)
        assert marks == {item.rov_tier}, f'{item.nodeid} has tiers {marks}'
        if item.rov_tier == 'unit':
            used = set(item.fixturenames) & {'rclpy_init', 'spin', 'ros_process'}
            assert not used, f'{item.nodeid} is unit but uses {used}'
