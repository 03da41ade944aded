# SPDX-License-Identifier: Apache-2.0
"""Perception figures: model latency at 640x480, classifier time, the node fed at 30 fps.

Run: . tools/env.sh && python benchmarks/bench_perception.py [--quick] [--frames N]
Frames are 640x480 composites of real pictures: the hand video
(../shared/data/hand_videos, when present) beside matplotlib's Grace Hopper portrait,
so that both models have something real to find. Each case is timed on the same frames:
the perception core as the landmark node runs it (HandTracker + Face Mesh) and MediaPipe's
legacy solutions as it ran them before. Prints figures and the load average; asserts
nothing. The whole chain is bench_chain.py.
"""
import argparse
import os
from pathlib import Path
import subprocess
import sys
import time

import cv2
import numpy as np

REPO = Path(__file__).resolve().parent.parent
VIDEO = REPO.parent / 'shared' / 'data' / 'hand_videos' / 'coderenko007_hand.mp4'


def composite_frames(count: int) -> list[np.ndarray]:
    """640x480 RGB frames: the portrait on the left, a hand video frame on the right."""
    from matplotlib import cbook
    portrait = cv2.imread(str(cbook.get_sample_data('grace_hopper.jpg', asfileobj=False)))
    portrait = cv2.cvtColor(portrait, cv2.COLOR_BGR2RGB)
    portrait = cv2.resize(portrait, (368, 432))
    hands: list[np.ndarray] = []
    if VIDEO.is_file():
        cap = cv2.VideoCapture(str(VIDEO))
        while len(hands) < count:
            ok, bgr = cap.read()
            if not ok:
                cap.set(cv2.CAP_PROP_POS_FRAMES, 0)
                continue
            hands.append(cv2.resize(cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB), (272, 480)))
        cap.release()
    frames = []
    for i in range(count):
        canvas = np.full((480, 640, 3), 90, np.uint8)
        canvas[24:456, :368] = portrait
        if hands:
            canvas[:, 368:] = hands[i]
        frames.append(canvas)
    return frames


def load() -> str:
    one, five, _ = os.getloadavg()
    return f'load average {one:.2f} (5 min {five:.2f})'


def machine() -> str:
    """Name the machine: CPU model, cores, frequency, vector extensions, hypervisor, load.

    From /proc/cpuinfo (what lscpu reads): the figures of a benchmark only mean something
    beside the machine they were taken on.
    """
    info: dict[str, str] = {}
    try:
        for line in Path('/proc/cpuinfo').read_text().splitlines():
            key, _, value = line.partition(':')
            info.setdefault(key.strip(), value.strip())
    except OSError:
        return f'{os.cpu_count()} CPUs (no /proc/cpuinfo); {load()}'
    flags = set(info.get('flags', '').split())
    vectors = [name for name in ('sse4_2', 'avx', 'avx2', 'fma', 'avx512f', 'avx512_vnni',
                                 'avx_vnni', 'avx512_bf16', 'amx_tile') if name in flags]
    mhz = info.get('cpu MHz', '?')
    try:
        mhz = f'{float(mhz) / 1000:.2f} GHz'
    except ValueError:
        pass
    virtual = 'virtual machine' if 'hypervisor' in flags else 'bare metal'
    # A hypervisor may name every EPYC alike; family and model tell them apart (25/1 is
    # Zen 3, 26 Zen 5).
    family = (f' (family {info["cpu family"]} model {info.get("model", "?")})'
              if 'cpu family' in info else '')
    return (f'{info.get("model name", "unknown CPU")}{family}, {os.cpu_count()} CPUs at {mhz}, '
            f'{" ".join(vectors) or "no AVX"}, {virtual}; {load()}')


def cpu_seconds(pid: int) -> float:
    """User + system CPU time of a process and its threads so far (s)."""
    try:
        fields = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()
    except OSError:
        return float('nan')
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


class Samples:
    """Latency samples in ms, with numpy percentiles."""

    def __init__(self, values: list[float] | None = None) -> None:
        self.values = list(values or [])

    def add(self, value: float) -> None:
        self.values.append(value)

    @property
    def n(self) -> int:
        return len(self.values)

    def p(self, q: float) -> float:
        return float(np.percentile(self.values, q)) if self.values else float('nan')

    def max(self) -> float:
        return max(self.values) if self.values else float('nan')


def percentiles(ms: list[float]) -> str:
    a = np.asarray(ms)
    return (f'p50 {np.percentile(a, 50):6.1f} ms  p99 {np.percentile(a, 99):6.1f} ms  '
            f'mean {a.mean():6.1f} ms  (n={a.size})')


def bench_models(frames: list[np.ndarray], quick: bool) -> None:
    from rov_teleop_perception.hands import Perceiver, PerceptionConfig
    print(f'== per-frame latency, 640x480, video (tracking) mode, back to back; {load()} ==')
    cases = [('both (defaults)', dict()),
             ('hands (defaults)', dict(enable_face=False)),
             ('face mesh', dict(enable_hands=False)),
             ('both, complexity 0', dict(model_complexity=0)),
             ('both, max 1 hand', dict(max_num_hands=1)),
             ('both, search every frame', dict(hand_search_interval=1)),
             ('both, face every 2nd frame', dict(face_interval=2)),
             ('both, face every 3rd frame', dict(face_interval=3))]
    for name, kwargs in cases[:3] + cases[-1:] if quick else cases:
        with Perceiver(PerceptionConfig(**kwargs)) as perceiver:
            for frame in frames[:5]:       # warm-up: graph start and first detection
                perceiver.process(frame)
            ms, hands_found, faces_found = [], 0, 0
            for frame in frames:
                t0 = time.perf_counter()
                result = perceiver.process(frame)
                ms.append((time.perf_counter() - t0) * 1e3)
                hands_found += result.hand is not None
                faces_found += result.head is not None
        print(f'{name:26s} {percentiles(ms)}  hand in {hands_found}, face in {faces_found}')
    bench_legacy(frames, quick)


def bench_legacy(frames: list[np.ndarray], quick: bool) -> None:
    """MediaPipe's legacy solutions on the same frames, as landmark_node ran them before."""
    from concurrent.futures import ThreadPoolExecutor

    import mediapipe as mp
    cases = [('legacy both (old defaults)', 2, True), ('legacy hands, max 2', 2, False),
             ('legacy both, max 1 hand', 1, True)]
    for name, max_hands, with_face in cases[:1] if quick else cases:
        with mp.solutions.hands.Hands(max_num_hands=max_hands) as hands, \
                mp.solutions.face_mesh.FaceMesh(max_num_faces=1) as face, \
                ThreadPoolExecutor(1) as pool:
            ms, hands_found = [], 0
            for i, frame in enumerate(frames[:5] + frames):
                t0 = time.perf_counter()
                image = np.ascontiguousarray(frame[:, ::-1])
                job = pool.submit(face.process, image) if with_face else None
                result = hands.process(image)
                if job is not None:
                    job.result()
                if i >= 5:
                    ms.append((time.perf_counter() - t0) * 1e3)
                    hands_found += bool(result.multi_hand_landmarks)
        print(f'{name:26s} {percentiles(ms)}  hand in {hands_found}')


def bench_agreement(frames: list[np.ndarray]) -> None:
    """How far HandTracker's landmarks are from the legacy Hands graph's, frame by frame."""
    import mediapipe as mp
    from rov_teleop_perception.hand_tracker import HandTracker
    diffs, counts = [], {'legacy': [], 'tracker': []}
    times = {'legacy': [], 'tracker': []}
    tracker = HandTracker(max_num_hands=2)
    with mp.solutions.hands.Hands(max_num_hands=2) as legacy:
        for frame in frames:
            image = cv2.flip(frame, 1)
            t0 = time.perf_counter()
            old = legacy.process(image).multi_hand_landmarks or []
            t1 = time.perf_counter()
            new = tracker.process(image)
            t2 = time.perf_counter()
            times['legacy'].append((t1 - t0) * 1e3)
            times['tracker'].append((t2 - t1) * 1e3)
            counts['legacy'].append(len(old))
            counts['tracker'].append(len(new))
            if old and new:
                size = np.array([image.shape[1], image.shape[0]])
                a = np.array([(p.x, p.y) for p in old[0].landmark]) * size
                b = new[0].points[:, :2] * size
                diffs.append(float(np.abs(a - b).max()))
    tracker.close()
    d = np.asarray(diffs)
    print(f'== HandTracker vs legacy Hands (max 2 hands), {len(frames)} frames, each frame '
          f'through both; {load()} ==')
    for name in ('legacy', 'tracker'):
        print(f'{name + " hands":26s} {percentiles(times[name][5:])}')
    print(f'hands per frame: legacy {np.bincount(counts["legacy"]).tolist()}, tracker '
          f'{np.bincount(counts["tracker"]).tolist()} (index = number of hands); first hand\'s '
          f'largest landmark difference p50 {np.percentile(d, 50):.2f} px, p99 '
          f'{np.percentile(d, 99):.2f} px; identical (< 0.01 px) in {int((d < 0.01).sum())} '
          f'of {d.size} frames')


def bench_classifier() -> None:
    from rov_teleop_perception.gesture_model import GestureClassifier
    from rov_teleop_perception.preprocess import preprocess_landmarks
    clf = GestureClassifier.load()
    rng = np.random.default_rng(0)
    pixels = rng.uniform(100, 400, (21, 2))
    features = preprocess_landmarks(pixels)
    print('== gesture classifier, one sample per call ==')
    for name, fn in (('predict_proba_open (preprocess + MLP)',
                      lambda: clf.predict_proba_open(pixels)),
                     ('p_open_features (MLP only)', lambda: clf.p_open_features(features))):
        n = 20000
        for _ in range(500):
            fn()
        best = []
        for _ in range(5):
            t0 = time.perf_counter()
            for _ in range(n):
                fn()
            best.append((time.perf_counter() - t0) / n * 1e6)
        print(f'{name:40s} {min(best):6.2f} us/sample (best of 5 x {n})')


def bench_drops(frames: list[np.ndarray], seconds: float, rate: float) -> None:
    from ament_index_python.packages import get_package_prefix
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import PoseArray
    import rclpy
    from rclpy.qos import qos_profile_sensor_data
    from rov_teleop_perception.images import rgb_to_image_msg
    from sensor_msgs.msg import Image
    exe = Path(get_package_prefix('rov_teleop_perception')) / 'lib' / \
        'rov_teleop_perception' / 'landmark_node'
    print(f'== landmark_node (own process) fed {rate:.0f} fps 640x480 bgr8 for {seconds:.0f} s, '
          f'Fast DDS profile {os.environ.get("FASTRTPS_DEFAULT_PROFILES_FILE", "default")}; '
          f'{load()} ==')
    env = dict(os.environ)
    proc = subprocess.Popen([str(exe), '--ros-args', '-p', 'diagnostics_period:=0.5'],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env)
    rclpy.init()
    node = rclpy.create_node('bench_perception_feeder')
    pub = node.create_publisher(Image, 'image_raw', qos_profile_sensor_data)
    sent: dict[tuple[int, int], float] = {}
    latencies: list[float] = []
    diags: list[dict[str, str]] = []

    def on_hand(msg: PoseArray) -> None:
        key = (msg.header.stamp.sec, msg.header.stamp.nanosec)
        if key in sent:
            latencies.append((time.monotonic() - sent[key]) * 1e3)

    def on_diag(msg: DiagnosticArray) -> None:
        for st in msg.status:
            if st.name.startswith('landmark_node'):
                diags.append({kv.key: kv.value for kv in st.values})

    node.create_subscription(PoseArray, 'hand/landmarks', on_hand, qos_profile_sensor_data)
    node.create_subscription(DiagnosticArray, '/diagnostics', on_diag, 10)
    msgs = [rgb_to_image_msg(f, encoding='bgr8') for f in frames]
    try:
        deadline = time.monotonic() + 30.0
        while time.monotonic() < deadline and (pub.get_subscription_count() == 0 or not diags):
            rclpy.spin_once(node, timeout_sec=0.05)
        if not diags:
            print('landmark_node did not come up')
            return
        # The node loads its models before it answers: wait for its first answer.
        while time.monotonic() < deadline + 60.0 and not latencies:
            msg = msgs[0]
            msg.header.stamp = node.get_clock().now().to_msg()
            sent[(msg.header.stamp.sec, msg.header.stamp.nanosec)] = time.monotonic()
            pub.publish(msg)
            end = time.monotonic() + 0.2
            while time.monotonic() < end:
                rclpy.spin_once(node, timeout_sec=0.05)
        latencies.clear()
        end = time.monotonic() + 1.5
        while time.monotonic() < end:      # one more diagnostics period as the base
            rclpy.spin_once(node, timeout_sec=0.05)
        base = dict(diags[-1])
        period = 1.0 / rate
        start = time.monotonic()
        next_t = start
        i = 0
        while time.monotonic() - start < seconds:
            now = time.monotonic()
            if now >= next_t:
                msg = msgs[i % len(msgs)]
                msg.header.stamp = node.get_clock().now().to_msg()
                sent[(msg.header.stamp.sec, msg.header.stamp.nanosec)] = now
                pub.publish(msg)
                i += 1
                next_t += period
            rclpy.spin_once(node, timeout_sec=max(0.0, min(0.002, next_t - time.monotonic())))
        end = time.monotonic() + 3.0
        while time.monotonic() < end:
            rclpy.spin_once(node, timeout_sec=0.05)
        last = diags[-1]

        def delta(key: str) -> int:
            return int(last[key]) - int(base[key])
        sent_rate = i / seconds
        print(f'sent {i} frames ({sent_rate:.1f} fps); node received {delta("frames_received")}, '
              f'processed {delta("frames_processed")} '
              f'({delta("frames_processed") / seconds:.1f} fps), '
              f'dropped {delta("frames_dropped")} (old frames overwritten)')
        if latencies:
            print(f'image stamp -> hand/landmarks latency: {percentiles(latencies)}')
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
        proc.terminate()
        try:
            proc.wait(10)
        except subprocess.TimeoutExpired:
            proc.kill()


def bench_niceness(frames: list[np.ndarray], rate: float, rounds: int) -> None:
    """Time the same frames at the camera rate, blocks of 30 through two perceivers in turn.

    The perceivers differ only in hand_search_niceness (0 and the default); blocks
    alternate so that both see the same load, and each block's first 3 frames are left
    out (the other perceiver's search may still be running then).
    """
    from dataclasses import fields as dc_fields

    from rov_teleop_perception.hands import Perceiver, PerceptionConfig
    default = next(f.default for f in dc_fields(PerceptionConfig)
                   if f.name == 'hand_search_niceness')
    arms = {n: Perceiver(PerceptionConfig(hand_search_niceness=n)) for n in (0, default)}
    print(f'== hand_search_niceness 0 vs {default}: blocks of 30 frames at {rate:.0f} fps, '
          f'{rounds} rounds; {load()} ==')
    ms: dict[int, list[float]] = {n: [] for n in arms}
    try:
        for perceiver in arms.values():
            for frame in frames[:5]:
                perceiver.process(frame)
        start, i = time.monotonic(), 0
        for r in range(rounds):
            for n in (arms if r % 2 == 0 else reversed(list(arms))):
                for k in range(30):
                    delay = start + i / rate - time.monotonic()
                    if delay > 0.0:
                        time.sleep(delay)
                    t0 = time.perf_counter()
                    arms[n].process(frames[i % len(frames)])
                    if k >= 3:
                        ms[n].append((time.perf_counter() - t0) * 1e3)
                    i += 1
    finally:
        for perceiver in arms.values():
            perceiver.close()
    for n, values in ms.items():
        print(f'hand_search_niceness {n:2d}: {percentiles(values)}')
    print(f'end of comparison: {load()}')


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--frames', type=int, default=200, help='frames per latency case')
    parser.add_argument('--seconds', type=float, default=5.0, help='duration of the feed')
    parser.add_argument('--rate', type=float, default=30.0, help='feed rate (fps)')
    parser.add_argument('--quick', action='store_true', help='fewer cases and frames')
    parser.add_argument('--transport', choices=('shm', 'default'), default='shm',
                        help='Fast DDS profile of the feed: config/fastdds_large_images.xml '
                             'or the defaults')
    parser.add_argument('--niceness', type=int, default=0, metavar='ROUNDS',
                        help='only compare hand_search_niceness 0 with the default, '
                             'ROUNDS alternating pairs of 30-frame blocks')
    opts = parser.parse_args()
    if opts.niceness:
        print(f'bench_perception {time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())}: '
              f'{machine()}')
        bench_niceness(composite_frames(300), opts.rate, opts.niceness)
        return 0
    if opts.quick:
        opts.frames = min(opts.frames, 100)
    if opts.transport == 'shm':
        os.environ['FASTRTPS_DEFAULT_PROFILES_FILE'] = str(
            REPO / 'src' / 'rov_teleop_perception' / 'config' / 'fastdds_large_images.xml')
    else:
        os.environ.pop('FASTRTPS_DEFAULT_PROFILES_FILE', None)
    print(f'bench_perception {time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())}: '
          f'{machine()}'
          + ('' if VIDEO.is_file() else '; hand video absent: portrait-only frames'))
    frames = composite_frames(opts.frames)
    bench_models(frames, opts.quick)
    if not opts.quick:
        bench_agreement(frames)
    bench_classifier()
    bench_drops(frames, opts.seconds, opts.rate)
    print(f'end: {load()}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
