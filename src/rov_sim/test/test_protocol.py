# SPDX-License-Identifier: Apache-2.0
"""sim_server as a real process, driven by pymavlink over real sockets as a GCS would."""
from concurrent.futures import ThreadPoolExecutor
import math
import os
import socket
import subprocess
import time

import pytest
from rov_common.processes import executable
from rov_sim.gcs import Gcs, mavutil
import yaml

pytestmark = pytest.mark.e2e

M = mavutil.mavlink
SPEED = 5.0
KEY = bytes(range(32))


def start_sim(ros_process, free_port, tmp_path, *args, settings=None, speed=SPEED):
    port = free_port('tcp')
    argv = ['--tcp-port', str(port), '--speed', str(speed), *args]
    if settings:
        path = tmp_path / 'sim.yaml'
        path.write_text(yaml.safe_dump(settings))
        argv += ['--config', str(path)]
    proc = ros_process('rov_sim', 'sim_server', *argv)
    deadline = time.monotonic() + 30
    while 'sim ready' not in proc.output():
        assert proc.alive(), proc.output()
        assert time.monotonic() < deadline, 'no ready line'
        time.sleep(0.05)
    assert f'sim ready tcp={port} udp=' in proc.output()
    return proc, port


@pytest.fixture
def sim(ros_process, free_port, tmp_path):
    return start_sim(ros_process, free_port, tmp_path)


@pytest.fixture
def gcs(sim):
    client = Gcs(f'tcp:127.0.0.1:{sim[1]}', speed=SPEED)
    yield client
    client.close()


def sim_rate(gcs, kind, wall):
    """Messages per simulated second, timed by the vehicle's own time_boot_ms."""
    return sim_rates(gcs, [kind], wall)[kind]


def sim_rates(gcs, kinds, wall):
    """Messages per simulated second of each kind, all counted over one window."""
    def boot_ms():
        return gcs.get('ATTITUDE').time_boot_ms
    c0, t0 = {k: gcs.counts.get(k, 0) for k in kinds}, boot_ms()
    time.sleep(wall)
    c1, t1 = {k: gcs.counts.get(k, 0) for k in kinds}, boot_ms()
    return {k: (c1[k] - c0[k]) / ((t1 - t0) / 1000.0) for k in kinds}


def test_heartbeat_is_an_ardusub_submarine_with_default_streams(gcs):
    hb = gcs.get('HEARTBEAT')
    assert (hb.type, hb.autopilot) == (M.MAV_TYPE_SUBMARINE, M.MAV_AUTOPILOT_ARDUPILOTMEGA)
    assert hb.get_srcSystem() == 1 and hb.get_srcComponent() == 1
    assert hb.custom_mode == 19 and not gcs.armed()
    kinds = ['ATTITUDE', 'VFR_HUD', 'GLOBAL_POSITION_INT', 'LOCAL_POSITION_NED', 'SYS_STATUS',
             'SCALED_PRESSURE2', 'SERVO_OUTPUT_RAW', 'NAMED_VALUE_FLOAT:CamTilt']
    assert gcs.wait(lambda: all(k in gcs.latest for k in kinds), 20), gcs.latest.keys()
    assert gcs.get('SCALED_PRESSURE2').press_abs == pytest.approx(1024.0, abs=0.5)
    assert gcs.get('SYS_STATUS').voltage_battery > 13000
    assert gcs.get('NAMED_VALUE_FLOAT:CamTilt').value == pytest.approx(0.5)
    # One window for the three (each at least as long as it needs on its own).
    rates = sim_rates(gcs, ['ATTITUDE', 'HEARTBEAT', 'GLOBAL_POSITION_INT'], 2.0)
    assert rates['ATTITUDE'] == pytest.approx(10, rel=0.25)
    assert rates['HEARTBEAT'] == pytest.approx(1, rel=0.5)
    assert rates['GLOBAL_POSITION_INT'] == pytest.approx(3, rel=0.35)


def test_arm_disarm_and_modes(gcs):
    assert gcs.arm().result == M.MAV_RESULT_ACCEPTED
    assert gcs.wait(gcs.armed, 10)
    for name, number in [('ALT_HOLD', 2), ('SURFACE', 9), ('STABILIZE', 0), ('MANUAL', 19)]:
        assert gcs.set_mode(name).result == M.MAV_RESULT_ACCEPTED
        assert gcs.wait(lambda n=number: gcs.get('HEARTBEAT').custom_mode == n, 10), name
    assert gcs.set_mode(4).result == M.MAV_RESULT_UNSUPPORTED  # GUIDED: not simulated
    assert gcs.set_mode(77).result == M.MAV_RESULT_DENIED      # not an ArduSub mode
    ack = gcs.set_mode_message(2)
    assert ack.command == 11 and ack.result == M.MAV_RESULT_ACCEPTED
    assert gcs.arm(False).result == M.MAV_RESULT_ACCEPTED
    assert gcs.wait(lambda: not gcs.armed(), 10)
    assert gcs.command(31999).result == M.MAV_RESULT_UNSUPPORTED


def local(gcs):
    pos = gcs.get('LOCAL_POSITION_NED')
    return pos.y, pos.x, pos.z  # east, north, depth


def test_drive_needs_arming_and_moves_forward_then_turns(gcs):
    gcs.sticks = (800, 0, 500, 0)
    time.sleep(1.0)
    assert math.hypot(*local(gcs)[:2]) < 0.01  # disarmed: the thrusters do nothing
    gcs.arm()
    assert gcs.wait(lambda: local(gcs)[0] > 2.0, 20)
    east, north, _ = local(gcs)
    assert abs(north) < 0.05  # heading east at start (yaw 0 ENU = heading 90)
    assert gcs.get('VFR_HUD').heading == 90
    assert gcs.get('VFR_HUD').groundspeed > 0.5
    gcs.sticks = (0, 0, 500, 500)  # yaw right: heading grows
    assert gcs.wait(lambda: 150 < gcs.get('VFR_HUD').heading < 250, 20)


def test_depth_hold_with_position_targets_and_stick(gcs):
    gcs.sticks = (0, 0, 500, 0)
    gcs.arm()
    assert gcs.set_mode('ALT_HOLD').result == M.MAV_RESULT_ACCEPTED
    gcs.depth_target = 2.0
    assert gcs.wait(lambda: abs(gcs.depth() - 2.0) < 0.05, 30)
    assert gcs.get('VFR_HUD').alt == pytest.approx(-gcs.depth(), abs=0.05)
    expected_hpa = 1024 + 1025 * 9.80665 * 2.0 / 100  # rho g h on the surface pressure
    assert gcs.wait(lambda: abs(gcs.get('SCALED_PRESSURE2').press_abs - expected_hpa) < 1.5,
                    10)
    # One message alone moves the held depth only part of the way.
    gcs.depth_target = None
    time.sleep(0.3)
    gcs.send_depth_target(8.0)
    time.sleep(10 / SPEED)
    assert 2.1 < gcs.depth() < 3.5
    held = gcs.depth()
    time.sleep(2 / SPEED)
    assert gcs.depth() == pytest.approx(held, abs=0.1)
    # Stick up moves the held depth; releasing it holds the new one.
    gcs.sticks = (0, 0, 900, 0)
    assert gcs.wait(lambda: gcs.depth() < 1.0, 20)
    gcs.sticks = (0, 0, 500, 0)
    time.sleep(1.0)
    settled = gcs.depth()
    time.sleep(4 / SPEED)
    assert gcs.depth() == pytest.approx(settled, abs=0.1)


def servo(gcs, n):
    return getattr(gcs.get('SERVO_OUTPUT_RAW'), f'servo{n}_raw')


def test_camera_tilt_by_mount_control_and_gimbal_manager(gcs):
    assert gcs.tilt(30).result == M.MAV_RESULT_ACCEPTED
    assert gcs.wait(lambda: servo(gcs, 8) == round(1500 + 400 * 30 / 45), 10)
    assert gcs.wait(lambda: gcs.get('NAMED_VALUE_FLOAT:CamTilt').value == pytest.approx(
        0.5 - (400 * 30 / 45) / 800, abs=0.01), 10)
    ack = gcs.command(M.MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW, -70, 0, float('nan'),
                      float('nan'), 0, 0, 0)
    assert ack.result == M.MAV_RESULT_ACCEPTED
    assert gcs.wait(lambda: servo(gcs, 8) == 1100, 10)  # clamped to -45 deg
    assert gcs.tilt(float('nan')).result == M.MAV_RESULT_DENIED


def test_servo_commands_refused_on_motor_and_camera_outputs(gcs):
    for channel in (1, 4, 6, 8):
        assert gcs.servo(channel, 1700).result == M.MAV_RESULT_DENIED, channel
    assert gcs.servo(11, 1900).result == M.MAV_RESULT_ACCEPTED
    assert gcs.wait(lambda: servo(gcs, 11) == 1900, 10)
    assert gcs.servo(11, 1500).result == M.MAV_RESULT_ACCEPTED
    assert gcs.wait(lambda: servo(gcs, 11) == 1500, 10)


def drive_to_east(gcs, target, tolerance=0.06, timeout=60):
    """PD surge on the telemetry until the east position is near target."""
    gcs.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_LOCAL_POSITION_NED, 50_000)
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        east = local(gcs)[0]
        error = target - east
        vel = gcs.get('LOCAL_POSITION_NED').vy
        if abs(error) < tolerance and abs(vel) < 0.03:
            gcs.sticks = (0, 0, gcs.sticks[2], 0)
            return True
        gcs.sticks = (int(max(-300, min(300, 500 * error - 700 * vel))), 0, gcs.sticks[2], 0)
        time.sleep(0.02)
    return False


def test_pick_and_place_over_mavlink(ros_process, free_port, tmp_path):
    settings = {'sea_floor_depth': 3.0, 'object_ids': ['sample'], 'object_x': [1.5],
                'object_y': [0.0], 'object_depth': [-1.0], 'object_size': [0.05],
                'drop_zone_x': 3.0, 'drop_zone_y': 0.0, 'drop_zone_radius': 0.4}
    _, port = start_sim(ros_process, free_port, tmp_path, settings=settings)
    gcs = Gcs(f'tcp:127.0.0.1:{port}', speed=SPEED)
    try:
        gcs.sticks = (0, 0, 0, 0)  # full down: the floor stops it at 2.8 m
        gcs.arm()
        assert gcs.wait(lambda: gcs.depth() > 2.75, 30)
        assert drive_to_east(gcs, 1.5 - 0.3)  # jaws 0.3 m ahead of the centre
        assert gcs.gripper(True).result == M.MAV_RESULT_ACCEPTED
        assert gcs.wait(lambda: any('grasped sample' in t for t in gcs.texts), 15), gcs.texts
        assert gcs.wait(lambda: servo(gcs, 11) == 1900, 5)
        gcs.sticks = (0, 0, 800, 0)  # lift it
        assert gcs.wait(lambda: gcs.depth() < 2.0, 20)
        gcs.sticks = (0, 0, 500, 0)
        assert drive_to_east(gcs, 3.0 - 0.3)
        assert gcs.gripper(False).result == M.MAV_RESULT_ACCEPTED
        assert gcs.wait(lambda: any('released sample' in t for t in gcs.texts), 15)
        assert gcs.wait(lambda: any('delivered sample' in t for t in gcs.texts), 30), gcs.texts
    finally:
        gcs.close()


def test_pilot_input_failsafe_disarms(gcs):
    gcs.sticks = (0, 0, 500, 0)
    gcs.arm()
    assert gcs.wait(gcs.armed, 10)
    time.sleep(1.0)
    assert gcs.armed()  # MANUAL_CONTROL flowing: no failsafe
    gcs.sticks = None
    t0 = gcs.get('ATTITUDE').time_boot_ms
    assert gcs.wait(lambda: not gcs.armed(), 10)
    elapsed = (gcs.get('ATTITUDE').time_boot_ms - t0) / 1000
    assert 2.5 < elapsed < 5.0  # FS_PILOT_TIMEOUT 3 s of simulated time (+ heartbeat 1 s)
    assert 'Lost manual control' in gcs.texts


def test_gcs_heartbeat_failsafe_disarms(ros_process, free_port, tmp_path):
    _, port = start_sim(ros_process, free_port, tmp_path, settings={'fs_pilot_input': 0})
    gcs = Gcs(f'tcp:127.0.0.1:{port}', speed=SPEED)
    try:
        gcs.arm()
        assert gcs.wait(gcs.armed, 10)
        gcs._hb_period = 1e9  # the GCS goes silent
        assert gcs.wait(lambda: not gcs.armed(), 15)
        assert any('heartbeat lost' in t for t in gcs.texts)
    finally:
        gcs.close()


def test_manual_control_from_the_gcs_counts_as_gcs_presence(ros_process, free_port,
                                                            tmp_path):
    # As ArduSub (GCS_Mavlink.cpp, MANUAL_CONTROL sets failsafe.last_heartbeat_ms): a GCS
    # that sends sticks but no HEARTBEAT (a thin link's rare heartbeat) is present.
    _, port = start_sim(ros_process, free_port, tmp_path, settings={'fs_pilot_input': 0})
    gcs = Gcs(f'tcp:127.0.0.1:{port}', speed=SPEED)
    try:
        gcs.sticks = (0, 0, 500, 0)
        gcs.arm()
        assert gcs.wait(gcs.armed, 10)
        gcs._hb_period = 1e9  # heartbeats stop, sticks go on
        t0 = gcs.get('ATTITUDE').time_boot_ms
        assert gcs.wait(lambda: gcs.get('ATTITUDE').time_boot_ms - t0 > 8000, 20)
        assert gcs.armed() and not any('heartbeat lost' in t for t in gcs.texts)
        gcs.sticks = None  # now nothing at all: the GCS failsafe fires
        assert gcs.wait(lambda: not gcs.armed(), 15)
        assert any('heartbeat lost' in t for t in gcs.texts)
    finally:
        gcs.close()


def test_bad_input_is_ignored_and_never_crashes(sim, gcs):
    proc, port = sim
    gcs.send_raw(os.urandom(4000))
    gcs.send_raw(b'\xfd\x09\x00\x00\x00\xff\xbe\x45\x00\x00')  # truncated MAVLink 2 frame
    gcs.send_raw(b'\xfe' * 300)
    # A second client with another system id: its sticks are not obeyed.
    intruder = Gcs(f'tcp:127.0.0.1:{port}', speed=SPEED, source_system=42)
    try:
        intruder.sticks = (1000, 0, 500, 0)
        # The last of the 0xFE bytes claims a 254-byte frame: the parser waits for that
        # many bytes before it can throw the false start away, as a firmware parser does,
        # so the arm command sent next is only read once enough bytes followed it (one
        # heartbeat a second: seconds; once, under load, more than the 10 s it waited).
        # A GCS resends an unanswered command; so here.
        ack = None
        deadline = time.monotonic() + 40
        while ack is None and time.monotonic() < deadline:
            ack = gcs.arm(timeout=2)
        assert ack is not None and ack.result == M.MAV_RESULT_ACCEPTED
        time.sleep(1.5)
        assert math.hypot(*local(gcs)[:2]) < 0.01
        # Out of range and non-finite fields: clamped or refused, nothing breaks.
        gcs.sticks = (5000, -5000, 2000, 0)
        assert gcs.wait(lambda: gcs.get('VFR_HUD').groundspeed > 0.3, 20)
        gcs.sticks = (0, 0, 500, 0)
        assert gcs.command(M.MAV_CMD_DO_SET_SERVO, float('nan'), 1500).result == \
            M.MAV_RESULT_DENIED
        assert gcs.command(M.MAV_CMD_DO_SET_MODE, float('nan'), 2).result == \
            M.MAV_RESULT_DENIED
        assert gcs.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, float('inf'), 1).result == \
            M.MAV_RESULT_DENIED
        gcs.set_mode('ALT_HOLD')
        gcs.send_depth_target(float('nan'))
        gcs.send_raw(os.urandom(2000))
        count = gcs.counts['HEARTBEAT']
        assert gcs.wait(lambda: gcs.counts['HEARTBEAT'] >= count + 2, 10)
        assert proc.alive()
        assert 'ignored MANUAL_CONTROL from system 42' in proc.output()
    finally:
        intruder.close()


def test_signing_required_when_a_key_is_given(ros_process, free_port, tmp_path):
    proc, port = start_sim(ros_process, free_port, tmp_path, '--signing-key', KEY.hex())
    unsigned = Gcs(f'tcp:127.0.0.1:{port}', speed=SPEED)
    forged = Gcs(f'tcp:127.0.0.1:{port}', speed=SPEED, signing_key=bytes(32),
                 accept_unverified=True)
    signed = Gcs(f'tcp:127.0.0.1:{port}', speed=SPEED, signing_key=KEY)
    try:
        # Each waits 3 s for an answer that must not come: both wait at once.
        with ThreadPoolExecutor(2) as pool:
            refused = [pool.submit(client.arm, timeout=3) for client in (unsigned, forged)]
            assert [future.result() for future in refused] == [None, None]  # ignored
        assert not signed.armed()
        ack = signed.arm()
        assert ack is not None and ack.result == M.MAV_RESULT_ACCEPTED
        assert ack._signed  # the vehicle signs what it sends
        assert signed.wait(signed.armed, 10)
        assert signed.get('HEARTBEAT')._signed
        assert 'unsigned or wrongly signed' in proc.output()
    finally:
        for client in (unsigned, forged, signed):
            client.close()


def test_message_intervals_and_data_streams(gcs):
    # The three settings touch different messages: set all, then watch one window.
    ack = gcs.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_ATTITUDE, 500_000)
    assert ack.result == M.MAV_RESULT_ACCEPTED
    gcs.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_VFR_HUD, -1)
    with gcs.lock:
        gcs.conn.mav.request_data_stream_send(1, 1, M.MAV_DATA_STREAM_POSITION, 10, 1)
    time.sleep(0.5)
    count = gcs.counts['VFR_HUD']
    rates = sim_rates(gcs, ['ATTITUDE', 'GLOBAL_POSITION_INT'], 2.0)
    assert gcs.counts['VFR_HUD'] == count
    assert rates['ATTITUDE'] == pytest.approx(2.0, rel=0.35)
    assert rates['GLOBAL_POSITION_INT'] == pytest.approx(10, rel=0.3)
    assert gcs.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, 9999, 1000).result == \
        M.MAV_RESULT_UNSUPPORTED


def test_parameters_read_and_set(gcs):
    def param(name):
        gcs.latest.pop('PARAM_VALUE', None)
        with gcs.lock:
            gcs.conn.mav.param_request_read_send(1, 1, name.encode(), -1)
        assert gcs.wait(lambda: gcs.get('PARAM_VALUE') is not None, 10)
        return gcs.get('PARAM_VALUE')
    assert param('FS_PILOT_TIMEOUT').param_value == pytest.approx(3.0)
    assert param('SYSID_MYGCS').param_value == 255
    assert param('GRIP_ENABLE').param_value == 1
    for value, expected in [(1.5, 1.5), (99.0, 1.5)]:  # 99 s is out of range: refused
        gcs.latest.pop('PARAM_VALUE', None)
        with gcs.lock:
            gcs.conn.mav.param_set_send(1, 1, b'FS_PILOT_TIMEOUT', value,
                                        M.MAV_PARAM_TYPE_REAL32)
        assert gcs.wait(lambda: gcs.get('PARAM_VALUE') is not None, 10)
        assert gcs.get('PARAM_VALUE').param_value == pytest.approx(expected)


def test_udp_endpoint_replies_to_the_last_peer(ros_process, free_port, tmp_path):
    udp = free_port('udp')
    _, _tcp = start_sim(ros_process, free_port, tmp_path, '--udp-port', str(udp))
    gcs = Gcs(f'udpout:127.0.0.1:{udp}', speed=SPEED)
    try:
        assert gcs.get('HEARTBEAT').type == M.MAV_TYPE_SUBMARINE
        assert gcs.arm().result == M.MAV_RESULT_ACCEPTED
    finally:
        gcs.close()


def test_udp_out_reaches_a_gcs_listening_with_udpin(ros_process, free_port, tmp_path):
    gcs_port = free_port('udp')
    start_sim(ros_process, free_port, tmp_path, '--udp-out', f'127.0.0.1:{gcs_port}')
    gcs = Gcs(f'udpin:127.0.0.1:{gcs_port}', speed=SPEED)
    try:
        assert gcs.get('HEARTBEAT').type == M.MAV_TYPE_SUBMARINE
        assert gcs.arm().result == M.MAV_RESULT_ACCEPTED
    finally:
        gcs.close()


def test_tcp_clients_one_after_another(sim):
    for _ in range(2):
        client = Gcs(f'tcp:127.0.0.1:{sim[1]}', speed=SPEED)
        assert client.get('HEARTBEAT').type == M.MAV_TYPE_SUBMARINE
        client.close()
    assert sim[0].alive()


def test_cli_duration_help_and_bad_arguments(free_port):
    exe = executable('rov_sim', 'sim_server')
    out = subprocess.run([exe, '--help'], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0 and 'usage' in out.stdout
    bad = subprocess.run([exe, '--signing-key', 'abc', '--tcp-port', '0'],
                         capture_output=True, text=True, timeout=60)
    assert bad.returncode == 2 and 'signing_key' in bad.stderr
    port = free_port('tcp')
    run = subprocess.run([exe, '--tcp-port', str(port), '--speed', '50', '--duration', '5'],
                         capture_output=True, text=True, timeout=60)
    assert run.returncode == 0
    assert run.stdout.strip() == f'sim ready tcp={port} udp=0'
    with socket.socket() as probe:  # the port is free again
        probe.bind(('127.0.0.1', port))
