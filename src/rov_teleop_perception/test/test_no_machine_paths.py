# SPDX-License-Identifier: Apache-2.0
"""No absolute path of one machine in the package, its model metadata or its docs."""
from pathlib import Path

import pytest

pytestmark = [pytest.mark.unit, pytest.mark.timeout(30)]

PACKAGE = Path(__file__).resolve().parents[1]
REPO = PACKAGE.parents[1]
# Spelled in pieces so that this file does not match itself.
MARKERS = ('/' + 'work/', '/' + 'root/')


def test_sources_metadata_config_and_docs_name_no_machine_path():
    files = [*PACKAGE.glob('rov_teleop_perception/**/*.py'),
             *PACKAGE.glob('rov_teleop_perception/models/*.json'),
             *PACKAGE.glob('config/*.yaml'), REPO / 'docs' / 'gesture.md']
    assert len(files) > 15
    found = [f'{path.relative_to(REPO)}:{n}' for path in files
             for n, line in enumerate(path.read_text(encoding='utf-8').splitlines(), 1)
             if any(m in line for m in MARKERS)]
    assert not found, found
