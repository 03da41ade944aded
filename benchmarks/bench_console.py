# SPDX-License-Identifier: Apache-2.0
"""Benchmark: the operator console, from ROS to a real browser's page.

Run: . tools/env.sh && python benchmarks/bench_console.py [--seconds 20] [--fps 15]
     python benchmarks/bench_console.py --profile   # and where the console's CPU goes
     python benchmarks/bench_console.py --chain      # the chain's command latency,
                                                     # with and without a stalled client
     python benchmarks/bench_console.py --rov [--fps 30] [--size 640x480]
                                   # the ROV camera's path: JPEG on ROS -> drawn in the page
     python benchmarks/bench_console.py --rov --external [--topic camera/image_raw/compressed]
                                   # the same, fed by whatever publishes the topic now

What runs: console_node as its own process; this process plays the chain's side. It
publishes a 640x480 camera as image_raw/compressed (JPEG of a real photograph, the
portrait shipped with matplotlib) at --fps, with hand/landmarks and head/pose beside
each frame, so the console decodes, draws and encodes every frame it sends; and a depth
value that changes 10 times a second. One headless Chromium (Debian's) shows the page.

- telemetry: the time from publishing a depth value on ROS to that value's text being in
  the page's DOM (the page notes the moment it writes it);
- camera: the time from a frame's stamp (the clock at publication) to the page having
  decoded and shown it (the image's load event);
- CPU: the console process's user + system time over the measured window, as a share of
  one core (from /proc/<pid>/stat).

--rov: the console's own path of the main view. This process publishes JPEG frames (a
moving synthetic seabed, test/console_testing/rov_frames.py) on
camera/image_raw/compressed, each stamped with the clock when it is published; the page
notes when each frame is drawn (the animation frame after its image decoded). The
latency is drawn minus stamp. With --external nothing is published here: the console
shows what the running chain publishes on --topic (the simulator's camera through RTP and
video_node, or a real vehicle's; run it with the chain's ROS_DOMAIN_ID, which
`teleop_demo` prints in its summary), and the latency is the same drawn minus header stamp:
from the moment the frame's stamp names (the time it was rendered, where the sender
carries it) to the screen. The stamps must be on this machine's clock (not sim time).

--chain: the bundled operator session through the real chain (rov_teleop_bringup.chain:
sim, bridge, mapping, gesture node as processes) with the console and one reading browser, once
alone and once with a client that opens the WebSocket and never reads; it prints the
bridge's command latency (camera stamp to MAVLink on the socket) of both runs.
"""
import argparse
import os
from pathlib import Path
import sys
import tempfile
import threading
import time

sys.path.insert(0, str(Path(__file__).resolve().parent))
# The console's browser support is test support, in its test folder (not installed).
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / 'src' / 'rov_teleop_console'
                       / 'test'))
from bench_perception import cpu_seconds, machine


def percentile(values: list[float], q: float) -> float:
    ordered = sorted(values)
    if not ordered:
        return float('nan')
    k = min(len(ordered) - 1, max(0, round(q / 100 * (len(ordered) - 1))))
    return ordered[k]


def thread_cpu(pid: int) -> dict[int, float]:
    """Return each thread's user + system CPU seconds, by native thread id."""
    out = {}
    for task in Path(f'/proc/{pid}/task').iterdir():
        try:
            fields = (task / 'stat').read_text().rsplit(')', 1)[1].split()
        except FileNotFoundError:
            continue  # the thread ended
        out[int(task.name)] = (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')
    return out


def print_profile(folder: Path, before: dict[int, float], after: dict[int, float],
                  wall: float) -> None:
    """Print each thread's share of a core and its costliest functions (own CPU time)."""
    import pstats
    names = {}
    for line in (folder / 'threads.txt').read_text().splitlines():
        tid, name = line.split(' ', 1)
        names[int(tid)] = name
    shares = sorted(((after[t] - before.get(t, 0.0)) / wall * 100.0, t) for t in after)
    print('per thread (% of one core; C++ threads of DDS unnamed):')
    for share, tid in reversed(shares):
        if share >= 0.1:
            print(f'  {share:5.1f} %  {names.get(tid, "(not Python)")}')
    for name in ('MAIN', 'console_server', 'console_jpeg_0'):
        path = folder / f'{name}.prof'
        if path.is_file():
            print(f'--- {name}: functions by own CPU time (whole run, start-up included)')
            pstats.Stats(str(path)).sort_stats('tottime').print_stats(8)


def load_average() -> str:
    return ' '.join(f'{v:.2f}' for v in os.getloadavg())


def start_console(port: int, log: Path, extra: list[str] | None = None,
                  profile: Path | None = None):
    from rov_common.processes import executable, Process
    command = [executable('rov_teleop_console', 'console_node')]
    if profile is not None:
        command = [sys.executable, str(Path(__file__).with_name('console_profile.py')),
                   str(profile)]
    proc = Process('console_node', [*command, '--ros-args', '-p', f'port:={port}',
                                    *(extra or [])], log)
    deadline = time.monotonic() + 30
    while 'console: http' not in proc.output():
        if not proc.alive() or time.monotonic() > deadline:
            raise SystemExit(f'the console did not start:\n{proc.output()[-2000:]}')
        time.sleep(0.1)
    return proc


class Publishing:
    """A publisher thread (its _run) with its node: start, then close."""

    node: object
    stop: threading.Event
    thread: threading.Thread

    def start(self) -> None:
        self.thread.start()

    def close(self) -> None:
        self.stop.set()
        self.thread.join(5)
        self.node.destroy_node()


class Camera(Publishing):
    """Publishes the camera, the perception results and a changing depth."""

    def __init__(self, fps: float) -> None:
        import cv2
        from geometry_msgs.msg import Point, PointStamped, Pose, PoseArray, PoseStamped
        from matplotlib import cbook
        import numpy as np
        import rclpy
        from rov_common.qos import SENSOR
        from sensor_msgs.msg import CompressedImage
        rclpy.init()
        self.node = rclpy.create_node('bench_camera')
        self.image = self.node.create_publisher(CompressedImage, 'image_raw/compressed', SENSOR)
        self.landmarks = self.node.create_publisher(PoseArray, 'hand/landmarks', SENSOR)
        self.head = self.node.create_publisher(PoseStamped, 'head/pose', SENSOR)
        self.depth = self.node.create_publisher(PointStamped, 'depth', SENSOR)
        face = cv2.imread(str(cbook.get_sample_data('grace_hopper.jpg', asfileobj=False)))
        face = cv2.resize(face, (640, 480))
        self.jpegs = []
        for shift in range(15):  # a little motion, so no two frames are the same bytes
            frame = np.roll(face, shift * 4, axis=1)
            self.jpegs.append(cv2.imencode('.jpg', frame, [cv2.IMWRITE_JPEG_QUALITY, 85])[1]
                              .tobytes())
        self.msgs = (CompressedImage, PointStamped, PoseArray, PoseStamped, Pose, Point)
        self.fps = fps
        self.published_depth: dict[float, float] = {}
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._run, daemon=True)

    def _run(self) -> None:
        compressed, point_stamped, pose_array, pose_stamped, pose, point = self.msgs
        hand = pose_array(poses=[pose(position=point(x=300.0 + 5 * i, y=350.0 - 7 * i))
                                 for i in range(21)])
        head = pose_stamped()
        head.pose.orientation.z, head.pose.orientation.w = 0.1, 0.995
        n = 0
        next_frame = next_depth = time.monotonic()
        while not self.stop.is_set():
            now = time.monotonic()
            if now >= next_frame:
                msg = compressed(format='jpeg', data=self.jpegs[n % len(self.jpegs)])
                stamp = self.node.get_clock().now().to_msg()
                msg.header.stamp = hand.header.stamp = head.header.stamp = stamp
                self.image.publish(msg)
                self.landmarks.publish(hand)
                self.head.publish(head)
                n += 1
                next_frame += 1.0 / self.fps
            if now >= next_depth:
                value = round(1.0 + (n % 500) * 0.01 + (len(self.published_depth) % 7) * 1e-3,
                              3)
                while value in self.published_depth:
                    value = round(value + 0.1, 3)
                depth = point_stamped()
                depth.point.z = -value
                self.published_depth[value] = time.time()
                self.depth.publish(depth)
                next_depth += 0.1
            time.sleep(max(0.0, min(next_frame, next_depth) - time.monotonic()))

def bench_page(seconds: float, fps: float, profiled: bool = False) -> None:
    from console_testing.browser import ensure_chromium, open_chromium, wait_for
    from rov_common.processes import free_port
    reason = ensure_chromium()
    if reason:
        raise SystemExit(f'no browser: {reason}')
    port = free_port()
    logs = Path(tempfile.mkdtemp(prefix='bench_console_'))
    console = start_console(port, logs / 'console.log',
                            profile=logs / 'profile' if profiled else None)
    camera = Camera(fps)
    driver, profile = open_chromium()
    try:
        camera.start()
        driver.get(f'http://127.0.0.1:{port}/')
        wait_for(lambda: driver.execute_script('return window.consoleStats.frames.length') > 10,
                 30, 'frames in the page')
        time.sleep(3.0)  # warm-up
        driver.execute_script('window.consoleStats.frames = []; window.consoleStats.values = [];')
        start_depths = len(camera.published_depth)
        cpu0, wall0 = cpu_seconds(console.pid), time.monotonic()
        threads0 = thread_cpu(console.pid)
        load = load_average()
        time.sleep(seconds)
        cpu1, wall1 = cpu_seconds(console.pid), time.monotonic()
        threads1 = thread_cpu(console.pid)
        # Values published in the last moment may not have reached the page yet.
        cutoff = time.time() - 0.5
        published = {v: t for v, t in list(camera.published_depth.items())[start_depths:]
                     if t < cutoff}
        time.sleep(0.5)
        stats = driver.execute_script('return window.consoleStats')
    finally:
        camera.close()
        driver.quit()
        console.stop()
    frames = [f['shown'] / 1000.0 - f['stamp'] for f in stats['frames']]
    first_seen: dict[float, float] = {}
    for entry in stats['values']:
        first_seen.setdefault(round(entry['value'], 3), entry['t'] / 1000.0)
    telemetry = [first_seen[v] - t for v, t in published.items() if v in first_seen]
    missed = sum(v not in first_seen for v in published)
    cpu = (cpu1 - cpu0) / (wall1 - wall0) * 100.0
    print(f'load average at start: {load}')
    print(f'camera {fps:g} fps 640x480 JPEG, annotated by the console; one Chromium; '
          f'{seconds:g} s measured')
    print(f'telemetry ROS -> DOM: n={len(telemetry)} (missed {missed}) '
          f'p50={percentile(telemetry, 50) * 1e3:.1f} ms '
          f'p99={percentile(telemetry, 99) * 1e3:.1f} ms '
          f'max={max(telemetry, default=float("nan")) * 1e3:.1f} ms')
    print(f'camera stamp -> shown: n={len(frames)} '
          f'({len(frames) / seconds:.1f} fps shown) '
          f'p50={percentile(frames, 50) * 1e3:.1f} ms p99={percentile(frames, 99) * 1e3:.1f} '
          f'ms max={max(frames, default=float("nan")) * 1e3:.1f} ms')
    print(f'console_node CPU: {cpu:.1f} % of one core'
          f'{" (profiled: the profiler costs CPU too)" if profiled else ""}')
    print(f'load average at end: {load_average()}')
    if profiled:
        print_profile(logs / 'profile', threads0, threads1, wall1 - wall0)


class RovCamera(Publishing):
    """Publishes the ROV camera: JPEG frames on camera/image_raw/compressed at fps."""

    def __init__(self, fps: float, width: int, height: int, topic: str) -> None:
        from console_testing.rov_frames import RovFrames
        import rclpy
        from rov_common.qos import SENSOR
        from sensor_msgs.msg import CompressedImage
        rclpy.init()
        self.node = rclpy.create_node('bench_rov_camera')
        self.pub = self.node.create_publisher(CompressedImage, topic, SENSOR)
        frames = RovFrames(width, height)
        self.jpegs = [frames.jpeg(n) for n in range(30)]  # made before: no cost while timed
        self.kind = CompressedImage
        self.fps = fps
        self.sent = 0
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._run, daemon=True)

    def _run(self) -> None:
        next_frame = time.monotonic()
        while not self.stop.is_set():
            msg = self.kind(format='jpeg', data=self.jpegs[self.sent % len(self.jpegs)])
            msg.header.frame_id = 'camera_optical_frame'
            msg.header.stamp = self.node.get_clock().now().to_msg()
            self.pub.publish(msg)
            self.sent += 1
            next_frame += 1.0 / self.fps
            self.stop.wait(max(0.0, next_frame - time.monotonic()))

# The page's moments of a ROV frame (ms on the page's clock), and the stages timed.
PAGE_TIMES = ('received', 'decoded', 'drawn', 'shown')
STAGES = {
    'stamp -> console callback (DDS, executor)': ('stamp', 'arrived'),
    'callback -> queued for the clients (loop)': ('arrived', 'queued'),
    'queued -> sent (held while 3 are not drawn)': ('queued', 'sent'),
    'sent -> WebSocket message in the page': ('sent', 'received'),
    'message -> decoded': ('received', 'decoded'),
    'decoded -> drawn (the next animation frame)': ('decoded', 'drawn'),
    'drawn -> shown (the animation frame after)': ('drawn', 'shown'),
}


def browser_cpu(profile: str) -> dict[str, float]:
    """Return the CPU seconds of the Chromium processes of this profile, by process type."""
    total: dict[str, float] = {}
    for proc in Path('/proc').iterdir():
        if not proc.name.isdigit():
            continue
        try:
            # The zygote's children rewrite theirs: one string, the arguments spaced.
            cmdline = (proc / 'cmdline').read_bytes().replace(b'\0', b' ')
            fields = (proc / 'stat').read_text().rsplit(')', 1)[1].split()
        except (FileNotFoundError, ProcessLookupError, PermissionError):
            continue
        if b'--user-data-dir=' + profile.encode() not in cmdline:
            continue
        kind = cmdline.split(b'--type=', 1)[1].split(b' ', 1)[0].decode() \
            if b'--type=' in cmdline else 'browser'
        total[kind] = total.get(kind, 0.0) + (int(fields[11]) + int(fields[12])) / \
            os.sysconf('SC_CLK_TCK')
    return total


MAIN_THREAD = ('TaskDuration', 'ScriptDuration', 'LayoutDuration', 'RecalcStyleDuration')


def page_metrics(driver) -> dict[str, float]:
    """Return the page's main-thread time so far (s) by kind, from DevTools' metrics."""
    metrics = driver.execute_cdp_cmd('Performance.getMetrics', {})['metrics']
    return {m['name']: m['value'] for m in metrics if m['name'] in MAIN_THREAD}


def print_page_profile(profile: dict, top: int = 12) -> None:
    """Print the page's functions by own time (DevTools' sampling profile)."""
    nodes = {n['id']: n for n in profile['nodes']}
    own: dict[str, int] = {}
    for sample in profile['samples']:
        frame = nodes[sample]['callFrame']
        name = f"{frame['functionName'] or '(anonymous)'} " \
               f"{frame['url'].rsplit('/', 1)[-1]}:{frame['lineNumber'] + 1}"
        own[name] = own.get(name, 0) + 1
    total = max(1, len(profile['samples']))
    print(f"the page's script by own time ({total} samples of its main thread):")
    for name, n in sorted(own.items(), key=lambda kv: -kv[1])[:top]:
        print(f'  {n / total * 100:5.1f} %  {name}')


def clock_offset(driver) -> tuple[float, float]:
    """Return (the page's clock - the system's wall clock, their spread) in s.

    The page times with performance.timeOrigin + performance.now() (a monotonic clock
    from the moment the page opened); the stamps and the console's times are the
    system's wall clock, which the page reads as Date.now() (whole ms). Compared in the
    page, with no WebDriver round trip in between.
    """
    diffs = driver.execute_script('''
        const out = [];
        for (let i = 0; i < 200; i += 1) {
          const wall = Date.now() + 0.5;
          out.push(performance.timeOrigin + performance.now() - wall);
        }
        return out;''')
    return percentile(diffs, 50) / 1000.0, (max(diffs) - min(diffs)) / 2000.0


class SimClockWatch(Publishing):
    """Listens to /clock: how far the simulated time is behind this machine's wall clock.

    On simulated time (the main job) the simulator stamps its camera frames with it; a
    frame's latency is the page's wall clock minus that stamp, so a simulated time behind
    the wall clock would count as latency. Each /clock message gives wall - clock at its
    arrival: the offset plus a delivery delay, so the smallest is the offset's bound.
    """

    def __init__(self) -> None:
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.qos import qos_profile_sensor_data
        from rosgraph_msgs.msg import Clock
        rclpy.init()
        self.node = rclpy.create_node('bench_sim_clock')
        self.lags: list[float] = []
        self.node.create_subscription(Clock, '/clock', self._on_clock, qos_profile_sensor_data)
        self.executor = SingleThreadedExecutor()
        self.executor.add_node(self.node)
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._run, daemon=True)

    def _on_clock(self, msg) -> None:
        self.lags.append(time.time() - (msg.clock.sec + msg.clock.nanosec * 1e-9))

    def _run(self) -> None:
        while not self.stop.is_set():
            self.executor.spin_once(timeout_sec=0.1)

    def lag(self) -> float | None:
        """Return the smallest wall - simulated time seen (s), None without /clock."""
        return min(self.lags) if self.lags else None


def bench_rov(seconds: float, fps: float, size: str, external: bool, topic: str,
              viewport: str = '1920x1080', decoder: str = '',
              flags: tuple[str, ...] = (), page_js: str = '',
              page_profile: bool = False) -> None:
    """Measure the main view's latency: a frame's header stamp to the page drawing it."""
    from console_testing.browser import ensure_chromium, open_chromium, wait_for
    from rov_common.processes import free_port
    reason = ensure_chromium()
    if reason:
        raise SystemExit(f'no browser: {reason}')
    width, height = (int(v) for v in size.lower().split('x'))
    lease = None
    if not external:
        # A ROS graph of its own: nobody else's camera/image_raw/compressed in the figures.
        from rov_common.domains import isolated_domain
        domain, lease = isolated_domain()   # held until this process ends
        os.environ['ROS_DOMAIN_ID'] = str(domain)
    port = free_port()
    logs = Path(tempfile.mkdtemp(prefix='bench_console_rov_'))
    console = start_console(port, logs / 'console.log',
                            extra=['-p', f'rov_image_topic:={topic}', '-p',
                                   f'rov_max_fps:={max(fps, 30.0):g}'])
    camera = None if external else RovCamera(fps, width, height, topic)
    sim_clock = SimClockWatch() if external else None
    driver, profile = open_chromium(flags=flags)
    view_w, view_h = (int(v) for v in viewport.lower().split('x'))
    driver.execute_cdp_cmd('Emulation.setDeviceMetricsOverride',
                           {'width': view_w, 'height': view_h, 'deviceScaleFactor': 1,
                            'mobile': False})
    try:
        for helper in (camera, sim_clock):
            if helper is not None:
                helper.start()
        driver.get(f'http://127.0.0.1:{port}/' + (f'?decoder={decoder}' if decoder else ''))
        wait_for(lambda: driver.execute_script('return window.consoleStats.rovFrameCount') > 10,
                 60, f'ROV frames from {topic} in the page')
        if page_js:
            driver.execute_script(page_js)
        driver.execute_cdp_cmd('Performance.enable', {})
        time.sleep(3.0)  # warm-up
        driver.execute_script('window.consoleStats.rovFrames = [];')
        metrics0 = page_metrics(driver)
        if page_profile:
            driver.execute_cdp_cmd('Profiler.enable', {})
            driver.execute_cdp_cmd('Profiler.start', {})
        sent0 = camera.sent if camera else 0
        cpu0, wall0 = cpu_seconds(console.pid), time.monotonic()
        browser0 = browser_cpu(profile)
        load = load_average()
        started = time.strftime('%Y-%m-%d %H:%M:%S %Z')
        time.sleep(seconds)
        cpu1, wall1 = cpu_seconds(console.pid), time.monotonic()
        browser1 = browser_cpu(profile)
        sent = (camera.sent - sent0) if camera else None
        metrics1 = page_metrics(driver)
        profiled = driver.execute_cdp_cmd('Profiler.stop', {})['profile'] if page_profile \
            else None
        stats = driver.execute_script('return window.consoleStats')
        offset, spread = clock_offset(driver)
    finally:
        for helper in (camera, sim_clock):
            if helper is not None:
                helper.close()
        driver.quit()
        console.stop()
    # The page's times on this process's clock (the stamps and the console's are on it).
    page = [{k: (v / 1000.0 - offset if k in PAGE_TIMES else v) for k, v in f.items()}
            for f in stats['rovFrames'] if all(f.get(k) for k in PAGE_TIMES)]
    frames = [f['shown'] - f['stamp'] for f in page]
    shown = len(frames)
    lag = sim_clock.lag() if sim_clock is not None else None
    print(f'machine: {machine()}; {started}; load average at start {load}, at end '
          f'{load_average()} (the machine is shared)')
    source = f'external publisher on {topic}' if external else \
        f'{fps:g} fps {width}x{height} JPEG published here on {topic}'
    print(f'ROV camera: {source}; console passes the JPEG through; one Chromium at '
          f'{viewport}{" with " + " ".join(flags) if flags else ""}; {seconds:g} s measured')
    print(f'page clock - wall clock: {offset * 1e3:+.2f} ms '
          f'(+/- {max(spread, 5e-4) * 1e3:.1f} ms), '
          f'taken out of the figures; the page decodes with {stats.get("rovDecoder", "?")}')
    if lag is not None:
        print(f'simulated time (/clock) behind the wall clock by {lag * 1e3:.1f} ms at least '
              f'({len(sim_clock.lags)} messages): counted in the figures below where the '
              'stamps are simulated time (left in: the smallest seen also holds a delivery)')
    print(f'ROV camera stamp -> shown in the page: n={shown} ({shown / seconds:.1f} fps '
          f'shown{f", {sent} published" if sent is not None else ""}) '
          f'p50={percentile(frames, 50) * 1e3:.1f} ms p99={percentile(frames, 99) * 1e3:.1f} '
          f'ms max={max(frames, default=float("nan")) * 1e3:.1f} ms')
    print("  stage by stage (p50 / p99 ms; each frame's own times, so the rows do not add "
          'up at p99):')
    for name, (a, b) in STAGES.items():
        values = [f[b] - f[a] for f in page if f.get(a) and f.get(b)]
        print(f'  {name:<44} {percentile(values, 50) * 1e3:7.1f} / '
              f'{percentile(values, 99) * 1e3:7.1f}')
    wall = wall1 - wall0
    chromium = ', '.join(f'{kind} {(browser1[kind] - browser0.get(kind, 0.0)) / wall * 100:.1f}'
                         for kind in sorted(browser1))
    total = (sum(browser1.values()) - sum(browser0.values())) / wall * 100.0
    per_frame = total * 10.0 / (shown / seconds) if shown else float('nan')
    print(f'CPU, % of one core: console_node {(cpu1 - cpu0) / wall * 100.0:.1f}; Chromium '
          f'{total:.1f} ({chromium}); Chromium per frame shown {per_frame:.1f} ms')
    busy = {k.replace('Duration', ''): (metrics1.get(k, 0.0) - metrics0.get(k, 0.0)) / wall * 100
            for k in MAIN_THREAD}
    print("the page's main thread, % of the time: " + ', '.join(f'{k} {v:.1f}'
                                                               for k, v in busy.items()))
    if profiled is not None:
        print_page_profile(profiled)
    if frames and not 0.0 <= percentile(frames, 50) < 10.0:  # s
        print('warning: the stamps are not on this clock (sim time?): the figures above '
              'do not measure latency')


def chain_latency(stalled: bool, out: Path) -> dict[str, float]:
    """Run the bundled session through the chain with the console; return latency figures."""
    import base64
    import socket

    from console_testing.browser import open_chromium, wait_for
    from rov_common.processes import free_port
    from rov_teleop_bringup.chain import ChainConfig, ChainRun, default_session
    port = free_port()
    out.mkdir(parents=True, exist_ok=True)
    console = start_console(port, out / 'console.log')
    driver, _ = open_chromium()
    sock = None
    try:
        driver.get(f'http://127.0.0.1:{port}/')
        wait_for(lambda: driver.execute_script('return window.consoleStats.telemetry') > 0,
                 30, 'the page')
        if stalled:
            sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
            sock.connect(('127.0.0.1', port))
            key = base64.b64encode(os.urandom(16)).decode()
            sock.sendall(f'GET /ws HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\n'
                         f'Origin: http://127.0.0.1:{port}\r\nUpgrade: websocket\r\n'
                         f'Connection: Upgrade\r\nSec-WebSocket-Key: {key}\r\n'
                         'Sec-WebSocket-Version: 13\r\n\r\n'.encode())
        run = ChainRun(ChainConfig(session=default_session(), out_dir=out))
        bag = run.run()
    finally:
        if sock is not None:
            sock.close()
        driver.quit()
        console.stop()
    from rov_teleop_bringup.session_report import summarise
    return summarise(bag)[0].latency_ms


def bench_chain(order: list[str]) -> None:
    out = Path(tempfile.mkdtemp(prefix='bench_console_chain_'))
    for n, stalled in enumerate(kind == 'stalled' for kind in order):
        load = load_average()
        figures = chain_latency(stalled, out / f'{n}_{"stalled" if stalled else "alone"}')
        print(f'chain with console + 1 browser{" + a client that never reads" if stalled else ""}'
              f': command latency n={figures["n"]:.0f} p50={figures["p50"]:.1f} ms '
              f'p99={figures["p99"]:.1f} ms max={figures["max"]:.1f} ms '
              f'(load average at start {load})')


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--seconds', type=float, default=20.0)
    parser.add_argument('--fps', type=float, default=None,
                        help='camera frames per second (15; --rov: 30)')
    parser.add_argument('--rov', action='store_true',
                        help="the ROV camera's path (the main view): stamp -> drawn")
    parser.add_argument('--external', action='store_true',
                        help='--rov: publish nothing, measure what already publishes --topic')
    parser.add_argument('--topic', default='camera/image_raw/compressed',
                        help='--rov: the ROV camera topic (sensor_msgs/CompressedImage)')
    parser.add_argument('--size', default='640x480', help='--rov: frame size published')
    parser.add_argument('--viewport', default='1920x1080', help="--rov: the page's size")
    parser.add_argument('--decoder', default='', choices=('', 'bitmap'),
                        help='--rov: bitmap: the page decodes with createImageBitmap, as '
                        'where ImageDecoder is missing')
    parser.add_argument('--chromium-flag', action='append', default=[],
                        help='--rov: one more Chromium flag (repeat it for more)')
    parser.add_argument('--page-profile', action='store_true',
                        help="--rov: profile the page's script (DevTools) while measuring")
    parser.add_argument('--page-js', default='',
                        help='--rov: a script run in the page before the warm-up (to try '
                        "a change, e.g. \"document.getElementById('hud-canvas').style"
                        ".display = 'none'\")")
    parser.add_argument('--profile', action='store_true',
                        help="profile the console's threads (cProfile on each thread's own "
                        'CPU time) and print where the time goes')
    parser.add_argument('--chain', action='store_true',
                        help="the chain's command latency with and without a stalled client")
    parser.add_argument('--order', default='alone,stalled',
                        help='--chain runs in this order (comma-separated alone/stalled; '
                        'alternate them, e.g. alone,stalled,stalled,alone, where the '
                        "machine's load drifts)")
    args = parser.parse_args()
    if args.chain:
        bench_chain(args.order.split(','))
    elif args.rov:
        bench_rov(args.seconds, args.fps or 30.0, args.size, args.external, args.topic,
                  args.viewport, args.decoder, tuple(args.chromium_flag), args.page_js,
                  args.page_profile)
    else:
        bench_page(args.seconds, args.fps or 15.0, args.profile)


if __name__ == '__main__':
    sys.exit(main())
