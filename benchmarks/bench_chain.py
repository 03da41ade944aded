# SPDX-License-Identifier: Apache-2.0
"""Benchmark: camera stamp -> MAVLink send, stage by stage, beside the models alone.

Run: . tools/env.sh && python benchmarks/bench_chain.py [--quick] [--wakeup both|off|held]

The header names the machine (CPU model, frequency, vector extensions, virtual or not,
load). One run, the same frames for every phase (640x480 composites of real pictures: the
portrait shipped with matplotlib beside the real hand video of ../shared/data), twice by
default: without the landmark node's CPU wake-up request (cpu_wakeup_latency=-1, as an
operator's laptop runs it, without root) and with it (0; held only as root). Each time:

1. The models alone: the perception core (MediaPipe's hand and face models on LiteRT,
   landmark_node's defaults) in this process, fed the frames at the camera rate. With
   --legacy also MediaPipe's legacy Hands + Face Mesh solutions on the same frames.
2. The chain, every node in its own process: rov_sim, the bridge, the mapping node, the
   gesture node and the landmark node. This process is the camera (it publishes the
   frames, stamped when published, at --fps) and the gamepad (dead-man held, unstamped
   so that only camera frames stamp commands). The bridge reports, for every MAVLink
   command it writes to the socket, send time minus the stamp of the frame that caused
   it; this process sees every stamped message on the way (arrival minus stamp), and
   the landmark node's /diagnostics gives its own stages.

--transport: `shm` (default) publishes raw bgr8 with the Fast DDS profile
config/fastdds_large_images.xml in every process; `default` with Fast DDS's defaults
(which lose large frames); `jpeg` publishes CompressedImage (JPEG encoded beforehand, as
an MJPEG camera gives it) on image_raw/compressed with the defaults.
Prints each phase's tables, then a summary row per phase (the models alone, the legacy
solutions, the chain, their p99 ratio, the landmark node's frames and its degradation
level at the end), with the load average; asserts nothing.
"""
import argparse
import contextlib
import os
from pathlib import Path
import re
import statistics
import sys
import threading
import time

import cv2
import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_perception import composite_frames, cpu_seconds, load, machine, Samples  # noqa: E402

XML = REPO / 'src' / 'rov_teleop_perception' / 'config' / 'fastdds_large_images.xml'
STAGE_ROWS = (('capture', 'camera stamp -> landmark_node callback'),
              ('queue', 'callback -> worker'),
              ('decode', 'image message -> RGB'),
              ('hands', 'hand landmarks (tracking)'),
              ('face', 'Face Mesh + head pose (parallel to hands)'),
              ('models', 'both models, wall time'),
              ('publish', 'landmarks + head pose messages'),
              ('total', 'camera stamp -> published (in the node)'))


def pace(period: float, start: float, index: int) -> None:
    delay = start + index * period - time.monotonic()
    if delay > 0.0:
        time.sleep(delay)


def alone(frames_rgb: list[np.ndarray], fps: float, warmup: int, legacy: bool) -> dict:
    """Time the perception core on the frames at the camera rate, without ROS.

    With `legacy`, MediaPipe's legacy solutions (Hands with 2 hands, Face Mesh on a second
    thread, as landmark_node ran them before) take the same frame right after the core,
    in alternating order, so that both see the same moment of a shared machine's load.
    """
    from concurrent.futures import ThreadPoolExecutor

    import mediapipe as mp
    from rov_teleop_perception.hands import Perceiver, PerceptionConfig
    wall, hands, face, old = Samples(), Samples(), Samples(), Samples()
    found = [0, 0]
    perceiver = Perceiver(PerceptionConfig())
    old_hands = mp.solutions.hands.Hands(max_num_hands=2) if legacy else None
    old_face = mp.solutions.face_mesh.FaceMesh(max_num_faces=1) if legacy else None
    pool = ThreadPoolExecutor(1)

    def run_legacy(rgb: np.ndarray) -> float:
        t0 = time.perf_counter()
        image = cv2.flip(rgb, 1)
        job = pool.submit(old_face.process, image)
        old_hands.process(image)
        job.result()
        return (time.perf_counter() - t0) * 1e3
    try:
        start = time.monotonic()
        for i, rgb in enumerate(frames_rgb):
            pace(1.0 / fps, start, i)
            if legacy and i % 2:
                old_ms = run_legacy(rgb)
            t0 = time.perf_counter()
            out = perceiver.process(rgb)
            ms = (time.perf_counter() - t0) * 1e3
            if legacy and not i % 2:
                old_ms = run_legacy(rgb)
            if i >= warmup:
                wall.add(ms)
                hands.add(out.hands_ms)
                face.add(out.face_ms)
                found[0] += out.hand is not None
                found[1] += out.head is not None
                if legacy:
                    old.add(old_ms)
    finally:
        perceiver.close()
        pool.shutdown()
        for model in (old_hands, old_face):
            if model is not None:
                model.close()
    result = {'core': (wall, hands, face, found)}
    if legacy:
        result['legacy'] = old
    return result


class Observer:
    """Arrival minus stamp of every stamped message of the chain, first arrival per stamp."""

    def __init__(self, node, bridge: str, stages: bool = True) -> None:
        from diagnostic_msgs.msg import DiagnosticArray
        from geometry_msgs.msg import PoseArray, PoseStamped, TwistStamped
        from rclpy.qos import qos_profile_sensor_data
        from rov_common.qos import COMMANDS, QUIET_SUBSCRIPTION
        from sensor_msgs.msg import JointState
        from std_msgs.msg import Float64
        self.node = node
        self.measuring = False
        self.published: set[int] = set()    # stamps of the measured frames
        self.started = threading.Event()    # the landmark node answered a frame
        self.first: dict[str, dict[int, int]] = {}
        self.counts: dict[str, int] = {}
        self.send = Samples()
        self.sends: list[tuple[int, float, str]] = []
        self.diags: list[dict[str, str]] = []
        self.cpu: dict[str, float] = {}
        self.wait: dict[str, dict[str, float]] = {}  # ms per measured frame, per thread
        self.hand_seen = 0
        self.face_seen = 0
        sd = qos_profile_sensor_data
        topics = (('hand/landmarks', PoseArray, sd), ('head/pose', PoseStamped, sd),
                  ('hand/state', JointState, sd), ('cmd_vel', TwistStamped, COMMANDS),
                  ('cmd_camera_tilt', JointState, COMMANDS),
                  ('cmd_gripper', JointState, COMMANDS))
        for topic, kind, qos in topics if stages else topics[:1]:
            self.first[topic] = {}
            # Without rclpy's QoS-event handlers: this process watches 10 topics, and
            # every handler costs CPU at each wake-up, CPU the chain then lacks.
            node.create_subscription(kind, topic, self._stamped(topic), qos,
                                     event_callbacks=QUIET_SUBSCRIPTION)
        for topic, *_ in topics:
            self.first.setdefault(topic, {})
        for kind in ('velocity', 'tilt', 'gripper'):
            node.create_subscription(Float64, f'/{bridge}/command_latency/{kind}',
                                     self._on_send(kind), 100,
                                     event_callbacks=QUIET_SUBSCRIPTION)
        node.create_subscription(DiagnosticArray, '/diagnostics', self._on_diag, 50,
                                 event_callbacks=QUIET_SUBSCRIPTION)

    def _stamped(self, topic: str):
        table = self.first[topic]

        def callback(msg) -> None:
            if topic == 'hand/landmarks':
                self.started.set()
            if not self.measuring:
                return
            now = self.node.get_clock().now().nanoseconds
            stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
            # Only camera frames: the mapping node stamps a command with its own clock
            # while an input is missing.
            if stamp in self.published and stamp not in table:
                table[stamp] = now - stamp
                if topic == 'hand/landmarks':
                    self.hand_seen += len(msg.poses) == 21
                elif topic == 'head/pose':
                    self.face_seen += msg.pose.orientation.w != 0.0
        return callback

    def _on_send(self, kind: str):
        def callback(msg) -> None:
            if self.measuring:
                self.send.add(msg.data * 1e3)
                self.sends.append((self.node.get_clock().now().nanoseconds, msg.data, kind))
        return callback

    def camera_sends(self, kind: str | None = None) -> tuple[Samples, int]:
        """Bridge samples caused by a measured frame, and how many were not.

        A bridge sample is send time - stamp, without the stamp. The stamp it implies
        (arrival here - latency) is a frame's stamp plus this sample's delivery time:
        it is matched to the newest frame published at most 10 ms before. The mapping
        node stamps a command with its own clock while an input is stale (a loaded
        machine); those samples match no frame and are left out. `kind`: only the
        bridge's samples of that command (velocity, tilt, gripper).
        """
        import bisect
        stamps = sorted(self.published)
        matched = Samples()
        sends = [s for s in self.sends if kind in (None, s[2])]
        for arrival_ns, seconds, _ in sends:
            implied = arrival_ns - int(seconds * 1e9)
            i = bisect.bisect_right(stamps, implied + 1_000_000) - 1
            if i >= 0 and implied - stamps[i] <= 10_000_000:
                matched.add(seconds * 1e3)
        return matched, len(sends) - matched.n

    def _on_diag(self, msg) -> None:
        for status in msg.status:
            if status.name.startswith('landmark_node'):
                values = {kv.key: kv.value for kv in status.values}
                values['_measuring'] = '1' if self.measuring else '0'
                self.diags.append(values)

    def milestone(self, topic: str) -> Samples:
        return Samples([ns * 1e-6 for ns in self.first[topic].values()])

    def between(self, a: str, b: str) -> Samples:
        """Per frame: (arrival on b) - (arrival on a), for stamps seen on both."""
        ta, tb = self.first[a], self.first[b]
        return Samples([(tb[s] - ta[s]) * 1e-6 for s in ta if s in tb])


def print_slowest(observer: Observer, share: float = 0.01) -> None:
    """Print the slowest frames (camera stamp -> the later of cmd_vel and cmd_gripper) by hop.

    Tells whether a tail is one stage's (and which) or the whole machine's, and from the
    offsets into the run whether the slow frames come together (a stall of the machine)
    or one by one.
    """
    first = observer.first
    vel, grip = first['cmd_vel'], first['cmd_gripper']
    frames = sorted((max(vel[s], grip[s]), s) for s in vel if s in grip)
    if not frames:
        return
    start = min(observer.published)
    worst = frames[-max(1, round(share * len(frames))):][::-1]
    print()
    print(f'| slowest {share:.0%} of frames: at (s into the run) | camera -> hand/landmarks '
          '| -> hand/state | -> cmd_gripper | camera -> head/pose | -> cmd_vel |')
    print('| --- | --- | --- | --- | --- | --- |')

    def ms(topic: str, stamp: int) -> str:
        ns = first[topic].get(stamp)
        return '-' if ns is None else f'{ns * 1e-6:.1f}'
    for _, stamp in worst:
        print(f'| {(stamp - start) * 1e-9:.2f} | {ms("hand/landmarks", stamp)} | '
              f'{ms("hand/state", stamp)} | {ms("cmd_gripper", stamp)} | '
              f'{ms("head/pose", stamp)} | {ms("cmd_vel", stamp)} |')


def diag_stages(diags: list[dict[str, str]]) -> dict[str, tuple[int, float, float]]:
    """n, median of the windows' p50 and worst window p99 of each landmark_node stage."""
    windows = [d for d in diags if d.get('_measuring') == '1' and 'latency_samples' in d]
    out = {}
    for stage, _ in STAGE_ROWS:
        p50 = [float(d[f'{stage}_ms_p50']) for d in windows if f'{stage}_ms_p50' in d]
        p99 = [float(d[f'{stage}_ms_p99']) for d in windows if f'{stage}_ms_p99' in d]
        n = sum(int(d['latency_samples']) for d in windows if f'{stage}_ms_p50' in d)
        if p50:
            out[stage] = (n, float(np.median(p50)), max(p99))
    return out


def counter_delta(diags: list[dict[str, str]], key: str) -> int:
    """Change of a landmark_node counter over the measured windows."""
    first = next((i for i, d in enumerate(diags) if d.get('_measuring') == '1'), None)
    last = max((i for i, d in enumerate(diags) if d.get('_measuring') == '1'), default=None)
    if first is None or key not in diags[last]:
        return -1
    base = int(diags[first - 1][key]) if first > 0 else 0
    return int(diags[last][key]) - base


def run_queue_wait(pid: int) -> dict[str, float]:
    """Time each thread of a process has spent runnable but waiting for a core so far (s).

    From /proc/<pid>/task/*/schedstat (second field, ns), summed per thread name (Python
    threads all carry the process's name); a thread that ended takes its share with it.
    """
    out: dict[str, float] = {}
    for task in Path(f'/proc/{pid}/task').glob('*'):
        try:
            wait_ns = int((task / 'schedstat').read_text().split()[1])
            # One row per kind of thread: mediapipe/1234 and dds.shm.7411 without their ids.
            name = re.sub(r'[/.]?\d+$', '', (task / 'comm').read_text().strip())
        except (OSError, IndexError, ValueError):
            continue
        out[name] = out.get(name, 0.0) + wait_ns * 1e-9
    return out


def run_chain(opts, frames_bgr: list[np.ndarray], warmup: int) -> tuple[Observer, int, int]:
    import tempfile

    import cv2
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import qos_profile_sensor_data
    from rov_common.spin import spinning_in_background
    from rov_teleop_bringup.chain import (
        BRIDGE,
        ChainConfig,
        ChainRun,
        executable,
        free_port,
        Process,
        SIM,
    )
    from rov_teleop_bringup.chain_client import VehicleClient
    from sensor_msgs.msg import CompressedImage, Image, Joy

    out = Path(tempfile.mkdtemp(prefix='bench_chain_'))
    # The chain as ChainRun.start_nodes starts it, with this process as the camera.
    run = ChainRun(ChainConfig(session=out, out_dir=out, video='topic'))
    run.log_dir.mkdir(parents=True, exist_ok=True)
    run.take_domain()
    os.environ['ROS_DOMAIN_ID'] = str(run.domain_id)
    port = free_port()
    launched = run.launched(port)  # launch/teleop.launch.xml, as the run reads it
    params = run.node_params(port)
    params['landmark_node'] = {'diagnostics_period': 1.0, **opts.landmark_params}
    files = [f for node in launched if node.name != SIM for f in node.param_files]
    files += run.sim_param_files()
    files.append(run.write_params(params))
    ros = ['--ros-args']
    for path in files:
        ros += ['--params-file', str(path)]
    if opts.composed:
        run.processes.append(Process(
            'teleop_composed',
            [executable('rov_teleop_bringup', 'teleop_composed'), '--landmarks', *ros],
            run.log_dir / 'teleop_composed.log', run.env))
    else:
        for node in launched:
            name = node.name
            argv = [executable(node.package, node.executable)]
            if opts.executor and name != BRIDGE:  # the bridge has one executor only
                argv += ['--executor', opts.executor]
            argv += [*ros, *node.ros_args()]
            if name in opts.profile:
                # Its main thread under cProfile (written when SIGINT ends it).
                argv = [sys.executable, '-m', 'cProfile', '-o',
                        str(out / f'{name}.prof'), *argv]
            run.processes.append(Process(name, argv, run.log_dir / f'{name}.log', run.env))
    if opts.transport == 'jpeg':
        msgs = [CompressedImage(format='jpeg', data=cv2.imencode(
            '.jpg', f, [cv2.IMWRITE_JPEG_QUALITY, 90])[1].tobytes()) for f in frames_bgr]
    else:
        msgs = [Image(height=f.shape[0], width=f.shape[1], encoding='bgr8',
                      step=f.shape[1] * 3, data=f.tobytes()) for f in frames_bgr]
    try:
        run._client = VehicleClient(BRIDGE, domain_id=run.domain_id,
                                    watch_source='landmark_node')
        run.prepare_vehicle()
        rclpy.init()
        node = rclpy.create_node('bench_chain_camera')
        topic = 'image_raw/compressed' if opts.transport == 'jpeg' else 'image_raw'
        image_pub = node.create_publisher(type(msgs[0]), topic, qos_profile_sensor_data)
        joy_pub = node.create_publisher(Joy, 'joy', qos_profile_sensor_data)
        observer = Observer(node, BRIDGE, opts.stages)
        observer.out = out
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        with spinning_in_background(executor):
            deadline = time.monotonic() + 30.0
            while image_pub.get_subscription_count() == 0 and time.monotonic() < deadline:
                time.sleep(0.05)
            joy = Joy(axes=[0.0] * 8, buttons=[0, 0, 0, 0, 1, 0, 0, 0, 0, 0, 0, 0])
            pids = {p.name: p.proc.pid for p in run.processes}
            pids['bench (camera + observer)'] = os.getpid()
            cpu0: dict[str, float] = {}
            t_cpu0 = 0.0
            def send(i: int, msg) -> int:
                msg.header.stamp = node.get_clock().now().to_msg()
                msg.header.frame_id = 'operator_camera'
                image_pub.publish(msg)
                joy_pub.publish(joy)
                return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec

            # Until the node has loaded its models and answers, frames go round the warm-up
            # part of the list; then the whole list is played once, the same frames as alone.
            start = time.monotonic()
            i = 0
            while not observer.started.is_set() and time.monotonic() - start < 120.0:
                pace(1.0 / opts.fps, start, i)
                send(i, msgs[i % max(1, warmup)])
                i += 1
            start = time.monotonic()
            for i, msg in enumerate(msgs):
                pace(1.0 / opts.fps, start, i)
                if i == warmup:
                    observer.measuring = True
                    cpu0 = {name: cpu_seconds(pid) for name, pid in pids.items()}
                    wait0 = {name: run_queue_wait(pid) for name, pid in pids.items()}
                    t_cpu0 = time.monotonic()
                stamp = send(i, msg)
                if observer.measuring:
                    observer.published.add(stamp)
            observer.cpu = {name: (cpu_seconds(pid) - cpu0[name]) / (time.monotonic() - t_cpu0)
                            for name, pid in pids.items()}
            frames = len(msgs) - warmup
            for name, pid in pids.items():
                now = run_queue_wait(pid)
                observer.wait[name] = {thread: (seconds - wait0[name].get(thread, 0.0)) * 1e3
                                       / frames for thread, seconds in now.items()}
            time.sleep(1.5)     # the last frames' commands and one more diagnostics period
            observer.measuring = False
            time.sleep(0.2)
        node.destroy_node()
        rclpy.try_shutdown()
        return observer, len(msgs), len(msgs) - warmup
    finally:
        if run._client is not None:
            run._client.close()
        run.stop()
        run.release_domain()
        if os.environ.get('BENCH_KEEP_LOGS'):
            print(f'logs: {run.log_dir}')


def print_profile(path: Path, name: str, top: int = 25) -> None:
    import pstats
    if not path.exists():
        print(f'no profile of {name} (did it end with SIGINT?)')
        return
    print(f'\n{name}: main thread, top {top} by own time')
    pstats.Stats(str(path)).sort_stats('tottime').print_stats(top)


def row(name: str, s: Samples, note: str = '') -> str:
    if not s.n:
        return f'| {name} | 0 | - | - | - | {note} |'
    return (f'| {name} | {s.n} | {s.p(50):.1f} | {s.p(99):.1f} | {s.max():.1f} | {note} |')


def cpu_wakeup_request(landmark_params: dict):
    """Return the landmark node's CPU wake-up request (its parameter); None: it asks none."""
    from rov_common.cpu_latency import CpuLatencyRequest
    from rov_teleop_perception.landmark_node import landmark_params as declared
    default = next(p.default for p in declared() if p.name == 'cpu_wakeup_latency')
    max_us = int(landmark_params.get('cpu_wakeup_latency', default))
    return CpuLatencyRequest(max_us) if max_us >= 0 else None


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--quick', action='store_true',
                        help='8 s measured after 3 s warm-up, no legacy reference')
    parser.add_argument('--seconds', type=float, default=20.0, help='measured time (s)')
    parser.add_argument('--warmup', type=float, default=5.0, help='warm-up time (s)')
    parser.add_argument('--fps', type=float, default=30.0)
    parser.add_argument('--transport', choices=('shm', 'default', 'jpeg'), default='shm')
    parser.add_argument('--legacy', action=argparse.BooleanOptionalAction, default=None,
                        help='also time the legacy MediaPipe solutions alone '
                             '(default: yes unless --quick)')
    parser.add_argument('--no-alone', action='store_true', help='skip the models alone')
    parser.add_argument('--stages', action=argparse.BooleanOptionalAction, default=False,
                        help='also subscribe to every stamped topic of the chain, for the '
                             'per-hop rows (default: only hand/landmarks and the bridge). '
                             'The observer then wakes on every message: on 2 cores that '
                             'added about 2 ms to the chain p99 (9.2-10.2 -> 11.3-12.4 ms)')
    parser.add_argument('--landmark-param', action='append', default=[], metavar='NAME=VALUE',
                        help='a landmark_node parameter (repeatable)')
    parser.add_argument('--composed', action='store_true',
                        help='all five nodes in one process (teleop_composed --landmarks)')
    parser.add_argument('--executor', choices=('events', 'single'), default=None,
                        help='executor of every node but the bridge (default: each '
                             "node's own, rov_common.spin)")
    parser.add_argument('--wakeup', choices=('both', 'off', 'held'), default='both',
                        help="the landmark node's CPU wake-up request: both phases, off "
                             '(cpu_wakeup_latency=-1, the goal: no root) first, then held '
                             '(0; needs root, else it reports "not held"); or only one')
    parser.add_argument('--rounds', type=int, default=1,
                        help='repeat the phases this many times, alternating, and give the '
                             "median ratio: a shared host's speed drifts within minutes, "
                             'and a ratio counts only between phases next to each other')
    parser.add_argument('--profile', action='append', default=[], metavar='NODE',
                        help='run this node (e.g. mavlink_bridge) under cProfile and print '
                             "its main thread's top functions (repeatable; slows it)")
    opts = parser.parse_args()
    if opts.quick:
        opts.seconds, opts.warmup = 8.0, 3.0
    if opts.legacy is None:
        opts.legacy = not opts.quick
    opts.landmark_params = {}
    for item in opts.landmark_param:
        name, _, value = item.partition('=')
        opts.landmark_params[name] = (int(value) if value.lstrip('-').isdigit() else
                                      {'true': True, 'false': False}.get(value, value))
    if opts.transport == 'shm':
        os.environ['FASTRTPS_DEFAULT_PROFILES_FILE'] = str(XML)
    else:
        os.environ.pop('FASTRTPS_DEFAULT_PROFILES_FILE', None)

    warmup = int(opts.warmup * opts.fps)
    count = warmup + int(opts.seconds * opts.fps)
    print(f'bench_chain {time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())}: {machine()}')
    print(f'{count} frames 640x480 at {opts.fps:.0f} fps ({opts.warmup:.0f} s warm-up, '
          f'{opts.seconds:.0f} s measured) per phase; transport {opts.transport}; '
          f'landmark_node {opts.landmark_params or "defaults"}; '
          f'{"composed in one process" if opts.composed else "one process per node"}; '
          f'executor {opts.executor or "per node (rov_common.spin)"}; CPU wake-up request: '
          f'{opts.wakeup}')
    frames_rgb = composite_frames(count)
    frames_bgr = [cv2.cvtColor(f, cv2.COLOR_RGB2BGR) for f in frames_rgb]
    settings = {'both': ('off', 'held'), 'off': ('off',), 'held': ('held',)}[opts.wakeup]
    results = []
    base_params = dict(opts.landmark_params)
    rounds = max(1, opts.rounds)
    for index, setting in enumerate(s for _ in range(rounds) for s in settings):
        params = dict(base_params)
        if setting == 'off':
            params['cpu_wakeup_latency'] = -1
        elif 'cpu_wakeup_latency' not in params or int(params['cpu_wakeup_latency']) < 0:
            params['cpu_wakeup_latency'] = 0
        print()
        turn = f'round {index // len(settings) + 1} of {rounds}, ' if rounds > 1 else ''
        print(f'=== phase: {turn}CPU wake-up request {setting} (landmark_node cpu_wakeup_latency='
              f'{params["cpu_wakeup_latency"]}); {load()} ===')
        code, summary = phase(opts, params, frames_rgb, frames_bgr, warmup)
        if code:
            return code
        results.append((setting, summary))
    print()
    print(f'=== summary (camera stamp -> ms, p50 / p99; goal: chain p99 <= 33 ms and <= 0.5 x '
          f'the legacy p99, every frame processed); {load()} ===')
    print('| CPU wake-up request | models alone (core) | legacy Hands + Face Mesh alone | '
          'chain: MAVLink on the socket | chain p99 / legacy p99 | landmark_node frames '
          'received / processed / dropped | degradation at the end |')
    print('| --- | --- | --- | --- | --- | --- | --- |')
    for setting, r in results:
        print(f'| {setting} | {r["alone"]} | {r["legacy"]} | {r["chain"]} | {r["ratio"]} | '
              f'{r["frames"]} | {r["degradation"]} |')
    for setting in settings:
        ratios = [float(r['ratio']) for s, r in results if s == setting and r['ratio'] != '-']
        if len(ratios) > 1:
            print(f'wake-up request {setting}: chain p99 / legacy p99 over {len(ratios)} rounds: '
                  f'median {statistics.median(ratios):.2f} (min {min(ratios):.2f}, max '
                  f'{max(ratios):.2f})')
    print(f'end: {load()}')
    return 0


def fmt(s: Samples) -> str:
    return f'{s.p(50):.1f} / {s.p(99):.1f}' if s.n else '-'


def phase(opts, landmark_params: dict, frames_rgb, frames_bgr, warmup: int
          ) -> tuple[int, dict[str, str]]:
    """Run the models alone (and the legacy solutions), then the chain; print the tables."""
    opts.landmark_params = landmark_params
    alone_result = {}
    if not opts.no_alone:
        # The models alone under the same CPU wake-up request as the landmark node will make
        # (its parameter), so that the ratio compares like with like.
        wakeup = cpu_wakeup_request(opts.landmark_params)
        with wakeup if wakeup is not None else contextlib.nullcontext():
            held = wakeup.status() if wakeup is not None else 'not asked'
            alone_result = alone(frames_rgb, opts.fps, warmup, opts.legacy)
        print(f'models alone done (CPU wake-up latency {held}); {load()}')
    observer, sent, measured = run_chain(opts, frames_bgr, warmup)
    print(f'chain done; {load()}')
    for name in opts.profile:
        print_profile(observer.out / f'{name}.prof', name)

    end_to_end, unmatched = observer.camera_sends()
    print()
    print('| camera stamp -> (ms) | n | p50 | p99 | max | |')
    print('| --- | --- | --- | --- | --- | --- |')
    if alone_result:
        wall, hands, face, found = alone_result['core']
        print(row('models alone: perception core, hands and face', wall,
                  f'hand in {found[0]}, face in {found[1]} of {wall.n}'))
        print(row('  of it hands', hands))
        print(row('  of it face', face))
        if 'legacy' in alone_result:
            print(row('MediaPipe legacy solutions alone (before)', alone_result['legacy'],
                      'Hands max 2 + Face Mesh in parallel, same frames, interleaved'))
    print(row('chain: hand/landmarks out', observer.milestone('hand/landmarks'),
              f'hand in {observer.hand_seen}'))
    if opts.stages:
        print(row('chain: head/pose out', observer.milestone('head/pose'),
                  f'face in {observer.face_seen}'))
        print(row('chain: hand/state out', observer.milestone('hand/state')))
        print(row('chain: cmd_vel out', observer.milestone('cmd_vel')))
        print(row('chain: cmd_gripper out', observer.milestone('cmd_gripper')))
    print(row('chain: MAVLink on the socket (goal p99 <= 33)', end_to_end,
              'bridge command_latency (velocity, tilt, gripper) of the measured frames'))
    for kind in ('velocity', 'tilt', 'gripper'):
        print(row(f'  of it {kind}', observer.camera_sends(kind)[0]))
    print(row('  every bridge sample', observer.send,
              f'{unmatched} stamped by the mapping node itself (stale input)'))
    print()
    print('| stage | n | p50 (ms) | p99 (ms) | |')
    print('| --- | --- | --- | --- | --- |')
    stages = diag_stages(observer.diags)
    for stage, meaning in STAGE_ROWS:
        if stage in stages:
            n, p50, p99 = stages[stage]
            print(f'| {stage} | {n} | {p50:.1f} | {p99:.1f} | {meaning} (landmark_node '
                  f'/diagnostics: median window p50, worst 1 s window p99) |')
    for name, a, b, meaning in (
            ('classify', 'hand/landmarks', 'hand/state', 'gesture node'),
            ('map (hand)', 'hand/state', 'cmd_gripper', 'mapping node'),
            ('map (head)', 'head/pose', 'cmd_vel', 'mapping node')):
        s = observer.between(a, b)
        if s.n:
            print(f'| {name} | {s.n} | {s.p(50):.1f} | {s.p(99):.1f} | {meaning}: arrival '
                  f'of {b} - arrival of {a}, per frame |')
    cmd = observer.milestone('cmd_vel')
    if cmd.n and end_to_end.n:
        print(f'| send | - | {end_to_end.p(50) - cmd.p(50):.1f} | - | bridge: socket p50 - '
              f'cmd_vel p50 |')
    print_slowest(observer)
    print()
    received = counter_delta(observer.diags, 'frames_received')
    processed = counter_delta(observer.diags, 'frames_processed')
    dropped = counter_delta(observer.diags, 'frames_dropped')
    print(f'frames: {sent} published ({measured} measured); landmark_node while measuring: '
          f'received {received}, processed {processed}, dropped {dropped} (newest-frame '
          f'drops); hand/landmarks for {len(observer.first["hand/landmarks"])} measured '
          f'frames; CPU wake-up latency '
          f'{observer.diags[-1].get("cpu_wakeup_latency", "?") if observer.diags else "?"}')
    if observer.cpu:
        print('CPU while measuring (share of one core): ' + ', '.join(
            f'{name} {share:.0%}' for name, share in observer.cpu.items())
            + f'; sum {sum(observer.cpu.values()):.0%} of one core '
            f'({sum(observer.cpu.values()) / (os.cpu_count() or 1):.0%} of the '
            f'{os.cpu_count()} cores)')
    if observer.wait:
        print('waiting for a core while measuring (run queue, ms per frame, all threads): '
              + ', '.join(f'{name} {sum(w.values()):.1f}' for name, w in observer.wait.items()))
        for name in ('landmark_node', 'mavlink_bridge', 'mapping_node', 'gesture_node'):
            threads = sorted(observer.wait.get(name, {}).items(), key=lambda kv: -kv[1])
            if threads:
                print(f'  {name}: ' + ', '.join(f'{t} {ms:.2f}' for t, ms in threads[:5]))
    if alone_result and end_to_end.n:
        wall = alone_result['core'][0]
        print(f'chain / models alone: p50 {end_to_end.p(50) / wall.p(50):.2f}x, p99 '
              f'{end_to_end.p(99) / wall.p(99):.2f}x; overhead beyond the models: p50 '
              f'{end_to_end.p(50) - wall.p(50):+.1f} ms, p99 {end_to_end.p(99) - wall.p(99):+.1f}'
              f' ms (goal <= 3 ms)')
    summary = {'alone': '-', 'legacy': '-', 'chain': fmt(end_to_end), 'ratio': '-',
               'frames': f'{received} / {processed} / {dropped}',
               'degradation': (observer.diags[-1].get('degradation', '?')
                               if observer.diags else '?')}
    if alone_result:
        summary['alone'] = fmt(alone_result['core'][0])
        if 'legacy' in alone_result:
            legacy = alone_result['legacy']
            summary['legacy'] = fmt(legacy)
            if end_to_end.n and legacy.n:
                summary['ratio'] = f'{end_to_end.p(99) / legacy.p(99):.2f}'
    if not end_to_end.n:
        print('no latency samples: the bridge sent nothing caused by a frame', file=sys.stderr)
        return 1, summary
    return 0, summary


if __name__ == '__main__':
    sys.exit(main())
