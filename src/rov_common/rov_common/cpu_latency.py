# SPDX-License-Identifier: Apache-2.0
"""Keep the CPUs out of deep idle while a deadline matters (Linux PM QoS).

A process that writes a 32-bit number of microseconds to /dev/cpu_dma_latency, and keeps
the file open, asks the kernel not to let any CPU enter an idle state whose wake-up takes
longer than that. 0 means the CPUs poll instead of halting. The request ends when the
file is closed, so a process that dies takes its request with it: nothing is left set.

Why it matters here (docs/perception.md, "Waking up between frames"): every node of the
chain sleeps for most of each 33 ms camera period. On this project's machine (a virtual
machine whose idle CPUs halt) a small piece of Python work ran about 50 times slower
right after a 33 ms sleep than back to back, and about 10 times slower with a request of
0 held; MediaPipe's models and every DDS hop pay the same price after each frame's gap.

The cost is power: a polling CPU never rests. A topside computer on mains power can
afford it; one on battery may not, so every user of this module can turn it off.
"""
import os
from pathlib import Path
import struct

DEVICE = Path('/dev/cpu_dma_latency')
# The kernel's own limit for a request (PM_QOS_DEFAULT_VALUE is 2,000 s in us).
MAX_US = 2_000_000_000


def current_limit_us(device: Path = DEVICE) -> int:
    """Return the limit in force now, the smallest of every process's request (us)."""
    with open(device, 'rb') as f:
        return struct.unpack('=i', f.read(4))[0]


class CpuLatencyRequest:
    """One request for a wake-up latency of at most `max_us`, held until release()."""

    def __init__(self, max_us: int, device: Path = DEVICE) -> None:
        if isinstance(max_us, bool) or not isinstance(max_us, int) or \
                not 0 <= max_us <= MAX_US:
            raise ValueError(f'max_us must be an integer in [0, {MAX_US}], not {max_us!r}')
        self.max_us = max_us
        self.device = Path(device)
        self._fd: int | None = None
        self.error = ''

    @property
    def held(self) -> bool:
        return self._fd is not None

    def hold(self) -> bool:
        """Make the request; False (and `error` says why) when the kernel refuses it.

        A refusal is not fatal to the caller: the system works, only with the slower
        wake-ups. Writing the device needs root or a udev rule that grants it.
        """
        if self._fd is not None:
            return True
        try:
            fd = os.open(self.device, os.O_WRONLY | os.O_CLOEXEC)
        except OSError as exc:
            self.error = f'cannot open {self.device}: {exc.strerror or exc}'
            return False
        try:
            os.write(fd, struct.pack('=i', self.max_us))
        except OSError as exc:
            os.close(fd)
            self.error = f'cannot write {self.device}: {exc.strerror or exc}'
            return False
        self._fd, self.error = fd, ''
        return True

    def release(self) -> None:
        """End the request (closing the file is what ends it)."""
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None

    def status(self) -> str:
        """One line for logs and diagnostics."""
        if self._fd is not None:
            return f'held at {self.max_us} us'
        return f'not held: {self.error}' if self.error else 'not held'

    def __enter__(self) -> 'CpuLatencyRequest':
        self.hold()
        return self

    def __exit__(self, *exc: object) -> None:
        self.release()
