# SPDX-License-Identifier: Apache-2.0
"""ROS split across the tether: one DDS probe per host, the relay between them.

A DDS probe in `rov-<tag>`, one in `topside-<tag>`, and the tether between them a relay in
--mode ether in `tether-<tag>`, so that every frame (SPDP multicast, RTPS user data,
ACKNACKs, heartbeats) crosses the impairment.

Discovery across the veth: ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET (the suite's LOCALHOST
default stays inside one namespace). Fast DDS's shared-memory transport is turned off
(FASTDDS_BUILTIN_TRANSPORTS=UDPv4): both namespaces share /dev/shm, and Fast DDS would
otherwise take the shortcut around the tether.
"""
from __future__ import annotations

from collections.abc import Sequence
import json
from pathlib import Path
import sys
import time
from typing import Any

from rov_common.processes import Process

from rov_tether import netns
from rov_tether.launch import start_relay

LINGER = 3.0  # s: a probe's window may start this much after its peer's and still be fed


def dds_env(domain_id: int | str) -> dict[str, str]:
    return {'ROS_DOMAIN_ID': str(domain_id), 'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SUBNET',
            'FASTDDS_BUILTIN_TRANSPORTS': 'UDPv4'}


def tether_fastdds_profile() -> str:
    """Return the installed config/fastdds_tether.xml (100 ms writer heartbeat)."""
    from ament_index_python.packages import get_package_share_directory
    return f'{get_package_share_directory("rov_tether")}/config/fastdds_tether.xml'


def dds_run(workdir: Path, profile: str, streams: Sequence[str], domain_id: int | str,
            seconds: float = 20.0, warmup: float = 6.0, tag: str | None = None,
            settle: float = 1.5, trace: bool = False, fastdds_profile: str | None = None,
            warmup_after_data: float | None = None) -> dict[str, Any]:
    """Measure QoS streams ('reliable:30', ...) side by side across one tether profile.

    Returns {'rov': summary, 'topside': summary, 'relay': counters per direction} (a
    summary None where a probe wrote none); see dds_probe for the figures. trace=True
    keeps the relay's packet trace (payloads too) in workdir/relay_trace.jsonl.
    fastdds_profile: a Fast DDS XML file for both probes (FASTRTPS_DEFAULT_PROFILES_FILE),
    e.g. tether_fastdds_profile(); None leaves Fast DDS at its defaults.
    warmup_after_data: end each probe's warmup this long after its streams all had data
    (at `warmup` at the latest; None: the whole warmup). Each then publishes past its
    window (LINGER s at most: the peer's may have started later) until both are closed.
    """
    workdir = Path(workdir)
    workdir.mkdir(parents=True, exist_ok=True)
    env = dds_env(domain_id)
    if fastdds_profile:
        env['FASTRTPS_DEFAULT_PROFILES_FILE'] = str(fastdds_profile)
    hosts = netns.TwoHosts(tag, middle=True).create()
    processes: list[Process] = []
    relay = None
    try:
        relay = start_relay(profile, f'{netns.PORTS[0]}:0', f'{netns.PORTS[1]}:0', workdir,
                            mode='ether', names=('commands', 'telemetry'),
                            netns=hosts.middle, duration=warmup + seconds + 60, env=env,
                            trace=trace, trace_payload=trace)
        stream_args = [a for s in streams for a in ('--stream', s)]
        if warmup_after_data is not None:
            stream_args += ['--warmup-after-data', str(warmup_after_data),
                            '--linger', str(LINGER)]
        for role, ns in (('rov', hosts.rov), ('topside', hosts.topside)):
            processes.append(Process(role, hosts.exec_argv(ns, [
                sys.executable, '-m', 'rov_tether.dds_probe', '--role', role, *stream_args,
                '--seconds', str(seconds), '--warmup', str(warmup), '--settle', str(settle),
                '--out', str(workdir / f'{role}.json')]), workdir / f'{role}.log', env))
        outs = {role: workdir / f'{role}.json' for role in ('rov', 'topside')}
        deadline = time.monotonic() + warmup + seconds + 45
        while time.monotonic() < deadline and any(p.alive() for p in processes):
            if warmup_after_data is not None and all(o.exists() for o in outs.values()):
                break  # both windows are closed: neither needs the other's lingering now
            time.sleep(0.05)
        for process in processes:
            process.stop(5)
        results = {}
        for role, path in outs.items():
            results[role] = json.loads(path.read_text()) if path.exists() else None
        results['relay'] = relay.stop()['directions']
        return results
    finally:
        for process in processes:
            process.stop(5)
        if relay is not None:
            relay.stop()
        hosts.close()
