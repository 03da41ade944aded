# SPDX-License-Identifier: Apache-2.0
"""Per-client outboxes that keep only the newest item of each kind (ROS-free, asyncio).

A browser that reads slowly must never build a backlog, and one that stops reading must
never slow anything else down. Each client has one slot per kind of message (a camera
frame, a telemetry update): a new item replaces the one still waiting, and the count of
replaced items says how many that client skipped. The producer never waits. The
client's sender task takes whatever is waiting, oldest slot first, so a steady stream
of frames cannot starve telemetry, and the other way round.

A slot can be held (hold(kind, until)): its item stays, replaced by newer ones, and is
not taken before the hold is released or expires. The server holds a camera stream
while the page has not yet drawn the frames it was sent: a browser reads its socket
whatever its page does with the messages, so without this a busy page collects seconds
of frames in its own buffers.
"""
from __future__ import annotations

import asyncio
import time
from typing import Any, cast


class ClientQueue:
    """Newest-only slots for one client; put() never blocks, get() waits for an item."""

    def __init__(self, kinds: tuple[str, ...] = ('telemetry', 'frame')) -> None:
        self._slots: dict[str, tuple[int, Any] | None] = {k: None for k in kinds}
        self._order = 0
        self._ready = asyncio.Event()
        self.put_count = {k: 0 for k in kinds}
        self.skipped = {k: 0 for k in kinds}
        self.closed = False
        self._held: dict[str, float] = {}   # kind -> monotonic time the hold expires

    def put(self, kind: str, item: Any) -> bool:
        """Leave an item for the client; returns False where it replaced an unsent one."""
        if self.closed:
            return True
        replaced = self._slots[kind] is not None
        if replaced:
            self.skipped[kind] += 1
        self._order += 1
        self._slots[kind] = (self._order, item)
        self.put_count[kind] += 1
        self._ready.set()
        return not replaced

    def pending(self, kind: str) -> bool:
        return self._slots[kind] is not None

    def hold(self, kind: str, until: float | None) -> None:
        """Hold a slot until the monotonic time `until` (None: release it now)."""
        if until is None:
            if self._held.pop(kind, None) is not None:
                self._ready.set()
        else:
            self._held[kind] = until

    def held(self, kind: str, now: float | None = None) -> bool:
        until = self._held.get(kind)
        if until is None:
            return False
        if (time.monotonic() if now is None else now) >= until:
            del self._held[kind]
            return False
        return True

    def take(self) -> tuple[str, Any] | None:
        """Return the item waiting longest that is not held, or None."""
        now = time.monotonic()
        waiting = [(slot[0], kind) for kind, slot in self._slots.items()
                   if slot is not None and not self.held(kind, now)]
        if not waiting:
            self._ready.clear()
            return None
        _, kind = min(waiting)
        _, item = cast(tuple[int, Any], self._slots[kind])
        self._slots[kind] = None
        if not any(slot is not None for slot in self._slots.values()):
            self._ready.clear()
        return kind, item

    async def get(self) -> tuple[str, Any] | None:
        """Wait for an item; None once the queue is closed."""
        while not self.closed:
            found = self.take()
            if found is not None:
                return found
            # A held item becomes due when its hold expires, without a put to wake us.
            expiry = min((until for kind, until in self._held.items()
                          if self._slots[kind] is not None), default=None)
            if expiry is None:
                await self._ready.wait()
            else:
                try:
                    await asyncio.wait_for(self._ready.wait(),
                                           max(0.0, expiry - time.monotonic()))
                except TimeoutError:
                    pass
        return None

    def close(self) -> None:
        self.closed = True
        self._ready.set()
