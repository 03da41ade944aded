# SPDX-License-Identifier: Apache-2.0
"""Write the bytecode caches of the third-party modules that the workspace imports.

A new environment holds no bytecode: uv installs without compiling (12,000 modules, most
never loaded here). Without caches, the first processes of a run or of the test suite
compile what they import, many of them the same modules at once (docs/benchmarks.md,
"Test suite"). tools/env.sh runs this once, beside the workspace build, when it has made
the environment: it imports every module that a source under src/ or test/ names in an
import statement (the workspace's own packages aside) and pytest's plugins, so Python
writes their caches and those of all they import when loaded. A module that fails to
import is skipped: this only warms caches, and the code that needs the module reports
its absence itself.

Usage: python tools/warm_bytecode.py [DIR ...]   (default: src and test; one summary line)
"""
from __future__ import annotations

import ast
import importlib
from importlib.metadata import entry_points
import importlib.util
from pathlib import Path
import sys
import time

SKIP_DIRS = {'__pycache__', 'build', 'install', 'log', '.hypothesis'}


def sources(src: Path) -> list[Path]:
    """Return the workspace's Python files (not caches or build output)."""
    # Below src only: the repository itself may sit in a folder named build or log.
    return sorted(p for p in src.rglob('*.py') if not SKIP_DIRS & set(p.relative_to(src).parts))


def own_names(files: list[Path]) -> set[str]:
    """Return the top-level names that the workspace itself provides (its packages, modules)."""
    names = set()
    for path in files:
        names.add(path.stem)
        names.update(part for part in path.parts[:-1])
    return names


def imported(files: list[Path]) -> list[tuple[str, tuple[str, ...]]]:
    """Return (module, names taken from it) of every absolute import in the files."""
    found: dict[str, set[str]] = {}
    for path in files:
        try:
            tree = ast.parse(path.read_bytes(), str(path))
        except (SyntaxError, ValueError, OSError):
            continue
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                for alias in node.names:
                    found.setdefault(alias.name, set())
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                found.setdefault(node.module, set()).update(a.name for a in node.names)
    return sorted((module, tuple(sorted(names))) for module, names in found.items())


def warm(modules: list[tuple[str, tuple[str, ...]]], own: set[str]) -> tuple[int, int]:
    """Import each module (and the submodules taken from it); return (loaded, failed)."""
    loaded = failed = 0
    for module, names in modules:
        if module.split('.')[0] in own or module == '__future__':
            continue
        try:
            loaded_module = importlib.import_module(module)
        except BaseException:  # noqa: BLE001 - any failure only leaves a cache cold
            failed += 1
            continue
        loaded += 1
        if not hasattr(loaded_module, '__path__'):
            continue
        for name in names:
            # `from package import submodule` loads the submodule too
            try:
                if name != '*' and importlib.util.find_spec(f'{module}.{name}') is not None:
                    importlib.import_module(f'{module}.{name}')
            except BaseException:  # noqa: BLE001
                pass
    return loaded, failed


def main(argv: list[str]) -> int:
    root = Path(__file__).resolve().parents[1]
    dirs = [Path(a) for a in argv[1:]] or [root / 'src', root / 'test']
    started = time.monotonic()
    files = {d: sources(d) for d in dirs}
    own = own_names([p.relative_to(d) for d, found in files.items() for p in found])
    modules = imported([p for found in files.values() for p in found])
    # and pytest's plugins, which pytest loads by entry point rather than by a name
    modules += [(entry.module, ()) for entry in entry_points(group='pytest11')]
    loaded, failed = warm(modules, own)
    print(f'{loaded} modules and what they load in {time.monotonic() - started:.0f} s'
          + (f' ({failed} not importable here)' if failed else ''))
    return 0


if __name__ == '__main__':
    sys.exit(main(sys.argv))
