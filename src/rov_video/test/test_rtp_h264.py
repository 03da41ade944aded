# SPDX-License-Identifier: Apache-2.0
"""RFC 6184 packetizer and depacketizer, and the RFC 8285 capture-time extension."""
import random
import struct

import pytest
from rov_video.rtp_h264 import (
    build_rtp,
    capture_time_element,
    FU_A,
    H264Depacketizer,
    H264Packetizer,
    join_annexb,
    ns_to_ntp,
    ntp_to_ns,
    parse_rtp,
    RtpError,
    RtpPacket,
    split_annexb,
    STAP_A,
)

pytestmark = pytest.mark.unit

SPS = bytes([0x67, 0x42, 0xC0, 0x1E]) + bytes(range(10))
PPS = bytes([0x68, 0xCE, 0x3C, 0x80])


def idr(size: int, seed: int = 0) -> bytes:
    rng = random.Random(seed)
    return bytes([0x65]) + bytes(rng.randrange(1, 256) for _ in range(size - 1))


def slice_p(size: int, seed: int = 1) -> bytes:
    rng = random.Random(seed)
    return bytes([0x41]) + bytes(rng.randrange(1, 256) for _ in range(size - 1))


def keyframe(size: int = 5000, seed: int = 0) -> bytes:
    return join_annexb([SPS, PPS, idr(size, seed)])


def delta(size: int = 800, seed: int = 1) -> bytes:
    return join_annexb([slice_p(size, seed)])


def test_annexb_split_with_3_and_4_byte_start_codes():
    data = b'\x00\x00\x00\x01' + SPS + b'\x00\x00\x01' + PPS + b'\x00\x00\x01' + idr(50)
    assert split_annexb(data) == [SPS, PPS, idr(50)]
    assert split_annexb(join_annexb([SPS, PPS])) == [SPS, PPS]
    assert split_annexb(b'') == []


def test_ntp_round_trip_is_exact_to_the_nanosecond():
    for ns in (0, 1, 999_999_999, 1_766_570_000_123_456_789, 12_345):
        assert ntp_to_ns(ns_to_ntp(ns)) == ns


def test_rtp_header_fields_and_extension_round_trip():
    packet = RtpPacket(96, True, 65535, 0xFFFFFFFF, 0x12345678, b'\x41abc',
                       {1: capture_time_element(123_456_789_000)})
    data = build_rtp(packet)
    assert data[0] == 0x90 and data[1] == 0x80 | 96
    assert parse_rtp(data) == packet
    plain = build_rtp(RtpPacket(96, False, 7, 9, 1, b'\x41x'))
    assert len(plain) == 14 and parse_rtp(plain).extensions == {}


@pytest.mark.parametrize('data, reason', [
    (b'', 'shorter'), (b'\x80' * 11, 'shorter'), (b'\x40' + b'\x00' * 20, 'version'),
    (b'\x90\x60' + b'\x00' * 10 + b'\xbe\xde\x00\x05', 'extension'),
    (b'\x8f\x60' + b'\x00' * 12, 'CSRC'), (b'\xa0\x60' + b'\x00' * 10 + b'\x41\x09', 'padding'),
])
def test_malformed_rtp_is_refused_with_a_reason(data, reason):
    with pytest.raises(RtpError, match=reason):
        parse_rtp(data)


def test_small_units_aggregate_into_stap_a_and_large_ones_fragment():
    packetizer = H264Packetizer(ssrc=5, sequence=65534, max_payload=1200)
    packets = [parse_rtp(d) for d in packetizer.packetize(keyframe(5000), 9000, None)]
    assert packets[0].payload[0] & 0x1F == STAP_A
    assert all(p.payload[0] & 0x1F == FU_A for p in packets[1:])
    assert all(len(p.payload) <= 1200 for p in packets)
    assert [p.marker for p in packets] == [False] * (len(packets) - 1) + [True]
    assert [p.sequence for p in packets[:3]] == [65534, 65535, 0]  # wraps
    assert {p.timestamp for p in packets} == {9000} and {p.ssrc for p in packets} == {5}
    assert {p.payload_type for p in packets} == {96}
    # FU-A: start bit on the first fragment, end bit on the last, type of the IDR.
    assert packets[1].payload[1] == 0x80 | 5 and packets[-1].payload[1] == 0x40 | 5


def test_without_aggregation_each_small_unit_is_a_single_nal_packet():
    packetizer = H264Packetizer(aggregate=False)
    packets = [parse_rtp(d) for d in packetizer.packetize([SPS, PPS, slice_p(300)], 1)]
    assert [p.payload for p in packets] == [SPS, PPS, slice_p(300)]


@pytest.mark.parametrize('max_payload', [64, 1200, 1400])
@pytest.mark.parametrize('aggregate', [True, False])
def test_round_trip_of_a_stream(max_payload, aggregate):
    packetizer = H264Packetizer(max_payload=max_payload, aggregate=aggregate)
    depacketizer = H264Depacketizer()
    units = [keyframe(7000, 0)] + [delta(300 + 500 * i, i) for i in range(1, 6)]
    out = []
    for i, unit in enumerate(units):
        for d in packetizer.packetize(unit, 3000 * i, 10**9 + i * 33_000_000):
            out += depacketizer.push(d, arrival_ns=i)
    assert [u.data for u in out] == units
    assert [u.keyframe for u in out] == [True] + [False] * 5
    assert [u.capture_time_ns for u in out] == [10**9 + i * 33_000_000 for i in range(6)]
    assert [u.rtp_timestamp for u in out] == [3000 * i for i in range(6)]
    assert depacketizer.stats.lost == depacketizer.stats.malformed == 0


def test_without_the_extension_there_is_no_capture_time():
    packetizer = H264Packetizer(capture_time_extension_id=0)
    data = packetizer.packetize(keyframe(), 0, capture_time_ns=123)
    assert parse_rtp(data[0]).extensions == {}
    plain = H264Depacketizer()
    assert [u.capture_time_ns for d in data for u in plain.push(d, 0)] == [None]
    # A receiver that does not read the extension ignores it.
    ignoring = H264Depacketizer(capture_time_extension_id=0)
    with_ext = H264Packetizer().packetize(keyframe(), 0, capture_time_ns=123)
    assert [u.capture_time_ns for d in with_ext for u in ignoring.push(d, 0)] == [None]


def test_a_lost_packet_drops_its_unit_and_everything_until_the_next_keyframe():
    packetizer = H264Packetizer()
    depacketizer = H264Depacketizer()
    stream = [keyframe(4000, 0), delta(3000, 1), delta(600, 2), keyframe(4000, 3),
              delta(600, 4)]
    got = []
    for i, unit in enumerate(stream):
        datagrams = packetizer.packetize(unit, 3000 * i)
        if i == 1:
            del datagrams[1]  # a fragment in the middle of the first P frame
        for d in datagrams:
            got += depacketizer.push(d, 0)
    assert [u.data for u in got] == [stream[0], stream[3], stream[4]]
    assert depacketizer.stats.lost == 1
    assert depacketizer.stats.dropped_units == 2  # the damaged one and the next P frame


def test_a_lost_marker_packet_is_noticed_at_the_next_timestamp():
    packetizer = H264Packetizer()
    depacketizer = H264Depacketizer()
    got = []
    for i, unit in enumerate([keyframe(3000, 0), keyframe(3000, 1), keyframe(3000, 2)]):
        datagrams = packetizer.packetize(unit, 3000 * i)
        if i == 1:
            datagrams.pop()  # the end of the second unit
        for d in datagrams:
            got += depacketizer.push(d, 0)
    assert [u.rtp_timestamp for u in got] == [0, 6000]


def test_late_and_duplicated_packets_are_dropped_and_counted():
    packetizer = H264Packetizer(aggregate=False)
    depacketizer = H264Depacketizer()
    first = packetizer.packetize(keyframe(500), 0)
    assert len([u for d in first for u in depacketizer.push(d, 0)]) == 1
    second = packetizer.packetize(delta(200), 3000)
    assert depacketizer.push(first[-1], 0) == []  # a duplicate from the past
    assert len(depacketizer.push(second[0], 0)) == 1
    assert depacketizer.stats.late == 1 and depacketizer.stats.lost == 0


def test_a_new_ssrc_is_a_restart_that_waits_for_a_keyframe():
    depacketizer = H264Depacketizer()
    old = H264Packetizer(ssrc=1)
    for d in old.packetize(keyframe(), 0) + old.packetize(delta(), 3000)[:1]:
        depacketizer.push(d, 0)
    new = H264Packetizer(ssrc=2)
    got = [u for d in new.packetize(delta(), 100) for u in depacketizer.push(d, 0)]
    got += [u for d in new.packetize(keyframe(), 3100) for u in depacketizer.push(d, 0)]
    assert [u.ssrc for u in got] == [2] and got[0].keyframe
    assert depacketizer.stats.restarts == 1 and depacketizer.stats.lost == 0


def test_a_sequence_jump_on_the_same_ssrc_is_a_restart_not_loss():
    depacketizer = H264Depacketizer()
    packetizer = H264Packetizer(ssrc=9, sequence=100)
    for d in packetizer.packetize(keyframe(), 0):
        depacketizer.push(d, 0)
    packetizer.sequence = 40000
    got = [u for d in packetizer.packetize(keyframe(), 3000) for u in depacketizer.push(d, 0)]
    assert len(got) == 1 and depacketizer.stats.restarts == 1 and depacketizer.stats.lost == 0


def rtp(payload: bytes, seq: int, marker: bool = True, ts: int = 0) -> bytes:
    return build_rtp(RtpPacket(96, marker, seq, ts, 77, payload))


@pytest.mark.parametrize('payload', [
    b'',  # empty
    bytes([STAP_A]) + struct.pack('!H', 50) + b'\x67\x01',  # unit larger than the packet
    bytes([STAP_A, 0x00]),  # size cut short
    bytes([STAP_A]),  # empty STAP-A
    bytes([FU_A]),  # FU-A without header
    bytes([25, 0, 0]),  # STAP-B
    bytes([29, 0x85, 1]),  # FU-B
    bytes([0, 1, 2]),  # type 0
])
def test_malformed_payloads_are_counted_and_never_raise(payload):
    depacketizer = H264Depacketizer()
    packetizer = H264Packetizer(ssrc=77, sequence=0)
    for d in packetizer.packetize(keyframe(), 0):
        depacketizer.push(d, 0)
    assert depacketizer.push(rtp(payload, packetizer.sequence, ts=3000), 0) == []
    assert depacketizer.stats.malformed == 1 and depacketizer.stats.lost == 0
    # The next keyframe comes through all the same.
    packetizer.sequence += 1
    got = [u for d in packetizer.packetize(keyframe(), 6000) for u in depacketizer.push(d, 0)]
    assert len(got) == 1


def test_random_garbage_never_raises_and_the_stream_recovers():
    rng = random.Random(4)
    depacketizer = H264Depacketizer()
    packetizer = H264Packetizer()
    for _ in range(3000):
        size = rng.randrange(0, 200)
        data = bytearray(rng.randrange(256) for _ in range(size))
        if data and rng.random() < 0.5:
            data[0] = 0x80 | (data[0] & 0x3F)  # looks like RTP version 2
        depacketizer.push(bytes(data), 0)
    datagrams = packetizer.packetize(keyframe(), 0)
    # A truncated copy of every packet first, then the real ones.
    for d in datagrams:
        depacketizer.push(d[:rng.randrange(1, len(d))], 0)
    got = [u for d in datagrams for u in depacketizer.push(d, 0)]
    got += [u for d in packetizer.packetize(keyframe(), 3000) for u in depacketizer.push(d, 0)]
    assert got and got[-1].data == keyframe()
    assert depacketizer.stats.malformed > 0


def test_an_unfinished_fragment_damages_its_unit():
    depacketizer = H264Depacketizer()
    start = bytes([0x60 | FU_A, 0x80 | 5]) + b'abc'
    single = rtp(bytes([0x65]) + b'x' * 10, 1, True)
    assert depacketizer.push(rtp(start, 0, marker=False), 0) == []
    assert depacketizer.push(single, 0) == []  # FU-A start without end, then another NAL
    assert depacketizer.stats.malformed == 1
    assert len(depacketizer.push(rtp(bytes([0x65]) + b'y' * 10, 2, True, ts=5), 0)) == 1


def test_the_arrival_time_is_that_of_the_first_packet():
    packetizer = H264Packetizer()
    depacketizer = H264Depacketizer()
    out = []
    for i, d in enumerate(packetizer.packetize(keyframe(5000), 0)):
        out += depacketizer.push(d, arrival_ns=1000 + i)
    assert out[0].arrival_ns == 1000 and out[0].packets > 3


def test_packetizer_refuses_bad_settings():
    with pytest.raises(ValueError, match='max_payload'):
        H264Packetizer(max_payload=10)
    with pytest.raises(ValueError, match='payload type'):
        H264Packetizer(payload_type=200)


def test_a_stray_packet_of_another_source_costs_the_stream_nothing():
    packetizer = H264Packetizer(ssrc=1)
    depacketizer = H264Depacketizer()
    stray = H264Packetizer(ssrc=2, sequence=500)
    got = []
    for i, unit in enumerate([keyframe(3000, 0), delta(900, 1), delta(900, 2)]):
        datagrams = packetizer.packetize(unit, 3000 * i)
        if i == 1:
            datagrams.insert(0, stray.packetize(delta(100), 77)[0])
            # and one that jumps far in the stream's own numbering
            far = H264Packetizer(ssrc=1, sequence=packetizer.sequence + 20000)
            datagrams.insert(1, far.packetize(delta(100), 78)[0])
        for d in datagrams:
            got += depacketizer.push(d, 0)
    assert [u.rtp_timestamp for u in got] == [0, 3000, 6000]
    assert depacketizer.stats.restarts == 0 and depacketizer.stats.dropped_units == 0
    assert depacketizer.stats.stray == 1  # the second replaced the first as the candidate
