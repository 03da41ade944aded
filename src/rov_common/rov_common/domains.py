# SPDX-License-Identifier: Apache-2.0
"""Give each run of the chain a ROS graph of its own: a free ROS domain id, leased.

Two runs on one host in one domain see each other's topics and services: one drives the
other's vehicle. A run therefore takes a domain that no DDS participant on this host
uses, and holds a lock on it for as long as it runs, so that a second run started in the
same second cannot take the same one. A domain counts as used when any local UDP port of
its Fast DDS / RTPS port range (7400 + 250 * id, 250 ports; RTPS 2.x default port
mapping) is bound, or when another run holds its lock. Domain 0, the default of every
live stack, is never leased.
"""
from __future__ import annotations

import fcntl
import os
from pathlib import Path
import random
import tempfile

# RTPS well-known ports: PB + DG * domain; a domain's ports lie in [base, base + DG).
PORT_BASE = 7400
DOMAIN_GAIN = 250
# Domains whose ports stay below Linux's ephemeral range (32768) on every participant id.
LEASE_RANGE = range(1, 102)


def _bound_udp_ports() -> set[int]:
    ports: set[int] = set()
    for table in ('/proc/net/udp', '/proc/net/udp6'):
        try:
            lines = Path(table).read_text().splitlines()[1:]
        except OSError:
            continue
        for line in lines:
            fields = line.split()
            if len(fields) > 1 and ':' in fields[1]:
                ports.add(int(fields[1].rsplit(':', 1)[1], 16))
    return ports


def domain_in_use(domain_id: int, bound: set[int] | None = None) -> bool:
    """Return whether any UDP port of the domain's RTPS range is bound on this host."""
    bound = _bound_udp_ports() if bound is None else bound
    base = PORT_BASE + DOMAIN_GAIN * domain_id
    return any(base <= port < base + DOMAIN_GAIN for port in bound)


class DomainLease:
    """A ROS domain id held for this process; released by close() or at exit."""

    def __init__(self, domain_id: int, lock_file) -> None:
        self.domain_id = domain_id
        self._lock_file = lock_file

    def close(self) -> None:
        if self._lock_file is not None:
            self._lock_file.close()
            self._lock_file = None

    def __enter__(self) -> DomainLease:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def lock_dir() -> Path:
    path = Path(tempfile.gettempdir()) / 'rov_teleop_domains'
    path.mkdir(mode=0o777, exist_ok=True)
    return path


def lease_free_domain(rng: random.Random | None = None) -> DomainLease:
    """Lease a domain id that no participant on this host uses and no other run holds."""
    rng = rng or random.Random(os.getpid() ^ int.from_bytes(os.urandom(4), 'little'))
    candidates = list(LEASE_RANGE)
    rng.shuffle(candidates)
    bound = _bound_udp_ports()
    for domain_id in candidates:
        if domain_in_use(domain_id, bound):
            continue
        lock = open(lock_dir() / f'{domain_id}.lock', 'a')
        try:
            fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            lock.close()
            continue
        # Another run may have started its participants between the scan and the lock.
        if domain_in_use(domain_id):
            lock.close()
            continue
        return DomainLease(domain_id, lock)
    raise RuntimeError('no free ROS domain id on this host (all of 1-101 are in use)')


def isolated_domain() -> tuple[int, DomainLease | None]:
    """Return the domain this run should use: ROS_DOMAIN_ID if the user set it, else a lease.

    The caller keeps the lease (if any) for the run's lifetime and exports the id to the
    processes it starts.
    """
    given = os.environ.get('ROS_DOMAIN_ID', '').strip()
    if given:
        return int(given), None
    lease = lease_free_domain()
    return lease.domain_id, lease
