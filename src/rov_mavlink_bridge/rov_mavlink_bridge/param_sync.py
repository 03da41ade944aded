# SPDX-License-Identifier: Apache-2.0
"""Set one vehicle parameter on connect and keep asking until the vehicle confirms it.

ArduPilot answers a PARAM_SET with a PARAM_VALUE carrying the value now in force (also
when it refused or clamped the value). The value counts as set only when such an answer,
received after our latest PARAM_SET, equals what we asked for (to float32 precision).
Until then the PARAM_SET is re-sent every retry_period, at most `attempts` times; after
that the state is 'failed' and says why, and it stays failed (reported on the bridge's
diagnostics and vehicle/state) until the next connect. Driven by the control loop's tick:
nothing here blocks.
"""
from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
import struct
import threading

from rov_mavlink_bridge.vehicle_link import VehicleLink

IDLE, PENDING, CONFIRMED, FAILED = 'idle', 'pending', 'confirmed', 'failed'


def as_float32(value: float) -> float:
    """Return the value as MAVLink's REAL32 param_value carries it."""
    return struct.unpack('<f', struct.pack('<f', value))[0]


@dataclass(frozen=True)
class SyncStatus:
    name: str
    wanted: float
    state: str
    attempts: int
    vehicle_value: float | None  # what the vehicle last said it holds (None: no answer)
    detail: str


class ParamSync:
    """One parameter the bridge sets on every connect, confirmed by PARAM_VALUE."""

    def __init__(self, link: VehicleLink, name: str, value: float, *, attempts: int = 5,
                 retry_period: float = 1.0,
                 on_event: Callable[[str, str], None] | None = None) -> None:
        self.link = link
        self.name = name
        self.value = float(value)
        self.max_attempts = attempts
        self.retry_period = retry_period
        self.on_event = on_event or (lambda level, text: None)
        self._lock = threading.Lock()
        self._state = IDLE
        self._attempts = 0
        self._last_send = 0.0
        self._vehicle_value: float | None = None
        self._detail = 'not connected'

    def restart(self, value: float | None = None) -> None:
        """Start over (a new connect, or a new wanted value); the next tick sends."""
        with self._lock:
            if value is not None:
                self.value = float(value)
            self._state = PENDING
            self._attempts = 0
            self._last_send = 0.0
            self._detail = 'PARAM_SET not yet answered'

    def reset(self) -> None:
        with self._lock:
            self._state = IDLE
            self._detail = 'not connected'

    def tick(self, now: float) -> None:
        with self._lock:
            if self._state != PENDING or not self.link.state.connected:
                return  # attempts are not spent on a vehicle that is not there
            answer = self.link.param(self.name)
            if self._attempts and answer is not None and answer.received >= self._last_send:
                self._vehicle_value = answer.value
                if abs(answer.value - as_float32(self.value)) <= 1e-6 * max(1.0,
                                                                            abs(self.value)):
                    self._state = CONFIRMED
                    self._detail = f'vehicle confirmed {self.name}={answer.value:g}'
                    event = ('info', self._detail)
                else:
                    self._detail = (f'vehicle holds {self.name}={answer.value:g}, '
                                    f'asked {self.value:g}')
                    event = None
                    if self._attempts >= self.max_attempts:
                        event = self._fail()
                if event:
                    self._emit(event)
                    return
            if self._attempts and now - self._last_send < self.retry_period:
                return
            if self._attempts >= self.max_attempts:
                self._emit(self._fail())
                return
            if self.link.send_param_set(self.name, self.value) is not None:
                self._attempts += 1
                self._last_send = now

    def _fail(self) -> tuple[str, str]:
        self._state = FAILED
        if self._vehicle_value is None:
            self._detail = (f'{self.name}={self.value:g} not confirmed: no PARAM_VALUE '
                            f'after {self._attempts} PARAM_SET')
        else:
            self._detail = (f'{self.name}={self.value:g} not confirmed: the vehicle '
                            f'holds {self._vehicle_value:g} after {self._attempts} '
                            'PARAM_SET')
        return 'error', self._detail

    def _emit(self, event: tuple[str, str]) -> None:
        # Called with the lock held; the sink only logs.
        self.on_event(*event)

    def status(self) -> SyncStatus:
        with self._lock:
            return SyncStatus(self.name, self.value, self._state, self._attempts,
                              self._vehicle_value, self._detail)
