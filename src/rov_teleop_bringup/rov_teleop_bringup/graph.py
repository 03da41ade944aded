# SPDX-License-Identifier: Apache-2.0
"""The chain's graph, read from launch/teleop.launch.xml: its one description.

`ros2 launch rov_teleop_bringup teleop.launch.xml` starts it for a ROS user; the main
job's runner (chain.ChainRun) and the composed process (teleop_composed) read the same
file here: which nodes, under which condition, with which parameter files, parameters
and remappings, and which respawn after how long. The file is plain launch XML; what
this reader understands of it is what the file uses:

- `<arg name= default=>`, and `$(var NAME)` in any attribute;
- `$(find-pkg-share PACKAGE)`;
- `<node pkg= exec= name= if= unless= respawn= respawn_delay=>` holding
  `<param from=FILE/>`, `<param name= value=/>` and `<remap from= to=/>`.

Anything else in the file is refused with its name, so that the launch file cannot grow
a feature that the main job would silently leave out.
"""
from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
import functools
from pathlib import Path
import re
import xml.etree.ElementTree as ET

from ament_index_python.packages import get_package_share_directory

LAUNCH_FILE = 'teleop.launch.xml'
_SUBSTITUTION = re.compile(r'\$\((var|find-pkg-share) ([^)\s]+)\)')
_NODE_ATTRIBUTES = {'pkg', 'exec', 'name', 'if', 'unless', 'respawn', 'respawn_delay'}


class LaunchError(ValueError):
    """The launch file holds something this reader does not understand, or is invalid."""


@dataclass(frozen=True)
class LaunchNode:
    """One node of the launch file, its substitutions resolved for one set of arguments."""

    package: str
    executable: str
    name: str
    param_files: tuple[Path, ...] = ()
    params: dict[str, str] = field(default_factory=dict)
    remaps: tuple[tuple[str, str], ...] = ()
    respawn: bool = False
    respawn_delay: float = 0.0

    def ros_args(self) -> list[str]:
        """Return this node's own arguments as launch gives them (name and remappings)."""
        args = ['-r', f'__node:={self.name}']
        for source, target in self.remaps:
            args += ['-r', f'{source}:={target}']
        return args


def launch_path() -> Path:
    """Return the installed launch file."""
    return Path(get_package_share_directory('rov_teleop_bringup')) / 'launch' / LAUNCH_FILE


@functools.cache
def _parsed(path: Path) -> ET.Element:
    try:
        return ET.parse(path).getroot()
    except (OSError, ET.ParseError) as err:
        raise LaunchError(f'cannot read {path}: {err}') from None


def arguments(path: Path | None = None) -> dict[str, str | None]:
    """Return the launch file's arguments and their defaults (None: no default)."""
    root = _parsed(path or launch_path())
    return {arg.get('name'): arg.get('default') for arg in root.iter('arg')}


def launch_nodes(args: Mapping[str, object] | None = None,
                 path: Path | None = None) -> list[LaunchNode]:
    """Return the nodes the launch file starts with these arguments, in its order.

    args: launch arguments by name (bools as true/false); the rest take their defaults.
    """
    path = path or launch_path()
    root = _parsed(path)
    if root.tag != 'launch':
        raise LaunchError(f'{path}: the root element is <{root.tag}>, not <launch>')
    values = {name: default for name, default in arguments(path).items()}
    for name, value in (args or {}).items():
        if name not in values:
            raise LaunchError(f'{path} has no argument {name!r}')
        values[name] = str(value).lower() if isinstance(value, bool) else str(value)

    def resolve(text: str) -> str:
        def one(found: re.Match) -> str:
            kind, name = found.groups()
            if kind == 'find-pkg-share':
                return get_package_share_directory(name)
            if values.get(name) is None:
                raise LaunchError(f'{path}: argument {name!r} has no value')
            return values[name]
        return _SUBSTITUTION.sub(one, text)

    nodes = []
    for element in root:
        if element.tag == 'arg':
            continue
        if element.tag != 'node':
            raise LaunchError(f'{path}: <{element.tag}> is not understood by the main job')
        unknown = set(element.attrib) - _NODE_ATTRIBUTES
        if unknown:
            raise LaunchError(f'{path}: node attribute(s) {sorted(unknown)} not understood')
        if 'if' in element.attrib and not _true(resolve(element.get('if'))):
            continue
        if 'unless' in element.attrib and _true(resolve(element.get('unless'))):
            continue
        files, params, remaps = [], {}, []
        for child in element:
            if child.tag == 'param' and 'from' in child.attrib:
                files.append(Path(resolve(child.get('from'))))
            elif child.tag == 'param':
                params[child.get('name')] = resolve(child.get('value'))
            elif child.tag == 'remap':
                remaps.append((resolve(child.get('from')), resolve(child.get('to'))))
            else:
                raise LaunchError(f'{path}: <{child.tag}> in a node is not understood')
        package, executable = element.get('pkg'), element.get('exec')
        nodes.append(LaunchNode(
            package=package, executable=executable, name=element.get('name', executable),
            param_files=tuple(files), params=params, remaps=tuple(remaps),
            respawn=_true(resolve(element.get('respawn', 'false'))),
            respawn_delay=float(resolve(element.get('respawn_delay', '0')))))
    return nodes


def _true(text: str) -> bool:
    if text.lower() in ('true', '1'):
        return True
    if text.lower() in ('false', '0'):
        return False
    raise LaunchError(f'{text!r} is not a launch condition (true, false, 1 or 0)')
