# SPDX-License-Identifier: Apache-2.0
"""Benchmark the suite over an impaired tether, two hosts in network namespaces.

Run (root, iproute2): . tools/env.sh && python benchmarks/bench_tether.py
      [--profiles clean lossy outage thin] [--dds] [--out out/bench_tether]

Per tether profile, the rig of src/rov_tether (rov_sim sending to the topside through
tether_relay, bridge_node and a scripted operator on the topside) drives a ramp of
commands that changes every 0.1 s, and reads from the relay's packet trace what reached
the vehicle and when:
- command latency at the vehicle: arrival of the first MANUAL_CONTROL carrying a command
  minus the command's ROS stamp (one machine, one clock), p50 / p99;
- outage -> neutral: the vehicle's "Lost manual control" minus the last MANUAL_CONTROL
  that got through (FS_PILOT_TIMEOUT 0.5 s), and minus the outage's start;
- link back: first telemetry at the topside, and the vehicle's "Pilot input restored",
  after the outage's end;
- command bytes/s: everything the bridge sent towards the vehicle while driving.
The outage profile here has its 10 s outage at 14 s of the drive (the preset's is at
30 s). The thin profile uses config/bridge_thin.yaml with the stream rates of
docs/tether.md, reached over a clean tether first (see test_impairment_e2e.py).
With --dds: best effort, reliable keep-last 5 and reliable keep-last 40 side by side
across the lossy tether (dds_rig), once with Fast DDS's defaults (3 s writer heartbeat)
and once with config/fastdds_tether.xml (100 ms).
Prints a table and writes out/bench_tether/results.json.
"""
import argparse
import json
import os
from pathlib import Path
import time

from rov_tether.analysis import (
    command_latencies,
    delivered,
    first,
    mavlink_packets,
    percentiles,
)
from rov_tether.dds_rig import dds_run, tether_fastdds_profile
from rov_tether.rig import ros_env, TetherRig

from rov_tether import netns

VEHICLE = {'fs_pilot_input': 1, 'fs_gcs_enable': 3}
BRIDGE = {'pilot_timeout': 0.5}  # FS_PILOT_TIMEOUT, set by the bridge on connect
DRIVE = (10.0, 32.0)  # plan seconds of the command ramp
OUTAGE_AT = 14.0
DDS_STREAMS = ('best_effort:5', 'reliable:5', 'reliable:40')


def ramp() -> list[dict]:
    out = []
    steps = int((DRIVE[1] - DRIVE[0]) / 0.1)
    for i in range(steps):
        t = DRIVE[0] + i * 0.1
        phase = i % 100  # forward 0.2 -> 0.4 m/s over 10 s, then again
        out.append({'from': round(t, 2), 'to': round(t + 0.1, 2), 'vx': 0.2 + 0.002 * phase})
    return out


def stick(record: dict) -> tuple[int, int]:
    return (int(round(1000 * record['vx'] / 0.95)), int(round(-1000 * record['wz'] / 1.41)))


def run_profile(name: str, out: Path, domain: str) -> dict:
    work = out / name
    profile = name
    options = {'sim_config': VEHICLE, 'bridge_params': BRIDGE}
    if name == 'outage':
        work.mkdir(parents=True, exist_ok=True)
        profile = str(work / 'outage_bench.yaml')
        Path(profile).write_text(f'extends: outage\nname: outage\n'
                                 f'outages: [{{start_s: {OUTAGE_AT}, duration_s: 10}}]\n')
    if name == 'thin':
        from ament_index_python.packages import get_package_share_directory
        options = {'sim_config': VEHICLE,  # FS_PILOT_TIMEOUT 3 s from bridge_thin.yaml
                   'bridge_params_file': get_package_share_directory('rov_mavlink_bridge')
                   + '/config/bridge_thin.yaml'}
        profile = 'clean'
    rig = TetherRig(work, profile, use_netns=True, env=ros_env(domain), **options).start()
    try:
        probe = rig.start_topside_probe({
            'duration': DRIVE[1] + 3, 'grace': 8, 'commands': ramp(),
            'requests': [{'at': 1, 'call': 'arm'}, {'at': 3.5, 'call': 'arm'},
                         {'at': 5, 'call': 'alt_hold'}, {'at': 7.5, 'call': 'alt_hold'}]})
        deadline = time.monotonic() + 60
        t0 = None
        while t0 is None and time.monotonic() < deadline:
            t0 = first(rig.topside_records(), 0, ev='t0')
            time.sleep(0.05)
        if t0 is None:
            raise RuntimeError(f'{name}: the vehicle never connected')
        t0 = t0['t']
        if name == 'outage':
            rig.relay.restart_schedule()
        if name == 'thin':
            time.sleep(max(0.0, t0 + 2.5 - time.time()))
            rig.relay.switch_profile('thin')
        probe.wait(DRIVE[1] + 60)
        time.sleep(0.5)
        stats = rig.relay.counters()
        packets = mavlink_packets(rig.relay.trace(), 'commands')
        topside = rig.topside_records()
        vehicle = rig.vehicle_records()
    finally:
        rig.stop()
    manual = delivered(packets, 'MANUAL_CONTROL')
    cmds = [r for r in topside if r['ev'] == 'cmd' and r['t'] >= t0 + DRIVE[0]]
    lat = command_latencies(cmds, manual, stick)
    p50, p99 = percentiles(lat)
    window = [p for p in packets if t0 + DRIVE[0] + 1 <= p.t < t0 + DRIVE[1] - 1]
    seconds = DRIVE[1] - DRIVE[0] - 2
    result = {'profile': name, 'latency_ms_p50': _ms(p50), 'latency_ms_p99': _ms(p99),
              'latency_samples': len(lat),
              'command_bytes_per_s': round(sum(p.size for p in window) / seconds, 1),
              'manual_control_hz': round(sum(m.get_type() == 'MANUAL_CONTROL'
                                             for p in window for m in p.messages) / seconds, 2),
              'requests_ok': sum(r['success'] for r in topside if r['ev'] == 'request'),
              'relay': stats['directions']}
    if name == 'outage' and stats.get('outages'):
        start, end = stats['outages'][0]['start'], stats['outages'][0]['end']
        last_in = max(t for t, _ in manual if t < start)
        lost = first(vehicle, last_in, m='STATUSTEXT', text='Lost manual control')
        imu = first(topside, end, ev='imu')
        back = first(vehicle, end, m='STATUSTEXT', text='Pilot input restored')
        state = first(topside, end, ev='state', connected=True)
        result.update({
            'neutral_after_last_command_s': _s(lost and lost['t'] - last_in),
            'neutral_after_outage_start_s': _s(lost and lost['t'] - start),
            'telemetry_back_s': _s(imu and imu['t'] - end),
            'control_back_s': _s(back and back['t'] - end),
            'state_connected_back_s': _s(state and state['t'] - end)})
    return result


def _ms(value):
    return None if value is None else round(value * 1e3, 1)


def _s(value):
    return None if value is None else round(value, 3)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--profiles', nargs='*', default=['clean', 'lossy', 'outage', 'thin'])
    parser.add_argument('--dds', action='store_true', help='also reliable vs best-effort DDS')
    parser.add_argument('--dds-seconds', type=float, default=20.0)
    parser.add_argument('--out', type=Path, default=Path('out/bench_tether'))
    args = parser.parse_args()
    reason = netns.unavailable()
    if reason:
        raise SystemExit(f'bench_tether: needs network namespaces: {reason}')
    domain = os.environ.get('ROS_DOMAIN_ID', '0')
    results = {'load_before': os.getloadavg(), 'profiles': [], 'dds': {}}
    for name in args.profiles:
        result = run_profile(name, args.out, domain)
        result['load'] = [round(v, 2) for v in os.getloadavg()]
        results['profiles'].append(result)
        print(json.dumps({k: v for k, v in result.items() if k != 'relay'}), flush=True)
    if args.dds:
        for label, xml in (('fastdds_defaults', None), ('fastdds_tether', 'tether')):
            r = dds_run(args.out / f'dds_{label}', 'lossy', DDS_STREAMS, domain,
                        seconds=args.dds_seconds, warmup=8, settle=4.0,
                        fastdds_profile=xml and tether_fastdds_profile())
            r['load'] = [round(v, 2) for v in os.getloadavg()]
            results['dds'][label] = r
            print(label, json.dumps({'rov': r['rov'], 'topside': r['topside'],
                                     'load': r['load']}), flush=True)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / 'results.json').write_text(json.dumps(results, indent=1))
    print('\n| profile | latency p50 / p99 (ms) | MANUAL_CONTROL Hz | command B/s | '
          'outage -> neutral (s) | link back: telemetry / control (s) | load |')
    print('| --- | --- | --- | --- | --- | --- | --- |')
    for r in results['profiles']:
        neutral = (f"{r['neutral_after_last_command_s']} after the last command"
                   if 'neutral_after_last_command_s' in r else '-')
        back = (f"{r['telemetry_back_s']} / {r['control_back_s']}"
                if 'telemetry_back_s' in r else '-')
        print(f"| {r['profile']} | {r['latency_ms_p50']} / {r['latency_ms_p99']} | "
              f"{r['manual_control_hz']} | {r['command_bytes_per_s']} | {neutral} | {back} | "
              f"{r['load'][0]} |")
    if results['dds']:
        print('\n| Fast DDS | stream | telemetry delivered (settled) | latency p50 / p99 / max '
              '(ms) | command freshness p50 / p99 (ms) | load |')
        print('| --- | --- | --- | --- | --- | --- |')
    for label, r in results['dds'].items():
        if not (r['rov'] and r['topside']):
            print(f'| {label} | the probes wrote no summary | | | | |')
            continue
        for name, t in r['topside']['streams'].items():
            c = r['rov']['streams'][name]
            print(f"| {label} | {name} | {t['delivered']} ({t.get('settled_delivered')}) | "
                  f"{t['latency_ms_p50']} / {t['latency_ms_p99']} / {t['latency_ms_max']} | "
                  f"{c['freshness_ms_p50']} / {c['freshness_ms_p99']} | {r['load'][0]} |")


if __name__ == '__main__':
    main()
