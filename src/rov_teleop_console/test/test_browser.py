# SPDX-License-Identifier: Apache-2.0
"""The console in a real headless Chromium, against the real simulator and bridge.

sim_node, bridge_node and console_node run as processes over real MAVLink and DDS; the
test publishes an annotated camera stream and the gesture, as the landmark and gesture
nodes would. Two browsers at once: both show what the ROS topics say, both get frames;
arm and disarm from the page reach the simulator, and the simulator's STATUSTEXT
('Arming motors') reaches vehicle/status_text and the page's log; values grey out when
they stop.
"""
import threading
import time

from console_testing.browser import wait_for
import cv2
from diagnostic_msgs.msg import DiagnosticStatus
from geometry_msgs.msg import Point, PointStamped, Pose, PoseArray, PoseStamped
import numpy as np
import pytest
from rcl_interfaces.msg import Log
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rov_common.qos import LATCHED, LOG, SENSOR
from selenium.webdriver.common.by import By
from sensor_msgs.msg import CompressedImage, JointState
from std_msgs.msg import Bool

pytestmark = [pytest.mark.e2e, pytest.mark.timeout(240)]


class Operator:
    """Publishes the camera and the gesture; keeps the bridge's vehicle state and depth."""

    def __init__(self, node: Node) -> None:
        self.node = node
        self.image = node.create_publisher(CompressedImage, 'image_raw/compressed', SENSOR)
        self.landmarks = node.create_publisher(PoseArray, 'hand/landmarks', SENSOR)
        self.head = node.create_publisher(PoseStamped, 'head/pose', SENSOR)
        self.hand = node.create_publisher(JointState, 'hand/state', SENSOR)
        self.engaged = node.create_publisher(Bool, 'engaged', 10)
        self.state: dict[str, str] = {}
        self.depth = None
        node.create_subscription(DiagnosticStatus, 'vehicle/state', self._on_state, LATCHED)
        node.create_subscription(PointStamped, 'depth', self._on_depth, SENSOR)
        self.status_text: list[Log] = []
        node.create_subscription(Log, 'vehicle/status_text', self.status_text.append, LOG)
        self.executor = SingleThreadedExecutor()
        self.executor.add_node(node)
        self.publishing = threading.Event()
        self.publishing.set()
        self.stopped = threading.Event()
        self.frames = 0
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._spin = threading.Thread(target=self._spin_loop, daemon=True)
        self._thread.start()
        self._spin.start()

    def _on_state(self, msg: DiagnosticStatus) -> None:
        self.state = {kv.key: kv.value for kv in msg.values}

    def _on_depth(self, msg: PointStamped) -> None:
        self.depth = -msg.point.z

    def _spin_loop(self) -> None:
        while not self.stopped.is_set():
            self.executor.spin_once(timeout_sec=0.05)

    def _run(self) -> None:
        # A 640x480 camera at 15 fps (JPEG, as image_raw/compressed carries it), each frame
        # numbered, with the landmarks and head pose the landmark node would publish.
        base = np.zeros((480, 640, 3), np.uint8)
        base[:, :, 2] = np.linspace(40, 200, 640, dtype=np.uint8)[None, :]
        hand = PoseArray(poses=[Pose(position=Point(x=200.0 + 6 * i, y=300.0 - 8 * i))
                                for i in range(21)])
        head = PoseStamped()
        head.pose.orientation.z, head.pose.orientation.w = 0.17, 0.985
        while not self.stopped.is_set():
            if self.publishing.is_set():
                frame = base.copy()
                cv2.putText(frame, f'frame {self.frames}', (40, 240),
                            cv2.FONT_HERSHEY_SIMPLEX, 2.0, (255, 255, 255), 3)
                msg = CompressedImage(format='jpeg',
                                      data=cv2.imencode('.jpg', frame)[1].tobytes())
                stamp = self.node.get_clock().now().to_msg()
                msg.header.stamp = hand.header.stamp = head.header.stamp = stamp
                self.image.publish(msg)
                self.landmarks.publish(hand)
                self.head.publish(head)
                self.hand.publish(JointState(
                    name=['hand_open', 'hand_open_probability', 'hand_openness'],
                    position=[1.0, 0.9, 0.8]))
                self.engaged.publish(Bool(data=True))
                self.frames += 1
            time.sleep(1 / 15)

    def close(self) -> None:
        self.stopped.set()
        self._thread.join(5)
        self._spin.join(5)
        self.executor.shutdown()


@pytest.fixture
def chain(ros_process, start_console, free_port, rclpy_init):
    mav = free_port()
    sim = ros_process('rov_sim', 'sim_node', params={'tcp_port': mav, 'udp_port': 0})
    wait_for(lambda: 'sim ready' in sim.output() or not sim.alive(), 60, 'the simulator')
    ros_process('rov_mavlink_bridge', 'bridge_node',
                params={'connection': f'tcp:127.0.0.1:{mav}'},
                ros_args=['-r', '__node:=mavlink_bridge'])
    port = free_port()
    console = start_console(port)
    node = Node('test_operator')
    operator = Operator(node)
    try:
        wait_for(lambda: operator.state.get('connected') == 'true', 60,
                 'the bridge to connect')
        yield operator, f'http://127.0.0.1:{port}/', console
    finally:
        operator.close()
        node.destroy_node()


def text(driver, element_id: str) -> str:
    return driver.find_element(By.ID, element_id).text


def confirm_action(driver, button_id: str) -> None:
    driver.find_element(By.ID, button_id).click()
    wait_for(lambda: driver.find_element(By.ID, 'confirm').is_displayed(), 5,
             'the confirmation dialog')
    driver.find_element(By.ID, 'confirm-yes').click()


def frames_shown(driver) -> int:
    return driver.execute_script('return window.consoleStats.frames.length')


def test_two_browsers_show_the_vehicle_and_the_camera_and_disarm_reaches_the_simulator(
        chain, browser, out_dir):
    operator, url, _ = chain
    pages = [browser(), browser()]
    for page in pages:
        page.get(url)
    for page in pages:
        # What the page shows is what the ROS topics say.
        wait_for(lambda p=page: text(p, 'mode') == operator.state.get('mode'), 20,
                 'the mode')
        wait_for(lambda p=page: text(p, 'connected') == 'yes', 10, 'connected')
        assert text(page, 'armed') == ('ARMED' if operator.state['armed'] == 'true'
                                       else 'disarmed')
        wait_for(lambda p=page: text(p, 'depth').endswith(' m'), 10, 'the depth')
        shown = float(text(page, 'depth').split()[0])
        assert shown == pytest.approx(operator.depth, abs=0.05)
        wait_for(lambda p=page: text(p, 'engaged') == 'ENGAGED', 10, 'engaged')
        assert text(page, 'hand-open') == 'OPEN'
    # Both get frames, and keep getting them: ten more each, however fast this host is.
    counts = [frames_shown(p) for p in pages]
    wait_for(lambda: all(frames_shown(p) - n >= 10 for p, n in zip(pages, counts)), 20,
             f'ten more frames on both pages (from {counts})')

    confirm_action(pages[0], 'btn-arm')
    wait_for(lambda: operator.state.get('armed') == 'true', 20, 'the simulator to arm')
    for page in pages:
        wait_for(lambda p=page: text(p, 'armed') == 'ARMED', 10, 'ARMED on every page')
    wait_for(lambda: 'arm: acknowledged' in text(pages[0], 'actions-log'), 10,
             'the acknowledgement in the page')
    # The simulator says so as ArduSub does (STATUSTEXT): on the bridge's topic, and in
    # the vehicle log of every page.
    wait_for(lambda: any(m.msg == 'Arming motors' and m.level == Log.INFO
                         for m in operator.status_text), 10, 'the STATUSTEXT on its topic')
    for page in pages:
        wait_for(lambda p=page: 'Arming motors' in text(p, 'status-log'), 10,
                 "the STATUSTEXT in the page's vehicle log")
    time.sleep(1.0)  # a moment of telemetry for the screenshot
    pages[0].save_screenshot(str(out_dir / 'console.png'))

    # Nothing happens before the pilot confirms.
    pages[1].find_element(By.ID, 'btn-disarm').click()
    pages[1].find_element(By.ID, 'confirm-no').click()
    time.sleep(1.0)
    assert operator.state.get('armed') == 'true'
    confirm_action(pages[1], 'btn-disarm')
    wait_for(lambda: operator.state.get('armed') == 'false', 20, 'the simulator to disarm')
    wait_for(lambda: text(pages[0], 'armed') == 'disarmed', 10, 'disarmed on the other page')
    # The service answers once the heartbeat confirms; the page logs it when it arrives.
    wait_for(lambda: 'disarm: acknowledged' in text(pages[1], 'actions-log'), 10,
             'the disarm acknowledgement in the page')


def test_values_grey_out_when_their_topic_stops_and_when_the_console_goes(chain, browser):
    operator, url, console = chain
    page = browser()
    page.get(url)
    wait_for(lambda: text(page, 'hand-open') == 'OPEN', 20, 'the gesture')
    assert 'stale' not in page.find_element(By.ID, 'hand-open').get_attribute('class')
    # The vehicle's latched state reaches the console once it has seen the bridge's
    # publisher (its graph check), which on a loaded machine may come after the gesture.
    wait_for(lambda: text(page, 'mode') not in ('', '–') and
             'stale' not in page.find_element(By.ID, 'mode').get_attribute('class'), 20,
             'the vehicle mode')
    operator.publishing.clear()  # the operator's side goes quiet; the vehicle does not
    wait_for(lambda: 'stale' in page.find_element(By.ID, 'hand-open').get_attribute('class'),
             5, 'the gesture to grey out')
    wait_for(lambda: 'stale' in page.find_element(By.ID, 'camera').get_attribute('class'),
             5, 'the camera to grey out')
    # Engaged is state published on change: it holds while its publisher is there.
    assert text(page, 'engaged') == 'ENGAGED'
    assert 'stale' not in page.find_element(By.ID, 'mode').get_attribute('class')
    console.stop()
    wait_for(lambda: text(page, 'link-state') == 'console disconnected', 10,
             'the page to say the console is gone')
    wait_for(lambda: 'stale' in page.find_element(By.ID, 'mode').get_attribute('class'), 5,
             'every value to grey out')
    assert text(page, 'engaged') == 'ENGAGED: NO DATA'


def test_a_token_is_taken_once_from_the_url_and_kept_out_of_the_script(
        ros_process, start_console, free_port, browser):
    token = 'browser-test-token-0123456789'
    port = free_port()
    start_console(port, token=token)
    page = browser()
    page.get(f'http://127.0.0.1:{port}/')
    assert 'access token is needed' in page.page_source
    page.get(f'http://127.0.0.1:{port}/?token={token}')
    wait_for(lambda: text(page, 'link-state') == 'console live', 20, 'the page to connect')
    assert token not in page.current_url          # dropped from the address bar
    assert token not in page.execute_script('return document.cookie')  # HttpOnly
    cookie = page.get_cookie('rov_console_token')
    assert cookie['httpOnly'] and cookie['sameSite'] == 'Strict'
