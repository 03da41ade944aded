# SPDX-License-Identifier: Apache-2.0
"""sim_node: MAVLink in, ground truth out on ROS topics; parameters validated live."""
import math
import subprocess
import time

from geometry_msgs.msg import PoseArray
from nav_msgs.msg import Odometry
import pytest
import rclpy
from rclpy.parameter import Parameter
from rov_common.params import ParameterError
from rov_common.processes import executable, program_lines
from rov_common.qos import LATCHED, SENSOR
from rov_sim.gcs import Gcs, mavutil
from sensor_msgs.msg import JointState
from std_msgs.msg import String

pytestmark = pytest.mark.e2e


@pytest.fixture
def listener(rclpy_init):
    node = rclpy.create_node('sim_truth_listener')
    got: dict = {}
    for topic, kind, qos in [('/sim_node/odom', Odometry, SENSOR),
                             ('/sim_node/joint_states', JointState, SENSOR),
                             ('/sim_node/objects', PoseArray, SENSOR),
                             ('/sim_node/grasped', String, LATCHED)]:
        node.create_subscription(kind, topic, lambda m, t=topic: got.__setitem__(t, m), qos)
    yield node, got
    node.destroy_node()


def test_sim_node_process_publishes_ground_truth_of_mavlink_driving(
        ros_process, free_port, listener, spin):
    node, got = listener
    port = free_port('tcp')
    proc = ros_process('rov_sim', 'sim_node', params={'tcp_port': port, 'speed': 4.0})
    deadline = time.monotonic() + 60
    while 'sim ready' not in proc.output():
        assert proc.alive() and time.monotonic() < deadline, proc.output()
        time.sleep(0.05)
    assert f'sim ready tcp={port} udp=0' in proc.output()
    assert spin(node, lambda: len(got) == 4, 30), got.keys()
    objects = got['/sim_node/objects']
    assert objects.header.frame_id == 'odom' and len(objects.poses) == 1
    assert (objects.poses[0].position.x, objects.poses[0].position.z) == pytest.approx(
        (4.0, -(10.0 - 0.025)))
    assert got['/sim_node/grasped'].data == ''
    joints = got['/sim_node/joint_states']
    assert list(joints.name) == ['camera_tilt', 'gripper']
    assert list(joints.position) == pytest.approx([0.0, 1.0])

    gcs = Gcs(f'tcp:127.0.0.1:{port}', speed=4.0)
    try:
        gcs.sticks = (600, 0, 200, 0)  # forward and down
        assert gcs.arm().result == mavutil.mavlink.MAV_RESULT_ACCEPTED
        gcs.tilt(-20)
        gcs.gripper(True)
        assert spin(node, lambda: got['/sim_node/odom'].pose.pose.position.x > 1.0
                    and got['/sim_node/odom'].pose.pose.position.z < -0.5, 30)
        odom = got['/sim_node/odom']
        assert odom.header.frame_id == 'odom' and odom.child_frame_id == 'base_link'
        assert odom.twist.twist.linear.x > 0.3
        assert odom.twist.twist.linear.z < 0.0  # diving: z up is negative
        assert spin(node, lambda: got['/sim_node/joint_states'].position[0] == pytest.approx(
            math.radians(-20)) and got['/sim_node/joint_states'].position[1] == 0.0, 20)
    finally:
        gcs.close()
    assert proc.stop() == 0 or proc.proc.returncode in (0, -2)


def test_parameters_are_declared_and_validated_live(rclpy_init, free_port, capsys):
    from rov_sim.sim_node import SimNode
    node = SimNode(parameter_overrides=[Parameter('tcp_port', value=free_port('tcp')),
                                        Parameter('speed', value=3.0)])
    try:
        assert 'sim ready tcp=' in capsys.readouterr().out
        descriptor = node.describe_parameter('max_forward_speed')
        assert 'm/s' in descriptor.description
        assert descriptor.floating_point_range[0].to_value == 5.0
        assert node.describe_parameter('tcp_port').read_only
        ok = node.set_parameters([Parameter('max_forward_speed', value=1.2)])[0]
        assert ok.successful and node.server.sim.kin_params.max_forward_speed == 1.2
        bad = node.set_parameters([Parameter('fs_pilot_timeout', value=9.0)])[0]
        assert not bad.successful
        assert node.get_parameter('fs_pilot_timeout').value == 3.0
        assert not node.set_parameters([Parameter('tcp_port', value=1)])[0].successful
        assert node.set_parameters([Parameter('speed', value=6.0)])[0].successful
        assert node.server.config.speed == 6.0
    finally:
        node.destroy_node()


def test_bad_startup_parameters_refuse_the_start(rclpy_init, free_port):
    from rov_sim.sim_node import SimNode
    for name, value, rule in [('speed', -1.0, 'must be in [0, 1000]'),
                              ('signing_key', 'not-hex', '64 hex characters'),
                              ('max_yaw_rate', 'fast', 'must be of type float'),
                              ('object_x', [1.0, 2.0], 'same length')]:
        with pytest.raises(ParameterError, match=name if name != 'object_x' else 'object'
                           ) as caught:
            SimNode(parameter_overrides=[Parameter('tcp_port', value=free_port('tcp')),
                                         Parameter(name, value=value)])
        assert rule in str(caught.value)


@pytest.mark.parametrize(('ros_args', 'expected'), [
    (['-p', 'tcp_port:=-1'], 'tcp_port=-1: must be in [0, 65535]'),
    (['-p', 'speed:=fast'], "speed='fast': must be of type float"),
    (['-p', 'fs_pilot_timeout:=9.0'], 'fs_pilot_timeout=9.0: must be in [0.1, 3]'),
    (['-p', 'object_x:=[1.0, 2.0]'], 'must have the same length'),
    (['--params-file', '/nonexistent.yaml'], 'cannot read parameter file /nonexistent.yaml'),
])
def test_bad_start_is_one_line_and_a_non_zero_exit(ros_args, expected):
    run = subprocess.run([executable('rov_sim', 'sim_node'), '--ros-args', *ros_args],
                         capture_output=True, text=True, timeout=60)
    lines = program_lines(run.stderr)
    assert run.returncode != 0
    assert len(lines) == 1, run.stderr
    assert expected in lines[0]
    assert 'Traceback' not in run.stderr + run.stdout


def test_a_port_in_use_is_one_line_too(free_port):
    import socket
    with socket.socket() as busy:
        busy.bind(('127.0.0.1', 0))
        busy.listen(1)
        port = busy.getsockname()[1]
        run = subprocess.run([executable('rov_sim', 'sim_node'), '--ros-args', '-p',
                              f'tcp_port:={port}'], capture_output=True, text=True,
                             timeout=60)
    assert run.returncode != 0 and 'Traceback' not in run.stderr
    assert len(run.stderr.strip().splitlines()) == 1 and 'cannot listen' in run.stderr
