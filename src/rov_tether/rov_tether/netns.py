# SPDX-License-Identifier: Apache-2.0
"""Two hosts on one machine: network namespaces `topside-<tag>` and `rov-<tag>`, one veth.

    with TwoHosts('t1234') as hosts:
        argv = hosts.exec_argv(hosts.rov, ['sim_server', '--udp-out', f'{hosts.topside_ip}:14550'])

Each namespace has lo up and one end of a veth pair (`tether0`) with an address of a
private /30 that exists only inside these two namespaces, so two rigs never collide and
nothing outside them is reachable. Needs root and iproute2; `unavailable()` says why not.
close() (also at exit of the `with`) deletes both namespaces, which removes the veth too,
and first ends any process still inside them: a namespace deleted with a process in it
lives on unnamed, and so does the process, where no later sweep can find it.
"""
from __future__ import annotations

from collections.abc import Sequence
import contextlib
import os
import shutil
import signal
import subprocess
import uuid

SUBNET = ('10.77.0.1', '10.77.0.2', 30)  # topside, rov, prefix length (inside the pair only)
DEVICE = 'tether0'
PORTS = ('to-topside', 'to-rov')  # the middle namespace's ends of the two veths


def _ip(*args: str, check: bool = True) -> subprocess.CompletedProcess:
    return subprocess.run(['ip', *args], capture_output=True, text=True, timeout=20,
                          check=check)


def unavailable() -> str | None:
    """Why namespaces cannot be made here, or None when they can."""
    if shutil.which('ip') is None:
        return 'iproute2 (`ip`) is not installed'
    if os.geteuid() != 0:
        return 'network namespaces need root (ip netns add)'
    probe = f'rovprobe-{uuid.uuid4().hex[:8]}'
    try:
        result = _ip('netns', 'add', probe, check=False)
    except (OSError, subprocess.TimeoutExpired) as exc:
        return f'ip netns add failed: {exc}'
    if result.returncode != 0:
        return f'ip netns add failed: {result.stderr.strip() or result.returncode}'
    _ip('netns', 'delete', probe, check=False)
    return None


def kill_inside(name: str) -> list[int]:
    """SIGKILL every process still in namespace `name` but this one; return their pids.

    Called once the owner has stopped what it started, so what is left is an orphan
    (e.g. a node started while its runner was being stopped, or a dead runner's children).
    """
    listed = _ip('netns', 'pids', name, check=False).stdout.split()
    killed = []
    for text in listed:
        with contextlib.suppress(OSError, ValueError):
            pid = int(text)
            if pid != os.getpid():
                os.kill(pid, signal.SIGKILL)
                killed.append(pid)
    return killed


class TwoHosts:
    """The namespaces of one rig; create() builds them, close() removes them."""

    def __init__(self, tag: str | None = None, middle: bool = False) -> None:
        tag = tag or uuid.uuid4().hex[:8]
        if not tag.replace('-', '').isalnum() or len(tag) > 20:
            raise ValueError(f'namespace tag {tag!r} must be short and alphanumeric')
        self.tag = tag
        self.topside = f'topside-{tag}'
        self.rov = f'rov-{tag}'
        self.topside_ip, self.rov_ip, self.prefix = SUBNET
        # With a middle, the two hosts are not wired to each other but to `tether-<tag>`,
        # whose two ports (PORTS) only a relay in --mode ether joins: the tether itself.
        self.middle = f'tether-{tag}' if middle else None
        self._made: list[str] = []

    def create(self) -> TwoHosts:
        try:
            for ns in (self.topside, self.rov):
                _ip('netns', 'add', ns)
                self._made.append(ns)
                _ip('-n', ns, 'link', 'set', 'lo', 'up')
            # Created straight inside the namespaces: no name ever appears on the host.
            if self.middle is None:
                _ip('link', 'add', DEVICE, 'netns', self.topside, 'type', 'veth', 'peer',
                    'name', DEVICE, 'netns', self.rov)
            else:
                _ip('netns', 'add', self.middle)
                self._made.append(self.middle)
                for ns, port in ((self.topside, PORTS[0]), (self.rov, PORTS[1])):
                    _ip('link', 'add', DEVICE, 'netns', ns, 'type', 'veth', 'peer', 'name',
                        port, 'netns', self.middle)
                    _ip('-n', self.middle, 'link', 'set', port, 'up')
            for ns, address in ((self.topside, self.topside_ip), (self.rov, self.rov_ip)):
                _ip('-n', ns, 'addr', 'add', f'{address}/{self.prefix}', 'dev', DEVICE)
                _ip('-n', ns, 'link', 'set', DEVICE, 'up')
                # Multicast for DDS discovery across the veth (SPDP goes to 239.255.0.1).
                _ip('-n', ns, 'route', 'add', '224.0.0.0/4', 'dev', DEVICE, check=False)
        except subprocess.CalledProcessError as exc:
            self.close()
            raise RuntimeError(f'cannot build the two-host rig: {" ".join(exc.cmd)}: '
                               f'{exc.stderr.strip()}') from None
        return self

    def exec_argv(self, ns: str, argv: Sequence[str]) -> list[str]:
        """Return argv run inside namespace ns (the environment passes through)."""
        return ['ip', 'netns', 'exec', ns, *argv]

    def close(self) -> None:
        while self._made:
            name = self._made.pop()
            kill_inside(name)
            _ip('netns', 'delete', name, check=False)

    def __enter__(self) -> TwoHosts:
        return self.create()

    def __exit__(self, *exc) -> None:
        self.close()
