# SPDX-License-Identifier: Apache-2.0
"""The console node with real rclpy.

Topics fill the page's model, actions call services, and the node never publishes a
command.
"""
import json
import math
import time
import urllib.request

from console_testing.browser import wait_for
import cv2
from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
from geometry_msgs.msg import PointStamped, PoseStamped, TwistStamped
import numpy as np
import pytest
import rclpy
from rclpy.executors import MultiThreadedExecutor
from rclpy.node import Node
from rov_common.qos import SENSOR
from rov_common.spin import spinning_in_background
from rov_teleop_console.console_node import ConsoleNode
from sensor_msgs.msg import CompressedImage, JointState
from std_msgs.msg import Bool
from std_srvs.srv import Trigger

pytestmark = [pytest.mark.node, pytest.mark.timeout(90)]


@pytest.fixture
def console_and_peer(rclpy_init):
    console = ConsoleNode(parameter_overrides=[
        rclpy.parameter.Parameter('port', value=0)])
    peer = Node('mapping_node')  # offers the recalibrate service a mapping node offers
    calls = []

    def recalibrate(request, response):
        calls.append(time.monotonic())
        response.success, response.message = True, 'neutral head pose taken'
        return response
    peer.create_service(Trigger, '~/recalibrate', recalibrate)
    executor = MultiThreadedExecutor(2)
    executor.add_node(console)
    executor.add_node(peer)
    with spinning_in_background(executor):
        yield console, peer, calls
    executor.shutdown()
    console.destroy_node()
    peer.destroy_node()


def post(port: int, body: dict) -> dict:
    request = urllib.request.Request(
        f'http://127.0.0.1:{port}/api/action', data=json.dumps(body).encode(),
        headers={'Content-Type': 'application/json', 'Origin': f'http://127.0.0.1:{port}'},
        method='POST')
    with urllib.request.urlopen(request, timeout=20) as answer:
        return json.loads(answer.read())


def test_topics_fill_the_model_with_what_the_page_shows(console_and_peer):
    console, peer, _ = console_and_peer
    pubs = {
        'hand': peer.create_publisher(JointState, 'hand/state', SENSOR),
        'head': peer.create_publisher(PoseStamped, 'head/pose', SENSOR),
        'engaged': peer.create_publisher(Bool, 'engaged', 10),
        'cmd_vel': peer.create_publisher(TwistStamped, 'cmd_vel', 10),
        'vehicle': peer.create_publisher(DiagnosticStatus, 'vehicle/state', 10),
        'depth': peer.create_publisher(PointStamped, 'depth', SENSOR),
        'image': peer.create_publisher(CompressedImage, 'image_raw/compressed', SENSOR),
    }
    hand = JointState(name=['hand_open', 'hand_open_probability', 'hand_openness'],
                      position=[1.0, 0.93, 0.81])
    head = PoseStamped()
    head.pose.orientation.w = 0.0  # all-zero orientation: no face
    twist = TwistStamped()
    twist.twist.linear.x, twist.twist.angular.z = 0.3, -0.2
    state = DiagnosticStatus(level=DiagnosticStatus.OK, message='armed ALT_HOLD', values=[
        KeyValue(key='connected', value='true'), KeyValue(key='armed', value='true'),
        KeyValue(key='mode', value='ALT_HOLD'), KeyValue(key='heartbeat_age', value='0.2')])
    depth = PointStamped()
    depth.point.z = -1.75
    image = CompressedImage(format='jpeg', data=cv2.imencode(
        '.jpg', np.full((480, 640, 3), 90, np.uint8))[1].tobytes())

    def publish_all() -> bool:
        pubs['hand'].publish(hand)
        pubs['head'].publish(head)
        pubs['engaged'].publish(Bool(data=True))
        pubs['cmd_vel'].publish(twist)
        pubs['vehicle'].publish(state)
        pubs['depth'].publish(depth)
        pubs['image'].publish(image)
        groups = console.model.snapshot()['groups']
        return all(g in groups for g in ('gesture', 'head', 'engaged', 'cmd_vel', 'vehicle',
                                         'depth', 'camera'))
    wait_for(publish_all, 20, 'every group in the model', period=0.1)
    m = console.model
    assert m.get('gesture') == {'hand': True, 'hand_open': 1.0, 'probability': 0.93,
                                'openness': 0.81}
    assert m.get('head') == {'face': False}
    assert m.get('engaged') == {'engaged': True}
    assert m.get('cmd_vel')['forward'] == pytest.approx(0.3)
    assert m.get('cmd_vel')['yaw_rate'] == pytest.approx(-0.2)
    vehicle = m.get('vehicle')
    assert vehicle['armed'] and vehicle['connected'] and vehicle['mode'] == 'ALT_HOLD'
    assert m.get('depth')['depth'] == pytest.approx(1.75)
    assert m.get('camera')['encoding'] == 'jpeg'
    pubs['hand'].publish(JointState())  # nothing seen is a message: no hand
    wait_for(lambda: m.get('gesture') == {'hand': False}, 10, 'no hand')
    assert not any(math.isnan(v) for v in m.get('cmd_vel').values())


def test_the_console_never_publishes_a_command(console_and_peer):
    console, _, _ = console_and_peer
    published = {name for name, _ in console.get_publisher_names_and_types_by_node(
        'console', console.get_namespace())}
    assert published <= {'/rosout', '/parameter_events'}, published


def test_an_action_goes_through_the_service_and_comes_back_with_its_answer(
        console_and_peer):
    console, _, calls = console_and_peer
    wait_for(lambda: console._service_clients['recalibrate'].service_is_ready(), 20,
             'the recalibrate service')
    answer = post(console.server.port, {'action': 'recalibrate'})
    assert answer == {'ok': True, 'action': 'recalibrate',
                      'message': 'neutral head pose taken'}
    assert len(calls) == 1
    # No bridge runs here: after its wait (5 s; a disarm's is longer) the console says so.
    answer = post(console.server.port, {'action': 'arm'})
    assert not answer['ok'] and 'not available' in answer['message']
    assert 'waited 5 s' in answer['message']
    actions = console.model.since({})['actions']['items']
    assert [(a['action'], a['ok']) for a in actions] == [('recalibrate', True),
                                                          ('arm', False)]


def test_the_vehicle_log_comes_from_the_status_text_topic(console_and_peer):
    console, peer, _ = console_and_peer
    from rcl_interfaces.msg import Log
    from rov_common.qos import LOG
    status = peer.create_publisher(Log, 'vehicle/status_text', LOG)
    from rov_teleop_console.console_node import ROSOUT
    rosout_copy = peer.create_publisher(Log, '/rosout', ROSOUT)
    said = peer.get_clock().now().to_msg()
    said.sec -= 30  # a line from before the console looked: it keeps its own time
    lines = [Log(stamp=said, level=Log.ERROR, name='mavlink_bridge.vehicle',
                 msg='Lost manual control', function='MAV_SEVERITY_CRITICAL', line=2),
             Log(level=Log.INFO, name='mavlink_bridge.vehicle', msg='Arming motors')]
    for line in lines:
        status.publish(line)
    # The bridge also logs each STATUSTEXT as 'vehicle: ...': that copy is not shown twice.
    rosout_copy.publish(Log(level=Log.ERROR, name='mavlink_bridge',
                            msg='vehicle: Lost manual control'))
    wait_for(lambda: sum(i['source'] == 'vehicle' for i in console.model.since({})['log'][
        'items']) >= 2, 20, 'the lines in the log')
    time.sleep(0.5)  # room for a duplicate to arrive, were there one
    items = [i for i in console.model.since({})['log']['items'] if i['source'] == 'vehicle']
    assert [(i['severity'], i['text'], i['source']) for i in items] == [
        ('error', 'Lost manual control', 'vehicle'), ('info', 'Arming motors', 'vehicle')]
    assert items[0]['t'] == pytest.approx(said.sec + said.nanosec * 1e-9, abs=1e-3)
    assert console.failsafes.active.keys() == {'pilot input'}


def test_landmark_pixels_read_from_the_bytes_match_rclpy():
    from geometry_msgs.msg import Point, Pose, PoseArray
    from rclpy.serialization import serialize_message
    from rov_teleop_console.landmarks import LandmarkError, pose_array_xy
    rng = np.random.default_rng(7)
    for frame_id in ('', 'c', 'cam', 'camera', 'camera_optical_7'):  # every alignment
        for count in (0, 1, 21):
            xyz = rng.uniform(-1000, 1000, (count, 3))
            msg = PoseArray(poses=[Pose(position=Point(x=x, y=y, z=z)) for x, y, z in xyz])
            msg.header.frame_id = frame_id
            msg.header.stamp.sec, msg.header.stamp.nanosec = 1797393180, 987846020
            got = pose_array_xy(serialize_message(msg))
            assert got.shape == (count, 2)
            np.testing.assert_allclose(got, xyz[:, :2], rtol=0, atol=1e-12)
    for bad in (b'', b'\x00\x00\x00\x00' + bytes(20), b'\x00\x01\x00\x00' + bytes(8) +
                (1000).to_bytes(4, 'little')):
        with pytest.raises(LandmarkError):
            pose_array_xy(bad)


@pytest.mark.e2e
def test_the_node_does_not_import_the_test_support():
    import subprocess
    import sys
    code = ('import sys, rov_teleop_console.console_node; bad = [m for m in sys.modules if '
            'm.startswith(("selenium", "pytest", "console_testing"))]; '
            'print(bad); sys.exit(1 if bad else 0)')
    done = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                          timeout=60)
    assert done.returncode == 0, done.stdout + done.stderr[-2000:]
