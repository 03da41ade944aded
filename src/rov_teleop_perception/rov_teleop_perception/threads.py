# SPDX-License-Identifier: Apache-2.0
"""The perception core's helper threads, named and prioritised as the OS sees them.

Python threads carry the process's name in /proc (and in top, perf, bench_chain.py's
run-queue figures) until Python 3.14; naming them there tells the face's thread and the
palm search apart from the frame's own.
"""
from concurrent.futures import ThreadPoolExecutor
import os
import threading

from rov_common.processes import name_this_thread


def lower_thread_priority(steps: int) -> None:
    """Make the calling thread `steps` nicer (at most 19); threads it creates inherit it.

    Raising niceness needs no privilege. Only this thread changes, not the process.
    """
    if steps <= 0:
        return
    tid = threading.get_native_id()
    try:
        now = os.getpriority(os.PRIO_PROCESS, tid)
        os.setpriority(os.PRIO_PROCESS, tid, min(19, now + steps))
    except OSError:
        pass    # a platform without per-thread niceness: the thread still runs


def _start_helper(name: str, niceness: int) -> None:
    name_this_thread(name)
    lower_thread_priority(niceness)


def helper_pool(name: str, niceness: int = 0) -> ThreadPoolExecutor:
    """Return a one-thread pool whose thread is called `name` and runs `niceness` nicer."""
    return ThreadPoolExecutor(max_workers=1, thread_name_prefix=name,
                              initializer=_start_helper, initargs=(name, int(niceness)))
