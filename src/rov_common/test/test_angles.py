# SPDX-License-Identifier: Apache-2.0
import math

import pytest
from rov_common.angles import (
    euler_from_quaternion,
    quaternion_from_euler,
    quaternion_multiply,
    unit_quaternion,
    wrap_angle,
    yaw_from_quaternion,
)

pytestmark = [pytest.mark.unit, pytest.mark.timeout(10)]


@pytest.mark.parametrize('angles', [(0.0, 0.0, 0.0), (0.3, -0.4, 2.5), (-1.0, 1.2, -3.0)])
def test_euler_round_trip(angles):
    q = quaternion_from_euler(*angles)
    assert math.sqrt(sum(c * c for c in q)) == pytest.approx(1.0, abs=1e-12)
    assert euler_from_quaternion(*q) == pytest.approx(angles, abs=1e-9)
    assert yaw_from_quaternion(*q) == pytest.approx(angles[2], abs=1e-9)


def test_multiply_composes_yaws():
    q = quaternion_multiply(quaternion_from_euler(0, 0, 0.5), quaternion_from_euler(0, 0, 0.25))
    assert yaw_from_quaternion(*q) == pytest.approx(0.75, abs=1e-12)


def test_wrap_and_unit():
    assert wrap_angle(3 * math.pi) == pytest.approx(-math.pi)
    assert wrap_angle(-0.5) == pytest.approx(-0.5)
    assert unit_quaternion((0, 0, 0, 2.0)) is None
    assert unit_quaternion((0, 0, math.nan, 1.0)) is None
    assert unit_quaternion((0, 0, 0, 1.05)) == pytest.approx((0, 0, 0, 1.0))
