# SPDX-License-Identifier: Apache-2.0
"""Every node of the chain composed in one process, on one executor.

The Python counterpart of a component container: the same node classes that run as
separate executables are instantiated here and added to one executor, so a stack that
already runs its own nodes in one process can host these the same way. Parameters come
from the usual `--ros-args` (a `--params-file` keyed by node name configures each node
separately).

Which nodes, their names and remappings come from launch/teleop.launch.xml
(rov_teleop_bringup.graph), as for the separate processes; `--no-sim` and `--landmarks`
are its `use_sim` and `camera` arguments. The executor is rov_common.spin's `single` by
default, `multi` with `--executor multi`. Nothing in these nodes blocks the executor:
the simulator, the MAVLink I/O, the bridge's service waits and the landmark inference
each run on their own thread. Measured on the bundled session (docs/chain.md), rclpy's
MultiThreadedExecutor spent most of the interpreter lock on its own bookkeeping here
(wait sets and futures for about a hundred entities on every pass): command latency was
p50 130 ms, max 487 ms, against p50 18 ms, max 46 ms single-threaded, and a stall that
long trips the 0.5 s input timeouts and disengages the operator.
"""
import argparse
import importlib
import inspect

from rclpy.node import Node
from rov_common.entry import node_main

from rov_teleop_bringup.graph import launch_nodes, LaunchNode


def node_class(node: LaunchNode) -> type[Node]:
    """Return the Node class of a launch file's node: the one its executable's module runs.

    The executable `<package>/<exec>` is the module `<package>.<exec>` (setup.py's
    console_scripts), and that module defines one Node subclass.
    """
    module = importlib.import_module(f'{node.package}.{node.executable}')
    found = [cls for _, cls in inspect.getmembers(module, inspect.isclass)
             if issubclass(cls, Node) and cls is not Node and cls.__module__ == module.__name__]
    if len(found) != 1:
        raise RuntimeError(f'{module.__name__} defines {len(found)} Node classes, not one')
    return found[0]


def build_nodes(with_sim: bool = True, with_landmarks: bool = False) -> list[Node]:
    """Instantiate the launch file's nodes, in its order (the vehicle side first).

    Each gets its launch name and remappings as node arguments; the parameter files come
    with the process's --ros-args, keyed by node name, as in separate processes.
    """
    nodes: list[Node] = []
    for node in launch_nodes({'use_sim': with_sim, 'camera': with_landmarks}):
        nodes.append(node_class(node)(cli_args=['--ros-args', *node.ros_args()]))
    return nodes


def options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument('--no-sim', action='store_true',
                        help='leave the simulator out (the bridge talks to a real vehicle)')
    parser.add_argument('--landmarks', action='store_true',
                        help='also run the landmark node (image input)')


def main(args: list[str] | None = None) -> None:
    # With four or five nodes in one interpreter about 200,000 objects exist after
    # start-up: rov_common.spin freezes them out of the collector's full passes (an
    # unfrozen full pass, about 95 ms on an idle core, once starved the mapping node's
    # gamepad callback past its 0.5 s timeout). The nodes are destroyed in reverse order:
    # the bridge sends neutral to a simulator that is still there.
    node_main(lambda opts: build_nodes(not opts.no_sim, opts.landmarks), args,
              prog='teleop_composed', executor='single', executors=('single', 'multi'),
              options=options, description=(
                  'Run the nodes of launch/teleop.launch.xml (simulator, bridge, mapping and '
                  'gesture nodes, and optionally the landmark node) in one process on one '
                  'executor.'))


if __name__ == '__main__':
    main()
