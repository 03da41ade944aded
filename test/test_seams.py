# SPDX-License-Identifier: Apache-2.0
"""Package seams that match the dependencies: no import loops, no test tools at run time.

Read from the sources (ast) and the package.xml files, nothing imported: a module of the
workspace never imports, directly or through others, a module that imports it back; no
package's run-time dependencies name torch, pytest or selenium, except torch where it is
used (the gesture training and the mapping solver), and no other package imports torch.
"""
import ast
from pathlib import Path
import xml.etree.ElementTree as ET

import pytest

pytestmark = pytest.mark.unit

REPO = Path(__file__).resolve().parents[1]
PACKAGES = sorted(p.parent.name for p in (REPO / 'src').glob('*/package.xml'))
# Who may depend on torch at run time, and import it.
TORCH_USERS = {'rov_gesture_training', 'rov_teleop_mapping'}
TEST_TOOLS = ('pytest', 'selenium')


def modules() -> dict[str, Path]:
    """Return {dotted name: path} of every installed module of the workspace (no tests)."""
    found = {}
    for package in PACKAGES:
        for path in (REPO / 'src' / package / package).rglob('*.py'):
            parts = path.relative_to(REPO / 'src' / package).with_suffix('').parts
            name = '.'.join(parts[:-1] if parts[-1] == '__init__' else parts)
            found[name] = path
    return found


def imports(path: Path, known: set[str]) -> set[str]:
    """Return the workspace modules a module imports anywhere (also inside functions)."""
    out = set()
    for node in ast.walk(ast.parse(path.read_text(encoding='utf-8'), str(path))):
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names if a.name in known}
        elif isinstance(node, ast.ImportFrom) and node.module and not node.level:
            for alias in node.names:
                sub = f'{node.module}.{alias.name}'
                out.add(sub if sub in known else node.module)
    return out & known


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Return the strongly connected components of more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return found


def test_the_cycle_finder_finds_a_loop():
    assert cycles({'a': {'b'}, 'b': {'c'}, 'c': {'a'}, 'd': {'a'}}) == [['a', 'b', 'c']]
    assert cycles({'a': {'b'}, 'b': set()}) == []


def test_no_modules_import_each_other_in_a_loop():
    found = modules()
    known = set(found)
    # A package's __init__ is imported with each of its modules: not an edge of its own.
    graph = {name: {m for m in imports(path, known) if m != name and m not in PACKAGES}
             for name, path in found.items()}
    assert cycles(graph) == []


def run_time_dependencies(package: str) -> set[str]:
    root = ET.parse(REPO / 'src' / package / 'package.xml').getroot()
    names = {e.text.strip() for tag in ('exec_depend', 'depend', 'run_depend')
             for e in root.iter(tag) if e.text}
    return names | {e.text.strip() for e in root.iter('pip_depend') if e.text}


@pytest.mark.parametrize('package', PACKAGES)
def test_no_run_time_dependency_on_test_tools_or_stray_torch(package):
    deps = run_time_dependencies(package)
    for tool in TEST_TOOLS:
        assert not {tool, f'python3-{tool}'} & deps, f'{package}: {tool} at run time'
    if package not in TORCH_USERS:
        assert not {'torch', 'python3-torch'} & deps, f'{package} depends on torch'
    else:
        assert {'torch', 'python3-torch'} & deps, f'{package} uses torch: declare it'


def test_only_the_torch_users_import_torch():
    users = set()
    for name, path in modules().items():
        tree = ast.parse(path.read_text(encoding='utf-8'), str(path))
        for node in ast.walk(tree):
            names = [a.name for a in node.names] if isinstance(node, ast.Import) else \
                [node.module or ''] if isinstance(node, ast.ImportFrom) else []
            if any(n == 'torch' or n.startswith('torch.') for n in names):
                users.add(name.split('.')[0])
    assert users == TORCH_USERS
