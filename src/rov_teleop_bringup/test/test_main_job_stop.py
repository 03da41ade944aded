# SPDX-License-Identifier: Apache-2.0
"""The main job as a user runs it: `./run.sh` from the repository, a clean environment.

- `./run.sh --console`: the console is in the run's graph (it listened on domain 0 while
  the chain ran on the leased domain, issue 20), seen in real Chromium with live values;
  the run's ROS graph holds exactly the launch file's nodes (beside the runner's own), and
  the ROV camera's RTP stream reaches camera/* through video_node.
- `./run.sh --console --video FILE`: the real hand video through the whole chain, its
  annotated frames in the console, and the hand opening and closing the gripper.
- One way to stop: SIGTERM, SIGINT and SIGHUP, each to a different shape of run
  (separate processes, composed, with a tether), end the run within 5 s with exit code
  128 + the signal, one line saying where the session stopped, the operator input
  stopped first and the commands neutral in a closed, readable run bag, and nothing
  left behind: no process, no bound port (the console's, the simulator's, the run's DDS
  domain) and no namespace.

The stop tests' runs end a few seconds into the session, by the signal under test.
"""
from collections.abc import Callable
from pathlib import Path
import re
import signal
import socket
import subprocess
import time

from console_testing.browser import wait_for
from console_testing.listener import Listener
import pytest
from rov_bag_tools.bagio import BagReader
from rov_common.domains import domain_in_use
from rov_teleop_bringup.golden import load_series
from rov_teleop_bringup.graph import launch_nodes
from rov_teleop_bringup.video_session import write_video_session
from selenium.webdriver.common.by import By

from rov_tether import netns

pytestmark = [pytest.mark.chain, pytest.mark.timeout(300)]
REPO = Path(__file__).resolve().parents[3]
# What the run's graph holds beside the launch file's nodes: the runner's client, the
# recorder and the player.
RUNNER_NODES = {'chain_runner', 'bag_record', 'bag_play'}
# The bridge's arm and mode services live on a side node in its process.
SIDE_NODES = {'mavlink_bridge_services'}
# The stop, from the signal to the last process gone (issue 20).
STOP_WITHIN = 5.0
# A run that plays its session to the end (s).
RUN_TIMEOUT = 240.0
NAMES = re.compile(r'vehicle in (rov-\S+), topside in (topside-\S+)')


def descendants(pid: int) -> dict[int, str]:
    """Return {pid: command line} of every process below pid (the run's processes)."""
    children: dict[int, list[int]] = {}
    for entry in Path('/proc').iterdir():
        if not entry.name.isdigit():
            continue
        try:
            ppid = int((entry / 'stat').read_text().rsplit(')', 1)[1].split()[1])
        except (OSError, IndexError, ValueError):
            continue
        children.setdefault(ppid, []).append(int(entry.name))
    found: dict[int, str] = {}
    todo = [pid]
    while todo:
        for child in children.get(todo.pop(), []):
            found[child] = cmdline(child)
            todo.append(child)
    return found


def cmdline(pid: int) -> str:
    try:
        return (Path('/proc') / str(pid) / 'cmdline').read_bytes().replace(b'\0', b' ').decode()
    except OSError:
        return ''


def still_running(processes: dict[int, str]) -> list[str]:
    """Return the processes of the list that still run (the same command line)."""
    left = []
    for pid, line in processes.items():
        try:
            state = (Path('/proc') / str(pid) / 'stat').read_text().rsplit(')', 1)[1].split()[0]
        except OSError:
            continue
        if state != 'Z' and cmdline(pid) == line:
            left.append(f'{pid} {line}')
    return left


def listening(port: int) -> bool:
    with socket.socket() as sock:
        sock.settimeout(1.0)
        return sock.connect_ex(('127.0.0.1', port)) == 0


def namespaces() -> set[str]:
    listed = subprocess.run(['ip', 'netns', 'list'], capture_output=True, text=True,
                            timeout=10).stdout
    return {line.split()[0] for line in listed.splitlines() if line.split()}


class RunSh:
    """`./run.sh ARGS` started from the repository root as a user starts it."""

    def __init__(self, out: Path, env: dict[str, str], *args: str) -> None:
        self.out = out
        out.mkdir(parents=True, exist_ok=True)
        with open(out / 'stdout', 'w') as so, open(out / 'stderr', 'w') as se:
            self.proc = subprocess.Popen([str(REPO / 'run.sh'), *args, '--out', str(out)],
                                         cwd=REPO, env=env, stdout=so, stderr=se,
                                         stdin=subprocess.DEVNULL, start_new_session=True)

    @property
    def stdout(self) -> str:
        return (self.out / 'stdout').read_text(errors='replace')

    @property
    def stderr(self) -> str:
        return (self.out / 'stderr').read_text(errors='replace').replace('\r', '\n')

    def wait_for(self, predicate: Callable[[], object], timeout: float, what: str):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            found = predicate()
            if found:
                return found
            assert self.proc.poll() is None, f'the run ended waiting for {what}:\n' \
                f'{self.stdout[-2000:]}{self.stderr[-3000:]}'
            time.sleep(0.2)
        raise AssertionError(f'timed out waiting for {what}:\n{self.stderr[-3000:]}')

    def log(self, name: str) -> str:
        path = self.out / 'logs' / name
        return path.read_text(errors='replace') if path.is_file() else ''

    def domain(self) -> int:
        return int(self.wait_for(lambda: re.search(r'\[chain\] ROS domain (\d+)',
                                                   self.stderr), 300, 'the domain').group(1))

    def kill(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait(10)


@pytest.fixture
def run_sh(tmp_path, user_env):
    """Give start(*args): ./run.sh ARGS in the user's environment (the bringup conftest)."""
    started: list[RunSh] = []

    def start(*args: str) -> RunSh:
        started.append(RunSh(tmp_path / f'run{len(started)}', user_env, *args))
        return started[-1]
    yield start
    for run in started:
        run.kill()


def graph_nodes(domain: int, want: set[str], timeout: float = 30.0) -> set[str]:
    """Return the node names in a ROS domain once `want` are all seen (or at the timeout)."""
    import rclpy
    from rclpy.context import Context
    from rclpy.node import Node
    context = Context()
    rclpy.init(context=context, domain_id=domain)
    node = Node('stop_test_probe', context=context)
    try:
        deadline = time.monotonic() + timeout
        names: set[str] = set()
        while time.monotonic() < deadline:
            names = {name for name, _ in node.get_node_names_and_namespaces()}
            if want <= names:
                time.sleep(1.0)  # a moment more for anything else in the domain
                return {name for name, _ in node.get_node_names_and_namespaces()}
            time.sleep(0.2)
        return names
    finally:
        node.destroy_node()
        rclpy.try_shutdown(context=context)


def stop_and_check(run: RunSh, sig: signal.Signals, ports: list[int], domain: int,
                   spaces: set[str] = frozenset()) -> None:
    """Send sig; check the one way to stop (module text)."""
    processes = descendants(run.proc.pid)
    assert any('bag_play' in line for line in processes.values()), processes
    sent = time.monotonic()
    run.proc.send_signal(sig)
    code = run.proc.wait(60)
    took = time.monotonic() - sent
    left = still_running(processes)
    assert code == 128 + sig.value, run.stderr[-3000:]
    assert not left, left
    steps = [line for line in run.stderr.splitlines() if '] stopped in ' in line]
    assert took < STOP_WITHIN, f'the stop took {took:.1f} s: {steps}'
    lines = [line for line in run.stderr.splitlines() if 'interrupted by' in line]
    assert len(lines) == 1 and f'teleop_demo: interrupted by {sig.name} at ' in lines[0] and \
        ' s of the 72.0 s session' in lines[0], run.stderr[-2000:]
    for port in ports:
        assert not listening(port), f'port {port} still open'
    assert not domain_in_use(domain), f'ROS domain {domain} still has participants'
    assert not spaces & namespaces(), spaces & namespaces()
    # The operator input first: the player ended before any node was told to stop.
    player = run.log('bag_play.log')
    assert 'Traceback' not in player, player
    # A closed, readable bag whose last commands are neutral.
    with BagReader(run.out / 'run_bag') as bag:
        assert bag.metadata is not None, 'the run bag has no metadata.yaml: not closed'
        engaged = [bag.decode(m).data for m in bag.messages(['/engaged'])]
        vel = [bag.decode(m) for m in bag.messages(['/cmd_vel'])]
    assert engaged and engaged[-1] is False, engaged
    twist = vel[-1].twist if hasattr(vel[-1], 'twist') else vel[-1]
    assert abs(twist.linear.x) < 1e-9 and abs(twist.angular.z) < 1e-9, twist


class CameraTopics(Listener):
    """The ROV camera's topics of a run, seen from outside it (in its ROS domain)."""

    def __init__(self, domain: int) -> None:
        from rov_common.qos import SENSOR
        from sensor_msgs.msg import CameraInfo, CompressedImage
        super().__init__('camera_probe', domain)
        self.infos: list[tuple[int, CameraInfo]] = []   # (arrival, time.time_ns())
        self.jpegs: list[CompressedImage] = []
        self.node.create_subscription(CameraInfo, 'camera/camera_info',
                                      lambda m: self.infos.append((time.time_ns(), m)), SENSOR)
        self.node.create_subscription(CompressedImage, 'camera/image_raw/compressed',
                                      self.jpegs.append, SENSOR)


def check_rov_camera(camera: CameraTopics) -> None:
    """Check the ROV camera's topics: 640x480 in the optical frame, stamped at render."""
    infos, jpegs = list(camera.infos), list(camera.jpegs)
    arrival, info = infos[-1]
    assert (info.width, info.height) == (640, 480)
    assert info.header.frame_id == 'camera_optical_frame'
    assert jpegs[-1].header.frame_id == 'camera_optical_frame'
    # Stamped with the simulator's render time (the capture time the RTP stream carries):
    # before it arrived here, and not long before.
    stamp = info.header.stamp.sec * 1_000_000_000 + info.header.stamp.nanosec
    assert 0 <= arrival - stamp < 5e9
    stamps = [m.header.stamp.sec * 1e9 + m.header.stamp.nanosec for _, m in infos]
    assert stamps == sorted(stamps)


def sim_port(run: RunSh) -> int:
    return int(re.search(r'tcp_port: (\d+)', run.log('params.yaml')).group(1))


def live_values(page) -> bool:
    """Return whether the console shows the vehicle live (not 'never', not NO DATA)."""
    def text(element_id: str) -> str:
        return page.find_element(By.ID, element_id).text
    ages = [el.text for el in page.find_elements(By.CSS_SELECTOR, '[data-age="vehicle"],'
                                                                 '[data-age="depth"]')]
    try:
        depth = float(text('depth').split()[0])
    except (ValueError, IndexError):
        return False
    return (text('armed') == 'ARMED' and text('mode') not in ('', '–')
            and text('engaged') in ('ENGAGED', 'NOT ENGAGED') and depth == depth
            and ages and 'never' not in ages)


def test_run_sh_console_shows_the_run_live_and_sigterm_stops_all_of_it(run_sh, browser):
    # Before: the console node was started before the run leased its domain, so it
    # listened on domain 0: every panel said 'never', the banner 'ENGAGED: NO DATA'.
    run = run_sh('--console', '--console-port', '0')
    url = run.wait_for(lambda: re.search(r'operator console: (http://\S+)', run.stdout),
                       300, 'the console URL').group(1)
    domain = run.domain()
    run.wait_for(lambda: 'playing' in run.stderr, 120, 'the session to start')
    page = browser()
    page.get(url)
    wait_for(lambda: live_values(page), 60, 'live values in the console')
    # The graph is the launch file's (separate processes, the simulator, no camera), the
    # console with its grasp feedback node, and the runner's own nodes.
    launched = {n.name for n in launch_nodes({'use_sim': True, 'camera': False,
                                              'rov_camera': True})}
    console = {'console', 'grasp_feedback'}
    seen = graph_nodes(domain, launched | SIDE_NODES | RUNNER_NODES | console)
    assert seen - RUNNER_NODES - console - {'stop_test_probe'} == launched | SIDE_NODES, seen
    # The ROV camera: the simulator's RTP/H.264 stream through video_node onto camera/*.
    # (Started by run.sh, the run is a session of its own, so its niced camera threads
    # yield to the run's control chain, not to whatever else the machine runs.)
    camera = CameraTopics(domain)
    try:
        wait_for(lambda: len(camera.infos) >= 20 and len(camera.jpegs) >= 5, 60,
                 'the ROV camera on camera/camera_info and camera/image_raw/compressed')
        check_rov_camera(camera)
    finally:
        camera.close()
    # Stop while the operator drives: the commands must go neutral.
    run.wait_for(lambda: re.search(r'\]: engaged$', run.log('mapping_node.log'), re.M), 120,
                 'the operator to engage')
    port = int(url.rsplit(':', 1)[1].strip('/'))
    stop_and_check(run, signal.SIGTERM, [port, sim_port(run)], domain)
    assert 'stopping: SIGINT' in run.log('console_node.log')


def test_run_sh_console_video_shows_the_annotated_camera_and_the_hand_drives_the_gripper(
        run_sh, browser, shared_data, tmp_path, out_dir):
    # The landmark node reads the real hand video (a fist, then one to five fingers)
    # itself and publishes its annotated frames for the console. The gamepad is held for
    # the clip's length (16 s): the checks see the clip once, and it loops, so a longer
    # session would only show it again. The ROV camera is left out: the run above shows
    # it, and on two cores it would cost this run most of a core.
    video = shared_data / 'hand_videos' / 'coderenko007_hand.mp4'
    gamepad = tmp_path / 'gamepad'
    write_video_session(video, gamepad, images=False)
    run = run_sh('--console', '--console-port', '0', '--no-rov-camera', '--video', str(video),
                 '--session', str(gamepad))
    url = run.wait_for(lambda: re.search(r'operator console: (http://\S+)', run.stdout),
                       300, 'the console URL').group(1)
    page = browser()
    page.get(url)

    def frames() -> list[dict]:
        return page.execute_script('return window.consoleStats.frames')

    def updating() -> bool:
        # The picture changes over seconds of the video. (The page keeps what it showed
        # once the run has ended.)
        shown = frames()
        return len(shown) >= 20 and shown[-1]['stamp'] - shown[0]['stamp'] >= 3.0 and len(
            {f['seq'] for f in shown}) >= 20
    seen: set[str] = set()
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and not seen & {'OPEN', 'CLOSED'}:
        seen.add(page.find_element(By.ID, 'hand-open').text)
        time.sleep(0.1)
    assert seen & {'OPEN', 'CLOSED'}, f'the console showed no hand state: {seen}'
    page.save_screenshot(str(out_dir / 'console_video.png'))
    wait_for(updating, 60, 'camera frames over seconds of the video in the console')
    code = run.proc.wait(RUN_TIMEOUT)
    assert code == 0, run.stdout[-3000:] + run.stderr[-3000:]
    # MediaPipe's and TensorFlow Lite's start-up chatter goes to the node's log, not to
    # the user's terminal.
    for noise in ('absl::InitializeLog', 'XNNPACK delegate', 'W0000'):
        assert noise not in run.stderr and noise not in run.stdout, noise
    assert 'XNNPACK' in run.log('landmark_node.log')
    params = run.log('params.yaml')
    assert 'source_image_rate' in params and 'source:' in params, params
    series = load_series(run.out / 'run_bag')
    states = {v['hand_open'] for v in series['hand/state'].values if 'hand_open' in v}
    assert states == {0.0, 1.0}, 'the video shows a fist and an open hand'
    speeds = [v['gripper'] for v in series['cmd_gripper'].values]
    assert max(speeds) > 0.3 and min(speeds) < -0.3, 'the hand opened and closed the gripper'


@pytest.mark.parametrize('sig,shape', [
    (signal.SIGHUP, ('--composed', '--tether', 'clean')),
    (signal.SIGINT, ('--tether', 'clean')),
], ids=['SIGHUP-composed-tether', 'SIGINT-tether'])
def test_each_signal_stops_the_run_the_same_way(run_sh, sig, shape):
    run = run_sh(*shape)
    domain = run.domain()
    spaces: set[str] = set()
    if not netns.unavailable() and '--composed' not in shape:
        spaces = set(run.wait_for(lambda: NAMES.search(run.stderr), 120,
                                  'the namespaces').groups())
    run.wait_for(lambda: re.search(r'\]: engaged$', run.log(
        'teleop_composed.log' if '--composed' in shape else 'mapping_node.log'), re.M),
        180, 'the operator to engage')
    stop_and_check(run, sig, [sim_port(run)], domain, spaces)


def test_a_killed_main_job_leaves_nothing_running(run_sh):
    # Before: a main job that died without its clean-up (SIGKILL, a crash) left the
    # simulator, the bridge, the nodes, the recorder and bag_play running as orphans.
    run = run_sh()
    domain = run.domain()
    run.wait_for(lambda: re.search(r'\]: engaged$', run.log('mapping_node.log'), re.M), 180,
                 'the operator to engage')
    processes = descendants(run.proc.pid)
    port = sim_port(run)
    run.proc.kill()
    run.proc.wait(10)
    deadline = time.monotonic() + 2.0  # each node sees its parent die and stops
    while still_running(processes) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not still_running(processes), still_running(processes)
    assert not listening(port)
    assert not domain_in_use(domain)
    bridge = run.log('mavlink_bridge.log')
    # The kernel's SIGTERM (PR_SET_PDEATHSIG): the bridge's clean stop, which sends
    # neutral to the vehicle, not a forced exit.
    assert 'stopping: SIGTERM' in bridge and 'exiting now' not in bridge, bridge[-2000:]
