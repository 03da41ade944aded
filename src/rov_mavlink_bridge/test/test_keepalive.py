# SPDX-License-Identifier: Apache-2.0
"""The thin link's keepalive on the budgeted ticks, on a synthetic clock (no ROS, no socket).

The core runs its real VehicleLink and MAVLink encoder; only the wire is a recorder that
stamps each message with the synthetic time, and the ticks are driven by the test.
"""
import math
from pathlib import Path
import random

from pymavlink.dialects.v20 import ardupilotmega as mavlink
import pytest
from rov_mavlink_bridge.bridge_core import BridgeCore, CoreConfig
from rov_mavlink_bridge.bridge_node import check_parameters, PARAMS
from rov_mavlink_bridge.connection import LinkSpec
from rov_mavlink_bridge.vehicle_link import VehicleLink
import yaml

pytestmark = [pytest.mark.unit, pytest.mark.timeout(60)]

TICK = 0.2  # s, bridge_thin.yaml's control_rate of 5 Hz
LOOP_KINDS = ('MANUAL_CONTROL', 'COMMAND_LONG', 'SET_POSITION_TARGET_GLOBAL_INT')


class Clock:
    def __init__(self) -> None:
        self.t = 1000.0

    def __call__(self) -> float:
        return self.t


class RecordingWire:
    """A transport that keeps each message written, with the synthetic time it left."""

    def __init__(self, clock: Clock) -> None:
        self.clock = clock
        self.parser = mavlink.MAVLink(None)
        self.parser.robust_parsing = True
        self.sent: list[tuple[float, str, int, object]] = []

    def write(self, data: bytes) -> int:
        for msg in self.parser.parse_buffer(data) or []:
            self.sent.append((self.clock(), msg.get_type(), len(msg.get_msgbuf()), msg))
        return len(data)

    def read(self, timeout: float) -> bytes:
        return b''

    def close(self) -> None:
        pass


def thin_core(keepalive_period: float) -> tuple[BridgeCore, Clock, RecordingWire]:
    clock = Clock()
    wire = RecordingWire(clock)
    link = VehicleLink(LinkSpec('tcp', '127.0.0.1', 9))  # never started: no I/O thread
    link._transport = wire  # the wire of a connected link, written by VehicleLink.send
    link.state.system_id = 1
    config = CoreConfig(control_rate=1.0 / TICK, send_immediately=False,
                        suppress_unchanged=True, keepalive_period=keepalive_period,
                        pilot_timeout=3.0, stale_timeout=1.0, depth_rate=0.5,
                        gripper_refresh=0.0, command_budget=120.0,
                        tilt_min_change=math.radians(2.0))
    return BridgeCore(link, config, monotonic=clock), clock, wire


def run_busy_aux(core: BridgeCore, clock: Clock, ticks: int, seed: int) -> None:
    """Sticks held still; tilt changing every tick, gripper toggling, a depth target.

    Ticks come with up to 30 ms of jitter either way, as a loaded machine gives them.
    """
    rng = random.Random(seed)
    start = clock.t
    for k in range(ticks):
        clock.t = start + k * TICK + rng.uniform(-0.03, 0.03)
        core.set_velocity(0.2, 0.0, 0.0, 0.0, 1)
        core.set_tilt(math.radians(-40.0 + 5.0 * (k % 16)), 1)
        core.set_gripper(1.0 if (k // 3) % 2 else -1.0, 1)
        if k % 10 == 0:
            core.set_depth(-1.5 - 0.1 * (k % 3), 1)
        core._tick(clock.t)


@pytest.mark.parametrize('keepalive_period', [0.6, 1.0])
@pytest.mark.parametrize('seed', [1, 2])
def test_keepalive_is_never_a_tick_late_behind_busy_aux_commands(keepalive_period, seed):
    core, clock, wire = thin_core(keepalive_period)
    run_busy_aux(core, clock, 600, seed)  # 120 s of ticks
    manual = [t for t, kind, _, _ in wire.sent if kind == 'MANUAL_CONTROL']
    gaps = [b - a for a, b in zip(manual, manual[1:])]
    assert len(manual) >= 600 * TICK / (keepalive_period + TICK), len(manual)
    # Never later than the period plus one tick (and the ticks' own jitter): one keepalive
    # lost then leaves 2 x that at the vehicle, under FS_PILOT_TIMEOUT 3 s.
    assert max(gaps) <= keepalive_period + TICK + 0.07, sorted(gaps)[-5:]
    assert 2 * max(gaps) < core.config.pilot_timeout - 0.5, max(gaps)
    assert core.keepalive_overdraws == 0  # the reservation alone kept it paid
    longs = [m for _, kind, _, m in wire.sent if kind == 'COMMAND_LONG']
    tilts = [m for m in longs if m.command == mavlink.MAV_CMD_DO_MOUNT_CONTROL]
    servos = {round(m.param2) for m in longs if m.command == mavlink.MAV_CMD_DO_SET_SERVO}
    assert len(tilts) >= 30 and len(servos) >= 2, (len(tilts), servos)  # aux kept going
    assert any(kind == 'SET_POSITION_TARGET_GLOBAL_INT' for _, kind, _, _ in wire.sent)


@pytest.mark.parametrize('keepalive_period', [0.6, 1.0])
def test_busy_aux_and_keepalive_stay_within_the_command_budget(keepalive_period):
    core, clock, wire = thin_core(keepalive_period)
    run_busy_aux(core, clock, 600, seed=3)
    loop = [(t, size) for t, kind, size, _ in wire.sent if kind in LOOP_KINDS]
    # Any 10 s window: at most the budget plus the one burst the tokens may hold.
    cap = 48.0 + 120.0 * TICK
    for t0, _ in loop:
        window = sum(size for t, size in loop if t0 <= t < t0 + 10.0)
        assert window <= 120.0 * 10.0 + cap, (t0, window)


def test_a_due_keepalive_goes_even_on_an_overdrawn_budget():
    # Something outside the ticks' accounting took the bytes (here: an overdraw of 200 B,
    # as a burst of retried requests would): the keepalive still leaves on time.
    core, clock, wire = thin_core(0.6)
    run_busy_aux(core, clock, 50, seed=4)
    core._tokens = -200.0
    last = max(t for t, kind, _, _ in wire.sent if kind == 'MANUAL_CONTROL')
    run_busy_aux(core, clock, 10, seed=5)
    manual = [t for t, kind, _, _ in wire.sent if kind == 'MANUAL_CONTROL' and t > last]
    assert manual and manual[0] - last <= 0.6 + TICK + 0.07, (manual, last)
    assert core.keepalive_overdraws >= 1
    # and nothing else went out while the budget was overdrawn
    others = [kind for t, kind, _, _ in wire.sent if t > last and kind != 'MANUAL_CONTROL']
    assert len(others) <= 2, others


CONFIG = Path(__file__).resolve().parents[1] / 'config'


def _profile_values(name: str) -> dict:
    values = {p.name: p.default for p in PARAMS}
    path = CONFIG / name
    values.update(yaml.safe_load(path.read_text())['mavlink_bridge']['ros__parameters'])
    return values


@pytest.mark.parametrize('profile', ['bridge.yaml', 'bridge_thin.yaml'])
def test_the_shipped_profiles_pass_the_keepalive_rule(profile):
    assert check_parameters(_profile_values(profile)) is None


def test_a_keepalive_one_loss_could_fire_the_failsafe_with_is_refused():
    values = _profile_values('bridge_thin.yaml')
    values['keepalive_period'] = 1.4  # 2 x 1.4 + 0.2 = 3.0, not under 3.0
    error = check_parameters(values)
    assert error is not None and 'pilot_timeout=3 s' in error and '3 s' in error, error
    values['keepalive_period'] = 1.3
    assert check_parameters(values) is None
