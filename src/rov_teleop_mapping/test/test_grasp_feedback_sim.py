# SPDX-License-Identifier: Apache-2.0
"""Grasp feedback against the real simulator and bridge: the rumble matches the truth.

sim_node (the sample between the jaws at the start), bridge_node and grasp_feedback_node
run as processes over real MAVLink and DDS. The test plays the mapping node: it sends
cmd_gripper to the bridge, which drives the simulated Newton gripper with
MAV_CMD_DO_SET_SERVO. The feedback node sees only what it would see on the ROV (the
command, and the jaw opening from sim_node/joint_states standing in for a jaw sensor);
the simulator's ground truth, sim_node/grasped, only confirms here that the grasp and the
release it felt happened.
"""
import threading
import time

from diagnostic_msgs.msg import DiagnosticStatus
import pytest
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rov_common.qos import COMMANDS, EVENTS, LATCHED, SENSOR
from rov_teleop_mapping.grasp_feedback_node import FEEDBACK_QOS
from sensor_msgs.msg import JointState, JoyFeedbackArray
from std_msgs.msg import String

pytestmark = [pytest.mark.e2e, pytest.mark.timeout(180)]


def wait_for(predicate, timeout: float, what: str) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return
        time.sleep(0.05)
    raise AssertionError(f'timed out after {timeout:g} s waiting for {what}')


def test_closing_on_the_sample_rumbles_when_the_simulator_has_it_and_opening_releases(
        ros_process, free_port, rclpy_init):
    mav = free_port()
    # The sample (5 cm) rests on a 2 m sea floor, its centre at 1.975 m; the vehicle sits
    # so that the point between its jaws (0.3 m ahead, 0.15 m below its centre) is there.
    sim = ros_process('rov_sim', 'sim_node', params={
        'tcp_port': mav, 'udp_port': 0, 'sea_floor_depth': 2.0, 'initial_depth': 1.825,
        'object_x': '[0.3]', 'object_y': '[0.0]', 'object_depth': '[-1.0]'})
    wait_for(lambda: 'sim ready' in sim.output() or not sim.alive(), 60, 'the simulator')
    assert sim.alive(), sim.output()
    ros_process('rov_mavlink_bridge', 'bridge_node',
                params={'connection': f'tcp:127.0.0.1:{mav}'},
                ros_args=['-r', '__node:=mavlink_bridge'])
    # A loaded machine may hold the jaw samples back past the default 1 s; how long the
    # node trusts one is not what this test checks.
    ros_process('rov_teleop_mapping', 'grasp_feedback_node',
                params={'jaw_topic': 'sim_node/joint_states', 'jaw_timeout': 5.0})
    node = Node('grasp_sim_test')
    rumble: list[float] = []
    events: list[str] = []
    grasped: list[str] = []
    node.create_subscription(JoyFeedbackArray, 'joy/set_feedback',
                             lambda m: rumble.extend(f.intensity for f in m.array),
                             FEEDBACK_QOS)
    node.create_subscription(String, 'grasp_feedback/events', lambda m: events.append(m.data),
                             EVENTS)
    node.create_subscription(String, 'sim_node/grasped', lambda m: grasped.append(m.data),
                             LATCHED)
    sources: list[str] = []   # the node's jaw source, from its ~/state
    node.create_subscription(DiagnosticStatus, 'grasp_feedback/state', lambda m: sources.extend(
        v.value for v in m.values if v.key == 'jaw_source'), SENSOR)
    cmd = node.create_publisher(JointState, 'cmd_gripper', COMMANDS)
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    stop = threading.Event()
    velocity = [0.0]

    def loop() -> None:
        # The mapping node's way: the gripper command at 10 Hz, so the bridge keeps it.
        sent = 0.0
        while not stop.is_set():
            if time.monotonic() - sent >= 0.1:
                cmd.publish(JointState(name=['gripper'], velocity=[velocity[0]]))
                sent = time.monotonic()
            executor.spin_once(timeout_sec=0.02)
    thread = threading.Thread(target=loop, daemon=True)
    thread.start()
    try:
        wait_for(lambda: node.count_publishers('grasp_feedback/events') and
                 node.count_subscribers('cmd_gripper') >= 2, 30, 'the nodes')
        wait_for(lambda: 'measured' in sources, 30, 'the node to take the jaw samples')
        time.sleep(1.0)
        assert events == [] and rumble == []
        velocity[0] = -1.0   # close
        wait_for(lambda: events, 20, 'a grasp event')
        assert events[0].startswith('grasp: '), events
        wait_for(lambda: 'sample' in grasped, 5, 'the simulator to hold the sample')
        wait_for(lambda: rumble[-1:] == [0.0] and 1.0 in rumble, 5, 'the grasp pulse')
        time.sleep(1.0)      # still closing on the held sample: nothing more is felt
        assert [e.split(':')[0] for e in events] == ['grasp']
        velocity[0] = 1.0    # open
        wait_for(lambda: len(events) >= 2, 20, 'the release event')
        assert events[1].startswith('release: '), events
        wait_for(lambda: grasped and grasped[-1] == '', 5, 'the simulator to let go')
    finally:
        stop.set()
        thread.join(5)
        executor.shutdown()
        node.destroy_node()
