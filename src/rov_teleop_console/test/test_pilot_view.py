# SPDX-License-Identifier: Apache-2.0
"""The pilot's view in a real headless Chromium: the ROV camera with the HUD over it.

console_node runs as a process; this test plays the vehicle's side over real DDS: the
ROV camera on camera/image_raw/compressed (moving JPEG frames, as the simulator's camera
or rov_video's video_node publish them) and the bridge's topics (vehicle/state, depth,
imu/data, odom, joint_states, /diagnostics, vehicle/status_text), the mapping node's
cmd_depth and cmd_camera_tilt, and the grasp feedback node's state and events. The page
must show moving frames (count, stamp and a digest of the picture change), the HUD's
text must follow the values, NO VIDEO must say how long the camera has been gone, and
screenshots at 1280x720 and 1920x1080 go to out/console/.
"""
import json
import math
import threading
import time

from console_testing.browser import wait_for
from console_testing.rov_frames import RovFrames
import cv2
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Point, PointStamped, Pose, PoseArray, PoseStamped
from matplotlib import cbook
from nav_msgs.msg import Odometry
import pytest
from rcl_interfaces.msg import Log
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rov_common.angles import quaternion_from_euler
from rov_common.qos import COMMANDS, EVENTS, LATCHED, LOG, SENSOR
from selenium.webdriver.common.by import By
from sensor_msgs.msg import CompressedImage, Imu, JointState
from std_msgs.msg import Bool, String

pytestmark = [pytest.mark.e2e, pytest.mark.timeout(240)]

# What the page drew on the ROV camera's canvas: a digest of a 64x48 copy.
DIGEST_JS = '''
const img = document.getElementById('rov-camera');
if (!img.width) return null;
const c = document.createElement('canvas'); c.width = 64; c.height = 48;
const ctx = c.getContext('2d'); ctx.drawImage(img, 0, 0, 64, 48);
const d = ctx.getImageData(0, 0, 64, 48).data;
let h = 2166136261;
for (let i = 0; i < d.length; i += 1) { h ^= d[i]; h = Math.imul(h, 16777619) >>> 0; }
return h;
'''


class Vehicle:
    """Publishes the ROV camera and the telemetry as the bridge and the chain would."""

    def __init__(self, node: Node) -> None:
        self.node = node
        self.values = {'depth': 2.35, 'cmd_depth': 3.0, 'roll': 5.0, 'pitch': -3.0,
                       'heading': 30.0, 'tilt': 20.0, 'cmd_tilt': 25.0, 'servo': -0.6,
                       'armed': True, 'mode': 'ALT_HOLD', 'heartbeat_age': 0.4,
                       'loss': 1.5, 'held': True, 'jaw': 0.45}
        self.camera_on = threading.Event()
        self.camera_on.set()
        self.frames = RovFrames(640, 480)
        # Three seconds of distinct frames: two looks at the picture 1 s apart (plus what
        # the WebDriver calls take) never see the same one.
        self.jpegs = [self.frames.jpeg(n) for n in range(90)]
        self.sent = 0
        self.last_stamp = 0.0
        pub = node.create_publisher
        self.camera = pub(CompressedImage, 'camera/image_raw/compressed', SENSOR)
        self.state = pub(DiagnosticStatus, 'vehicle/state', LATCHED)
        self.depth = pub(PointStamped, 'depth', SENSOR)
        self.cmd_depth = pub(PointStamped, 'cmd_depth', COMMANDS)
        self.cmd_tilt = pub(JointState, 'cmd_camera_tilt', COMMANDS)
        self.imu = pub(Imu, 'imu/data', SENSOR)
        self.odom = pub(Odometry, 'odom', SENSOR)
        self.joints = pub(JointState, 'joint_states', SENSOR)
        self.diagnostics = pub(DiagnosticArray, '/diagnostics', SENSOR)
        self.status_text = pub(Log, 'vehicle/status_text', LOG)
        self.grasp_state = pub(DiagnosticStatus, 'grasp_feedback/state', SENSOR)
        self.grasp_events = pub(String, 'grasp_feedback/events', EVENTS)
        # The operator's side, for the picture in picture: a camera with the hand and
        # head the landmark node found, the gesture, engaged; and the simulator's truth.
        self.engaged = pub(Bool, 'engaged', LATCHED)
        self.operator = pub(CompressedImage, 'image_raw/compressed', SENSOR)
        self.landmarks = pub(PoseArray, 'hand/landmarks', SENSOR)
        self.head = pub(PoseStamped, 'head/pose', SENSOR)
        self.hand = pub(JointState, 'hand/state', SENSOR)
        self.sim_odom = pub(Odometry, 'sim_node/odom', SENSOR)
        self.sim_objects = pub(PoseArray, 'sim_node/objects', SENSOR)
        face = cv2.imread(str(cbook.get_sample_data('grace_hopper.jpg', asfileobj=False)))
        self.operator_jpeg = cv2.imencode('.jpg', cv2.resize(face, (640, 480)))[1].tobytes()
        self.ticks = 0
        self.executor = SingleThreadedExecutor()
        self.executor.add_node(node)
        self.stopped = threading.Event()
        self._threads = [threading.Thread(target=self._camera_loop, daemon=True),
                         threading.Thread(target=self._telemetry_loop, daemon=True)]
        for thread in self._threads:
            thread.start()

    def _camera_loop(self) -> None:
        n = 0
        while not self.stopped.is_set():
            if self.camera_on.is_set():
                msg = CompressedImage(format='jpeg', data=self.jpegs[n % len(self.jpegs)])
                msg.header.stamp = self.node.get_clock().now().to_msg()
                msg.header.frame_id = 'camera_optical_frame'
                self.camera.publish(msg)
                self.last_stamp = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
                self.sent += 1
                n += 1
            time.sleep(1 / 30)

    def _telemetry_loop(self) -> None:
        while not self.stopped.is_set():
            self.publish_telemetry()
            self.executor.spin_once(timeout_sec=0.1)

    def publish_telemetry(self) -> None:
        v = dict(self.values)
        stamp = self.node.get_clock().now().to_msg()
        self.ticks += 1
        self.engaged.publish(Bool(data=True))
        frame = CompressedImage(format='jpeg', data=self.operator_jpeg)
        frame.header.stamp = stamp
        self.operator.publish(frame)
        hand = PoseArray(poses=[Pose(position=Point(x=420.0 + 9 * (i % 5) + 4 * (i // 5),
                                                    y=400.0 - 14 * (i // 4) - 3 * (i % 4)))
                                for i in range(21)])
        hand.header.stamp = stamp
        self.landmarks.publish(hand)
        head = PoseStamped()
        head.header.stamp = stamp
        head.pose.orientation.z, head.pose.orientation.w = 0.1, 0.995
        self.head.publish(head)
        self.hand.publish(JointState(name=['hand_open', 'hand_open_probability',
                                           'hand_openness'], position=[0.0, 0.08, 0.2]))
        track = Odometry()
        angle = self.ticks * 0.02
        track.pose.pose.position.x = 3.0 * math.sin(angle)
        track.pose.pose.position.y = 2.0 * (1 - math.cos(angle))
        track.pose.pose.position.z = -v['depth']
        track.pose.pose.orientation.z = math.sin(math.radians(90.0 - v['heading']) / 2)
        track.pose.pose.orientation.w = math.cos(math.radians(90.0 - v['heading']) / 2)
        self.sim_odom.publish(track)
        self.sim_objects.publish(PoseArray(poses=[Pose(position=Point(x=4.0, y=0.0,
                                                                      z=-9.97))]))
        self.state.publish(DiagnosticStatus(name='mavlink_bridge: vehicle', values=[
            KeyValue(key='connected', value='true'),
            KeyValue(key='armed', value=str(v['armed']).lower()),
            KeyValue(key='mode', value=v['mode']),
            KeyValue(key='heartbeat_age', value=f'{v["heartbeat_age"]:.3f}')]))
        depth = PointStamped()
        depth.header.stamp = stamp
        depth.point.z = -v['depth']
        self.depth.publish(depth)
        target = PointStamped()
        target.header.stamp = stamp
        target.point.z = -v['cmd_depth']
        self.cmd_depth.publish(target)
        self.cmd_tilt.publish(JointState(name=['camera_tilt'],
                                         position=[math.radians(v['cmd_tilt'])]))
        # ENU: yaw 0 is east, counter-clockwise; the compass heading is 90 - yaw.
        q = quaternion_from_euler(math.radians(v['roll']), math.radians(v['pitch']),
                                  math.radians(90.0 - v['heading']))
        imu = Imu()
        imu.header.stamp = stamp
        imu.orientation.x, imu.orientation.y, imu.orientation.z, imu.orientation.w = q
        self.imu.publish(imu)
        odom = Odometry()
        odom.header.stamp = stamp
        o = odom.pose.pose.orientation
        o.x, o.y, o.z, o.w = q
        self.odom.publish(odom)
        self.joints.publish(JointState(name=['camera_tilt', 'gripper'],
                                       position=[math.radians(v['tilt']), v['servo']]))
        self.diagnostics.publish(DiagnosticArray(status=[DiagnosticStatus(
            name='mavlink_bridge: link', values=[
                KeyValue(key='heartbeat_age', value=f'{v["heartbeat_age"]:.3f}'),
                KeyValue(key='packet_loss_percent', value=f'{v["loss"]:.2f}'),
                KeyValue(key='bytes_per_s_in', value='2450.0'),
                KeyValue(key='bytes_per_s_out', value='1210.0'),
                KeyValue(key='command_latency_p50_ms', value='21.0'),
                KeyValue(key='command_latency_p99_ms', value='33.0')])]))
        self.grasp_state.publish(DiagnosticStatus(name='grasp_feedback', values=[
            KeyValue(key='held', value=str(v['held']).lower()),
            KeyValue(key='jaw_opening', value=f'{v["jaw"]:.3f}'),
            KeyValue(key='jaw_source', value='measured'),
            KeyValue(key='command', value=f'{v["servo"]:.3f}')]))

    def say(self, text: str, level: int = Log.ERROR) -> None:
        line = Log(level=level, name='mavlink_bridge.vehicle', msg=text, file='STATUSTEXT')
        line.stamp = self.node.get_clock().now().to_msg()
        self.status_text.publish(line)

    def close(self) -> None:
        self.stopped.set()
        for thread in self._threads:
            thread.join(5)
        self.executor.shutdown()


@pytest.fixture
def pilot(start_console, free_port, rclpy_init):
    port = free_port()
    start_console(port)
    node = Node('test_vehicle')
    vehicle = Vehicle(node)
    try:
        yield vehicle, f'http://127.0.0.1:{port}/'
    finally:
        vehicle.close()
        node.destroy_node()


def text(driver, element_id: str) -> str:
    return driver.find_element(By.ID, element_id).text


def stats(driver) -> dict:
    return driver.execute_script('return {n: window.consoleStats.rovFrameCount, '
                                 'seq: window.consoleStats.lastRovSeq, '
                                 'stamp: window.consoleStats.lastRovStamp}')


def viewport(driver, width: int, height: int) -> None:
    driver.execute_cdp_cmd('Emulation.setDeviceMetricsOverride',
                           {'width': width, 'height': height, 'deviceScaleFactor': 1,
                            'mobile': False})


def number(driver, element_id: str) -> float:
    return float(text(driver, element_id).split()[0].rstrip('°%'))


def test_the_main_view_shows_moving_rov_frames_and_the_hud_follows_the_telemetry(
        pilot, browser, out_dir):
    vehicle, url = pilot
    page = browser()
    viewport(page, 1920, 1080)
    page.get(url)
    wait_for(lambda: stats(page)['n'] > 10, 30, 'ROV frames in the main view')
    assert not page.find_element(By.ID, 'no-video').is_displayed()
    # Moving frames: the count, the stamp and the picture itself change.
    first, digest = stats(page), page.execute_script(DIGEST_JS)
    time.sleep(1.0)
    published = vehicle.last_stamp   # before asking: a WebDriver call can take a while
    later, digest_later = stats(page), page.execute_script(DIGEST_JS)
    assert later['n'] >= first['n'] + 5, (first, later)
    assert later['seq'] > first['seq'] and later['stamp'] > first['stamp']
    assert digest != digest_later
    # The stamp shown follows the camera's: no backlog anywhere on the way (the page
    # acknowledges the frames it drew). The bound is loose on purpose: frames take tens
    # of ms on a quiet machine, up to about a second here at load 15 (the benchmark
    # times it); a backlog was seconds and growing.
    assert published - later['stamp'] < 2.0, published - later['stamp']

    # The HUD shows what the topics say.
    wait_for(lambda: text(page, 'hud-depth') == '2.35 m', 10, 'the depth')
    assert text(page, 'hud-depth-set') == '3.00 m'
    assert number(page, 'hud-roll') == pytest.approx(5.0, abs=0.15)
    assert number(page, 'hud-pitch') == pytest.approx(-3.0, abs=0.15)
    wait_for(lambda: text(page, 'hud-heading') == '30°', 10, 'the heading')
    assert text(page, 'hud-tilt') == '20°'
    assert text(page, 'hud-armed') == 'ARMED' and text(page, 'hud-mode') == 'ALT_HOLD'
    assert text(page, 'hud-heartbeat') == '0.4 s'
    assert text(page, 'hud-loss') == '1.5 %'
    wait_for(lambda: text(page, 'hud-held') == 'HELD', 10, 'held')
    assert text(page, 'hud-jaw') == '45 % open'
    assert text(page, 'hud-gripper') == 'closing 0.60'
    assert 'fps' in text(page, 'hud-video')
    # A grasp event and a failsafe appear as they happen.
    vehicle.grasp_events.publish(String(data='grasp: the jaws stopped at 0.45 while closing'))
    wait_for(lambda: text(page, 'hud-grasp-event') == 'GRASPED', 10, 'the grasp toast')
    vehicle.say('Lost manual control')
    wait_for(lambda: 'pilot input' in text(page, 'hud-failsafes'), 10, 'the failsafe')
    time.sleep(0.5)
    page.save_screenshot(str(out_dir / 'pilot_1920x1080.png'))
    viewport(page, 1280, 720)
    time.sleep(0.8)
    page.save_screenshot(str(out_dir / 'pilot_1280x720.png'))
    # Everything the pilot needs is on the screen at 1280x720: nothing of the HUD or the
    # picture in picture outside the main view, the view not scrolled away.
    boxes = page.execute_script('''
        const r = (id) => document.getElementById(id).getBoundingClientRect().toJSON();
        return {view: r('pilot-view'), ids: ['hud-status', 'hud-link', 'hud-depth-box',
          'hud-right', 'hud-attitude', 'camera-panel', 'hud-heading-box'].map(
          (id) => [id, r(id)])};''')
    view = boxes['view']
    assert view['width'] >= 900 and view['bottom'] <= 720
    for name, box in boxes['ids']:
        assert box['left'] >= view['left'] and box['right'] <= view['right'] + 0.5, name
        assert box['top'] >= view['top'] and box['bottom'] <= view['bottom'] + 0.5, name

    # New values: the HUD follows.
    vehicle.values.update(depth=4.1, cmd_depth=4.5, roll=-12.0, pitch=8.0, heading=275.0,
                          tilt=-30.0, servo=0.5, armed=False, mode='MANUAL', held=False,
                          jaw=0.9, heartbeat_age=2.6)
    wait_for(lambda: text(page, 'hud-depth') == '4.10 m', 10, 'the new depth')
    wait_for(lambda: text(page, 'hud-heading') == '275°', 10, 'the new heading')
    assert text(page, 'hud-depth-set') == '4.50 m'
    assert number(page, 'hud-roll') == pytest.approx(-12.0, abs=0.15)
    assert number(page, 'hud-pitch') == pytest.approx(8.0, abs=0.15)
    wait_for(lambda: text(page, 'hud-armed') == 'DISARMED', 10, 'disarmed')
    assert text(page, 'hud-mode') == 'MANUAL'
    assert text(page, 'hud-tilt') == '-30°'
    assert text(page, 'hud-gripper') == 'opening 0.50'
    wait_for(lambda: text(page, 'hud-held') == 'empty', 10, 'empty')
    assert 'bad' in page.find_element(By.ID, 'hud-heartbeat').get_attribute('class')
    vehicle.grasp_events.publish(String(data='release: the open command while holding'))
    wait_for(lambda: text(page, 'hud-grasp-event') == 'RELEASED', 10, 'the release toast')
    vehicle.say('Pilot input restored', Log.INFO)
    wait_for(lambda: text(page, 'hud-failsafes') == 'no failsafe', 10, 'the failsafe cleared')

    # The camera stops: NO VIDEO, with how long it has been gone.
    vehicle.camera_on.clear()
    wait_for(lambda: page.find_element(By.ID, 'no-video').is_displayed(), 5, 'NO VIDEO')
    assert text(page, 'no-video').startswith('NO VIDEO')
    wait_for(lambda: 'last frame' in text(page, 'no-video-age') and
             float(text(page, 'no-video-age').split()[2]) >= 1.5, 5, 'the age counting on')
    assert 'none for' in text(page, 'hud-video')
    page.save_screenshot(str(out_dir / 'pilot_no_video.png'))
    vehicle.camera_on.set()
    wait_for(lambda: not page.find_element(By.ID, 'no-video').is_displayed(), 10,
             'the video back')
    print(json.dumps({'frames_shown': stats(page)['n'], 'published': vehicle.sent}))


def test_no_video_when_no_rov_camera_ever_came(start_console, free_port, browser):
    port = free_port()
    start_console(port)
    page = browser()
    viewport(page, 1280, 720)
    page.get(f'http://127.0.0.1:{port}/')
    wait_for(lambda: text(page, 'link-state') == 'console live', 20, 'the page to connect')
    assert page.find_element(By.ID, 'no-video').is_displayed()
    assert text(page, 'no-video-age') == 'no frame received'
    assert text(page, 'hud-depth') == '–'
