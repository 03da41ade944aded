# SPDX-License-Identifier: Apache-2.0
"""One way for a node's process to spin: the executor and the start-up heap.

- The executor: `events` (the default of the landmark, gesture, mapping, sim and bridge
  nodes), rclpy's EventsExecutor (`rclpy.experimental.events_executor`), a C++ executor
  that dispatches each ready callback from an event queue instead of rebuilding a wait
  set of every entity at each wake-up; `single`, rclpy's SingleThreadedExecutor (the
  console's, whose guard condition the EventsExecutor cannot take, and the composed
  process's); or `multi`, rclpy's MultiThreadedExecutor (offered by the composed
  process). A program's main (rov_common.entry) offers the choice as `--executor`;
  docs/architecture.md, "Executors", says what each supports.
- The start-up heap (rclpy, message types, numpy, MediaPipe, pymavlink's dialect) is
  frozen out of the garbage collector's full passes before spinning: a full pass over
  35,000-200,000 start-up objects holds the interpreter for several to tens of ms, with
  a command or a frame waiting behind it (docs/benchmarks.md).
- A side node (`SideNode`) for what the EventsExecutor cannot run, on a thread of its own.
"""
from __future__ import annotations

import argparse
from collections.abc import Iterator, Sequence
import contextlib
import gc
import threading

from rclpy.context import Context
from rclpy.executors import (
    Executor,
    ExternalShutdownException,
    MultiThreadedExecutor,
    SingleThreadedExecutor,
)
from rclpy.node import Node

from rov_common.rclpy_compat import RCLError

EXECUTORS = ('events', 'single', 'multi')
DEFAULT_EXECUTOR = 'events'
# threads of the 'multi' executor
MULTI_THREADS = 4
# s; only bounds how late the loop notices a shutdown that did not wake it
SPIN_ONCE_TIMEOUT = 0.5


class _SingleThreaded(SingleThreadedExecutor):
    """SingleThreadedExecutor whose finaliser survives a Ctrl-C inside its constructor.

    A Ctrl-C landing in Executor.__init__ leaves a half-built executor whose __del__
    fails with AttributeError '_sigint_gc'; the class default makes it a no-op then.
    """

    _sigint_gc = None


_EXECUTOR_HELP = {'events': 'EventsExecutor', 'single': 'SingleThreadedExecutor',
                  'multi': f'MultiThreadedExecutor, {MULTI_THREADS} threads'}


def add_executor_argument(parser: argparse.ArgumentParser,
                          default: str = DEFAULT_EXECUTOR,
                          choices: Sequence[str] = ('events', 'single')) -> None:
    """Offer --executor on a node's command line."""
    named = ', '.join(f"'{kind}' ({_EXECUTOR_HELP[kind]})" for kind in choices)
    parser.add_argument('--executor', choices=tuple(choices), default=default,
                        help=f'rclpy executor: {named}; default {default!r}')


def make_executor(kind: str = DEFAULT_EXECUTOR, context: Context | None = None) -> Executor:
    """Return a new executor of this kind, on `context` (default: rclpy's global one)."""
    if kind == 'events':
        from rclpy.experimental.events_executor import EventsExecutor
        return EventsExecutor(context=context)
    if kind == 'single':
        return _SingleThreaded(context=context)
    if kind == 'multi':
        return MultiThreadedExecutor(num_threads=MULTI_THREADS, context=context)
    raise ValueError(f'executor must be one of {", ".join(EXECUTORS)}, not {kind!r}')


def freeze_startup_heap() -> None:
    """Keep every object alive now out of the garbage collector's full passes."""
    gc.collect()
    gc.freeze()


def spin(nodes: Node | Sequence[Node], kind: str | None = None) -> None:
    """Freeze the start-up heap and spin the nodes until shutdown, Ctrl-C or SIGTERM.

    KeyboardInterrupt and ExternalShutdownException propagate to the caller
    (rov_common.entry), which destroys the nodes (their fail-safe stops run there) and
    shuts rclpy down.
    """
    kind = kind or DEFAULT_EXECUTOR
    executor = None
    try:
        nodes = [nodes] if isinstance(nodes, Node) else list(nodes)
        executor = make_executor(kind)
        for node in nodes:
            executor.add_node(node)
        context = nodes[0].context
        freeze_startup_heap()
        with _ended_by_shutdown(context):
            if kind == 'events':
                spin_events(executor, context)
            else:
                executor.spin()
    finally:
        if executor is not None:
            executor.shutdown()


@contextlib.contextmanager
def _ended_by_shutdown(context: Context) -> Iterator[None]:
    """Turn a callback's RCLError after the context shut down into the shutdown it is.

    A signal shuts the context down from rclpy's handler while a callback may be running:
    that callback's next publish fails ("publisher's context is invalid"). The node is
    ending anyway, so it ends as from any other shutdown, not with a traceback and a
    non-zero exit; the same error while the context is still up is a real one.
    """
    try:
        yield
    except RCLError:
        if context.ok():
            raise
        raise ExternalShutdownException() from None


def spin_events(executor: Executor, context: Context) -> None:
    """Spin an EventsExecutor until its context shuts down (SIGINT, SIGTERM, shutdown).

    Its own spin() (rclpy 7.1.6 here) dispatches no callback and keeps the interpreter
    lock: a timer never fires and another thread blocks in publish (docs/architecture.md,
    "Executors"). spin_once() dispatches the ready events or returns at the timeout,
    without the lock while it waits, and a shutdown wakes it at once.
    """
    while context.ok():
        executor.spin_once(timeout_sec=SPIN_ONCE_TIMEOUT)
    raise ExternalShutdownException()


@contextlib.contextmanager
def spinning_in_background(executor: Executor, period: float = 0.05) -> Iterator[None]:
    """Spin `executor` on a daemon thread for the length of a `with` block.

    For a test's or a benchmark's own nodes, beside the work of its main thread. The spin
    has ended when the block has: an executor shut down under a running spin() had its
    guard condition destroyed while a callback in flight was about to trigger it
    (InvalidHandle in the spin thread).
    """
    running = threading.Event()
    running.set()

    def loop() -> None:
        while running.is_set():
            executor.spin_once(timeout_sec=period)
    thread = threading.Thread(target=loop, daemon=True, name='spinning_in_background')
    thread.start()
    try:
        yield
    finally:
        running.clear()
        thread.join(5.0)


class SideNode:
    """A second node beside `parent`, spun by a SingleThreadedExecutor on its own thread.

    For the callbacks the parent's EventsExecutor cannot run (coroutine services, guard
    conditions): create them on `node` under the parent's resolved names
    (`parent.resolve_service_name('~/x')`), and clients see no difference, whatever
    executor spins the parent. The node is named `<parent><suffix>`, takes no global ROS
    arguments (a `__node:=` remap would give it the parent's name) and serves no
    parameters. `destroy()` ends the spin, then the node.
    """

    def __init__(self, parent: Node, suffix: str, period: float = SPIN_ONCE_TIMEOUT) -> None:
        self.node = Node(parent.get_name() + suffix, namespace=parent.get_namespace(),
                         context=parent.context, use_global_arguments=False,
                         start_parameter_services=False, enable_rosout=False)
        self.executor = _SingleThreaded(context=parent.context)
        self.executor.add_node(self.node)
        # Its callback ends the current spin_once at once (Executor.wake() only has the
        # wait looked at again, until its timeout).
        self._stop = self.node.create_guard_condition(lambda: None)
        self._running = threading.Event()
        self._running.set()
        self._period = period
        self._thread = threading.Thread(target=self._spin, daemon=True,
                                        name=f'{self.node.get_name()}_spin')
        self._thread.start()

    def _spin(self) -> None:
        try:
            while self._running.is_set() and self.node.context.ok():
                self.executor.spin_once(timeout_sec=self._period)
        except (ExternalShutdownException, RCLError):
            pass    # the context went down under the spin: the process is stopping

    def destroy(self) -> None:
        self._running.clear()
        self._stop.trigger()
        self._thread.join(5.0)
        self.executor.shutdown()
        self.node.destroy_node()
