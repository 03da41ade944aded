# SPDX-License-Identifier: Apache-2.0
"""Read a rig's records: MAVLink out of the relay's packet trace, events out of the probes.

The relay trace (tether_relay --trace --trace-payload) holds every datagram with the wall
time it was forwarded or dropped; decoding the MAVLink in it shows exactly what reached
the vehicle and when, from the vehicle's side of the tether.
"""
from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
import os
from typing import Any

os.environ.setdefault('MAVLINK20', '1')
from pymavlink.dialects.v20 import ardupilotmega as mavlink


@dataclass(frozen=True)
class Packet:
    t: float  # wall time (s) the relay forwarded or dropped it
    event: str  # 'forward' or 'drop_<reason>'
    size: int
    messages: tuple  # decoded MAVLink messages


def mavlink_packets(trace: Iterable[dict[str, Any]], direction: str) -> list[Packet]:
    """Decode the datagrams of one direction of a trace (each one parsed on its own)."""
    out = []
    for record in trace:
        if record.get('dir') != direction or 'hex' not in record:
            continue
        parser = mavlink.MAVLink(None)
        parser.robust_parsing = True
        try:
            messages = tuple(m for m in parser.parse_buffer(bytes.fromhex(record['hex'])) or []
                             if m.get_type() != 'BAD_DATA')
        except mavlink.MAVError:
            messages = ()
        out.append(Packet(record['t'], record['ev'], record['n'], messages))
    return out


def delivered(packets: Iterable[Packet], kind: str) -> list[tuple[float, Any]]:
    """(time, message) of every message of a kind that was forwarded."""
    return [(p.t, m) for p in packets if p.event == 'forward'
            for m in p.messages if m.get_type() == kind]


def sent(packets: Iterable[Packet], kind: str) -> list[tuple[float, Any]]:
    """(time, message) of every message of a kind that reached the relay, dropped or not."""
    return [(p.t, m) for p in packets for m in p.messages if m.get_type() == kind]


def first(records: Iterable[dict[str, Any]], after: float, **match: Any
          ) -> dict[str, Any] | None:
    """Return the first probe record at or after `after` whose fields equal `match`."""
    for record in records:
        if record.get('t', 0) >= after and all(record.get(k) == v for k, v in match.items()):
            return record
    return None


def percentiles(values: list[float], qs: Iterable[float] = (0.5, 0.99)) -> list[float | None]:
    ordered = sorted(values)
    if not ordered:
        return [None for _ in qs]
    out: list[float | None] = []
    for q in qs:
        pos = q * (len(ordered) - 1)
        low = int(pos)
        high = min(low + 1, len(ordered) - 1)
        out.append(ordered[low] + (ordered[high] - ordered[low]) * (pos - low))
    return out


def command_latencies(commands: list[dict[str, Any]], manual: list[tuple[float, Any]],
                      to_stick) -> list[float]:
    """Return the latency at the vehicle of each change of command.

    That is the arrival of its first MANUAL_CONTROL minus its ROS stamp; `to_stick(record)`
    gives the (x, r) the bridge sends for a command record.
    """
    out = []
    previous = None
    j = 0
    for record in commands:
        stick = to_stick(record)
        if stick == previous:
            continue
        previous = stick
        stamp = record['stamp']
        while j < len(manual) and manual[j][0] < stamp:
            j += 1
        for t, msg in manual[j:]:
            if (msg.x, msg.r) == stick:
                if t - stamp < 5.0:
                    out.append(t - stamp)
                break
    return out
