# SPDX-License-Identifier: Apache-2.0
"""Run console_node with every thread profiled by its own CPU time (for bench_console.py).

Run as: python console_profile.py OUT_DIR [console_node arguments]. Each Python thread
(the ROS executor, the aiohttp server, the JPEG worker) gets a cProfile on
time.thread_time, so waiting costs nothing in it; on exit OUT_DIR holds
<thread name>.prof and threads.txt (native thread id, name) for the per-thread CPU.
"""
import atexit
import cProfile
from pathlib import Path
import sys
import threading
import time

OUT = Path(sys.argv.pop(1))
OUT.mkdir(parents=True, exist_ok=True)
_profiles: list[tuple[str, cProfile.Profile]] = []
_lock = threading.Lock()


def _note(name: str) -> cProfile.Profile:
    profile = cProfile.Profile(time.thread_time)
    with _lock, open(OUT / 'threads.txt', 'a') as f:
        f.write(f'{threading.get_native_id()} {name}\n')
        _profiles.append((name, profile))
    return profile


_thread_run = threading.Thread.run


def _profiled_run(self) -> None:
    profile = _note(self.name)
    profile.enable()
    try:
        _thread_run(self)
    finally:
        profile.disable()


threading.Thread.run = _profiled_run
_main = _note('MAIN')


@atexit.register
def _dump() -> None:
    _main.disable()
    for name, profile in list(_profiles):
        profile.dump_stats(str(OUT / f'{name}.prof'))


if __name__ == '__main__':
    from rov_teleop_console.console_node import main
    sys.argv[0] = 'console_node'
    _main.enable()
    main()
