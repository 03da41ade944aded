# SPDX-License-Identifier: Apache-2.0
"""The console on the whole chain: real nodes, real MAVLink, a recorded session, Chromium.

While a session replays through the chain and the simulator (the chain runner: sim,
bridge, mapping and gesture node as processes), two headless Chromium pages show the
console. The test checks that what the pages show is what the ROS topics say, that
'disarm' from the page disarms the simulator, and that a client which connects and never
reads is dropped; the run's command latency is printed for the benchmark's comparison
(bench_console.py --chain). The console of a live video run, and its ROV camera, are
test_main_job_stop.py's (`./run.sh --console` as a user starts it).

The browser, start_console and out_dir fixtures are the console package's own
(console_testing.fixtures, brought in by this folder's conftest.py).
"""
import base64
from collections import deque
from collections.abc import Callable
import os
import socket
import threading
import time

from console_testing.browser import wait_for
from console_testing.listener import Listener
from diagnostic_msgs.msg import DiagnosticStatus
from geometry_msgs.msg import PointStamped
import pytest
from rov_common.qos import LATCHED, SENSOR
from rov_teleop_bringup.chain import ChainConfig, ChainRun, default_session
from selenium.webdriver.common.by import By
from sensor_msgs.msg import JointState

pytestmark = [pytest.mark.chain, pytest.mark.timeout(600)]


class Topics(Listener):
    """The chain's topics as the test sees them, with a short history of each value."""

    def __init__(self) -> None:
        super().__init__('console_chain_test')
        self.history: dict[str, deque] = {k: deque(maxlen=400) for k in (
            'depth', 'armed', 'mode', 'gripper', 'jaws')}
        self.node.create_subscription(PointStamped, 'depth', lambda m: self._keep(
            'depth', -m.point.z), SENSOR)
        self.node.create_subscription(DiagnosticStatus, 'vehicle/state', self._on_state,
                                      LATCHED)
        self.node.create_subscription(JointState, 'joint_states', lambda m: self._joint(
            'gripper', m), SENSOR)
        self.node.create_subscription(JointState, 'sim_node/joint_states', lambda m: self._joint(
            'jaws', m), SENSOR)

    def _keep(self, key: str, value) -> None:
        self.history[key].append((time.monotonic(), value))

    def _on_state(self, msg: DiagnosticStatus) -> None:
        values = {kv.key: kv.value for kv in msg.values}
        self._keep('armed', values.get('armed') == 'true')
        self._keep('mode', values.get('mode'))

    def _joint(self, key: str, msg: JointState) -> None:
        named = dict(zip(msg.name, msg.position))
        if 'gripper' in named:
            self._keep(key, named['gripper'])

    def latest(self, key: str):
        return self.history[key][-1][1] if self.history[key] else None

    def had(self, key: str, match: Callable[[object], bool], window: float = 1.5) -> bool:
        """Return True where the topic held a matching value within the last window s.

        The value that held when the window began counts too: state published on change
        (vehicle/state is latched) may not have been sent within the window at all.
        """
        now = time.monotonic()
        items = list(self.history[key])
        held = [v for t, v in items if now - t <= window]
        before = [v for t, v in items if now - t > window]
        return any(match(v) for v in held + before[-1:])


def stalled_client(port: int) -> socket.socket:
    """Open the console's WebSocket and never read from it."""
    sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)  # before connect: a tiny window
    sock.settimeout(5)
    sock.connect(('127.0.0.1', port))
    key = base64.b64encode(os.urandom(16)).decode()
    sock.sendall(f'GET /ws HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nOrigin: http://127.0.0.1:'
                 f'{port}\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n'
                 f'Sec-WebSocket-Key: {key}\r\nSec-WebSocket-Version: 13\r\n\r\n'.encode())
    assert b'101' in sock.recv(200)
    return sock


def number(text: str) -> float | None:
    try:
        return float(text.split()[0])
    except (ValueError, IndexError):
        return None


def text(page, element_id: str) -> str:
    return page.find_element(By.ID, element_id).text


def check_pages(pages, topics: Topics, deadline: float) -> tuple[dict[str, int], int]:
    """Compare what the pages show with the topics until `deadline` (time.monotonic()).

    Returns the counts and the samples taken (one sample: every page once). The deadline
    is checked at every sample: on a loaded machine one sample of two pages can take
    seconds of WebDriver calls.
    """
    counts = {'depth': 0, 'armed': 0, 'mode': 0, 'gripper': 0}
    samples = 0
    while time.monotonic() < deadline:
        samples += 1
        for page in pages:
            depth = number(text(page, 'depth'))
            if depth is not None and topics.had('depth', lambda v, d=depth: abs(v - d) < 0.011):
                counts['depth'] += 1
            armed = text(page, 'armed')
            if topics.had('armed', lambda v, a=armed: (a == 'ARMED') == v):
                counts['armed'] += 1
            mode = text(page, 'mode')
            if topics.had('mode', lambda v, m=mode: v == m):
                counts['mode'] += 1
            grip = number(text(page, 'gripper'))
            if grip is not None and topics.had('gripper', lambda v, g=grip: abs(v - g) < 0.011):
                counts['gripper'] += 1
        time.sleep(0.3)
    return counts, samples


def command_latency(bag) -> dict[str, float]:
    """Return the run's command latency (ms), as the main job's summary gives it."""
    from rov_teleop_bringup.session_report import summarise
    return summarise(bag)[0].latency_ms


def run_with_console(session, tmp_path, browser, start_console, free_port, checks,
                     **config):
    """Start the console, run the chain on a session, and run `checks` beside it.

    When the checks are done the replay ends there: the rest of the session would show
    nothing they look at. config: more ChainConfig fields (loop, ...).
    """
    port = free_port()
    start_console(port)
    pages = [browser(), browser()]
    for page in pages:
        page.get(f'http://127.0.0.1:{port}/')
    topics = Topics()
    result: dict[str, object] = {}
    failure: list[BaseException] = []
    playing = threading.Event()

    def progress(line: str) -> None:
        if line.startswith('playing'):
            playing.set()

    run = ChainRun(ChainConfig(session=session, out_dir=tmp_path / 'chain', **config),
                   progress=progress)

    def checker() -> None:
        try:
            playing.wait(120)
            result.update(checks(pages, topics, port))
        except BaseException as err:  # noqa: BLE001 - handed to the test's thread
            failure.append(err)
        finally:
            run.end_session()
    thread = threading.Thread(target=checker, daemon=True)
    thread.start()
    try:
        bag = run.run()
        thread.join(120)
    finally:
        topics.close()
    if failure:
        raise failure[0]
    result['latency'] = command_latency(bag)
    return result


def test_the_console_follows_the_operator_session_and_disarms_the_simulator(
        tmp_path, browser, start_console, free_port, out_dir):
    def checks(pages, topics, port):
        stalled = stalled_client(port)
        try:
            wait_for(lambda: topics.latest('armed') is True, 60, 'the chain to arm')
            # Until the operator has dived and grasped: 40 s of the session (played in a
            # loop, so that the chain is still up for the disarm however long the page
            # takes on a loaded machine).
            counts, samples = check_pages(pages, topics, time.monotonic() + 40)
            rounds = samples * len(pages)
            frames = [p.execute_script('return window.consoleStats.telemetry') for p in pages]
            pages[0].save_screenshot(str(out_dir / 'console_chain.png'))
            # Disarm from the page: the simulator disarms (the bridge reports its heartbeat).
            pages[0].find_element(By.ID, 'btn-disarm').click()
            wait_for(lambda: pages[0].find_element(By.ID, 'confirm').is_displayed(), 5,
                     'the confirmation')
            pages[0].find_element(By.ID, 'confirm-yes').click()
            try:
                # The console waits up to 20 s for the bridge's service (DISARM_WAIT).
                wait_for(lambda: topics.latest('armed') is False, 30, 'the simulator to disarm')
            except AssertionError as err:
                # What the page says tells a refused or lost action from a slow vehicle.
                seen = sorted(n for n, _ in topics.node.get_service_names_and_types()
                              if 'mavlink_bridge' in n)
                raise AssertionError(f'{err}; the page: armed {text(pages[0], "armed")!r}, '
                                     f'actions {text(pages[0], "actions-log")!r}; the '
                                     f"bridge's services this test sees: {seen}") from None
            wait_for(lambda: all(text(p, 'armed') == 'disarmed' for p in pages), 10,
                     'both pages to show it')
            acked = wait_for(lambda: 'disarm: acknowledged' in text(pages[0], 'actions-log')
                             and text(pages[0], 'actions-log'), 20, "the vehicle's answer")
            import urllib.request
            status = urllib.request.urlopen(f'http://127.0.0.1:{port}/api/status', timeout=5)
            import json
            dropped = json.loads(status.read())['dropped']
            return {'counts': counts, 'rounds': rounds, 'telemetry': frames,
                    'acked': acked, 'dropped': dropped}
        finally:
            stalled.close()

    result = run_with_console(default_session(), tmp_path, browser, start_console,
                              free_port, checks, loop=True)
    rounds = result['rounds']
    for key, n in result['counts'].items():
        # Each sample shows a value the topic had in the last 1.5 s (a few samples fall
        # between a change on ROS and the next telemetry message).
        assert n >= 0.9 * rounds, (key, n, rounds)
    assert all(n > 100 for n in result['telemetry']), 'both pages kept updating'
    assert 'disarm: acknowledged' in result['acked']
    assert result['dropped'] >= 1, 'the client that never read was not dropped'
    latency = result['latency']
    assert latency and latency['n'] > 100, 'the bridge measured no command latency'
    print('command latency with the console, 2 pages and a stalled client: '
          f'n={latency["n"]:.0f} p50={latency["p50"]:.1f} ms p99={latency["p99"]:.1f} ms')
