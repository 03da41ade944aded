# SPDX-License-Identifier: Apache-2.0
"""Fixtures of the tether tests: a two-host rig per test, removed afterwards (also on failure)."""
from collections.abc import Callable, Iterator
import os
from pathlib import Path
import uuid

import pytest
from rov_tether.rig import ros_env, TetherRig

from rov_tether import netns


@pytest.fixture
def two_hosts() -> Iterator[netns.TwoHosts]:
    """Namespaces topside-<id> and rov-<id> joined by a veth; skips where they cannot be made."""
    reason = netns.unavailable()
    if reason:
        pytest.skip(f'two-host test needs network namespaces: {reason}')
    hosts = netns.TwoHosts(uuid.uuid4().hex[:8]).create()
    try:
        yield hosts
    finally:
        hosts.close()


@pytest.fixture
def tether_rig(tmp_path: Path, request: pytest.FixtureRequest
               ) -> Iterator[Callable[..., TetherRig]]:
    """make(profile, **options) -> a started TetherRig across namespaces; stopped at teardown.

    Skips (saying why) where namespaces cannot be made. On failure the processes' logs and
    the relay's counters are printed.
    """
    reason = netns.unavailable()
    if reason:
        pytest.skip(f'two-host test needs network namespaces: {reason}')
    rigs: list[TetherRig] = []

    def make(profile: str, **options) -> TetherRig:
        options.setdefault('env', ros_env(os.environ.get('ROS_DOMAIN_ID')))
        rig = TetherRig(tmp_path / f'rig{len(rigs)}', profile, use_netns=True, **options)
        rigs.append(rig)
        return rig.start()

    yield make
    failed = getattr(request.node, 'rep_call', None)
    for rig in rigs:
        counters = rig.stop()
        if failed is not None and failed.failed:
            print(f'--- relay counters ({rig.profile}):', counters.get('directions'))
            for log in sorted(rig.workdir.glob('*.log')):
                print(f'--- {log.name}\n{log.read_text(errors="replace")[-2500:]}')

