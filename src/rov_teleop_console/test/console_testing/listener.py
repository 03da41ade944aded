# SPDX-License-Identifier: Apache-2.0
"""A test's own node in a context of its own, spun on a thread: a run's topics from outside.

Subclasses create their subscriptions on `self.node` in their `__init__` after calling
this one; `close()` ends the spin, then the node and the context.
"""
import threading


class Listener:
    """A node named `name` in its own context (ROS domain `domain`, default the caller's)."""

    def __init__(self, name: str, domain: int | None = None) -> None:
        import rclpy
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.node import Node
        self.context = Context()
        if domain is None:
            rclpy.init(context=self.context)
        else:
            rclpy.init(context=self.context, domain_id=domain)
        self.node = Node(name, context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _spin(self) -> None:
        while not self._stop.is_set():
            self.executor.spin_once(timeout_sec=0.05)

    def close(self) -> None:
        import rclpy
        self._stop.set()
        self._thread.join(5)
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)
