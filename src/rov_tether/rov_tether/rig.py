# SPDX-License-Identifier: Apache-2.0
"""The vehicle behind an impaired tether, the topside in front of it: one rig, real processes.

    rig = TetherRig(workdir, 'outage', bridge_params={'pilot_timeout': 0.5})
    rig.start()                          # namespaces (or loopback), relay, sim, probe, bridge
    probe = rig.start_topside_probe(plan)
    ...
    report = rig.stop()                  # relay counters, logs; namespaces removed

Where namespaces can be made (`netns.unavailable()` is None) the vehicle side lives in
`rov-<tag>`: rov_sim's sim_server sends its MAVLink to the relay on the namespace's
loopback the way BlueOS forwards to the topside, the relay forwards it across the veth to
`topside-<tag>`, where the bridge listens on udpin:0.0.0.0:14550. The vehicle probe sits
next to the vehicle on its TCP port. Without namespaces everything runs on loopback with
free ports, the relay still in the path.
"""
from __future__ import annotations

from collections.abc import Sequence
import json
import os
from pathlib import Path
import re
import sys
import time
from typing import Any
import uuid

from rov_common.processes import executable, free_port, Process
import yaml

from rov_tether import netns
from rov_tether.launch import RelayHandle, start_relay
from rov_tether.lifecycle import StartsOrCleansUp

GCS_PORT = 14550
THIN_LINK_BPS = 20_000  # a link this slow or slower takes the bridge's thin profile


def bridge_params_for(profile: str) -> dict[str, Any]:
    """Bridge parameters a tether profile needs: the thin profile below THIN_LINK_BPS."""
    from ament_index_python.packages import get_package_share_directory

    from rov_tether.profile import load
    p = load(profile)
    caps = [p.direction(d).bandwidth for d in ('forward', 'reverse')
            if p.direction(d).bandwidth > 0]
    if not caps or min(caps) > THIN_LINK_BPS:
        return {}
    path = Path(get_package_share_directory('rov_mavlink_bridge')) / 'config' / 'bridge_thin.yaml'
    values = dict(yaml.safe_load(path.read_text())['mavlink_bridge']['ros__parameters'])
    values.pop('connection', None)
    return values


def _read_jsonl(path: Path) -> list[dict[str, Any]]:
    if not path.exists():
        return []
    out = []
    for line in path.read_text(encoding='utf-8').splitlines():
        try:
            out.append(json.loads(line))
        except ValueError:
            pass
    return out


class TetherRig(StartsOrCleansUp):
    """Relay, simulator, vehicle probe and bridge across two hosts (or loopback)."""

    def __init__(self, workdir: Path, profile: str, *, sim_config: dict[str, Any] | None = None,
                 bridge_params: dict[str, Any] | None = None,
                 bridge_params_file: str | None = None, use_netns: bool | None = None,
                 tag: str | None = None, duration: float = 300.0,
                 env: dict[str, str] | None = None) -> None:
        self.workdir = Path(workdir)
        self.workdir.mkdir(parents=True, exist_ok=True)
        self.profile = profile
        self.sim_config = dict(sim_config or {})
        self.bridge_params = dict(bridge_params or {})
        self.bridge_params_file = bridge_params_file
        self.reason = netns.unavailable() if use_netns in (None, True) else 'not asked for'
        if use_netns and self.reason:
            raise RuntimeError(f'network namespaces: {self.reason}')
        self.hosts = netns.TwoHosts(tag or uuid.uuid4().hex[:8]) if not self.reason else None
        self.duration = duration
        self.env = dict(env or {})
        self.processes: list[Process] = []
        self.relay: RelayHandle | None = None
        self.bridge: Process | None = None
        self.sim: Process | None = None

    @property
    def netns(self) -> bool:
        return self.hosts is not None

    def _argv(self, side: str, argv: Sequence[str]) -> list[str]:
        if self.hosts is None:
            return list(argv)
        return self.hosts.exec_argv(self.hosts.rov if side == 'rov' else self.hosts.topside,
                                    argv)

    def spawn(self, side: str, name: str, argv: Sequence[str]) -> Process:
        """Start a process on 'rov' or 'topside' (its log in the workdir)."""
        process = Process(name, self._argv(side, argv), self.workdir / f'{name}.log', self.env)
        self.processes.append(process)
        return process

    def _wait_for(self, process: Process, pattern: str, timeout: float) -> re.Match:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            match = re.search(pattern, process.output())
            if match:
                return match
            if not process.alive():
                break
            time.sleep(0.05)
        raise RuntimeError(f'{process.name} did not start ({pattern!r}): {process.tail(1500)}')

    def _start(self) -> None:
        if self.hosts is not None:
            self.hosts.create()
            gcs_host, gcs_port, sim_tcp = self.hosts.topside_ip, GCS_PORT, 5760
        else:
            gcs_host, gcs_port, sim_tcp = '127.0.0.1', free_port('udp'), free_port('tcp')
        self.sim_tcp = sim_tcp
        self.relay = start_relay(
            self.profile, '127.0.0.1:0', f'{gcs_host}:{gcs_port}', self.workdir,
            names=('telemetry', 'commands'), trace=True, trace_payload=True,
            duration=self.duration, netns=self.hosts.rov if self.hosts else None,
            env=self.env)
        config = self.workdir / 'sim_config.yaml'
        config.write_text(yaml.safe_dump(self.sim_config), encoding='utf-8')
        self.sim = self.spawn('rov', 'sim', [
            executable('rov_sim', 'sim_server'), '--tcp-port', str(sim_tcp),
            '--udp-out', self.relay.listen_text, '--config', str(config),
            '--duration', str(self.duration)])
        self._wait_for(self.sim, r'sim ready', 20.0)
        self.vehicle_probe = self.spawn('rov', 'vehicle_probe', [
            sys.executable, '-m', 'rov_tether.vehicle_probe', '--connect',
            f'tcp:127.0.0.1:{sim_tcp}', '--out', str(self.workdir / 'vehicle.jsonl'),
            '--duration', str(self.duration)])
        self._wait_for(self.vehicle_probe, r'vehicle_probe ready', 20.0)
        params = {'connection': f'udpin:0.0.0.0:{gcs_port}', **self.bridge_params}
        argv = [executable('rov_mavlink_bridge', 'bridge_node'), '--ros-args']
        if self.bridge_params_file:
            argv += ['--params-file', self.bridge_params_file]
        for key, value in params.items():
            argv += ['-p', f'{key}:={_ros_value(value)}']
        self.bridge = self.spawn('topside', 'bridge', argv)

    def start_topside_probe(self, plan: dict[str, Any], name: str = 'topside') -> Process:
        plan_path = self.workdir / f'{name}_plan.json'
        plan_path.write_text(json.dumps(plan), encoding='utf-8')
        process = self.spawn('topside', f'{name}_probe', [
            sys.executable, '-m', 'rov_tether.topside_probe', '--plan', str(plan_path),
            '--out', str(self.workdir / f'{name}.jsonl')])
        return process

    def topside_records(self, name: str = 'topside') -> list[dict[str, Any]]:
        return _read_jsonl(self.workdir / f'{name}.jsonl')

    def vehicle_records(self) -> list[dict[str, Any]]:
        return _read_jsonl(self.workdir / 'vehicle.jsonl')

    def stop(self) -> dict[str, Any]:
        """Stop everything (newest first), remove the namespaces; return the relay's counters."""
        counters: dict[str, Any] = {}
        for process in reversed(self.processes):
            process.stop(8.0)
        self.processes.clear()
        if self.relay is not None:
            counters = self.relay.stop()
        if self.hosts is not None:
            self.hosts.close()
        report = self.workdir / 'relay_report.json'
        report.write_text(json.dumps({'netns': self.netns, 'why_not': self.reason,
                                      'relay': counters}, indent=1), encoding='utf-8')
        return counters


def _ros_value(value: Any) -> str:
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, (list, tuple)):
        return '[' + ','.join(f"'{v}'" if isinstance(v, str) else _ros_value(v)
                              for v in value) + ']'
    return str(value)


def ros_env(domain_id: int | str | None = None) -> dict[str, str]:
    """Return the ROS environment of the rig's processes (domain, discovery in one host)."""
    env = {'ROS_AUTOMATIC_DISCOVERY_RANGE': os.environ.get('ROS_AUTOMATIC_DISCOVERY_RANGE',
                                                           'LOCALHOST')}
    if domain_id is not None:
        env['ROS_DOMAIN_ID'] = str(domain_id)
    return env
