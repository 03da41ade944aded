# SPDX-License-Identifier: Apache-2.0
"""The workspace as a ROS 2 user meets it: packages, executables, launch and config files.

Everything is resolved through the ament index of the sourced install space, as
`ros2 run` and `ros2 launch` resolve it, never through a path inside this repository.
"""
from concurrent.futures import ThreadPoolExecutor
import importlib.metadata
import os
from pathlib import Path
import re
import subprocess
import xml.etree.ElementTree as ET

from ament_index_python.packages import get_package_prefix, get_package_share_directory
from catkin_pkg.package import parse_package
import pytest
import yaml

pytestmark = pytest.mark.unit

REPO = Path(__file__).resolve().parents[1]
PACKAGES = ['rov_teleop_perception', 'rov_teleop_mapping', 'rov_mavlink_bridge', 'rov_sim',
            'rov_common', 'rov_bag_tools', 'rov_teleop_bringup', 'rov_teleop_console',
            'rov_tether', 'rov_gesture_training', 'rov_video']
SUBST = re.compile(r'\$\(find-pkg-share ([A-Za-z0-9_]+)\)')
VAR = re.compile(r'\$\(var ([A-Za-z0-9_]+)\)')


def console_scripts(package: str) -> list[str]:
    dist = importlib.metadata.distribution(package)
    return sorted(ep.name for ep in dist.entry_points if ep.group == 'console_scripts')


def all_executables() -> list[tuple[str, str]]:
    return [(pkg, exe) for pkg in PACKAGES for exe in console_scripts(pkg)]


@pytest.mark.e2e
def test_colcon_sees_every_package_as_ament_python():
    out = subprocess.run(['colcon', 'list', '--base-paths', str(REPO / 'src')],
                         capture_output=True, text=True, check=True).stdout
    kinds = dict((line.split()[0], line.split()[-1]) for line in out.splitlines())
    assert {pkg: kinds.get(pkg) for pkg in PACKAGES} == {
        pkg: '(ros.ament_python)' for pkg in PACKAGES}


@pytest.mark.node
@pytest.mark.parametrize('package', PACKAGES)
def test_package_xml_is_format_3_and_installed(package):
    share = Path(get_package_share_directory(package))
    manifest = parse_package(str(share / 'package.xml'))
    assert manifest.package_format == 3
    assert manifest.name == package
    assert manifest.get_build_type() == 'ament_python'
    assert any(dep.name == 'rclpy' for dep in manifest.exec_depends)
    marker = share.parent / 'ament_index' / 'resource_index' / 'packages' / package
    assert marker.is_file(), 'ament index marker missing: ros2 run could not find the package'


@pytest.mark.e2e
def test_every_executable_is_where_ros2_run_looks_and_starts():
    executables = all_executables()
    assert len(executables) >= 12

    def run_help(item):
        pkg, exe = item
        path = Path(get_package_prefix(pkg)) / 'lib' / pkg / exe
        if not os.access(path, os.X_OK):
            return item, None, f'not an executable at {path}', ''
        proc = subprocess.run([str(path), '--help'], capture_output=True, text=True,
                              timeout=120)
        return item, proc.returncode, proc.stdout, proc.stderr

    with ThreadPoolExecutor(max_workers=2) as pool:
        results = list(pool.map(run_help, executables))
    failures = [f'{pkg}/{exe}: exit {code}\n{(out + err)[-800:]}'
                for (pkg, exe), code, out, err in results if code != 0]
    assert not failures, '\n'.join(failures)
    for (pkg, exe), _code, out, _err in results:
        assert 'usage' in out.lower(), f'{pkg}/{exe} --help printed no usage on stdout'


def _installed_launch_files() -> list[Path]:
    files = []
    for pkg in PACKAGES:
        files += sorted((Path(get_package_share_directory(pkg)) / 'launch').glob('*.launch.xml'))
    return files


def _resolve(text: str, args: dict[str, str]) -> Path:
    """Substitute $(var x) with the argument's default and $(find-pkg-share p)."""
    text = VAR.sub(lambda m: args[m.group(1)], text)
    return Path(SUBST.sub(lambda m: get_package_share_directory(m.group(1)), text))


def test_launch_files_name_existing_executables_and_parameter_files():
    files = _installed_launch_files()
    assert files, 'no launch files installed'
    known = set(all_executables())
    for launch_file in files:
        root = ET.parse(launch_file).getroot()
        assert root.tag == 'launch', launch_file
        args = {a.get('name'): a.get('default', '') for a in root.iter('arg')}
        for node in root.iter('node'):
            assert (node.get('pkg'), node.get('exec')) in known, \
                f'{launch_file.name}: no executable {node.get("pkg")}/{node.get("exec")}'
            for param in node.iter('param'):
                if param.get('from'):
                    assert _resolve(param.get('from'), args).is_file(), \
                        f'{launch_file.name}: missing parameter file {param.get("from")}'
        for include in root.iter('include'):
            assert _resolve(include.get('file'), args).is_file(), \
                f'{launch_file.name}: missing included file {include.get("file")}'


# Packages that ship YAML in config/ (rov_tether's holds only a Fast DDS profile).
@pytest.mark.parametrize('package', [p for p in PACKAGES
                                     if any((REPO / 'src' / p / 'config').glob('*.yaml'))])
def test_parameter_files_are_ros_parameter_yaml(package):
    checked = 0
    for config in (Path(get_package_share_directory(package)) / 'config').glob('*.yaml'):
        data = yaml.safe_load(config.read_text())
        assert isinstance(data, dict) and data, f'{config.name} is empty or not a mapping'
        if not any(isinstance(b, dict) and 'ros__parameters' in b for b in data.values()):
            continue  # a data file (e.g. the solver's reach tasks), not node parameters
        checked += 1
        for node_name, body in data.items():
            assert isinstance(body, dict) and isinstance(body.get('ros__parameters'), dict), \
                f'{config.name}: {node_name} has no ros__parameters mapping'
    assert checked, f'{package} installs no parameter file'


@pytest.mark.e2e
def test_colcon_test_runs_the_package_tests_with_pytest(tmp_path):
    # As a ROS user tests one package: `colcon test`, then `colcon test-result`. Run
    # from the repository root, where colcon reads colcon.meta. One quick test file is
    # enough to tell pytest (which finds it) from unittest (which finds nothing).
    install = Path(get_package_prefix('rov_teleop_mapping')).parent
    build = tmp_path / 'build'
    cmd = ['colcon', '--log-base', str(tmp_path / 'log'), 'test', '--base-paths',
           str(REPO / 'src' / 'rov_teleop_mapping'), '--install-base', str(install),
           '--build-base', str(build), '--pytest-args', 'test/test_action_map.py']
    subprocess.run(cmd, cwd=REPO, capture_output=True, text=True, check=True, timeout=300)
    result = subprocess.run(['colcon', 'test-result', '--test-result-base', str(build)],
                            capture_output=True, text=True, timeout=60)
    summary = re.search(r'Summary: (\d+) tests, (\d+) errors, (\d+) failures', result.stdout)
    assert summary, result.stdout + result.stderr
    tests, errors, failures = map(int, summary.groups())
    assert tests > 5 and errors == 0 and failures == 0, result.stdout
    assert (build / 'rov_teleop_mapping' / 'pytest.xml').is_file()
    log = (tmp_path / 'log' / 'latest_test' / 'logger_all.log').read_text()
    assert "'python_testing' from package metadata with 'pytest'" in log, \
        'colcon.meta was not applied'


# Import name -> the rosdep key a package.xml declares for it.
ROSDEP_KEYS = {
    'numpy': 'python3-numpy', 'yaml': 'python3-yaml', 'cv2': 'python3-opencv',
    'matplotlib': 'python3-matplotlib', 'pymavlink': 'python3-pymavlink',
    'serial': 'python3-serial', 'tqdm': 'python3-tqdm', 'torch': 'python3-torch',
    'catkin_pkg': 'python3-catkin-pkg', 'pytest': 'python3-pytest',
    'hypothesis': 'python3-hypothesis', 'aiohttp': 'python3-aiohttp',
    'selenium': 'python3-selenium', 'zstandard': 'python3-zstandard',
    'google': 'python3-protobuf',
}


def _imports(folder: Path) -> set[str]:
    """Return the top-level modules that the Python files below folder import."""
    import ast
    names: set[str] = set()
    for path in folder.rglob('*.py'):
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Import):
                names.update(alias.name.split('.')[0] for alias in node.names)
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names.add(node.module.split('.')[0])
    return names


def _pip_only(manifest) -> set[str]:
    """Return the distributions a package.xml declares as pip-only (no rosdep key)."""
    return {e.content.strip() for e in manifest.exports if e.tagname == 'pip_depend'}


@pytest.mark.unit
@pytest.mark.parametrize('package', PACKAGES)
def test_package_xml_declares_every_import(package):
    """Every import resolves to the package itself, the stdlib or a declared dependency.

    A dependency with a rosdep key is an exec_depend (test_depend for the tests); one
    without (mediapipe, rosbags, ...) is an <export><pip_depend> and pinned in
    requirements-ros.txt, which a user on a regular ROS install pip-installs.
    """
    import sys
    root = REPO / 'src' / package
    manifest = parse_package(str(root / 'package.xml'))
    run = {d.name for d in manifest.exec_depends}
    test = run | {d.name for d in manifest.test_depends}
    pip_only = _pip_only(manifest)
    pinned = {re.split(r'[=<>\[]', line)[0].strip().lower().replace('_', '-')
              for line in (REPO / 'requirements-ros.txt').read_text().splitlines()
              if line.strip() and not line.startswith('#')}
    assert {p.lower() for p in pip_only} <= pinned, 'pip_depend not in requirements-ros.txt'
    pip_modules = {'mediapipe': 'mediapipe', 'rosbags': 'rosbags', 'mcap': 'mcap',
                   'torch': 'torch', 'ai_edge_litert': 'ai-edge-litert', 'av': 'av'}
    missing = []
    for scope, folder, declared in (('exec', root / package, run),
                                    ('test', root / 'test', test)):
        for name in sorted(_imports(folder) if folder.is_dir() else ()):
            # (console_testing: the console's test support, in its test folder)
            if name in sys.stdlib_module_names or name == package or name in (
                    'conftest', 'landmark_harness', 'netns', 'console_testing'):
                continue
            if name in declared or ROSDEP_KEYS.get(name) in declared:
                continue
            if pip_modules.get(name) in pip_only:
                continue
            missing.append(f'{scope}: import {name}')
    assert not missing, f'{package}/package.xml does not declare: {missing}'


@pytest.mark.unit
def test_no_absolute_path_of_a_machine_in_the_repository():
    """Paths are relative to the repository; the shared data is ../shared/data."""
    tracked = subprocess.run(['git', 'ls-files'], cwd=REPO, capture_output=True, text=True,
                             check=True).stdout.split()
    pattern = re.compile(r'(?<![\w.])/(work|root|home|tmp/pytest)/[\w.-]')
    found = []
    for name in tracked:
        path = REPO / name
        if '/test/' in f'/{name}' or path.suffix not in (
                '.py', '.md', '.yaml', '.yml', '.xml', '.json', '.sh', '.txt', '.cfg', '.toml',
                '.html', '.js', '.css', ''):
            continue  # tests may name such paths to assert their absence
        try:
            text = path.read_text()
        except (UnicodeDecodeError, IsADirectoryError, FileNotFoundError):
            continue
        found += [f'{name}:{n}' for n, line in enumerate(text.splitlines(), 1)
                  if pattern.search(line)]
    assert not found, f'absolute machine paths: {found}'
