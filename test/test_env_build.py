# SPDX-License-Identifier: Apache-2.0
"""tools/env.sh: colcon runs only when what the install is made from changed.

A tiny workspace beside a copy of env.sh and the requirement files, on the environment
this test runs in: the first run builds, an unchanged one does not, a changed or added
source file builds again, and a failed build never leaves the install looking up to date.
"""
import hashlib
import os
from pathlib import Path
import shutil
import subprocess
import sys

import pytest

pytestmark = [pytest.mark.e2e, pytest.mark.timeout(300)]

REPO = Path(__file__).resolve().parents[1]
REQUIREMENTS = ('requirements.txt', 'constraints.txt', 'requirements-nodeps.txt')

SETUP_PY = '''from setuptools import setup

setup(
    name='tinypkg',
    version='0.0.1',
    packages=['tinypkg'],
    data_files=[('share/ament_index/resource_index/packages', ['resource/tinypkg']),
                ('share/tinypkg', ['package.xml'])],
    install_requires=['setuptools'],
    zip_safe=False,
)
'''

PACKAGE_XML = '''<?xml version="1.0"?>
<package format="3">
  <name>tinypkg</name>
  <version>0.0.1</version>
  <description>env.sh test package</description>
  <maintainer email="rov-teleop@example.com">ROV Teleop Team</maintainer>
  <license>Apache-2.0</license>
  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
'''


@pytest.fixture
def workspace(tmp_path: Path) -> Path:
    venv = Path(sys.prefix)
    want = hashlib.sha256(b''.join((REPO / name).read_bytes() for name in REQUIREMENTS))
    stamp = venv / '.rov_stamp'
    # env.sh would install into a venv made from other requirement files: never here.
    if not stamp.is_file() or stamp.read_text().strip() != want.hexdigest():
        pytest.skip(f'{venv} was not made by tools/env.sh from these requirement files')
    (tmp_path / 'tools').mkdir()
    shutil.copy(REPO / 'tools' / 'env.sh', tmp_path / 'tools' / 'env.sh')
    for name in REQUIREMENTS:
        shutil.copy(REPO / name, tmp_path / name)
    pkg = tmp_path / 'src' / 'tinypkg'
    (pkg / 'tinypkg').mkdir(parents=True)
    (pkg / 'resource').mkdir()
    (pkg / 'resource' / 'tinypkg').write_text('')
    (pkg / 'package.xml').write_text(PACKAGE_XML)
    (pkg / 'setup.py').write_text(SETUP_PY)
    (pkg / 'setup.cfg').write_text('[install]\ninstall_scripts=$base/lib/tinypkg\n')
    (pkg / 'tinypkg' / '__init__.py').write_text('VALUE = 1\n')
    return tmp_path


def source_env(ws: Path, probe: str = 'import tinypkg; print(tinypkg.VALUE)'):
    """Source env.sh in a fresh bash, then run probe in the environment it made."""
    env = {k: v for k, v in os.environ.items()
           if k not in ('AMENT_PREFIX_PATH', 'COLCON_PREFIX_PATH', 'PYTHONPATH')}
    env.update(ROV_VENV=sys.prefix, ROV_REBUILD='0')
    script = f'. tools/env.sh || exit 3; python -c "{probe}"'
    return subprocess.run(['bash', '-c', script], cwd=ws, env=env, capture_output=True,
                          text=True, timeout=240)


def built(run: subprocess.CompletedProcess) -> bool:
    assert run.returncode == 0, run.stdout + run.stderr
    if 'building the workspace with colcon' in run.stdout:
        assert 'built 1 packages' in run.stdout, run.stdout
        return True
    assert 'build in' in run.stdout and 'is up to date' in run.stdout, run.stdout
    return False


def test_builds_first_then_only_after_a_change(workspace):
    first = source_env(workspace)
    assert built(first) and first.stdout.rstrip().endswith('1')
    again = source_env(workspace)
    assert not built(again) and again.stdout.rstrip().endswith('1')

    code = workspace / 'src' / 'tinypkg' / 'tinypkg'
    (code / '__init__.py').write_text('VALUE = 2\n')
    changed = source_env(workspace)
    assert built(changed) and changed.stdout.rstrip().endswith('2')

    (code / 'extra.py').write_text('WORD = "added"\n')
    added = source_env(workspace, 'import tinypkg.extra; print(tinypkg.extra.WORD)')
    assert built(added) and added.stdout.rstrip().endswith('added')
    # Caches beside the sources are not sources.
    (code / '__pycache__').mkdir(exist_ok=True)
    (code / '__pycache__' / 'junk.cpython-311.pyc').write_bytes(b'junk')
    assert not built(source_env(workspace))


def test_a_failed_build_is_never_up_to_date(workspace):
    assert built(source_env(workspace))
    setup_py = workspace / 'src' / 'tinypkg' / 'setup.py'
    setup_py.write_text('this is not python\n')
    broken = source_env(workspace)
    assert broken.returncode == 3 and 'colcon build failed' in broken.stderr
    assert not (workspace / 'install' / '.rov_build_stamp').exists()
    # The sources are back to what the last good build was made from; the install
    # may hold a half-done build since, so it is built again.
    setup_py.write_text(SETUP_PY)
    assert built(source_env(workspace))
    assert not built(source_env(workspace))
