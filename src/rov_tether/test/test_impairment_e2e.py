# SPDX-License-Identifier: Apache-2.0
"""The vehicle behind an impaired tether, two hosts in namespaces (issue 12, item 4).

In `rov-<id>`: rov_sim's sim_server sending its MAVLink the way BlueOS does, through the
relay, to port 14550 of `topside-<id>`, where bridge_node listens (udpin:0.0.0.0:14550)
and a scripted operator (topside_probe) publishes cmd_vel and calls the services. A
vehicle probe beside the sim records what the vehicle does; the relay's packet trace
records what reached it. Outcomes are asserted, not millisecond timings (those are in
benchmarks/bench_tether.py).

The vehicle: FS_PILOT_TIMEOUT 0.5 s, set by the bridge on connect (its `pilot_timeout`
parameter, PARAM_SET; the sim's own default is ArduSub's 3 s, so a neutral within 0.5 s
shows the bridge's setting took), FS_PILOT_INPUT 1 (neutral, stay armed: ArduSub's
"warn only" still centres the sticks), FS_GCS_ENABLE 3 (hold depth): a tethered ROV that
holds still through an outage and can be driven again when the link returns.
"""
import json
import math
import time

import pytest
from rov_tether.analysis import delivered, first, mavlink_packets, sent

pytestmark = [pytest.mark.e2e, pytest.mark.timeout(240)]

VEHICLE = {'fs_pilot_input': 1, 'fs_gcs_enable': 3}  # FS_PILOT_TIMEOUT: the bridge's
BRIDGE = {'pilot_timeout': 0.5}
FS_PILOT_TIMEOUT = 0.5
# How late the relay's event loop may send a packet that was due before an outage.
RELAY_SLACK = 0.2
SETUP = [{'at': 0.5, 'call': 'arm'}, {'at': 4.0, 'call': 'alt_hold'}]
FORWARD_X = round(1000 * 0.3 / 0.95)  # the bridge's MANUAL_CONTROL x for 0.3 m/s
TURN_R = round(-1000 * 0.5 / 1.41)  # and its r for 0.5 rad/s


def wait_for(predicate, timeout, what):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        time.sleep(0.05)
    raise AssertionError(f'timed out waiting for {what}')


def outage_profile(tmp_path, start, extends='lossy'):
    path = tmp_path / 'outage_test.yaml'
    path.write_text(f'extends: {extends}\nname: outage_test\n'
                    f'outages: [{{start_s: {start}, duration_s: 10}}]\n')
    return str(path)


def test_outage_neutral_no_stale_command_and_back_in_2s(tether_rig, tmp_path):
    # Plan time (s) from the first 'connected': armed in ALT_HOLD by 8 s, forward 8-16 s,
    # the link dark 14-24 s, a turn asked from 19 s (during the outage) to 30 s.
    rig = tether_rig(outage_profile(tmp_path, 14.0), sim_config=VEHICLE,
                     bridge_params=BRIDGE)
    probe = rig.start_topside_probe({
        'duration': 32, 'requests': SETUP + [{'at': 2.0, 'call': 'arm'},
                                             {'at': 7.0, 'call': 'alt_hold'}],
        'commands': [{'from': 8, 'to': 16, 'vx': 0.3}, {'from': 19, 'to': 30, 'wz': 0.5}],
        'grace_until_answered': True})  # every answer is in long before the plan ends
    wait_for(lambda: first(rig.topside_records(), 0, ev='t0'), 60, 'the vehicle to connect')
    asked = rig.relay.restart_schedule()
    assert probe.wait(90) is not None, probe.tail()

    def restarted():
        counters = rig.relay.counters()
        outages = counters.get('outages')
        return counters if outages and outages[0]['start'] >= asked - 0.01 else None
    stats = wait_for(restarted, 10, "the relay's counters with the restarted outage")
    window = stats['outages'][0]
    start, end = window['start'], window['end']
    packets = mavlink_packets(rig.relay.trace(), 'commands')
    manual = delivered(packets, 'MANUAL_CONTROL')
    vehicle = rig.vehicle_records()
    topside = rig.topside_records()
    requests = [r for r in topside if r['ev'] == 'request']
    assert any(r['success'] and r['call'] == 'arm' for r in requests), requests
    assert any(r['success'] and r['call'] == 'alt_hold' for r in requests), requests
    moving = [r for r in vehicle if r['m'] == 'POS' and start - 2 < r['t'] < start]
    assert moving and math.hypot(moving[-1]['vx'], moving[-1]['vy']) > 0.2  # was driving

    # Neutral within FS_PILOT_TIMEOUT of the last command that got through.
    last_in = max(t for t, _ in manual if t < start)
    lost = first(vehicle, last_in, m='STATUSTEXT', text='Lost manual control')
    assert lost is not None and lost['t'] < end
    assert lost['t'] - last_in <= FS_PILOT_TIMEOUT + 0.3  # the sim's step and the probe's TCP
    still = [r for r in vehicle if r['m'] == 'POS' and lost['t'] + 3 < r['t'] < end]
    assert still and all(math.hypot(r['vx'], r['vy']) < 0.05 for r in still)
    assert abs(still[-1]['yaw'] - still[0]['yaw']) < 0.02  # the turn asked meanwhile: not run
    assert rig.vehicle_records() and all(r.get('armed', True) for r in vehicle
                                         if r['m'] == 'HEARTBEAT' and r['t'] > lost['t'])

    # Nothing from before the outage reaches the vehicle after it: the newest command only.
    after = [(t, m) for t, m in manual if t >= end]
    assert after, 'no MANUAL_CONTROL after the outage'
    assert all(m.x != FORWARD_X for _, m in after)
    assert after[0][1].r == TURN_R and after[0][1].x == 0
    # Nothing left the relay in the dark. The trace stamps a packet when the relay's loop
    # sends it, which can be a little after the moment it was due (before the outage).
    in_dark = [t for t, _ in delivered(packets, 'MANUAL_CONTROL')
               if start + RELAY_SLACK < t < end]
    assert not in_dark, (start, end, in_dark)

    # Telemetry and control back within 2 s; vehicle/state showed the outage.
    telemetry = first(topside, end, ev='imu')
    assert telemetry is not None and telemetry['t'] - end <= 2.0
    state_back = first(topside, end, ev='state', connected=True)
    assert state_back is not None and state_back['t'] - end <= 2.0
    restored = first(vehicle, end, m='STATUSTEXT', text='Pilot input restored')
    assert restored is not None and restored['t'] - end <= 2.0
    dark_states = [r for r in topside if r['ev'] == 'state' and start < r['t'] < end + 0.3]
    assert any(not r['connected'] and r['level'] == 2 for r in dark_states), dark_states
    turning = [r for r in vehicle if r['m'] == 'POS' and end + 2 < r['t'] < end + 5]
    assert turning and abs(turning[-1]['yaw'] - turning[0]['yaw']) > 0.5  # driven again

    report = {'outage': window, 'last_command_in': last_in, 'neutral_at': lost['t'],
              'neutral_after_s': round(lost['t'] - last_in, 3),
              'telemetry_back_s': round(telemetry['t'] - end, 3),
              'control_back_s': round(restored['t'] - end, 3),
              'relay': stats['directions']}
    (tmp_path / 'outage_report.json').write_text(json.dumps(report, indent=1))
    print(json.dumps(report, indent=1))


# A request is asked this long after the answer to the one before it. The bridge answers
# only after the ACK (or ack_timeout) and the heartbeat that shows the change, so every
# re-send of a request left before its answer: 1 s covers its 250 ms at most across the
# link, and the relay keeps the order of packets sent over 100 ms (its jitter) apart.
AFTER_ANSWER = 1.0
ACK_TIMEOUT = 3.0  # the bridge's ack_timeout: a request takes twice that at most


def _requests(n, first_at=1.0):
    calls = [{'at': first_at, 'call': 'arm'}]
    for i in range(1, n):
        calls.append({'after': AFTER_ANSWER, 'call': 'arm' if i % 2 == 0 else 'disarm'})
    return calls


def _vehicle_armed(vehicle, t):
    """Whether the vehicle was armed at t, from its own arming messages (its side)."""
    armed = False
    for r in vehicle:
        if r['t'] > t:
            break
        if r['m'] == 'STATUSTEXT' and r['text'] == 'Arming motors':
            armed = True
        elif r['m'] == 'STATUSTEXT' and r['text'].startswith('Disarming motors'):
            armed = False
    return armed


def _arm_disarm_run(tether_rig, tmp_path, n):
    rig = tether_rig('lossy', sim_config=VEHICLE, bridge_params=BRIDGE)
    # One request at a time, each once the one before has its answer; the plan ends at the
    # last answer. duration and grace are bounds only.
    duration = 2 + n * (2 * ACK_TIMEOUT + AFTER_ANSWER)
    probe = rig.start_topside_probe({'duration': duration, 'requests': _requests(n),
                                     'grace': 12, 'end_when_answered': True,
                                     'grace_until_answered': True})
    assert probe.wait(30 + duration + 30) is not None, probe.tail()
    topside = rig.topside_records()
    return rig, [r for r in topside if r['ev'] == 'request'], rig.vehicle_records()


def test_arm_disarm_during_loss_retried_acknowledged_never_twice(tether_rig, tmp_path):
    rig, answers, vehicle = _arm_disarm_run(tether_rig, tmp_path, 8)
    # Every request got an answer, and under 5 % loss each way every one succeeded: the
    # bridge re-sends a COMMAND_LONG (confirmation + 1) every 0.5 s until its ACK, within
    # ack_timeout, and then waits for the heartbeat that shows it.
    assert len(answers) == 8, answers
    for r in answers:
        assert r['success'], r
        if r['success']:
            # A success is what the vehicle itself shows (its own heartbeat, its side).
            want = r['call'] == 'arm'
            assert _vehicle_armed(vehicle, r['answered']) == want, r
    arming = [r for r in vehicle if r['m'] == 'STATUSTEXT' and r['text'] == 'Arming motors']
    disarming = [r for r in vehicle if r['m'] == 'STATUSTEXT'
                 and r['text'].startswith('Disarming motors')]
    # Never applied twice: each state change on the vehicle follows one request.
    assert len(arming) <= sum(r['call'] == 'arm' for r in answers)
    assert len(disarming) <= sum(r['call'] == 'disarm' for r in answers)
    packets = mavlink_packets(rig.relay.trace(), 'commands')
    commands = [m for _, m in sent(packets, 'COMMAND_LONG') if m.command == 400]
    print('arm/disarm answers:', [(r['call'], r['success'], r['message']) for r in answers],
          f'COMMAND_LONG arm/disarm sent: {len(commands)}, relay:',
          rig.relay.counters()['directions']['commands'])


def test_thin_link_commands_fit_and_the_vehicle_follows(tether_rig, tmp_path):
    from ament_index_python.packages import get_package_share_directory
    thin = (f"{get_package_share_directory('rov_mavlink_bridge')}/config/bridge_thin.yaml")
    # The vehicle is reached on a clean tether first, where the bridge sets its streams for
    # the thin link; then the link falls back to the 1,200 bit/s modem. Straight onto the
    # modem, the sim's default ~1,270 B/s of telemetry keeps the modem's queue full and the
    # first heartbeat can take minutes (a vehicle on a thin link has its streams set on
    # board; docs/tether.md). The thin profile's keepalive (2 s) needs FS_PILOT_TIMEOUT
    # above it: bridge_thin.yaml sets 3 s. Its GCS heartbeat is 0.25 Hz: MANUAL_CONTROL
    # keeps the vehicle's GCS failsafe (FS_GCS_ENABLE 3) quiet, as on ArduSub.
    rig = tether_rig('clean', sim_config=VEHICLE, bridge_params_file=thin)
    commands = []  # a ramp, a new command every 0.1 s, so that every 5 Hz tick has news
    for i in range(100):
        t = 16 + i * 0.1
        commands.append({'from': t, 'to': t + 0.1, 'vx': 0.2 + 0.002 * i})
    for i in range(50):
        t = 26 + i * 0.1
        commands.append({'from': t, 'to': t + 0.1, 'wz': 0.4 + 0.005 * i})
    probe = rig.start_topside_probe({'duration': 34, 'commands': commands, 'grace': 10,
                                     'grace_until_answered': True,
                                     'requests': [{'at': 4, 'call': 'arm'},
                                                  {'at': 7, 'call': 'arm'},
                                                  {'at': 10, 'call': 'alt_hold'},
                                                  {'at': 13, 'call': 'alt_hold'}]})
    t0 = wait_for(lambda: first(rig.topside_records(), 0, ev='t0'), 60,
                  'the vehicle to connect')['t']
    time.sleep(max(0.0, t0 + 2.5 - time.time()))
    rig.relay.switch_profile('thin')
    assert probe.wait(120) is not None, probe.tail()
    requests = [r for r in rig.topside_records() if r['ev'] == 'request']
    packets = mavlink_packets(rig.relay.trace(), 'commands')
    window = [p for p in packets if t0 + 17 <= p.t < t0 + 30]
    seconds = 13.0
    rate = sum(m.get_type() == 'MANUAL_CONTROL' for p in window for m in p.messages) / seconds
    bytes_per_s = sum(p.size for p in window) / seconds
    window_telemetry = [p for p in mavlink_packets(rig.relay.trace(), 'telemetry')
                        if t0 + 17 <= p.t < t0 + 30]
    kinds = [m.get_type() for p in window_telemetry for m in p.messages]
    pos = [r for r in rig.vehicle_records() if r['m'] == 'POS']
    start = [r for r in pos if r['t'] <= t0 + 16][-1]
    mid = [r for r in pos if r['t'] <= t0 + 26][-1]
    stop = [r for r in pos if r['t'] <= t0 + 33][-1]
    report = {'manual_control_hz': round(rate, 2), 'command_bytes_per_s': round(bytes_per_s, 1),
              'forward_m': round(math.hypot(mid['x'] - start['x'], mid['y'] - start['y']), 2),
              'turned_rad': round(abs(stop['yaw'] - mid['yaw']), 2),
              'telemetry_bytes_per_s': round(sum(p.size for p in window_telemetry) / seconds, 1),
              'telemetry_hz': {k: round(kinds.count(k) / seconds, 2) for k in sorted(set(kinds))},
              'requests': [(r['call'], r['success'], r['message']) for r in requests],
              'relay': rig.relay.counters()['directions']}
    (tmp_path / 'thin_report.json').write_text(json.dumps(report, indent=1))
    print(json.dumps(report, indent=1))
    assert any(r['success'] and r['call'] == 'alt_hold' for r in requests), requests
    assert rate >= 5.0 * 0.9  # 5 Hz from the bridge, counted as it reaches the relay
    assert report['forward_m'] > 1.5  # 0.2-0.4 m/s for 10 s, less the lag of the link
    assert report['turned_rad'] > 1.0  # 0.4-0.65 rad/s for 5 s
    # The budget: 5 Hz MANUAL_CONTROL (23 B) + a 0.25 Hz GCS HEARTBEAT (21 B).
    assert bytes_per_s <= 125, bytes_per_s
    # The vehicle streams what bridge_thin.yaml asked for (its own stream, as it crossed
    # the relay), not its defaults: ATTITUDE at 1 Hz, nothing unrequested but events.
    asked = {'ATTITUDE', 'VFR_HUD', 'SYS_STATUS', 'SERVO_OUTPUT_RAW', 'NAMED_VALUE_FLOAT'}
    events = {'HEARTBEAT', 'STATUSTEXT', 'COMMAND_ACK', 'PARAM_VALUE'}
    streamed = [m.get_type() for p in window_telemetry for m in p.messages]
    assert 0.5 <= streamed.count('ATTITUDE') / seconds <= 2.0, report['telemetry_hz']
    assert set(streamed) <= asked | events, report['telemetry_hz']
    assert report['telemetry_bytes_per_s'] <= 150
