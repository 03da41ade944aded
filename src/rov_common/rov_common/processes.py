# SPDX-License-Identifier: Apache-2.0
"""Start and stop the suite's executables as real processes, and find free resources.

Used by the runners in rov_teleop_bringup (the main job, the chain regression) and by
the tests: a child process whose output goes to a file, stopped like Ctrl-C, several
stopped at once (`stop_all`); an unused loopback port; an executable resolved the way
`ros2 run` resolves it; a thread's name as the OS shows it (`name_this_thread`).

A child runs in a session of its own (a Ctrl-C or SIGHUP to the starter's terminal or
process group is the starter's to handle, and it stops its children in order), and is
sent SIGTERM by the kernel when the thread that started it ends (`PR_SET_PDEATHSIG`):
a starter killed without a chance to clean up (SIGKILL, a crash) leaves nothing running.
Start children from a thread that lives as long as they should (the main thread).
"""
from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence
import ctypes
import os
from pathlib import Path
import re
import signal
import socket
import subprocess
import time

# Fast DDS's own log lines ("<date> [RTPS_TRANSPORT_SHM Error] Failed init_port ..."),
# in colour or not. Its shared-memory ports are host-wide, across ROS domains, so two
# participants starting at the same moment anywhere on the host can make one of them log
# this and go on (it takes the next port): noise of the machine, not of the program.
_MIDDLEWARE_LOG = re.compile(r'^(?:\x1b\[[0-9;]*m|\s)*\d{4}-\d\d-\d\d [0-9:.]+ '
                             r'(?:\x1b\[[0-9;]*m)*\[(?:\x1b\[[0-9;]*m)*RTPS_[A-Z_]+')


def program_lines(output: str) -> list[str]:
    """Return the non-blank lines of a process's output, less the middleware's own log."""
    return [line for line in output.splitlines()
            if line.strip() and not _MIDDLEWARE_LOG.match(line)]


_PR_SET_PDEATHSIG = 1
_PR_SET_NAME = 15
_COMM_BYTES = 15            # the kernel keeps 16 bytes of a thread's name, with the NUL
_prctl: Callable[..., int] | None
try:
    _prctl = ctypes.CDLL(None, use_errno=True).prctl
except (OSError, AttributeError):  # not Linux
    _prctl = None


def end_with_parent() -> None:
    """In a child before exec (preexec_fn): get SIGTERM when the parent's thread ends."""
    if _prctl is not None:
        _prctl(_PR_SET_PDEATHSIG, signal.SIGTERM, 0, 0, 0)


def name_this_thread(name: str) -> None:
    """Name the calling thread as the OS shows it (/proc/<pid>/task/<tid>/comm, top)."""
    if _prctl is not None:
        _prctl(_PR_SET_NAME, name.encode()[:_COMM_BYTES], 0, 0, 0)


def executable(package: str, name: str) -> str:
    """Resolve an installed executable as `ros2 run` does: <prefix>/lib/<package>/<name>."""
    from ament_index_python.packages import get_package_prefix
    return os.path.join(get_package_prefix(package), 'lib', package, name)


def free_port(kind: str = 'tcp', host: str = '127.0.0.1') -> int:
    """Return a port nothing listens on now, for 'tcp' or 'udp'."""
    sock_type = socket.SOCK_DGRAM if kind == 'udp' else socket.SOCK_STREAM
    with socket.socket(socket.AF_INET, sock_type) as sock:
        sock.bind((host, 0))
        return sock.getsockname()[1]


class Process:
    """A child process whose output goes to a log file; stopped with SIGINT like Ctrl-C."""

    def __init__(self, name: str, argv: Sequence[str], log_path: Path,
                 env: dict[str, str] | None = None) -> None:
        self.name = name
        self.argv = list(argv)
        self.log_path = Path(log_path)
        self._log = open(self.log_path, 'wb')
        self.proc = subprocess.Popen(self.argv, stdout=self._log, stderr=subprocess.STDOUT,
                                     stdin=subprocess.DEVNULL,
                                     env={**os.environ, **(env or {})},
                                     start_new_session=True, preexec_fn=end_with_parent)

    @property
    def pid(self) -> int:
        return self.proc.pid

    def alive(self) -> bool:
        return self.proc.poll() is None

    def wait(self, timeout: float) -> int | None:
        """Wait for the process to end; return its exit code, or None if still running."""
        try:
            return self.proc.wait(timeout)
        except subprocess.TimeoutExpired:
            return None

    def kill(self) -> None:
        """SIGKILL the whole process group, as a crash would end it."""
        if self.proc.poll() is None:
            os.killpg(self.proc.pid, signal.SIGKILL)
            self.proc.wait()

    def stop(self, timeout: float = 10.0) -> int:
        """SIGINT, then SIGKILL if it does not end in time; returns the exit code."""
        return stop_all([self], timeout)[0]

    def _close_log(self) -> None:
        if not self._log.closed:
            self._log.close()

    def output(self) -> str:
        if not self._log.closed:
            self._log.flush()
        return self.log_path.read_text(errors='replace')

    def tail(self, chars: int = 3000) -> str:
        return self.output()[-chars:]


def stop_all(processes: Iterable[Process], timeout: float = 10.0) -> list[int]:
    """SIGINT every process at once, SIGKILL what has not ended in `timeout` s.

    Returns the exit codes in order. At once, not one after another: a run's nodes end
    in about the time of the slowest, not of their sum.
    """
    processes = list(processes)
    for proc in processes:
        if proc.proc.poll() is None:
            proc.proc.send_signal(signal.SIGINT)
    deadline = time.monotonic() + timeout
    for proc in processes:
        try:
            proc.proc.wait(max(0.0, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            proc.kill()
        proc._close_log()
    return [proc.proc.returncode for proc in processes]
