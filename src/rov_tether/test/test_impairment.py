# SPDX-License-Identifier: Apache-2.0
"""The per-direction model on a virtual clock: loss rates, bursts, FIFO, cap, outages."""
import random

import pytest
from rov_tether.impairment import Link, Schedule
from rov_tether.profile import Burst, Impairment, Outage

pytestmark = pytest.mark.unit


def run(imp, n=20000, period=0.01, size=30, outages=(), seed=3, stream=False):
    link = Link(imp, Schedule(tuple(outages), 0.0), random.Random(seed), stream=stream)
    out = []
    for i in range(n):
        now = i * period
        for due in link.submit(size, now):
            if link.deliver(size, due, now):
                out.append((now, due))
    c = link.counters
    assert c.received + c.duplicated == c.forwarded + c.dropped  # every packet accounted
    return link, out


def test_clean_forwards_everything_at_once():
    link, out = run(Impairment(), n=100)
    assert link.counters.forwarded == 100 and link.counters.delayed == 0
    assert all(due == now for now, due in out)


def test_random_loss_rate_and_delay_bounds():
    link, out = run(Impairment(delay=0.2, jitter=0.05, loss=0.05))
    c = link.counters
    assert c.dropped_loss / c.received == pytest.approx(0.05, abs=0.006)
    delays = [due - now for now, due in out]
    assert min(delays) >= 0.15 - 1e-9
    # FIFO: a late packet holds the ones behind it, never more than one jitter span.
    assert max(delays) <= 0.25 + 1e-9
    dues = [due for _, due in out]
    assert dues == sorted(dues)


def test_same_seed_same_decisions():
    imp = Impairment(delay=0.1, jitter=0.05, loss=0.1, duplicate=0.05)
    assert run(imp, n=2000, seed=9)[1] == run(imp, n=2000, seed=9)[1]
    assert run(imp, n=2000, seed=9)[1] != run(imp, n=2000, seed=10)[1]


def test_gilbert_elliott_losses_come_in_bursts():
    burst = Burst(p_enter=0.01, p_leave=0.25)
    link = Link(Impairment(burst=burst), Schedule((), 0.0), random.Random(5))
    lost = []
    for i in range(40000):
        lost.append(not link.submit(20, i * 0.01))
    rate = sum(lost) / len(lost)
    assert rate == pytest.approx(burst.mean_loss, rel=0.15)
    runs, length = [], 0
    for x in lost:
        if x:
            length += 1
        elif length:
            runs.append(length)
            length = 0
    assert sum(runs) / len(runs) == pytest.approx(1 / burst.p_leave, rel=0.2)
    assert link.counters.dropped_burst == sum(lost)


def test_duplicates_and_reordering_are_counted():
    link, out = run(Impairment(delay=0.05, duplicate=0.1, reorder=0.1, reorder_delay=0.05),
                    n=5000)
    c = link.counters
    assert c.duplicated / c.received == pytest.approx(0.1, abs=0.02)
    assert c.reordered / (c.received + c.duplicated) == pytest.approx(0.1, abs=0.02)
    dues = [due for _, due in out]
    assert dues != sorted(dues)


def test_bandwidth_cap_serialises_and_tail_drops():
    # 1200 bit/s = 150 B/s; offered 30 B every 0.1 s = 300 B/s: half must go.
    link, out = run(Impairment(bandwidth=1200, queue_bytes=300), n=600, period=0.1)
    c = link.counters
    seconds = 60.0
    assert c.bytes_out / seconds == pytest.approx(150, rel=0.05)
    assert c.dropped_queue > 0
    gaps = [b[1] - a[1] for a, b in zip(out, out[1:])]
    assert min(gaps) >= 30 * 8 / 1200 - 1e-9  # one packet's serialisation time apart


def test_outage_drops_arrivals_and_packets_in_flight():
    link, out = run(Impairment(delay=0.5), n=1000, period=0.01,
                    outages=[Outage(2.0, 3.0)])
    c = link.counters
    assert all(not (2.0 <= due < 5.0) for _, due in out)
    assert c.dropped_outage == pytest.approx(350, abs=2)  # all sent in [1.5, 5) s
    # Nothing sent before the outage arrives after it: no backlog.
    assert all(now >= 4.5 - 1e-9 for now, due in out if due >= 5.0)


def test_stream_stalls_during_an_outage_and_loses_nothing():
    link, out = run(Impairment(delay=0.1, loss=0.5), n=1000, period=0.01,
                    outages=[Outage(2.0, 3.0)], stream=True)
    c = link.counters
    assert c.forwarded == 1000 and c.dropped == 0
    assert c.stalled_outage > 0
    assert all(not (2.0 <= due < 5.0) for _, due in out)


def test_schedule_restart_moves_the_outages():
    schedule = Schedule((Outage(1.0, 2.0),), epoch=100.0)
    assert schedule.dark_until(101.5) == pytest.approx(103.0)
    schedule.restart(200.0)
    assert schedule.dark_until(101.5) is None
    assert schedule.dark_until(201.0) == pytest.approx(203.0)


def test_checksums_completed_for_a_veth_frame():
    import struct

    from rov_tether.relay import _checksum, complete_checksums
    ip = bytearray(struct.pack('!BBHHHBBH4s4s', 0x45, 0, 20 + 8 + 4, 1, 0, 64, 17, 0,
                               bytes([10, 77, 0, 1]), bytes([10, 77, 0, 2])))
    udp = struct.pack('!HHHH', 7400, 7401, 12, 0xBEEF) + b'data'
    frame = b'\x02' * 12 + b'\x08\x00' + bytes(ip) + udp
    fixed = complete_checksums(frame)
    assert fixed[14 + 20 + 6:14 + 20 + 8] == b'\0\0'  # IPv4 UDP: no checksum is valid
    tcp = bytearray(struct.pack('!HHIIBBHHH', 1, 2, 0, 0, 0x50, 0x18, 100, 0xDEAD, 0) + b'x')
    ip_tcp = bytearray(ip)
    ip_tcp[9] = 6
    ip_tcp[2:4] = struct.pack('!H', 20 + len(tcp))
    frame = b'\x02' * 12 + b'\x08\x00' + bytes(ip_tcp) + bytes(tcp)
    fixed = complete_checksums(frame)
    segment = fixed[34:]
    pseudo = bytes(ip_tcp[12:20]) + struct.pack('!BBH', 0, 6, len(segment))
    assert _checksum(pseudo + segment) == 0  # a valid TCP checksum sums to zero
    arp = b'\x02' * 12 + b'\x08\x06' + b'\0' * 28
    assert complete_checksums(arp) == arp
