# SPDX-License-Identifier: Apache-2.0
"""The root conftest leaves unimported the modules that -m would deselect, and only those."""
from pathlib import Path

import pytest

pytestmark = pytest.mark.unit

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture
def root_conftest(request):
    """Return the root conftest.py as this run loaded it."""
    for plugin in request.config.pluginmanager.get_plugins():
        if Path(getattr(plugin, '__file__', '') or '.').resolve() == REPO / 'conftest.py':
            return plugin
    pytest.fail('the root conftest.py is not loaded')


def write(folder: Path, name: str, text: str) -> Path:
    path = folder / name
    path.write_text(text)
    return path


def test_module_tiers_come_from_a_module_level_pytestmark(root_conftest, tmp_path):
    tiers = root_conftest.module_tiers
    assert tiers(write(tmp_path, 'test_a.py', 'import pytest\n'
                       'pytestmark = [pytest.mark.e2e, pytest.mark.timeout(9)]\n')) == {'e2e'}
    mixed = write(tmp_path, 'test_b.py', 'import pytest\npytestmark = pytest.mark.node\n\n'
                  '@pytest.mark.unit\ndef test_x():\n    pass\n')
    assert tiers(mixed) == {'node', 'unit'}
    # No module-level tier (its collection fails), a tier only on a test, or unreadable:
    # nothing is certain, the module is imported.
    assert tiers(write(tmp_path, 'test_c.py', 'pytestmark = []\n')) is None
    assert tiers(write(tmp_path, 'test_d.py', '@pytest.mark.e2e\ndef test_y():\n  pass\n')) \
        is None
    assert tiers(write(tmp_path, 'test_e.py', 'def broken(:\n')) is None


@pytest.mark.parametrize(('expr', 'tiers', 'selectable'), [
    ('unit', {'e2e'}, False),
    ('unit', {'e2e', 'unit'}, True),
    ('not unit', {'e2e'}, True),
    ('not unit', {'unit'}, False),
    ('unit and not shared_data', {'node'}, False),
    ('unit or shared_data', {'node'}, True),      # a node test may be shared_data
    ('(node or e2e) and not slow', {'chain'}, False),
    ('not node', {'node', 'e2e'}, True),
])
def test_an_expression_is_false_only_where_no_marks_could_match(root_conftest, expr, tiers,
                                                                  selectable):
    assert root_conftest.could_match(expr, tiers) is selectable


def test_only_modules_the_expression_deselects_are_left_out(root_conftest, tmp_path, request):
    bomb = write(tmp_path, 'test_bomb.py', 'import pytest\npytestmark = pytest.mark.e2e\n'
                 'raise RuntimeError("imported")\n')
    plain = write(tmp_path, 'test_plain.py', 'raise RuntimeError("imported")\n')
    ignore = root_conftest.pytest_ignore_collect
    config = request.config
    marked = config.option.markexpr
    try:
        config.option.markexpr = 'unit'
        assert ignore(bomb, config) is True
        assert ignore(plain, config) is None
        config.option.markexpr = 'e2e'
        assert ignore(bomb, config) is None
        config.option.markexpr = ''
        assert ignore(bomb, config) is None
    finally:
        config.option.markexpr = marked
