# SPDX-License-Identifier: Apache-2.0
"""The simulator's parameter protocol in-process: ArduSub's PARAM_* answers, bytes in/out."""
import math

from pymavlink.dialects.v20 import ardupilotmega as mavlink
import pytest
from rov_sim.mavlink_vehicle import PARAM_TYPES, VehicleEndpoint
from rov_sim.simulator import make_config, Simulator, VEHICLE_PARAMS

pytestmark = pytest.mark.unit
M = mavlink


class Gcs:
    """A GCS on one in-process link of the endpoint: encodes requests, parses answers."""

    def __init__(self, endpoint: VehicleEndpoint, name: str = 'gcs') -> None:
        self.endpoint = endpoint
        self.link = endpoint.add_link(name)
        self.mav = M.MAVLink(None, srcSystem=255, srcComponent=190)
        self.parser = M.MAVLink(None)

    def send(self, msg) -> list:
        self.endpoint.receive(self.link, msg.pack(self.mav))
        return self.answers()

    def answers(self, kind: str = 'PARAM_VALUE') -> list:
        out = self.parser.parse_buffer(self.link.take_output()) or []
        return [m for m in out if m.get_type() == kind]


@pytest.fixture
def vehicle():
    sim = Simulator(make_config({'fs_pilot_input': 2}))
    return sim, VehicleEndpoint(sim)


def test_request_list_answers_every_parameter_with_count_index_and_type(vehicle):
    _, endpoint = vehicle
    gcs = Gcs(endpoint)
    values = gcs.send(gcs.mav.param_request_list_encode(1, 1))
    assert [v.param_id for v in values] == list(VEHICLE_PARAMS)
    assert {v.param_count for v in values} == {len(VEHICLE_PARAMS)}
    assert [v.param_index for v in values] == list(range(len(VEHICLE_PARAMS)))
    by_name = {v.param_id: v for v in values}
    assert by_name['FS_PILOT_TIMEOUT'].param_type == M.MAV_PARAM_TYPE_REAL32
    assert by_name['FS_PILOT_TIMEOUT'].param_value == pytest.approx(3.0)
    assert by_name['SYSID_MYGCS'].param_type == M.MAV_PARAM_TYPE_INT16
    # ArduPilot sends every value as a float, whatever its storage type.
    assert by_name['SYSID_MYGCS'].param_value == 255.0
    assert all(v.param_type == PARAM_TYPES[v.param_id] for v in values)


def test_request_read_by_name_and_by_index(vehicle):
    _, endpoint = vehicle
    gcs = Gcs(endpoint)
    [by_name] = gcs.send(gcs.mav.param_request_read_encode(1, 1, b'FS_PILOT_INPUT', -1))
    assert by_name.param_id == 'FS_PILOT_INPUT' and by_name.param_value == 2.0
    index = list(VEHICLE_PARAMS).index('GRIP_ENABLE')
    [by_index] = gcs.send(gcs.mav.param_request_read_encode(1, 1, b'', index))
    assert by_index.param_id == 'GRIP_ENABLE' and by_index.param_index == index
    assert gcs.send(gcs.mav.param_request_read_encode(1, 1, b'NO_SUCH_PARAM', -1)) == []
    assert gcs.send(gcs.mav.param_request_read_encode(7, 1, b'FS_PILOT_INPUT', -1)) == []


def test_param_set_answers_the_value_in_force_to_every_gcs(vehicle):
    sim, endpoint = vehicle
    gcs, other = Gcs(endpoint, 'a'), Gcs(endpoint, 'b')
    [answer] = gcs.send(gcs.mav.param_set_encode(1, 1, b'FS_PILOT_TIMEOUT', 0.3,
                                                 M.MAV_PARAM_TYPE_REAL32))
    assert answer.param_value == pytest.approx(0.3, abs=1e-6)  # float32 on the wire
    assert sim.config.fs_pilot_timeout == pytest.approx(0.3, abs=1e-6)
    assert [m.param_value for m in other.answers()] == [answer.param_value]
    # Out of ArduSub's documented range: refused, and the answer says what holds.
    [refused] = gcs.send(gcs.mav.param_set_encode(1, 1, b'FS_PILOT_TIMEOUT', 9.0,
                                                  M.MAV_PARAM_TYPE_REAL32))
    assert refused.param_value == pytest.approx(0.3, abs=1e-6)
    # Non-finite values and unknown names get no answer, as from ArduPilot.
    assert gcs.send(gcs.mav.param_set_encode(1, 1, b'FS_PILOT_TIMEOUT', math.nan,
                                             M.MAV_PARAM_TYPE_REAL32)) == []
    assert gcs.send(gcs.mav.param_set_encode(1, 1, b'NO_SUCH_PARAM', 1.0,
                                             M.MAV_PARAM_TYPE_REAL32)) == []


def failsafe_time(sim: Simulator, endpoint: VehicleEndpoint, gcs: Gcs) -> float:
    """Arm, give sticks once, then step until the pilot-input failsafe; its delay (s)."""
    gcs.send(gcs.mav.command_long_encode(1, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0,
                                         1, 0, 0, 0, 0, 0, 0))
    gcs.send(gcs.mav.manual_control_encode(1, 500, 0, 500, 0, 0))
    last_input = sim.time
    assert sim.armed and sim.sticks.x == pytest.approx(0.5)
    while not sim.failsafe_pilot:
        sim.step()
        assert sim.time < last_input + 10
    return sim.time - last_input


def test_a_changed_fs_pilot_timeout_changes_when_the_failsafe_fires(vehicle):
    sim, endpoint = vehicle
    gcs = Gcs(endpoint)
    assert failsafe_time(sim, endpoint, gcs) == pytest.approx(3.0, abs=0.02)
    assert not sim.armed  # FS_PILOT_INPUT 2: disarm
    gcs.send(gcs.mav.param_set_encode(1, 1, b'FS_PILOT_TIMEOUT', 0.5,
                                      M.MAV_PARAM_TYPE_REAL32))
    gcs.send(gcs.mav.param_set_encode(1, 1, b'FS_PILOT_INPUT', 1, M.MAV_PARAM_TYPE_INT8))
    assert failsafe_time(sim, endpoint, gcs) == pytest.approx(0.5, abs=0.02)
    assert sim.armed and sim.sticks.x == 0.0  # FS_PILOT_INPUT 1: neutral, still armed
