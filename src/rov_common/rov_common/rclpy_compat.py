# SPDX-License-Identifier: Apache-2.0
"""Every use of rclpy's private API in the suite, in one place.

rclpy offers no public way to do these; each is checked against the pinned rclpy by
src/rov_common/test/test_rclpy_compat.py, which fails, naming what changed, on an rclpy
this module was not checked against (TESTED_WITH) or when one of them stops working.

- `parameter_overrides(node)`: the values given on the command line or in a parameter
  file, before they are declared (Node._parameter_overrides). rov_common.params reads
  them to name a bad value in its one-line error and to take `-p rate:=5` as 5.0.
- `RCLError`: the exception rcl raises on a call into a shut-down context (a publish
  from a callback running while a signal shut the context down); rov_common.spin turns
  it into the shutdown it is. It lives in rclpy's C extension
  (rclpy.impl.implementation_singleton).
"""
from __future__ import annotations

from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.parameter import Parameter

# The rclpy versions these uses were checked against (the pin in requirements.txt).
TESTED_WITH = ('7.1.6',)

RCLError: type[Exception] = _rclpy.RCLError


def parameter_overrides(node: Node) -> dict[str, Parameter]:
    """Return the node's parameter overrides by name, to read or to replace before declaring.

    Changes to the dict take effect on the next declare_parameter of that name.
    """
    return node._parameter_overrides  # private: rclpy has no public accessor


def rclpy_version() -> str | None:
    """Return the installed rclpy's version (the wheel's, else its package.xml's)."""
    from importlib import metadata
    for dist in ('ros-jazzy-rclpy', 'ros-rclpy', 'rclpy'):
        try:
            return metadata.version(dist)
        except metadata.PackageNotFoundError:
            continue
    try:
        import re

        from ament_index_python.packages import get_package_share_directory
        with open(f'{get_package_share_directory("rclpy")}/package.xml') as xml:
            found = re.search(r'<version>([^<]+)</version>', xml.read())
        return found.group(1) if found else None
    except Exception:  # noqa: BLE001 - no ament index: the version is unknown
        return None
