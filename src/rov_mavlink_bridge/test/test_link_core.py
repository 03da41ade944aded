# SPDX-License-Identifier: Apache-2.0
"""BridgeCore + VehicleLink against a raw MAVLink peer on a real TCP socket (no ROS)."""
from collections.abc import Callable
import hashlib
import math
import socket
import threading
import time

from pymavlink.dialects.v20 import ardupilotmega as mavlink
import pytest
from rov_mavlink_bridge.bridge_core import BridgeCore, budget_burst, CoreConfig, MANUAL_BYTES
from rov_mavlink_bridge.commands import arm_command, CommandError, Scaling, set_mode_command
from rov_mavlink_bridge.connection import LinkSpec
from rov_mavlink_bridge.vehicle_link import VehicleLink

pytestmark = pytest.mark.e2e  # real MAVLink over real sockets

KEY = hashlib.sha256(b'open sesame').digest()


@pytest.fixture
def bridge(request):
    made = []

    def make(port: int, config: CoreConfig | None = None, **link_kwargs) -> BridgeCore:
        events: list[tuple[str, str]] = []
        rejects: list[tuple[str, str]] = []
        link_kwargs.setdefault('reconnect_period', 0.2)
        link = VehicleLink(LinkSpec('tcp', '127.0.0.1', port),
                           on_event=lambda lvl, txt: events.append((lvl, txt)),
                           on_reject=lambda cat, det: rejects.append((cat, det)),
                           **link_kwargs)
        core = BridgeCore(link, config or CoreConfig(),
                          on_event=lambda lvl, txt: events.append((lvl, txt)))
        link.on_message = core.on_message
        core.events, core.rejects = events, rejects
        core.start()
        made.append(core)
        return core

    yield make
    for core in made:
        core.stop()


def test_identifies_as_gcs_and_streams_manual_control(fake_vehicle, bridge, wait):
    vehicle = fake_vehicle()
    core = bridge(vehicle.port)
    assert wait(lambda: core.link.state.connected, 10)
    assert core.link.target_system == 1
    start = time.monotonic()
    time.sleep(2.2)
    beats = [m for m in vehicle.messages('HEARTBEAT', start)]
    assert 2 <= len(beats) <= 4
    assert all(m.type == mavlink.MAV_TYPE_GCS and m.get_srcSystem() == 255 for m in beats)
    controls = vehicle.messages('MANUAL_CONTROL', start)
    assert 33 <= len(controls) <= 70  # 30 Hz for 2.2 s (66), with room for a loaded machine
    assert all(m.target == 1 and (m.x, m.y, m.z, m.r) == (0, 0, 500, 0) for m in controls)


def test_new_command_goes_out_at_once_with_rep103_signs(fake_vehicle, bridge, wait):
    vehicle = fake_vehicle()
    scaling = Scaling(max_forward_speed=1.0, max_lateral_speed=1.0, max_yaw_rate=1.3)
    # A slow rate with nothing to repeat: the last send is over a period old, so a new
    # command may go at once (immediate sends are limited to the control rate).
    core = bridge(vehicle.port, CoreConfig(scaling=scaling, control_rate=2.0,
                                           suppress_unchanged=True, keepalive_period=2.0))
    assert wait(lambda: core.link.state.connected, 10)
    assert wait(lambda: vehicle.messages('MANUAL_CONTROL'), 5)  # the first (neutral) send
    time.sleep(0.7)
    sent = time.monotonic()
    core.set_velocity(0.5, 0.2, 0.0, 0.65, time.time_ns())
    assert wait(lambda: any(m.x == 500 for m in vehicle.messages('MANUAL_CONTROL', sent)), 5)
    arrival = next(t for t, m in vehicle.received
                   if m.get_type() == 'MANUAL_CONTROL' and m.x == 500)
    assert arrival - sent < 0.25  # well before the 0.5 s period
    mc = next(m for m in vehicle.messages('MANUAL_CONTROL', sent) if m.x == 500)
    assert (mc.y, mc.z, mc.r) == (-200, 500, -500)
    assert core.latency.count == 1 and 0 <= core.latency.p(50) < 1.0


def test_latency_is_measured_once_per_causing_stamp(fake_vehicle, bridge, wait):
    # The mapping node republishes a command on its timer with the stamp of its newest
    # input; only the first message a frame caused is that frame's latency.
    vehicle = fake_vehicle()
    # At 2 Hz the send limit may hold a command for up to 0.5 s, the default stale_timeout:
    # a late control thread then sends it as neutral, which has no latency. Here the
    # command must stay fresh while it waits.
    core = bridge(vehicle.port, CoreConfig(control_rate=2.0, stale_timeout=5.0))
    assert wait(lambda: core.link.state.connected, 10)
    frame = time.time_ns()
    core.set_velocity(0.3, 0.0, 0.0, 0.0, frame)
    assert wait(lambda: core.latency.count == 1, 5)
    core.set_velocity(0.31, 0.0, 0.0, 0.0, frame)  # same frame, republished
    assert wait(lambda: any(m.x != 0 and m.x != 300 for m in vehicle.messages(
        'MANUAL_CONTROL', 0)), 5)
    assert core.latency.count == 1
    core.set_velocity(0.32, 0.0, 0.0, 0.0, time.time_ns())  # a new frame
    assert wait(lambda: core.latency.count == 2, 5)


def test_stale_commands_become_neutral(fake_vehicle, bridge, wait):
    vehicle = fake_vehicle()
    core = bridge(vehicle.port, CoreConfig(stale_timeout=0.3))
    assert wait(lambda: core.link.state.connected, 10)
    t0 = time.monotonic()
    core.set_velocity(1.0, 0.0, 0.0, 0.0, 0)
    core.set_gripper(1.0, 0)
    assert wait(lambda: any(m.x == 1000 for m in vehicle.messages('MANUAL_CONTROL', t0)), 5)
    time.sleep(1.0)
    controls = [(t, m) for t, m in vehicle.received if m.get_type() == 'MANUAL_CONTROL'
                and t >= t0]
    last_moving = max(t for t, m in controls if m.x == 1000)
    assert last_moving - t0 < 0.3 + 0.4  # the timeout plus scheduling slack
    assert (controls[-1][1].x, controls[-1][1].z) == (0, 500)
    servos = [m for m in vehicle.messages('COMMAND_LONG', t0)
              if m.command == mavlink.MAV_CMD_DO_SET_SERVO]
    pwms = [m.param2 for m in servos]  # (a 1500 from start-up may come first)
    assert 1100.0 in pwms and pwms[-1] == 1500.0 and pwms.index(1100.0) < len(pwms) - 1
    assert all(m.param1 == 11 for m in servos)
    assert any('neutral' in text for _, text in core.events)


def test_nan_command_is_refused_and_sticks_go_neutral(fake_vehicle, bridge, wait):
    vehicle = fake_vehicle()
    core = bridge(vehicle.port)
    assert wait(lambda: core.link.state.connected, 10)
    core.set_velocity(0.8, 0.0, 0.0, 0.0, 0)
    with pytest.raises(CommandError):
        core.set_velocity(math.nan, 0.0, 0.0, 0.0, 0)
    with pytest.raises(CommandError):
        core.set_gripper(math.inf, 0)
    time.sleep(0.1)  # what was already on the wire
    t0 = time.monotonic()
    time.sleep(0.3)
    after = vehicle.messages('MANUAL_CONTROL', t0)
    assert after and all((m.x, m.z) == (0, 500) for m in after)


def test_garbage_and_truncated_bytes_are_rejected(fake_vehicle, bridge, wait):
    vehicle = fake_vehicle()
    core = bridge(vehicle.port)
    assert wait(lambda: core.link.state.connected, 10)
    good = vehicle._mav.heartbeat_encode(12, 3, 0, 19, 4).pack(vehicle._mav)
    vehicle.send_raw(b'\x00\x01garbage\xff' * 20)
    vehicle.send_raw(good[:7])  # a truncated frame
    vehicle.send_raw(bytes(range(256)))
    corrupt = bytearray(good)
    corrupt[-1] ^= 0xFF  # bad CRC
    vehicle.send_raw(bytes(corrupt))
    assert wait(lambda: core.link.rejected.get('bad data', 0) >= 2, 5)
    beats = core.link.state.heartbeats
    assert wait(lambda: core.link.state.heartbeats >= beats + 3, 5)  # still parsing
    assert core.link.state.connected


def test_other_system_ids_are_ignored(fake_vehicle, bridge, wait):
    vehicle = fake_vehicle()
    core = bridge(vehicle.port)
    assert wait(lambda: core.link.state.connected, 10)
    other = mavlink.MAVLink(None, srcSystem=42, srcComponent=1)
    vehicle.send_raw(other.heartbeat_encode(12, 3, 128, 0, 4).pack(other))
    vehicle.send_raw(other.command_ack_encode(400, 0).pack(other))
    gcs = mavlink.MAVLink(None, srcSystem=255, srcComponent=1)  # someone spoofing us
    vehicle.send_raw(gcs.heartbeat_encode(6, 8, 0, 0, 4).pack(gcs))
    assert wait(lambda: core.link.rejected.get('other system', 0) >= 2, 5)
    assert wait(lambda: core.link.rejected.get('own system id', 0) >= 1, 5)
    assert core.link.target_system == 1 and not core.link.state.armed


def test_fixed_target_system_ignores_other_vehicles(fake_vehicle, bridge, wait):
    vehicle = fake_vehicle(system_id=3)
    core = bridge(vehicle.port, target_system=2)
    assert wait(lambda: core.link.rejected.get('other system', 0) >= 2, 10)
    assert not core.link.state.connected


def test_ack_and_mode_services(fake_vehicle, bridge, wait):
    vehicle = fake_vehicle()
    core = bridge(vehicle.port)
    assert wait(lambda: core.link.state.connected, 10)
    assert core.link.request(arm_command(True), 3.0).result == 0
    assert core.link.wait_heartbeat(lambda s: s.armed, 3.0) is not None
    assert core.link.request(set_mode_command(2), 3.0).result == 0
    assert core.link.wait_heartbeat(lambda s: s.custom_mode == 2, 3.0) is not None
    vehicle.ack_result = 2  # DENIED
    outcome = core.link.request(arm_command(False), 3.0)
    assert outcome.result == 2 and outcome.attempts == 1
    assert core.link.state.armed


def arm_sends(vehicle, since: float = 0.0) -> list:
    return [m for m in vehicle.messages('COMMAND_LONG', since)
            if m.command == mavlink.MAV_CMD_COMPONENT_ARM_DISARM]


def test_request_is_retried_through_loss_until_acknowledged(fake_vehicle, bridge, wait):
    vehicle = fake_vehicle()
    core = bridge(vehicle.port)
    assert wait(lambda: core.link.state.connected, 10)
    vehicle.drop_commands = 3  # the first three COMMAND_LONGs are lost on the way
    outcome = core.link.request(arm_command(True), 5.0, retry_period=0.2)
    assert outcome.result == 0 and outcome.attempts == 4
    # Four sends reached the socket, each with the next confirmation; the 4th got through.
    assert [m.confirmation for m in arm_sends(vehicle)] == [0, 1, 2, 3]
    assert vehicle.armed and vehicle.arm_transitions == 1


def test_request_without_any_answer_fails_in_bounded_time(fake_vehicle, bridge, wait):
    vehicle = fake_vehicle()
    core = bridge(vehicle.port)
    assert wait(lambda: core.link.state.connected, 10)
    vehicle.ack_result = None  # a vehicle (or link) that never answers
    t0 = time.monotonic()
    outcome = core.link.request(arm_command(True), 1.0, retry_period=0.25)
    assert outcome.result is None and 3 <= outcome.attempts <= 5
    assert time.monotonic() - t0 < 1.5


def test_duplicate_ack_of_a_retry_is_not_taken_for_the_next_request(fake_vehicle, bridge,
                                                                    wait):
    vehicle = fake_vehicle()
    core = bridge(vehicle.port)
    assert wait(lambda: core.link.state.connected, 10)
    vehicle.duplicate_acks = True  # the vehicle answers the original and its retry
    first = core.link.request(arm_command(True), 3.0)
    assert first.result == 0
    # Every send is answered twice and one answer was taken; on a loaded machine the link
    # may also have re-sent before the first answer came. The vehicle answers in the order
    # it reads and the link reads in order, so once a later request of another command is
    # answered, every answer to the arm request is in (and dropped). ('ack unmatched'
    # alone cannot tell: the link's own message-interval commands are answered twice too.)
    owed = 2 * first.attempts - 1
    assert core.link.request(set_mode_command(vehicle.custom_mode), 3.0).result == 0
    assert core.link.counts.get('ack unmatched', 0) >= owed
    vehicle.duplicate_acks = False
    vehicle.ack_result = 2  # DENIED: the next arm request must see this, not a stale ACK
    assert core.link.request(arm_command(False), 3.0).result == 2
    assert vehicle.armed and vehicle.arm_transitions == 1


def test_vehicle_restart_reconnects_and_resumes(fake_vehicle, bridge, wait):
    vehicle = fake_vehicle()
    port = vehicle.port
    core = bridge(port)
    assert wait(lambda: core.link.state.connected, 10)
    core.set_velocity(0.3, 0.0, 0.0, 0.0, 0)
    vehicle.stop()
    assert wait(lambda: not core.link.state.connected, 5)
    assert any('lost' in text for _, text in core.events)
    time.sleep(0.5)  # bridge retries while nobody listens
    revived = fake_vehicle(port=port)
    assert wait(lambda: core.link.state.connected, 10)
    t0 = time.monotonic()
    core.set_velocity(0.38, 0.0, 0.0, 0.0, 0)
    assert wait(lambda: any(m.x == 400 for m in revived.messages('MANUAL_CONTROL', t0)), 5)
    assert core.link.reconnects >= 1


def test_depth_target_resent_until_reached(fake_vehicle, bridge, wait):
    vehicle = fake_vehicle()
    core = bridge(vehicle.port, CoreConfig(depth_rate=5.0, stale_timeout=5.0))
    assert wait(lambda: core.link.state.connected, 10)
    t0 = time.monotonic()
    core.set_depth(-2.0, 0)
    assert wait(lambda: len(vehicle.messages('SET_POSITION_TARGET_GLOBAL_INT', t0)) >= 4, 5)
    target = vehicle.messages('SET_POSITION_TARGET_GLOBAL_INT', t0)[0]
    assert target.alt == -2.0 and target.type_mask == 0b110111111011
    assert target.coordinate_frame == mavlink.MAV_FRAME_GLOBAL_INT
    vehicle.alt = -1.95
    assert wait(lambda: core.depth_reached, 5)
    t1 = time.monotonic()
    time.sleep(0.8)
    assert vehicle.messages('SET_POSITION_TARGET_GLOBAL_INT', t1 + 0.1) == []


def test_tilt_and_binary_gripper(fake_vehicle, bridge, wait):
    vehicle = fake_vehicle()
    core = bridge(vehicle.port, CoreConfig(gripper_mode='gripper'))
    assert wait(lambda: core.link.state.connected, 10)
    t0 = time.monotonic()
    core.set_tilt(math.radians(30), 0)
    core.set_gripper(0.4, 0)
    core.set_gripper(0.6, 0)  # same direction: not repeated
    core.set_gripper(-1.0, 0)

    def commands():
        return [m for m in vehicle.messages('COMMAND_LONG', t0)]
    assert wait(lambda: len(commands()) >= 3, 5)
    mount = [m for m in commands() if m.command == mavlink.MAV_CMD_DO_MOUNT_CONTROL]
    assert mount and mount[0].param1 == pytest.approx(30.0) and mount[0].param7 == 2
    grip = [m.param2 for m in commands() if m.command == mavlink.MAV_CMD_DO_GRIPPER]
    assert grip == [0.0, 1.0]


def settled(core: BridgeCore) -> bool:
    """Whether the bridge has run its connect handling (which forgets tilt and gripper).

    The link marks the vehicle connected before that handling runs on the link thread: a
    command sent in between would be forgotten right after.
    """
    return core.link.state.connected and core.pilot_timeout.status().state != 'idle'


def held_is_delivered_at_once(core: BridgeCore, kind: str,
                              command: Callable[[float, int], None], first: float,
                              second: float, last_sent: Callable[[], object]) -> object:
    """Send `first`, then `second` too soon (it waits), then `first` again; return what went.

    The vehicle holds `first` already, so the third needs no send: its latency counts at
    once and it supersedes the one waiting. Each call sends (or not) inside itself: no
    waiting in between.
    """
    command(first, time.time_ns())
    sent = last_sent()
    command(second, time.time_ns())                # a new value, too soon: it waits
    assert kind in core._pending and last_sent() == sent
    samples = core.latency.count
    command(first, time.time_ns())                 # what the vehicle holds: nothing to send
    assert core.latency.count == samples + 1, 'its latency counted at once'
    assert kind not in core._pending
    return sent


def only_sent(vehicle, since: float, wait, command: int, field: str) -> list[float]:
    """Return the values of `command` the vehicle got, once the limit would have sent more."""
    def values() -> list[float]:
        return [getattr(m, field) for m in vehicle.messages('COMMAND_LONG', since)
                if m.command == command]
    assert wait(values, 5)
    time.sleep(2.5)                                # the limit has allowed a send
    return values()


def test_a_gripper_command_the_vehicle_holds_is_not_held_by_the_send_limit(
        fake_vehicle, bridge, wait):
    # At 0.25 Hz the limit holds a changed PWM for 2 s after a send (longer than a loaded
    # machine stalls this thread); the same PWM again needs no send, so it counts as
    # delivered at once and supersedes the one waiting. No refresh: a stall past
    # gripper_refresh would make the same PWM due again.
    vehicle = fake_vehicle()
    core = bridge(vehicle.port, CoreConfig(control_rate=0.25, stale_timeout=30.0,
                                           gripper_refresh=0.0))
    assert wait(lambda: settled(core), 10)
    # The first tick after connect tells the vehicle its (neutral) gripper: wait for it,
    # and for the limit to allow the next send, so the three calls below start alike.
    assert wait(lambda: core._last_pwm is not None, 10)
    assert wait(lambda: core._limit('gripper').wait(core.monotonic()) <= 0.0, 5)
    t0 = time.monotonic()
    sent_pwm = held_is_delivered_at_once(core, 'gripper', core.set_gripper, 0.5, 0.8,
                                         lambda: core._last_pwm)
    assert only_sent(vehicle, t0, wait, mavlink.MAV_CMD_DO_SET_SERVO, 'param2') == \
        [sent_pwm]


def test_a_tilt_the_camera_holds_is_not_held_by_the_send_limit(fake_vehicle, bridge, wait):
    # The same as for the gripper: a tilt within tilt_min_change of the one sent needs no
    # send, so it counts as delivered at once and supersedes the one waiting.
    vehicle = fake_vehicle()
    core = bridge(vehicle.port, CoreConfig(control_rate=0.25, stale_timeout=30.0))
    assert wait(lambda: settled(core), 10)
    t0 = time.monotonic()
    held_is_delivered_at_once(core, 'tilt', core.set_tilt, math.radians(30),
                              math.radians(10), lambda: core._last_tilt_sent)
    assert only_sent(vehicle, t0, wait, mavlink.MAV_CMD_DO_MOUNT_CONTROL, 'param1') == \
        [pytest.approx(30.0)]


def test_stop_sends_neutral_before_closing(fake_vehicle, free_port, wait):
    vehicle = fake_vehicle()
    link = VehicleLink(LinkSpec('tcp', '127.0.0.1', vehicle.port))
    core = BridgeCore(link, CoreConfig(control_rate=1.0, send_immediately=True))
    core.start()
    assert wait(lambda: link.state.connected, 10)
    core.set_velocity(0.5, 0, 0, 0, 0)
    t0 = time.monotonic()
    core.stop()
    # The command sent just before stop() may still be on its way at t0: judge what the
    # vehicle got once the bridge has closed the link (TCP keeps the order of the sends).
    assert wait(lambda: not vehicle.connected, 3)
    assert vehicle.messages('MANUAL_CONTROL', t0)[-1].x == 0


def test_signed_link(fake_vehicle, bridge, wait):
    vehicle = fake_vehicle(signing_key=KEY)
    core = bridge(vehicle.port, signing_key=KEY)
    assert wait(lambda: core.link.state.connected, 10)
    t0 = time.monotonic()
    core.set_velocity(0.19, 0, 0, 0, 0)  # x = 200 at the default 0.95 m/s
    assert wait(lambda: any(m.x == 200 for m in vehicle.messages('MANUAL_CONTROL', t0)), 5)
    assert all(m.get_signed() for m in vehicle.messages('MANUAL_CONTROL', t0))
    assert vehicle.bad == []  # the vehicle verified every signature
    forger = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    forger.signing.secret_key = hashlib.sha256(b'wrong').digest()
    forger.signing.sign_outgoing = True
    forger.signing.timestamp = int((time.time() - 1420070400) * 1e5)
    vehicle.send_raw(forger.heartbeat_encode(12, 3, 128, 0, 4).pack(forger))  # "armed"
    plain = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    vehicle.send_raw(plain.heartbeat_encode(12, 3, 128, 0, 4).pack(plain))
    assert wait(lambda: core.link.rejected.get('bad signature', 0) >= 2, 5)
    time.sleep(0.3)
    assert not core.link.state.armed


def test_unsigned_bridge_is_refused_by_a_signing_vehicle(fake_vehicle, bridge, wait):
    vehicle = fake_vehicle(signing_key=KEY)
    core = bridge(vehicle.port, signing_key=None)
    time.sleep(1.5)
    assert vehicle.messages('MANUAL_CONTROL') == []  # all rejected by the vehicle's parser
    assert any('signature' in reason.lower() for reason in vehicle.bad)
    # Without a key the bridge still reads signed telemetry; it is the vehicle that refuses.
    assert core.link.state.connected


def test_thin_profile_sends_fewer_bytes(fake_vehicle, bridge, wait):
    def measure(config: CoreConfig) -> float:
        vehicle = fake_vehicle()
        core = bridge(vehicle.port, config, heartbeat_rate=1.0)
        assert wait(lambda: core.link.state.connected, 10)
        t0 = time.monotonic()
        end = t0 + 2.0
        while time.monotonic() < end:
            core.set_velocity(0.3, 0, 0, 0, 0)
            time.sleep(0.05)
        return core.link.tx_rate.rate(time.monotonic())
    # Two links side by side: each rate is its own link's, and both only wait.
    rates = side_by_side({
        'default': lambda: measure(CoreConfig()),
        'thin': lambda: measure(CoreConfig(control_rate=5.0, send_immediately=False,
                                           suppress_unchanged=True, keepalive_period=2.0))})
    default, thin = rates['default'], rates['thin']
    for rate in rates.values():
        if isinstance(rate, BaseException):
            raise rate
    assert thin < default / 4


def test_unreachable_vehicle_keeps_retrying(free_port, wait):
    port = free_port('tcp')
    events = []
    link = VehicleLink(LinkSpec('tcp', '127.0.0.1', port), reconnect_period=0.2,
                       on_event=lambda lvl, txt: events.append(txt))
    core = BridgeCore(link, CoreConfig())
    core.start()
    core.set_velocity(0.5, 0, 0, 0, 0)  # nowhere to go: no exception
    time.sleep(0.6)
    assert not link.state.connected
    assert len([e for e in events if 'cannot open' in e]) == 1  # said once, not every retry
    server = socket.socket()
    server.bind(('127.0.0.1', port))
    server.listen(1)
    server.settimeout(5)
    peer, _ = server.accept()
    assert peer.recv(100)  # the GCS heartbeat arrives once something listens
    core.stop()
    peer.close()
    server.close()


def test_pilot_timeout_is_set_on_connect_and_confirmed(fake_vehicle, bridge, wait):
    vehicle = fake_vehicle()
    core = bridge(vehicle.port, CoreConfig(pilot_timeout=0.7))
    assert wait(lambda: core.pilot_timeout.status().state == 'confirmed', 10), \
        core.pilot_timeout.status()
    assert vehicle.params['FS_PILOT_TIMEOUT'] == pytest.approx(0.7, abs=1e-6)
    sets = vehicle.messages('PARAM_SET')
    assert len(sets) == 1 and sets[0].param_id == 'FS_PILOT_TIMEOUT'
    assert sets[0].param_type == mavlink.MAV_PARAM_TYPE_REAL32


def test_pilot_timeout_never_answered_is_reported_failed(fake_vehicle, bridge, wait):
    vehicle = fake_vehicle()
    vehicle.answer_params = False
    core = bridge(vehicle.port, CoreConfig(pilot_timeout=0.5, param_attempts=3,
                                           param_retry_period=0.2))
    assert wait(lambda: core.pilot_timeout.status().state == 'failed', 10)
    status = core.pilot_timeout.status()
    assert status.attempts == 3 and 'no PARAM_VALUE' in status.detail
    assert len(vehicle.messages('PARAM_SET')) == 3
    assert any(level == 'error' and 'not confirmed' in text for level, text in core.events)


def test_pilot_timeout_the_vehicle_does_not_take_is_reported_with_its_value(
        fake_vehicle, bridge, wait):
    vehicle = fake_vehicle()
    vehicle.param_clamp['FS_PILOT_TIMEOUT'] = 2.0  # it holds no more than 2 s
    core = bridge(vehicle.port, CoreConfig(pilot_timeout=2.5, param_attempts=2,
                                           param_retry_period=0.2))
    assert wait(lambda: core.pilot_timeout.status().state == 'failed', 10)
    status = core.pilot_timeout.status()
    assert status.vehicle_value == pytest.approx(2.0) and 'holds 2' in status.detail


def drive_changing_commands(core, count: int, hz: float) -> float:
    """Give the core `count` new cmd_vel, scheduled at hz; return the seconds it took.

    Scheduled against one start (a late wake-up sends the next one sooner), so a loaded
    machine still gives every command, at about hz, where a sleep per command gave fewer.
    """
    t0 = time.monotonic()
    for i in range(count):
        core.set_velocity(0.01 * (i % 50), 0.0, 0.0, 0.0, time.time_ns())
        time.sleep(max(0.0, t0 + (i + 1) / hz - time.monotonic()))
    return time.monotonic() - t0


def test_immediate_sends_stay_at_the_control_rate(fake_vehicle, bridge, wait):
    # The mapping node may publish ~110 Hz; the link must still carry 25 Hz.
    vehicle = fake_vehicle()
    core = bridge(vehicle.port, CoreConfig(control_rate=25.0))
    assert wait(lambda: core.link.state.connected, 10)
    time.sleep(0.3)
    t0 = time.monotonic()
    seconds = drive_changing_commands(core, count=220, hz=110.0)
    sent = vehicle.messages('MANUAL_CONTROL', t0)
    rate = len(sent) / seconds
    # The commands came several times faster than the control rate; the link kept it.
    assert 220 / seconds > 2 * 25.0 and 20 <= rate <= 28, (seconds, rate)
    gaps = [b - a for (a, _), (b, _) in zip(
        [(t, m) for t, m in vehicle.received if m.get_type() == 'MANUAL_CONTROL' and t >= t0],
        [(t, m) for t, m in vehicle.received if m.get_type() == 'MANUAL_CONTROL' and t >= t0][1:],
        strict=False)]
    assert sorted(gaps)[len(gaps) // 20] > 0.02  # 95 % of gaps near the 40 ms period


def test_a_new_command_after_a_quiet_spell_still_goes_at_once(fake_vehicle, bridge, wait):
    vehicle = fake_vehicle()
    core = bridge(vehicle.port, CoreConfig(control_rate=2.0, suppress_unchanged=True,
                                           keepalive_period=2.0))
    assert wait(lambda: core.link.state.connected, 10)
    assert wait(lambda: vehicle.messages('MANUAL_CONTROL'), 5)  # the first (neutral) send
    time.sleep(0.7)  # the last send left more than one period ago
    sent = time.monotonic()
    core.set_velocity(0.5, 0.0, 0.0, 0.0, time.time_ns())
    assert wait(lambda: any(m.x == 526 for m in vehicle.messages('MANUAL_CONTROL', sent)), 5)
    arrival = next(t for t, m in vehicle.received
                   if m.get_type() == 'MANUAL_CONTROL' and m.x == 526)
    assert arrival - sent < 0.25  # at once, not at the next 0.5 s tick


def manual_controls(vehicle, since: float) -> list[tuple[float, object]]:
    return [(t, m) for t, m in vehicle.received
            if m.get_type() == 'MANUAL_CONTROL' and t >= since]


def test_a_fast_stream_stays_within_the_rate_over_any_window_and_the_keepalive_follows(
        fake_vehicle, bridge, wait):
    # 110 Hz of changing commands (what the mapping node once sent), then silence.
    vehicle = fake_vehicle()
    core = bridge(vehicle.port, CoreConfig(control_rate=30.0))
    assert wait(lambda: core.link.state.connected, 10)
    time.sleep(0.3)
    t0 = time.monotonic()
    seconds = drive_changing_commands(core, count=220, hz=110.0)
    stopped = time.monotonic()
    time.sleep(1.2)
    times = [t for t, _ in manual_controls(vehicle, t0)]
    # Any 1 s window: the rate plus the limit's burst of 1.5, and room for deliveries that
    # a loaded machine bunches up on the receiving side.
    most = max(sum(1 for u in times if t <= u < t + 1.0) for t in times)
    assert 220 / seconds > 2 * 30.0 and most <= 30 + 5, (seconds, most)
    assert len([t for t in times if t < stopped]) >= seconds * 30 * 0.5   # it used the rate
    # Commands stopped: the last one (then neutral, once stale) is repeated at the rate.
    repeats = [t for t in times if stopped + 0.1 <= t < stopped + 1.1]
    assert 12 <= len(repeats) <= 30 + 5, len(repeats)
    assert manual_controls(vehicle, stopped + 0.8)[-1][1].x == 0   # stale: neutral


def test_an_early_command_leaves_as_soon_as_allowed_before_any_repeat(fake_vehicle, bridge,
                                                                      wait):
    vehicle = fake_vehicle()
    core = bridge(vehicle.port, CoreConfig(control_rate=5.0, stale_timeout=2.0))
    assert wait(lambda: core.link.state.connected, 10)
    t0 = time.monotonic()
    core.set_velocity(0.095, 0.0, 0.0, 0.0, time.time_ns())   # x = 100
    assert wait(lambda: any(m.x == 100 for _, m in manual_controls(vehicle, t0)), 5)
    # Right after a send: held by the limit (0.1-0.2 s at 5 Hz); the newer replaces it.
    core.set_velocity(0.19, 0.0, 0.0, 0.0, time.time_ns())    # x = 200
    core.set_velocity(0.285, 0.0, 0.0, 0.0, time.time_ns())   # x = 300
    assert wait(lambda: any(m.x == 300 for _, m in manual_controls(vehicle, t0)), 5)
    xs = [m.x for _, m in manual_controls(vehicle, t0)]
    after = xs[xs.index(100) + 1:]
    # x = 300 left when the limit allowed (within a period), before the keepalive would
    # have repeated anything (1.5 periods after the last new command).
    assert after[:after.index(300)] in ([], [200]), xs


def test_commands_at_the_camera_rate_each_leave_at_once(fake_vehicle, bridge, wait):
    # A new command at least one period after the last send, and before the keepalive
    # (1.5 periods), must leave inside set_velocity. Whether each one qualifies is taken
    # from what the bridge did around the calls, so a loaded machine only makes fewer
    # qualify.
    vehicle = fake_vehicle()
    core = bridge(vehicle.port, CoreConfig(control_rate=30.0))
    assert wait(lambda: core.link.state.connected, 10)
    assert wait(lambda: vehicle.messages('MANUAL_CONTROL'), 5)
    period = 1.0 / 30.0
    calls = []   # (before, after, sends before, sends after, its own command went out)
    for i in range(90):
        count, before = core.manual_sent, time.monotonic()
        core.set_velocity(0.005 * (i % 100) + 0.1, 0.0, 0.0, 0.0, time.time_ns())
        after, sent = time.monotonic(), core.manual_sent
        calls.append((before, after, count, sent, core._last_mc == core._vel.value))
        time.sleep(period + 0.002)
    eligible = [sent > count1 and own
                for (b0, a0, count0, sent0, own0), (b1, a1, count1, sent, own)
                in zip(calls, calls[1:])
                # the previous call sent its own command and nothing went out in between
                if sent0 == count0 + 1 and own0 and count1 == sent0
                and b1 - a0 >= period + 0.001 and a1 - b0 <= 1.5 * period - 0.001]
    assert len(eligible) >= 10, len(eligible)
    assert all(eligible), f'{eligible.count(False)} of {len(eligible)} held'


def test_after_an_outage_the_newest_command_goes_out_never_a_backlog(fake_vehicle, bridge,
                                                                     wait):
    vehicle = fake_vehicle()
    core = bridge(vehicle.port, CoreConfig(stale_timeout=10.0), heartbeat_timeout=1.0)
    assert wait(lambda: core.link.state.connected, 10)
    core.set_velocity(0.095, 0.0, 0.0, 0.0, time.time_ns())  # x = 100
    assert wait(lambda: any(m.x == 100 for m in vehicle.messages('MANUAL_CONTROL')), 5)
    vehicle.dark = True
    assert wait(lambda: not core.link.state.connected, 5)
    for x in (200, 300, 400, 500):  # the operator keeps steering during the outage
        core.set_velocity(x / 1000 * 0.95, 0.0, 0.0, 0.0, time.time_ns())
        time.sleep(0.1)
    back = time.monotonic()
    vehicle.dark = False
    assert wait(lambda: core.link.state.connected, 5)
    assert wait(lambda: len(vehicle.messages('MANUAL_CONTROL', back)) >= 5, 5)
    after = [m.x for m in vehicle.messages('MANUAL_CONTROL', back)]
    assert after[0] == 500 and set(after) == {500}, after
    assert core.link.reconnects == 0  # the TCP link itself never broke


class UdpVehicle:
    """A vehicle behind BlueOS: sends UDP to the topside's udpin port, answers commands.

    drop: COMMAND_LONGs to lose on the way (the first N), as a lossy tether would.
    """

    def __init__(self, bridge_port: int, drop: int = 0) -> None:
        import threading
        self.addr = ('127.0.0.1', bridge_port)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(('127.0.0.1', 0))
        self.sock.settimeout(0.05)
        self.mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
        self.parser = mavlink.MAVLink(None)
        self.drop = drop
        self.armed = False
        self.commands: list = []
        self.acks_sent = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _send(self, msg) -> None:
        self.sock.sendto(msg.pack(self.mav), self.addr)

    def _run(self) -> None:
        next_hb = 0.0
        while not self._stop.is_set():
            if time.monotonic() >= next_hb:
                base = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (
                    mavlink.MAV_MODE_FLAG_SAFETY_ARMED if self.armed else 0)
                self._send(self.mav.heartbeat_encode(mavlink.MAV_TYPE_SUBMARINE,
                                                     mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA,
                                                     base, 19, 4))
                next_hb = time.monotonic() + 0.2
            try:
                data = self.sock.recv(65535)
            except (TimeoutError, OSError):
                continue
            for msg in self.parser.parse_buffer(data) or []:
                if msg.get_type() != 'COMMAND_LONG':
                    continue
                self.commands.append(msg)
                if self.drop > 0:
                    self.drop -= 1
                    continue
                if msg.command == mavlink.MAV_CMD_COMPONENT_ARM_DISARM:
                    self.armed = msg.param1 > 0.5
                self._send(self.mav.command_ack_encode(msg.command, 0, 0, 0, 255, 190))
                self.acks_sent += 1

    def close(self) -> None:
        self._stop.set()
        self._thread.join(2.0)
        self.sock.close()


def test_arm_over_udp_survives_dropped_commands(free_port, wait):
    port = free_port('udp')
    link = VehicleLink(LinkSpec('udpin', '127.0.0.1', port), reconnect_period=0.2)
    link.start()
    vehicle = UdpVehicle(port, drop=3)
    try:
        assert wait(lambda: link.state.connected, 10)
        outcome = link.request(arm_command(True), 5.0, retry_period=0.2)
        assert outcome.result == 0 and outcome.attempts == 4, outcome
        assert link.wait_heartbeat(lambda s: s.armed, 3.0) is not None
        arms = [m for m in vehicle.commands if m.command == mavlink.MAV_CMD_COMPONENT_ARM_DISARM]
        assert [m.confirmation for m in arms] == [0, 1, 2, 3] and vehicle.acks_sent == 1
    finally:
        vehicle.close()
        link.stop()


def _thin_config(**kw) -> CoreConfig:
    return CoreConfig(control_rate=5.0, send_immediately=False, suppress_unchanged=True,
                      keepalive_period=2.0, pilot_timeout=3.0, stale_timeout=1.0,
                      depth_rate=0.5, gripper_refresh=0.0, command_budget=120.0,
                      tilt_min_change=math.radians(2.0), **kw)


def _within_thin_budget(vehicle, since: float, seconds: float
                        ) -> tuple[float, float, float, int]:
    """Return (bytes/s on the link, command bytes, the most the budget allows, heartbeats).

    The thin profile's commands are held to command_budget (120 B/s) by a token bucket,
    which may hold one burst when the window opens and send one keepalive on credit at
    its end (bridge_core.budget_burst): a 10 s window with the bucket full at its start
    can carry 1,272 B of commands, 127 B/s, while their sustained rate stays at 120. The
    0.25 Hz GCS heartbeat (about 5 B/s) is outside the budget: 125 B/s in all.
    """
    config = _thin_config()
    received = [m for t, m in list(vehicle.received) if t >= since]
    commands = sum(len(m.get_msgbuf()) for m in received if m.get_type() != 'HEARTBEAT')
    allowed = config.command_budget * seconds + budget_burst(config) + MANUAL_BYTES
    heartbeats = sum(m.get_type() == 'HEARTBEAT' for m in received)
    return (sum(len(m.get_msgbuf()) for m in received) / seconds, commands, allowed,
            heartbeats)


def _thin_core(fake_vehicle, bridge, wait):
    """Return a vehicle and a bridge core on the thin profile, pilot timeout confirmed."""
    vehicle = fake_vehicle()
    core = bridge(vehicle.port, _thin_config(), heartbeat_rate=0.25)
    assert wait(lambda: core.pilot_timeout.status().state == 'confirmed', 10)
    return vehicle, core


def _every_tick(seconds: float, tick: Callable[[int, int], None]) -> tuple[float, float]:
    """Call tick(i, stamp_ns) every 20 ms (50 Hz) for seconds; return (start, seconds)."""
    t0 = time.monotonic()
    i = 0
    while time.monotonic() - t0 < seconds:
        tick(i, time.time_ns())
        i += 1
        time.sleep(0.02)
    return t0, time.monotonic() - t0


def _thin_sticks(fake_vehicle, bridge, wait) -> dict:
    vehicle, core = _thin_core(fake_vehicle, bridge, wait)
    t0, seconds = _every_tick(8.0, lambda i, now: core.set_velocity(
        0.01 * (i % 40), 0.0, 0.0, 0.1, now))
    return {'rate': len(vehicle.messages('MANUAL_CONTROL', t0)) / seconds,
            'budget': _within_thin_budget(vehicle, t0, seconds)}


def _thin_everything(fake_vehicle, bridge, wait) -> dict:
    vehicle, core = _thin_core(fake_vehicle, bridge, wait)

    def tick(i: int, now: int) -> None:
        core.set_velocity(0.01 * (i % 40), 0.0, 0.0, 0.1, now)
        core.set_tilt(math.radians(-20.0 + 0.1 * i), now)  # 5 deg/s
        core.set_gripper(1.0 if i < 250 else -1.0, now)
        if i % 25 == 0:
            core.set_depth(-1.5, now)
    t0, seconds = _every_tick(10.0, tick)
    longs = vehicle.messages('COMMAND_LONG', t0)
    return {'budget': _within_thin_budget(vehicle, t0, seconds),
            'tilts': [m for m in longs if m.command == mavlink.MAV_CMD_DO_MOUNT_CONTROL],
            'servos': [m for m in longs if m.command == mavlink.MAV_CMD_DO_SET_SERVO],
            'depths': vehicle.messages('SET_POSITION_TARGET_GLOBAL_INT', t0),
            'manual': len(vehicle.messages('MANUAL_CONTROL', t0)) / seconds}


def _thin_busy_tilt(fake_vehicle, bridge, wait) -> dict:
    vehicle, core = _thin_core(fake_vehicle, bridge, wait)
    core.set_velocity(0.2, 0.0, 0.0, 0.0, time.time_ns())
    time.sleep(0.5)

    def tick(i: int, now: int) -> None:
        core.set_velocity(0.2, 0.0, 0.0, 0.0, now)
        core.set_tilt(math.radians(-40.0 + 1.0 * (i % 80)), now)  # 50 deg/s back and forth
    t0, _ = _every_tick(8.0, tick)
    times = [t for t, m in list(vehicle.received)
             if m.get_type() == 'MANUAL_CONTROL' and t >= t0]
    return {'gaps': [b - a for a, b in zip([t0] + times, times + [time.monotonic()],
                                           strict=True)],
            'longs': len([m for t, m in list(vehicle.received)
                          if m.get_type() == 'COMMAND_LONG' and t >= t0])}


# The runs that go side by side. _thin_everything runs alone, as before: its bytes come
# close to the 125 B/s it asserts (120-124 B/s seen alone), depending on how many of its
# ticks come late, and beside the other two it twice reached 126.4 B/s.
THIN_RUNS = {'sticks': _thin_sticks, 'busy tilt': _thin_busy_tilt}


@pytest.fixture(scope='module')
def thin_runs() -> dict:
    """Hold what each thin-link run measured (or the error it raised), once per module."""
    return {}


def thin_run(name: str, thin_runs: dict, fake_vehicle, bridge, wait) -> dict:
    """Return what a thin-link run measured, running all of them on first use.

    The runs are 8 s of real time each on their own vehicle, bridge and socket, and they
    only wait (about 0.1 s of CPU a second): side by side they take 8 s, not 16.
    """
    if not thin_runs:
        thin_runs.update(side_by_side({key: (lambda run=run: run(fake_vehicle, bridge, wait))
                                       for key, run in THIN_RUNS.items()}))
    result = thin_runs[name]
    if isinstance(result, BaseException):
        raise result
    return result


def side_by_side(runs: dict[str, Callable[[], object]]) -> dict[str, object]:
    """Call each run on a thread of its own; return its result or the exception it raised."""
    results: dict[str, object] = {}

    def call(key: str, run: Callable[[], object]) -> None:
        try:
            results[key] = run()
        except BaseException as err:  # noqa: BLE001 - handed to the test that asks for it
            results[key] = err
    threads = [threading.Thread(target=call, args=item, daemon=True) for item in runs.items()]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    return results


def test_command_budget_sticks_at_5_hz_within_the_budget(thin_runs, fake_vehicle,
                                                         bridge, wait):
    # Thin link: 5 Hz MANUAL_CONTROL (23 B) within the 120 B/s budget, a 0.25 Hz heartbeat.
    run = thin_run('sticks', thin_runs, fake_vehicle, bridge, wait)
    per_s, commands, allowed, heartbeats = run['budget']
    assert run['rate'] >= 4.5 and commands <= allowed, (run['rate'], commands, allowed)
    assert heartbeats <= 0.25 * 8.0 + 1, heartbeats
    print(f'thin sticks: {per_s:.1f} B/s on the link')


def test_command_budget_folds_tilt_gripper_and_depth_into_it(fake_vehicle, bridge, wait):
    # The whole chain's commands (sticks changing all the time, head-tracked tilt, the
    # gripper, a depth target): all get through, and the bytes stay within the budget.
    run = _thin_everything(fake_vehicle, bridge, wait)
    tilts, servos, manual = run['tilts'], run['servos'], run['manual']
    per_s, commands, allowed, heartbeats = run['budget']
    assert commands <= allowed, (commands, allowed, per_s)
    assert heartbeats <= 0.25 * 10.0 + 1, heartbeats
    assert len(tilts) >= 2, len(tilts)  # about one aux turn a second, shared by three kinds
    assert len({round(m.param2) for m in servos}) >= 2, [m.param2 for m in servos]  # both ways
    assert run['depths']
    assert manual >= 2.5, manual  # the sticks still go at least every other tick


def test_command_budget_keepalive_wins_over_a_busy_tilt(thin_runs, fake_vehicle, bridge, wait):
    # Sticks held still while the head-tracked tilt changes every tick: the MANUAL_CONTROL
    # keepalive still goes at least every keepalive_period (else FS_PILOT_TIMEOUT fires).
    run = thin_run('busy tilt', thin_runs, fake_vehicle, bridge, wait)
    gaps = run['gaps']
    assert max(gaps) < 2.0 + 0.5, gaps  # keepalive_period plus a tick or two of budget
    assert run['longs'] >= 10  # and the tilt kept going
