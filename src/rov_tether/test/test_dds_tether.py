# SPDX-License-Identifier: Apache-2.0
"""ROS discovery and data across the tether (issue 12, item 5).

rov and topside in their own namespaces, every frame between them through the relay
(--mode ether) in a third. Several QoS settings cross the same tether at once (the same
loss, the same load), one pair of topics each.
"""
import json
import os

import pytest
from rov_tether.dds_rig import dds_run, tether_fastdds_profile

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
    # The window opens 1 s after the first data (6 s of warmup at most).
    result = dds_run(tmp_path, 'clean', ['reliable:5'], domain(), seconds=6, warmup=6,
                     warmup_after_data=1.0)
    print(json.dumps(result, indent=1))
    assert result['rov'] and result['topside'], result
    rov = result['rov']['streams']['reliable_5']
    topside = result['topside']['streams']['reliable_5']
    assert topside['delivered'] >= 0.95 and topside['received'] > 30  # telemetry
    # Commands: the rov side keeps the newest only (keep-last 1, as the bridge does), so
    # a probe that a loaded machine leaves unscheduled for a few hundred ms has commands
    # overwritten while the tether drops none (0.92-0.94 delivered in two parallel
    # suites, ci20 and ci21). What a bridge there needs is a fresh command at every tick.
    assert rov['received'] > 80 and rov['delivered'] >= 0.8, rov
    assert rov['stale_over_500ms'] == 0 and rov['freshness_ms_p50'] < 100, rov
    # Everything went through the relay: it forwarded the probes' frames both ways.
    assert result['relay']['commands']['forwarded'] > 100
    assert result['relay']['telemetry']['forwarded'] > 100


def test_best_effort_under_loss_is_fresh_and_deep_reliable_repairs_everything(
        can_netns, tmp_path):
    # The shipped tether profile (100 ms writer heartbeat) makes a repair one round trip,
    # about 0.5-1 s here; 40 samples of history (4 s at 10 Hz) outlast several of them.
    # Samples newer than `settle` may still be under repair when the window closes.
    result = dds_run(tmp_path, 'lossy', ['best_effort:5', 'reliable:5', 'reliable:40'],
                     domain(), seconds=20, warmup=8, settle=2.5,
                     fastdds_profile=tether_fastdds_profile(), warmup_after_data=1.0)
    print(json.dumps(result, indent=1))
    assert result['rov'] and result['topside'], result
    streams = result['topside']['streams']
    for name, s in streams.items():
        assert s['received'] > 100, (name, s)
        assert s['latency_ms_p50'] >= 150, (name, s)  # the 200 +- 50 ms one way
        assert result['rov']['streams'][name]['received'] > 100, name  # commands arrive
    be, deep = streams['best_effort_5'], streams['reliable_40']
    # Best effort loses about 5 % (a sample is one frame; no loss at all in 200 samples
    # has a chance of 0.95 ** 200 = 4e-5), and what arrives is one delay old (at most
    # 250 ms, plus the loaded relay's scheduling), never a repair's three (600 ms and up).
    assert 0.85 <= be['delivered'] < 1.0, be
    assert be['latency_ms_p99'] < 500, be
    # Reliable with a history that outlasts the repair delivers every settled sample
    # (expected: all of them; one miss in ~170 would still pass).
    assert deep['settled_delivered'] >= 0.99, deep
    # reliable:5 is not asserted: its 0.5 s of history is shorter than a repair's round
    # trip, so it repairs few losses (docs/tether.md).
