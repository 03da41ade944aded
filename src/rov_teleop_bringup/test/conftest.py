# SPDX-License-Identifier: Apache-2.0
"""Fixtures of the bringup tests: the console's browser fixtures, and the user's environment.

One Chromium set-up for every test that loads the console: the console package's test
support (src/rov_teleop_console/test/console_testing), not a copy.

`user_env`: the environment a user starts `./run.sh` with. Nothing the root conftest
sets for the test run (the leased ROS_DOMAIN_ID above all: with it the main job's tests
never saw a console listening on domain 0), nothing tools/env.sh exports (run.sh sources
it itself) and nothing of the venv or the install space on PATH.
"""
import os
from pathlib import Path
import sys

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / 'rov_teleop_console' / 'test'))
from console_testing.fixtures import browser, out_dir, start_console  # noqa: F401

REPO = Path(__file__).resolve().parents[3]
# What a user may set for run.sh and tools/env.sh (their documented overrides).
USER_SETTINGS = ('ROV_VENV', 'ROV_WS', 'PYTHON', 'ROV_INSTALLER')


@pytest.fixture(scope='session')
def user_env() -> dict[str, str]:
    """Return the environment a user starts the main job with (see the module's text)."""
    ours = (str(REPO / '.venv'), str(REPO / 'install'), os.environ.get('VIRTUAL_ENV') or '/-')
    path = [p for p in os.environ.get('PATH', '/usr/bin:/bin').split(os.pathsep)
            if p and not any(p.startswith(prefix) for prefix in ours)]
    env = {'PATH': os.pathsep.join(path), 'HOME': os.environ.get('HOME', '/root'),
           'LANG': os.environ.get('LANG', 'C.UTF-8')}
    for key in ('TMPDIR', *USER_SETTINGS):
        if key in os.environ:
            env[key] = os.environ[key]
    return env
