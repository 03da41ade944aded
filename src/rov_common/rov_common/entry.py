# SPDX-License-Identifier: Apache-2.0
"""One entry point for every node and ROS tool of the suite.

`node_main(SimNode, args, description=..)` runs nodes until a stop; `tool_main(work, ..)`
runs a bounded tool (bag_play, bag_record, the tether probes), whose own `work(tool)` loops
until its work is done and returns the exit code. Both do the same around it; what
node_main does, in order, so that a node's `main` is three lines:

- arguments: the program's own options (`--executor` where it offers a choice, more from
  `options`) before `--ros-args`; a bad ROS argument or parameter file, or a bad
  parameter value at start-up (rov_common.params.ParameterError), exits 1 with one line;
- `rclpy.init`, then the nodes built and spun on the chosen executor
  (rov_common.spin), the Jazzy shape: `except (KeyboardInterrupt,
  ExternalShutdownException)`, `finally` destroy the nodes (their fail-safe stops run
  there: the bridge sends neutral) and `rclpy.try_shutdown()`;
- one way to stop: SIGINT, SIGTERM and SIGHUP all shut the context down from a watcher
  thread (woken by the signal through `signal.set_wakeup_fd`, so a spin blocked in C
  notices at once), and so does the death of the process that started this one
  (`os.getppid()` changes: a main job killed without a chance to clean up). If the
  process has not ended `STOP_DEADLINE` s after the stop, it exits anyway (code 0 where
  the nodes were destroyed and only the interpreter's exit lingered, else 1): a node
  ends within 2 s whatever its peers are doing;
- Python `logging` (the console's web server, the simulator's MAVLink vehicle, the
  tether relay) goes to the first node's rclpy logger, so those lines reach /rosout.

Exit codes: 0 after a stop, 1 for a bad argument or parameter or a forced exit. A tool
returns its own code; one that uses no ROS (`tool_main(.., ros=False)`: bag_info) is
interrupted by the same three signals and exits 128 + the signal's number.
"""
from __future__ import annotations

import argparse
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
import faulthandler
import logging
import os
import select
import signal
import sys
import threading
import time
from typing import NoReturn, TypeVar

import rclpy
from rclpy.context import Context
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions
import rclpy.utilities

from rov_common.params import ParameterError, params_file_problem
from rov_common.spin import add_executor_argument, DEFAULT_EXECUTOR, spin

STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)
# s from a stop (signal, parent gone) to a forced exit where the nodes have not ended
STOP_DEADLINE = 1.5
# s between looks at the parent process
PARENT_PERIOD = 0.2

Made = Node | Sequence[Node]
N = TypeVar('N', bound=Node)


def node_main(make: Callable[..., Made], args: list[str] | None = None, *, description: str,
              epilog: str | None = None, prog: str | None = None,
              executor: str | None = DEFAULT_EXECUTOR,
              executors: Sequence[str] = ('events', 'single'),
              options: Callable[[argparse.ArgumentParser], None] | None = None) -> None:
    """Parse the arguments, then run the nodes `make` builds until a stop; exit.

    make: a Node class or a function returning a node or a list of nodes; it is given the
    parsed options where `options` adds some. executor: the default executor (None: the
    program offers no choice and runs 'single'); executors: the choices of --executor
    (one: no option).
    """
    argv = list(sys.argv if args is None else args)
    prog = prog or _program(argv)
    parser = argparse.ArgumentParser(prog=prog, description=description, epilog=epilog)
    kind = executor or 'single'
    if executor is not None and len(executors) > 1:
        add_executor_argument(parser, default=executor, choices=executors)
    if options is not None:
        options(parser)
    opts = parser.parse_args(user_args(argv, prog))
    kind = getattr(opts, 'executor', kind)
    exit_now(run(lambda: make(opts) if options is not None else make(), argv, kind, prog))


def exit_now(status: int | str) -> NoReturn:
    """End the program with its status once its clean-up is done (a string: exit 1).

    By then the nodes are destroyed and the context is shut down: the DDS participant and
    its shared memory are gone, and the peers have been told. What the interpreter's own
    exit would add is the teardown of Fast DDS's static objects: 0.2 s on an idle machine
    and about a second on a loaded one, most of a node's stop. So stdio and logging are
    flushed and the process ends here. Only for a program's own exit: a `main` called
    from Python code returns instead.
    """
    if isinstance(status, str):
        print(status, file=sys.stderr)
        status = 1
    logging.shutdown()
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):  # a closed pipe or stream: nothing left to say
            pass
    os._exit(status)


def run(make: Callable[[], Made], argv: Sequence[str], kind: str = DEFAULT_EXECUTOR,
        prog: str = 'node') -> int | str:
    """Init rclpy, build and spin the nodes until a stop, clean up; return the exit status.

    The status is 0, or a one-line message (exit 1) for a bad ROS argument or parameter.
    """
    def spin_made(tool: Tool) -> int:
        made = make()
        for node in [made] if isinstance(made, Node) else list(made):
            tool.add(node)
        spin(tool.nodes, kind)
        return 0
    return session(spin_made, argv, prog)


def tool_main(work: Callable[[Tool], int], ros_argv: Sequence[str] | None = None, *,
              prog: str | None = None, ros: bool = True,
              stop_deadline: float | None = STOP_DEADLINE) -> int:
    """Run a bounded tool: `work(tool)` does the work and returns the exit code.

    The tool parses its own options (the bag tools keep a bare `from:=to` that rclpy's
    remove_ros_args would take) and passes the argv for rclpy.init: the program's name and
    the --ros-args part. Around `work` the same as node_main: rclpy.init (a bad ROS
    argument: exit 1, one line), the stop on SIGINT, SIGTERM, SIGHUP or the parent's
    death (`tool.on_stop` callbacks run at once, then the context goes down), Python logging to
    the first node `tool.add` was given, and in the end those nodes destroyed (in reverse)
    and rclpy shut down; a stop ends the tool with its code, or 0 where it raised from the
    shut-down context. stop_deadline: s from a stop to a forced exit (None: none). ros=False:
    no rclpy at all; the three signals interrupt `work` (exit 128 + the signal's number).
    """
    argv = list(sys.argv[:1] if ros_argv is None else ros_argv)
    prog = prog or _program(argv)
    if not ros:
        return _interruptible(work)
    code = session(work, argv, prog, stop_deadline)
    if isinstance(code, str):
        print(code, file=sys.stderr, flush=True)
        return 1
    return code


def session(body: Callable[[Tool], int], argv: Sequence[str], prog: str,
            stop_deadline: float | None = STOP_DEADLINE) -> int | str:
    """Init rclpy, run `body(tool)` until it returns or a stop, clean up; return its status.

    The status is `body`'s, 0 after a stop that ended it with an exception, or a one-line
    message (exit 1) for a bad ROS argument or parameter.
    """
    try:
        # No rclpy signal handlers: StopWatch below answers SIGINT, SIGTERM and SIGHUP
        # the same way (rclpy's own answer only SIGINT and SIGTERM).
        rclpy.init(args=list(argv), signal_handler_options=SignalHandlerOptions.NO)
    except Exception as err:  # noqa: BLE001 - rcl's argument and parameter-file errors
        message = str(err).strip().splitlines()[0] if str(err).strip() else repr(err)
        return f'{prog}: invalid ROS arguments: {message}'
    context = rclpy.get_default_context()
    watch = StopWatch(context, stop_deadline)
    tool = Tool(watch)
    status: int | str = 0
    try:
        status = body(tool)
    except ParameterError as err:
        status = str(err)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception:
        if context.ok() and not watch.stopping:
            raise
        # A stop during start-up: what was being built failed on the shut-down context.
    finally:
        tool.close()
        rclpy.try_shutdown()
        watch.close()
    return status


@dataclass
class Tool:
    """What a tool's work function is handed: the stop, and the keeping of its nodes.

    Without ROS (watch None) there is neither: the signals interrupt it instead.
    """

    watch: StopWatch | None = None
    nodes: list[Node] = field(default_factory=list)
    routed: logging.Handler | None = None

    def add(self, node: N) -> N:
        """Keep `node` (destroyed at the end); the first one gets Python logging."""
        if self.watch is None:
            raise TypeError('tool_main(.., ros=False) runs no nodes')
        self.nodes.append(node)
        if self.routed is None:
            self.routed = route_logging([node])
            self.watch.node = node
        else:
            _log_from(node)
        return node

    def on_stop(self, callback: Callable[[], None]) -> None:
        """Call `callback` at a stop (from the watcher thread), before the context goes down.

        E.g. bag_play's stop, so that no message goes out after the signal.
        """
        if self.watch is not None:
            self.watch.callbacks.append(callback)

    def close(self) -> None:
        """Take the logging handler off and destroy the nodes, newest first."""
        if self.routed is not None:
            logging.getLogger().removeHandler(self.routed)
            self.routed = None
        # Reverse order: in a composed process the bridge sends neutral to a simulator
        # that is still there.
        for node in reversed(self.nodes):
            node.destroy_node()
        self.nodes.clear()


class Interrupted(Exception):  # noqa: N818 - not an error: a signal
    """SIGINT, SIGTERM or SIGHUP during a tool that uses no ROS."""

    def __init__(self, signum: int) -> None:
        super().__init__(signal.Signals(signum).name)
        self.signum = signum


def _interruptible(work: Callable[[Tool], int]) -> int:
    def interrupt(signum, frame) -> None:
        raise Interrupted(signum)
    previous = {sig: signal.signal(sig, interrupt) for sig in STOP_SIGNALS}
    try:
        return work(Tool())
    except Interrupted as stop:
        return 128 + stop.signum
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)


class StopWatch:
    """SIGINT, SIGTERM, SIGHUP and the parent's death: each shuts the context down once.

    The Python-level handlers do nothing themselves: Python writes the signal's number
    to a wakeup pipe from its C handler at once, whatever the main thread is doing (an
    executor waiting in C runs no Python handler until it wakes), and the watcher thread
    reading that pipe shuts the context down, which wakes the executor.
    """

    def __init__(self, context: Context, deadline: float | None = STOP_DEADLINE) -> None:
        self.context = context
        self.deadline = deadline
        self.node: Node | None = None
        self.callbacks: list[Callable[[], None]] = []
        self.stopping = ''
        self._parent = os.getppid()
        self._read, self._write = os.pipe()
        os.set_blocking(self._write, False)
        self._closed = threading.Event()  # the nodes are destroyed
        self._previous = {sig: signal.signal(sig, self._noted) for sig in STOP_SIGNALS}
        self._previous_fd = signal.set_wakeup_fd(self._write, warn_on_full_buffer=False)
        self._thread = threading.Thread(target=self._watch, daemon=True, name='stop_watch')
        self._thread.start()

    @staticmethod
    def _noted(signum, frame) -> None:
        """Python-level handler: the wakeup pipe has told the watcher already."""

    def _watch(self) -> None:
        while not self._closed.is_set():
            ready, _, _ = select.select([self._read], [], [], PARENT_PERIOD)
            if self._closed.is_set():
                return
            if ready:
                data = os.read(self._read, 64)
                signums = [b for b in data if b in STOP_SIGNALS]
                if signums:
                    self.stop(signal.Signals(signums[0]).name)
            elif os.getppid() != self._parent:
                self.stop('the parent process ended')

    def stop(self, why: str) -> None:
        """Shut the context down (once), and exit anyway if the nodes are not gone soon."""
        if self.stopping:
            return
        self.stopping = why
        if self.node is not None:
            try:
                self.node.get_logger().info(f'stopping: {why}')
            except Exception:  # noqa: BLE001 - a logger of a node being destroyed
                pass
        for callback in self.callbacks:
            callback()
        self.context.try_shutdown()
        if self.deadline is not None:
            threading.Thread(target=self._deadline, args=(self.deadline,), daemon=True,
                             name='stop_deadline').start()

    def _deadline(self, deadline: float) -> None:
        # A daemon thread: a process that ends in time ends it too. It outlives close()
        # on purpose, for an exit held up after the clean-up (a thread someone forgot to
        # make a daemon, which the interpreter waits for).
        time.sleep(deadline)
        cleaned = self._closed.is_set()
        print(f'{_program(sys.argv)}: still running {deadline} s after the stop '
              f'({self.stopping}), {"after" if cleaned else "before"} the clean-up: '
              'exiting now; where each thread was:', file=sys.stderr, flush=True)
        # What held the process up, in its log: the one clue to a stop that hangs.
        faulthandler.dump_traceback(file=sys.stderr, all_threads=True)
        os._exit(0 if cleaned else 1)

    def close(self) -> None:
        """Put the handlers back once the nodes are gone."""
        self._closed.set()
        if threading.current_thread() is threading.main_thread():
            signal.set_wakeup_fd(self._previous_fd)
            for sig, previous in self._previous.items():
                signal.signal(sig, previous)
        os.close(self._write)
        self._thread.join(1.0)
        os.close(self._read)


class RosoutHandler(logging.Handler):
    """Send Python logging records to a node's rclpy logger, so they reach /rosout."""

    def __init__(self, node: Node) -> None:
        super().__init__()
        self.logger = node.get_logger()

    def emit(self, record: logging.LogRecord) -> None:
        try:
            text = f'{record.name}: {self.format(record)}'
            if record.levelno >= logging.ERROR:
                self.logger.error(text)
            elif record.levelno >= logging.WARNING:
                self.logger.warning(text)
            elif record.levelno >= logging.INFO:
                self.logger.info(text)
            else:
                self.logger.debug(text)
        except Exception:  # noqa: BLE001 - logging never raises into the caller
            self.handleError(record)


def route_logging(nodes: Sequence[Node], level: int = logging.INFO) -> logging.Handler:
    """Route Python logging to the first node's logger; returns the handler (on root).

    The nodes' own packages log from `level` up (Python's default, WARNING, would keep
    the vehicle's and the console's INFO lines out); other libraries keep WARNING.
    """
    handler = RosoutHandler(nodes[0])
    logging.getLogger().addHandler(handler)
    for node in nodes:
        _log_from(node, level)
    return handler


def _log_from(node: Node, level: int = logging.INFO) -> None:
    package = logging.getLogger(type(node).__module__.split('.')[0])
    if package.level == logging.NOTSET:
        package.setLevel(level)


def user_args(argv: Sequence[str], prog: str) -> list[str]:
    """Return the arguments outside --ros-args; a bad ROS argument exits with one line."""
    problem = params_file_problem(argv)
    if problem:
        sys.exit(f'{prog}: {problem}')
    try:
        return rclpy.utilities.remove_ros_args(list(argv))[1:]
    except Exception as err:  # noqa: BLE001 - rcl's argument parser errors
        text = str(err).strip().splitlines()[0] if str(err).strip() else repr(err)
        sys.exit(f'{prog}: invalid ROS arguments: {text.split(", at /")[0]}')


def _program(argv: Sequence[str]) -> str:
    return os.path.basename(argv[0]) if argv and argv[0] else 'node'

