# SPDX-License-Identifier: Apache-2.0
"""tools/warm_bytecode.py: the bytecode of what the sources import, written once.

On a tiny workspace and a tiny third-party site folder: every module an import statement
names (at the top or inside a function, `from package import submodule` included) gets
its cache, the workspace's own packages are not imported, and a module that fails to
import is counted and skipped.
"""
import os
from pathlib import Path
import subprocess
import sys

import pytest

pytestmark = [pytest.mark.unit, pytest.mark.timeout(60)]

REPO = Path(__file__).resolve().parents[1]


def cached(path: Path) -> bool:
    """Tell whether a module's bytecode cache was written."""
    return any((path.parent / '__pycache__').glob(f'{path.stem}.*.pyc'))


def test_what_the_sources_import_is_compiled_and_nothing_of_their_own(tmp_path):
    site = tmp_path / 'site'
    (site / 'thirdparty').mkdir(parents=True)
    (site / 'thirdparty' / '__init__.py').write_text('VALUE = 1\n')
    (site / 'thirdparty' / 'sub.py').write_text('VALUE = 2\n')
    (site / 'thirdparty' / 'unused.py').write_text('VALUE = 3\n')
    (site / 'lazy.py').write_text('VALUE = 4\n')
    (site / 'broken.py').write_text('raise RuntimeError("not here")\n')
    # in a folder named build, as a user's checkout may be: only what lies below counts
    src = tmp_path / 'build' / 'src' / 'mypkg'
    (src / 'mypkg').mkdir(parents=True)
    (src / 'mypkg' / '__init__.py').write_text('')
    (src / 'mypkg' / 'node.py').write_text(
        'from thirdparty import sub\nimport broken\nfrom mypkg import helper\n\n\n'
        'def later():\n    import lazy\n    return lazy\n')
    # the workspace's own module: importing it would leave this file
    (src / 'mypkg' / 'helper.py').write_text(
        f'open({str(tmp_path / "imported")!r}, "w").close()\n')
    env = {k: v for k, v in os.environ.items() if k != 'PYTHONDONTWRITEBYTECODE'}
    env['PYTHONPATH'] = str(site)
    done = subprocess.run([sys.executable, str(REPO / 'tools' / 'warm_bytecode.py'),
                           str(tmp_path / 'build' / 'src')], env=env, capture_output=True,
                          text=True, timeout=30)
    assert done.returncode == 0, done.stderr
    assert '(1 not importable here)' in done.stdout, done.stdout
    for module in ('thirdparty/__init__.py', 'thirdparty/sub.py', 'lazy.py'):
        assert cached(site / module), module
    assert not cached(site / 'thirdparty' / 'unused.py')
    assert not (tmp_path / 'imported').exists(), 'a workspace module was imported'
