"""ROS discovery and data across the tether (issue 12, item 5).

rov and topside in their own namespaces, every frame between them through the relay
(--mode ether) in a third.
"""
import json
import os

import pytest
from rov_tether.dds_rig import dds_run

from rov_tether import netns

pytestmark = [pytest.mark.e2e, pytest.mark.timeout(200)]


@pytest.fixture
def can_netns():
    reason = netns.unavailable()
    if reason:
        pytest.skip(f'DDS across the tether needs network namespaces: {reason}')


def domain():
    return os.environ.get('ROS_DOMAIN_ID', '0')


def test_discovery_and_data_cross_a_clean_tether(can_netns, tmp_path):
    result = dds_run(tmp_path, 'clean', 'reliable', domain(), seconds=6, warmup=6)
    print(json.dumps(result, indent=1))
    rov, topside = result['rov'], result['topside']
    assert rov and topside, result
    assert topside['delivered'] >= 0.95 and topside['received'] > 30  # telemetry
    assert rov['delivered'] >= 0.95 and rov['received'] > 80  # commands
    # Everything went through the relay: it forwarded the probes' frames both ways.
    assert result['relay']['commands']['forwarded'] > 100
    assert result['relay']['telemetry']['forwarded'] > 100


def test_best_effort_under_loss_is_fresh_and_reliable_still_arrives(can_netns, tmp_path):
    results = {q: dds_run(tmp_path / q, 'lossy', q, domain(), seconds=12, warmup=8)
               for q in ('best_effort', 'reliable')}
    print(json.dumps(results, indent=1))
    be, rel = results['best_effort'], results['reliable']
    for r in (be, rel):
        assert r['rov'] and r['topside'], r
        assert r['topside']['latency_ms_p50'] >= 150  # the 200 +- 50 ms one way
    # Best effort loses about 5 % (a sample is one frame), and what arrives is at most
    # one delay old.
    assert 0.85 <= be['topside']['delivered'] < 1.0
    assert be['topside']['latency_ms_p99'] < 400
    # Reliable repairs the losses, at the cost of the repair's round trips.
    assert rel['topside']['delivered'] >= 0.97
