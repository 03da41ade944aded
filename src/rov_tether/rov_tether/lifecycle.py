# SPDX-License-Identifier: Apache-2.0
"""Start-or-clean-up: what a rig made before a failed start is undone before the error."""
from __future__ import annotations

from typing import Any, Self


class StartsOrCleansUp:
    """start() runs _start(); if that fails in any way, stop() undoes what it made.

    Namespaces and relay processes outlive the Python object that made them, so a start
    that fails half-way (or is interrupted) must remove what exists before the error
    propagates. Subclasses write _start() and an idempotent stop() that copes with a
    partial start.
    """

    def _start(self) -> None:
        raise NotImplementedError

    def stop(self) -> Any:
        raise NotImplementedError

    def start(self) -> Self:
        try:
            self._start()
        except BaseException:
            self.stop()
            raise
        return self
