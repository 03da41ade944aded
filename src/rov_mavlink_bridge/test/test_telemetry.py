# SPDX-License-Identifier: Apache-2.0
import math

import pytest
from rov_mavlink_bridge.link_stats import ByteRate, LatencyStats, percentile, SequenceLoss

from rov_mavlink_bridge import telemetry as t

pytestmark = pytest.mark.unit


def yaw_of(q):
    return t.quaternion_yaw(q)


def test_heading_north_is_enu_yaw_90_deg():
    q = t.ned_frd_to_enu_flu(0.0, 0.0, 0.0)
    assert yaw_of(q) == pytest.approx(math.pi / 2)
    # east in NED (yaw 90 deg) is yaw 0 in ENU
    assert yaw_of(t.ned_frd_to_enu_flu(0.0, 0.0, math.pi / 2)) == pytest.approx(0.0, abs=1e-9)
    # turning clockwise (NED yaw +) is turning right: ENU yaw decreases
    assert yaw_of(t.ned_frd_to_enu_flu(0, 0, 0.3)) == pytest.approx(math.pi / 2 - 0.3)


def test_nose_up_is_negative_pitch_in_flu():
    q = t.ned_frd_to_enu_flu(0.0, 0.2, math.pi / 2)  # facing east, nose up 0.2 rad
    forward = t._rotate(q, (1.0, 0.0, 0.0))
    assert forward[2] == pytest.approx(math.sin(0.2))  # nose points up in ENU
    assert forward[0] == pytest.approx(math.cos(0.2))  # and east


def test_roll_right_side_down():
    q = t.ned_frd_to_enu_flu(0.3, 0.0, math.pi / 2)  # facing east, rolled right 0.3 rad
    left = t._rotate(q, (0.0, 1.0, 0.0))
    assert left[2] == pytest.approx(math.sin(0.3))  # the left side rises


def test_unit_quaternions():
    for r, p, y in ((0.1, -0.4, 2.0), (-1.0, 0.5, -3.0)):
        q = t.ned_frd_to_enu_flu(r, p, y)
        assert sum(v * v for v in q) == pytest.approx(1.0)


def test_body_and_world_vectors():
    assert t.frd_to_flu(1.0, 2.0, 3.0) == (1.0, -2.0, -3.0)
    assert t.ned_to_enu(1.0, 2.0, 3.0) == (2.0, 1.0, -3.0)
    q = t.ned_frd_to_enu_flu(0, 0, 0)  # facing north = ENU +y
    body = t.rotate_inverse(q, (0.0, 1.0, 0.0))
    assert body == pytest.approx((1.0, 0.0, 0.0), abs=1e-9)


def test_pressure_to_depth():
    assert t.pressure_to_depth(1522.0, 1024.0, 1000.0) == pytest.approx(5.078, abs=1e-3)
    assert t.pressure_to_depth(1013.25, 1013.25, 1025.0) == 0.0
    with pytest.raises(ValueError):
        t.pressure_to_depth(1100, 1000, 0.0)


def test_camtilt():
    limit = math.radians(45)
    assert t.camtilt_to_angle(0.5, 'normalized', limit) == pytest.approx(0.0)
    assert t.camtilt_to_angle(0.0, 'normalized', limit) == pytest.approx(limit)
    assert t.camtilt_to_angle(30.0, 'degrees', limit) == pytest.approx(math.radians(30))
    with pytest.raises(ValueError):
        t.camtilt_to_angle(0.0, 'furlongs', limit)


def test_modes():
    assert t.MODES['alt_hold'] == 2 and t.MODES['manual'] == 19
    assert t.mode_name(9) == 'surface' and t.mode_name(77) == 'mode_77'


def test_local_origin():
    origin = t.LocalOrigin()
    assert origin.to_enu(473977420, 85455940) == (0.0, 0.0)
    east, north = origin.to_enu(473977420 + 900, 85455940)
    assert north == pytest.approx(10.0, abs=0.1) and east == pytest.approx(0.0)


def test_sequence_loss_wraps_and_ignores_restarts():
    loss = SequenceLoss()
    for seq in (250, 251, 252, 255, 0, 1, 3):  # lost 253, 254, 2
        loss.update(1, 1, seq)
    assert loss.lost == 3 and loss.received == 7
    assert loss.loss_percent == pytest.approx(30.0)
    loss.update(1, 1, 3)  # duplicate / restart: not 255 lost
    assert loss.lost == 3
    loss.update(1, 2, 100)  # another component has its own counter
    assert loss.lost == 3


def test_byte_rate_window():
    rate = ByteRate(window=2.0)
    rate.add(0.0, 100)
    rate.add(1.0, 100)
    assert rate.rate(1.0) == pytest.approx(100.0)
    assert rate.rate(2.5) == pytest.approx(50.0)
    assert rate.total == 200


def test_latency_percentiles():
    assert math.isnan(percentile([], 50))
    stats = LatencyStats(size=100)
    for i in range(200):
        stats.add(i / 1000)
    assert stats.count == 200 and len(stats.values()) == 100
    assert stats.p(50) == pytest.approx(0.1495)
    assert stats.p(100) == pytest.approx(0.199)


def test_mav_severity_maps_to_log_levels_and_names():
    levels = [t.log_level(s) for s in range(8)]
    assert levels == [t.LOG_FATAL, t.LOG_FATAL, t.LOG_ERROR, t.LOG_ERROR, t.LOG_WARN,
                      t.LOG_INFO, t.LOG_INFO, t.LOG_DEBUG]
    assert t.log_level(42) == t.LOG_WARN  # unknown: the pilot should read it
    assert t.severity_name(2) == 'CRITICAL' and t.severity_name(42) == 'UNKNOWN'
    assert t.statustext_text('Arming motors\x00\x00') == 'Arming motors'
    assert t.statustext_text(b'Leak \xff\x00junk') == 'Leak \ufffd'
