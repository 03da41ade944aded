# SPDX-License-Identifier: Apache-2.0
"""sim_node's clock gate: a --rate run's /clock stops where the player stopped, within a lead.

The player's progress comes over DDS (std_msgs/Header on /bag_play/progress, as bag_play
--sim-clock sends it): the clock runs on at speed while it advances, holds within
gate_lead of it when it stalls, and runs free again at its end.
"""

import pytest
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock
from rov_common.qos import EVENTS, SENSOR
from std_msgs.msg import Header

pytestmark = [pytest.mark.node, pytest.mark.timeout(120)]

LEAD = 0.15


def test_the_clock_holds_within_the_lead_of_a_stalled_player(rclpy_init, free_port, spin):
    from rov_sim.sim_node import SimNode
    sim = SimNode(parameter_overrides=[
        Parameter('tcp_port', value=free_port('tcp')), Parameter('speed', value=5.0),
        Parameter('publish_clock', value=True), Parameter('gate_lead', value=LEAD),
        Parameter('use_sim_time', value=True)])
    player = Node('bag_play')
    progress = player.create_publisher(Header, '~/progress', EVENTS)
    heard: list[int] = []
    player.create_subscription(Clock, '/clock', lambda m: heard.append(
        m.clock.sec * 1_000_000_000 + m.clock.nanosec), SENSOR)
    executor = SingleThreadedExecutor()
    for node in (sim, player):
        executor.add_node(node)
    try:
        assert spin(executor, lambda: progress.get_subscription_count() == 1 and heard, 30)

        def report(stamp_ns: int, frame_id: str = '') -> None:
            msg = Header(frame_id=frame_id)
            msg.stamp.sec, msg.stamp.nanosec = divmod(stamp_ns, 1_000_000_000)
            progress.publish(msg)

        # Before the player reports, nothing holds the clock (start-up).
        start = heard[-1]
        assert spin(executor, lambda: heard[-1] - start > 1e9, 30)
        # The player says it sent everything up to now, then stalls.
        stalled_at = heard[-1]
        report(stalled_at)
        spin(executor, lambda: False, 1.0)  # 1 s of wall time: 5 s of simulated time at speed
        assert heard[-1] - stalled_at <= (LEAD + 0.03) * 1e9, (heard[-1] - stalled_at) / 1e9
        assert sim.gate.holds >= 1 and sim.gate.active() == ['clock', 'player']
        # It goes on: so does the clock, as far as it got.
        report(stalled_at + 500_000_000)
        assert spin(executor, lambda: heard[-1] - stalled_at >= 0.6e9, 10)
        spin(executor, lambda: False, 0.5)
        assert heard[-1] - stalled_at <= (0.5 + LEAD + 0.03) * 1e9
        # Its end releases the clock.
        report(0, 'end')
        assert spin(executor, lambda: heard[-1] - stalled_at > 2e9, 10)
        assert sim.gate.active() == ['clock'] and not sim.gate.dropped
    finally:
        executor.shutdown()
        player.destroy_node()
        sim.destroy_node()
