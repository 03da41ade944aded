"""Every node of the chain composed in one process, on one executor.

The Python counterpart of a component container: the same node classes that run as
separate executables are instantiated here and added to one executor, so a stack that
already runs its own nodes in one process can host these the same way. Parameters come
from the usual `--ros-args` (a `--params-file` keyed by node name configures each node
separately).

The executor is single-threaded by default. Nothing in these nodes blocks the executor:
the simulator, the MAVLink I/O, the bridge's service waits and the landmark inference
each run on their own thread. Measured on the bundled session (docs/chain.md), rclpy's
MultiThreadedExecutor spent most of the interpreter lock on its own bookkeeping here
(wait sets and futures for about a hundred entities on every pass): command latency was
p50 130 ms, max 487 ms, against p50 18 ms, max 46 ms single-threaded, and a stall that
long trips the 0.5 s input timeouts and disengages the operator.
"""
import argparse
import sys

import rclpy
from rclpy.executors import (
    Executor,
    ExternalShutdownException,
    MultiThreadedExecutor,
    SingleThreadedExecutor,
)
from rclpy.node import Node
from rov_common.spin import freeze_startup_heap

EXECUTORS = ('single', 'multi')


def make_executor(kind: str, threads: int) -> Executor:
    """Return the executor the chain spins on: 'single' (default) or 'multi'."""
    if kind == 'single':
        return SingleThreadedExecutor()
    return MultiThreadedExecutor(num_threads=threads)


def build_nodes(with_sim: bool = True, with_landmarks: bool = False) -> list[Node]:
    """Instantiate the chain's nodes, the vehicle side first so it is there to talk to."""
    from rov_mavlink_bridge.bridge_node import BridgeNode
    from rov_teleop_mapping.mapping_node import MappingNode
    from rov_teleop_perception.gesture_node import GestureNode

    nodes: list[Node] = []
    if with_sim:
        from rov_sim.sim_node import SimNode
        nodes.append(SimNode())
    nodes += [BridgeNode(), MappingNode(), GestureNode()]
    if with_landmarks:
        from rov_teleop_perception.landmark_node import LandmarkNode
        nodes.append(LandmarkNode())
    return nodes


def main(args: list[str] | None = None) -> None:
    argv = rclpy.utilities.remove_ros_args(args if args is not None else sys.argv)[1:]
    parser = argparse.ArgumentParser(
        prog='teleop_composed',
        description='Run simulator, bridge, mapping and gesture nodes (and optionally the '
                    'landmark node) in one process on one executor.')
    parser.add_argument('--no-sim', action='store_true',
                        help='leave the simulator out (the bridge talks to a real vehicle)')
    parser.add_argument('--landmarks', action='store_true',
                        help='also run the landmark node (image input)')
    parser.add_argument('--executor', choices=EXECUTORS, default='single',
                        help='single-threaded (default) or multi-threaded executor')
    parser.add_argument('--threads', type=int, default=4,
                        help="threads of the 'multi' executor (default 4)")
    opts = parser.parse_args(argv)

    rclpy.init(args=args)
    nodes: list[Node] = []
    executor = make_executor(opts.executor, opts.threads)
    try:
        nodes = build_nodes(not opts.no_sim, opts.landmarks)
        for node in nodes:
            executor.add_node(node)
        # With four or five nodes in one interpreter about 200,000 objects exist after
        # start-up: an unfrozen full pass (about 95 ms on an idle core) once starved the
        # mapping node's gamepad callback past its 0.5 s timeout.
        freeze_startup_heap()
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        # Reverse order: the bridge sends neutral to a simulator that is still there.
        for node in reversed(nodes):
            node.destroy_node()
        executor.shutdown()
        rclpy.try_shutdown()


if __name__ == '__main__':
    main()
