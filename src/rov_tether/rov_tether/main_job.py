# SPDX-License-Identifier: Apache-2.0
"""The main job over a tether (`./run.sh --tether PROFILE`): two hosts where they can be made.

    tether = MainJobTether('lossy', log_dir, composed=False).start()
    tether.sim_udp_out          # where the simulator sends its MAVLink (the relay)
    tether.bridge_connection    # what the bridge listens on
    tether.vehicle_argv(argv)   # a vehicle-side command line (inside rov-<tag>)
    with tether.topside():      # this thread (and every process it starts) is the topside
        ...
    report = tether.stop()      # relay counters + mode; namespaces removed

Across namespaces: rov_sim's MAVLink endpoint runs in `rov-<tag>` and sends to the relay
on that namespace's loopback, the relay forwards it across the veth to the topside on
UDP 14550, as BlueOS sends to a ground station. The runner's main thread enters
`topside-<tag>` (setns), so the bridge, mapping, perception, recorder and player it
starts, and its own ROS client, all live there. The simulator's ground truth (odometry,
jaws, objects), which the run records for its summary, reaches the recorder over DDS
across the veth, not through the relay: it is the test's instrument, not the vehicle's
link. On loopback (no root, no `ip`, or a run that cannot be split) the relay sits between
the simulator and the bridge on 127.0.0.1, and the reason is said in one line.

Namespaces are named `rov-m<pid>x<n>` / `topside-m<pid>x<n>`: stop() removes them (the
runner calls it on a normal end, a failed node, Ctrl-C and SIGTERM), and a later run
removes those whose runner died without cleaning up (SIGKILL).
"""
from __future__ import annotations

from collections.abc import Iterator, Sequence
import contextlib
import ctypes
import os
from pathlib import Path
import re
import subprocess
import threading
from typing import Any
import uuid

from rov_common.processes import free_port

from rov_tether import netns
from rov_tether.launch import RelayHandle, start_relay
from rov_tether.lifecycle import StartsOrCleansUp

GCS_PORT = 14550  # BlueOS forwards MAVLink to the topside here
CLONE_NEWNET = 0x40000000
STALE = re.compile(r'^(?:rov|topside)-m(\d+)x[0-9a-f]+$')
# What discovery needs across the veth (the suite's LOCALHOST default stays in one host).
DDS_ENV = {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SUBNET'}


def loopback_reason(netns_unavailable: str | None, composed: bool,
                    asked: str | None = None) -> str | None:
    """Return why the run stays on loopback, or None when it can run across namespaces.

    asked: the caller's own reason (e.g. a console that serves on the host's loopback).
    """
    if netns_unavailable:
        return netns_unavailable
    if composed:
        return '--composed runs the vehicle in the topside process'
    return asked


def _setns(path: str) -> None:
    libc = ctypes.CDLL(None, use_errno=True)
    fd = os.open(path, os.O_RDONLY)
    try:
        if libc.setns(fd, CLONE_NEWNET) != 0:
            err = ctypes.get_errno()
            raise OSError(err, f'setns {path}: {os.strerror(err)}')
    finally:
        os.close(fd)


def sweep_stale() -> list[str]:
    """Remove the namespaces of main jobs whose runner is gone; return their names."""
    try:
        listed = subprocess.run(['ip', 'netns', 'list'], capture_output=True, text=True,
                                timeout=10).stdout
    except (OSError, subprocess.TimeoutExpired):
        return []
    removed = []
    for line in listed.splitlines():
        name = line.split()[0] if line.split() else ''
        match = STALE.match(name)
        if not match or _alive(int(match.group(1))):
            continue
        netns.kill_inside(name)  # the dead runner's orphans (the relay, the simulator)
        subprocess.run(['ip', 'netns', 'delete', name], capture_output=True, timeout=10)
        removed.append(name)
    return removed


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


class MainJobTether(StartsOrCleansUp):
    """The tether of one main-job run: namespaces (or loopback) and the relay."""

    def __init__(self, profile: str, log_dir: Path, *, composed: bool = False,
                 loopback: str | None = None, first_profile: str | None = None,
                 env: dict[str, str] | None = None) -> None:
        self.profile = profile
        self.first_profile = first_profile or profile
        self.log_dir = Path(log_dir)
        self.env = dict(env or {})
        self.reason = loopback_reason(netns.unavailable(), composed, loopback)
        self.hosts: netns.TwoHosts | None = None
        self.relay: RelayHandle | None = None
        self.swept: list[str] = []
        self._home: int | None = None  # fd of the runner's own network namespace
        self.counters: dict[str, Any] | None = None

    @property
    def mode(self) -> str:
        return 'namespaces' if self.hosts is not None else 'loopback'

    def _start(self) -> None:
        if self.reason is None:
            self.swept = sweep_stale()
            self.hosts = netns.TwoHosts(f'm{os.getpid()}x{uuid.uuid4().hex[:4]}')
            try:
                self.hosts.create()
            except RuntimeError as err:  # the namespaces could not be made after all
                self.hosts = None
                self.reason = str(err)
        if self.hosts is not None:
            self.gcs_port = GCS_PORT
            forward = f'{self.hosts.topside_ip}:{GCS_PORT}'
            self.bridge_connection = f'udpin:0.0.0.0:{GCS_PORT}'
        else:
            self.gcs_port = free_port('udp')
            forward = f'127.0.0.1:{self.gcs_port}'
            self.bridge_connection = f'udpin:127.0.0.1:{self.gcs_port}'
        self.relay = start_relay(self.first_profile, '127.0.0.1:0', forward, self.log_dir,
                                 names=('telemetry', 'commands'), name='tether_relay',
                                 netns=self.hosts.rov if self.hosts else None,
                                 duration=24 * 3600, env=self.env)
        self.sim_udp_out = self.relay.listen_text

    def describe(self) -> str:
        """One line: where the vehicle and the topside run, or why on loopback."""
        if self.hosts is not None:
            return (f'across namespaces: vehicle in {self.hosts.rov}, topside in '
                    f'{self.hosts.topside}, relay {self.sim_udp_out} -> '
                    f'{self.hosts.topside_ip}:{GCS_PORT}')
        return (f'on loopback ({self.reason}): relay {self.sim_udp_out} -> '
                f'127.0.0.1:{self.gcs_port}')

    def process_env(self) -> dict[str, str]:
        """Environment for every process of the run (DDS across the veth)."""
        return dict(DDS_ENV) if self.hosts is not None else {}

    def vehicle_argv(self, argv: Sequence[str]) -> list[str]:
        """Return a vehicle-side command line (inside rov-<tag> across namespaces)."""
        if self.hosts is None:
            return list(argv)
        return self.hosts.exec_argv(self.hosts.rov, argv)

    @contextlib.contextmanager
    def topside(self) -> Iterator[None]:
        """Run this thread, and what it starts from now, in the topside namespace."""
        self.enter_topside()
        try:
            yield
        finally:
            self.leave_topside()

    def enter_topside(self) -> None:
        """Move the calling thread into topside-<tag> (no-op on loopback)."""
        if self.hosts is None or self._home is not None:
            return
        self._home = os.open(f'/proc/self/task/{threading.get_native_id()}/ns/net', os.O_RDONLY)
        _setns(f'/run/netns/{self.hosts.topside}')

    def leave_topside(self) -> None:
        """Return the calling thread to the namespace it came from."""
        if self._home is None:
            return
        libc = ctypes.CDLL(None, use_errno=True)
        try:
            if libc.setns(self._home, CLONE_NEWNET) != 0:
                err = ctypes.get_errno()
                raise OSError(err, f'setns back home: {os.strerror(err)}')
        finally:
            os.close(self._home)
            self._home = None

    def stop(self) -> dict[str, Any]:
        """Stop the relay, leave and remove the namespaces; return what the relay did."""
        if self.relay is not None and self.counters is None:
            self.counters = self.relay.stop()
        self.leave_topside()
        if self.hosts is not None:
            self.hosts.close()
        report = dict(self.counters or {})
        report['mode'] = self.mode
        if self.hosts is not None:
            report['namespaces'] = [self.hosts.rov, self.hosts.topside]
        else:
            report['loopback_reason'] = self.reason
        return report
