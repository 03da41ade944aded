# SPDX-License-Identifier: Apache-2.0
"""The bridge says a state change once: a depth target reached is one line per arrival.

Before: "depth target ... m reached" went to the log at the command rate while the
operator held the depth stick and the vehicle followed the moving target within
tolerance (28 lines in one run of the bundled session, most of them in one dive).
"""
import pytest
from rov_mavlink_bridge.bridge_core import BridgeCore, CoreConfig
from rov_mavlink_bridge.connection import LinkSpec
from rov_mavlink_bridge.vehicle_link import VehicleLink

pytestmark = [pytest.mark.unit, pytest.mark.timeout(30)]
RATE = 25.0  # Hz, the mapping node's command rate


def reached_lines(track: list[tuple[float, float]]) -> list[str]:
    """Feed (target, vehicle depth) pairs at the command rate; return the 'reached' lines."""
    events: list[tuple[str, str]] = []
    link = VehicleLink(LinkSpec('tcp', '127.0.0.1', 9))  # never started: nothing is sent
    clock = [100.0]
    core = BridgeCore(link, CoreConfig(depth_tolerance=0.1), monotonic=lambda: clock[0],
                      on_event=lambda level, text: events.append((level, text)))
    for target, depth in track:
        clock[0] += 1.0 / RATE
        core.set_depth(-target, 0)
        core.depth = depth
        core._pursue_depth(clock[0])
    return [text for level, text in events if 'reached' in text]


def test_a_dive_followed_within_tolerance_is_one_arrival():
    # 4 s of dive from 0.5 m to 1.5 m at 0.25 m/s, the vehicle 5 cm behind, then a hold.
    dive = [(0.5 + 0.01 * i, 0.45 + 0.01 * i) for i in range(100)]
    hold = [(1.5, 1.5)] * 50
    lines = reached_lines([(0.5, 0.5)] * 10 + dive + hold)
    assert len(lines) == 1, lines


def test_leaving_the_target_and_coming_back_is_a_second_arrival():
    there = [(1.0, 1.0)] * 10
    away = [(2.0, 1.0 + 0.1 * i) for i in range(11)]  # the vehicle dives 1 m to 2.0 m
    lines = reached_lines(there + away + [(2.0, 2.0)] * 10)
    assert lines == ['depth target 1.00 m reached', 'depth target 2.00 m reached'], lines


def test_wobbling_at_the_edge_of_the_tolerance_is_no_new_arrival():
    wobble = [(1.0, 1.0 + (0.12 if i % 2 else 0.08)) for i in range(50)]
    assert len(reached_lines(wobble)) == 1
