# SPDX-License-Identifier: Apache-2.0
"""Gesture classifier time per sample, with its preprocessing (goal: under 15 us).

Run: . tools/env.sh && python benchmarks/bench_gesture.py [--csv PATH] [--model M ...]
Prints, for each model (default: both shipped ones, ``paper`` and ``distances``; a name or
an .npz path), the median over repeats of the time per sample for the numpy pass (what
gesture_node runs, the distances model's feature computation included), the torch
reference, and the whole per-frame work of the node.

``--startup [N]``: start the real gesture_node executable N times (3) and print, per run,
the time from process start to its 'loaded' log line and to its first hand/state message
(answering an empty hand/landmarks), and its resident memory (VmRSS, VmHWM from
/proc/<pid>/status) once it answered. ``--compare-source DIR`` also starts, interleaved
with those runs, the gesture_node of another checkout's package source (DIR holds the
``rov_teleop_perception`` package, e.g. one taken with ``git archive``), so that two
versions are timed under the same load.
"""
import argparse
import os
from pathlib import Path
import subprocess
import sys
import tempfile
import time
import timeit

import numpy as np

DEFAULT_CSV = (Path(__file__).resolve().parents[2] / 'shared' / 'data' / 'keypoints'
               / 'kazuhito00_open_close.csv')


def per_sample_us(func, samples: int, number: int, repeat: int = 7) -> float:
    """Median over repeats of the time of one call divided by the samples it handles."""
    times = timeit.repeat(func, number=number, repeat=repeat)
    return float(np.median(times)) / number / samples * 1e6


def proc_memory_kb(pid: int) -> dict[str, int]:
    """VmRSS and VmHWM (kB) of a running process, from /proc/<pid>/status."""
    out = {}
    with open(f'/proc/{pid}/status', encoding='ascii') as status:
        for line in status:
            key, _, value = line.partition(':')
            if key in ('VmRSS', 'VmHWM'):
                out[key] = int(value.split()[0])
    return out


def startup_once(timeout: float = 60.0, source: Path | None = None) -> dict[str, float]:
    """Start gesture_node, time 'loaded' and the first hand/state; read its memory."""
    from geometry_msgs.msg import PoseArray
    import rclpy
    from rclpy.qos import qos_profile_sensor_data
    from rov_common.processes import executable
    from sensor_msgs.msg import JointState

    node = rclpy.create_node('bench_gesture_startup')
    states: list[JointState] = []
    node.create_subscription(JointState, 'hand/state', states.append, 10)
    pub = node.create_publisher(PoseArray, 'hand/landmarks', qos_profile_sensor_data)
    with tempfile.TemporaryFile() as log:
        started = time.monotonic()
        argv = [executable('rov_teleop_perception', 'gesture_node')]
        env = dict(os.environ)
        if source is not None:
            argv = [sys.executable, '-m', 'rov_teleop_perception.gesture_node']
            env['PYTHONPATH'] = f'{source}{os.pathsep}{env.get("PYTHONPATH", "")}'
        proc = subprocess.Popen(argv, stdout=log, stderr=subprocess.STDOUT, env=env)
        loaded = first = None
        memory: dict[str, int] = {}
        try:
            while time.monotonic() - started < timeout and first is None:
                rclpy.spin_once(node, timeout_sec=0.005)
                if loaded is None:
                    log.seek(0)
                    if b'loaded' in log.read():
                        loaded = time.monotonic() - started
                pub.publish(PoseArray())
                if states:
                    first = time.monotonic() - started
                    memory = proc_memory_kb(proc.pid)
                if proc.poll() is not None:
                    break
        finally:
            proc.send_signal(2)
            proc.wait(10)
            node.destroy_node()
    if first is None:
        raise RuntimeError('gesture_node did not answer')
    return {'loaded_s': loaded or float('nan'), 'first_state_s': first,
            'rss_mb': memory.get('VmRSS', 0) / 1024, 'hwm_mb': memory.get('VmHWM', 0) / 1024}


def startup(runs: int, compare: Path | None = None) -> None:
    import rclpy
    rclpy.init()
    versions = {'installed': None, **({f'source {compare}': compare} if compare else {})}
    results: dict[str, list[dict[str, float]]] = {name: [] for name in versions}
    try:
        for _ in range(runs):
            for name, source in versions.items():
                results[name].append(startup_once(source=source))
    finally:
        rclpy.try_shutdown()
    print(f'gesture_node start-up, {runs} runs each (process start -> event; memory once it '
          f'answered); load average {" ".join(f"{v:.2f}" for v in os.getloadavg())}')
    for name, rows in results.items():
        print(f'  {name}')
        print(f'  {"run":<5}{"loaded s":>10}{"first state s":>15}{"VmRSS MB":>10}'
              f'{"VmHWM MB":>10}')
        for i, r in enumerate(rows, 1):
            print(f'  {i:<5}{r["loaded_s"]:>10.2f}{r["first_state_s"]:>15.2f}'
                  f'{r["rss_mb"]:>10.1f}{r["hwm_mb"]:>10.1f}')
        med = {k: float(np.median([r[k] for r in rows])) for k in rows[0]}
        print(f'  {"med":<5}{med["loaded_s"]:>10.2f}{med["first_state_s"]:>15.2f}'
              f'{med["rss_mb"]:>10.1f}{med["hwm_mb"]:>10.1f}')


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--csv', type=Path, default=DEFAULT_CSV,
                        help='keypoint CSV for real inputs (random inputs when absent)')
    parser.add_argument('--model', nargs='+', default=['paper', 'distances'],
                        help='shipped model names or .npz files (paper distances)')
    parser.add_argument('--startup', type=int, nargs='?', const=3, default=0, metavar='N',
                        help='measure the gesture_node start-up N times (3) instead')
    parser.add_argument('--compare-source', type=Path, default=None, metavar='DIR',
                        help='with --startup: also time the gesture_node of this package '
                             'source folder, interleaved')
    args = parser.parse_args()
    if args.startup:
        startup(args.startup, args.compare_source)
        return
    from rov_teleop_perception.datasets import read_keypoint_csv
    from rov_teleop_perception.gesture_model import GestureClassifier
    import torch
    torch.set_num_threads(1)
    if args.csv.is_file():
        features, _ = read_keypoint_csv(args.csv)
        source = str(args.csv)
    else:
        features = np.random.default_rng(0).uniform(-1, 1, (3094, 42))
        source = 'random inputs (CSV absent)'
    print(f'inputs: {source}; torch {torch.__version__}, 1 thread; median of 7 repeats, '
          f'per sample')
    for name in args.model:
        bench_model(GestureClassifier.load(name), features)


def bench_model(clf, features: np.ndarray) -> None:
    from rov_gesture_training.gesture_torch import to_module
    from rov_teleop_perception.datasets import integer_scales, row_to_pixels
    from rov_teleop_perception.features import featurise
    from rov_teleop_perception.openness import hand_openness
    from rov_teleop_perception.preprocess import preprocess_landmarks
    import torch
    one = features[0]
    row = features[:1]
    batch = features[:1024]
    pixels = row_to_pixels(one, scale=int(integer_scales(one)[0]) or 200) + 0.5
    from rov_teleop_perception.landmarks_cdr import pose_array_bytes
    landmarks_bytes = pose_array_bytes(1, 2, 'camera', np.column_stack(
        [pixels, np.zeros(len(pixels))]))
    model = to_module(clf)
    tensor_one = torch.as_tensor(featurise(clf.features, row), dtype=torch.float32)
    tensor_batch = torch.as_tensor(featurise(clf.features, batch), dtype=torch.float32)

    def torch_raw(x: torch.Tensor):
        with torch.no_grad():
            return torch.softmax(model(x), dim=1)

    print(f'gesture classifier {clf.path.name if clf.path else "?"} ({clf.features}) '
          f'{clf.layer_sizes}, {clf.parameters:,} parameters; load average '
          f'{" ".join(f"{v:.2f}" for v in os.getloadavg())}')
    rows = [
        ('numpy, single sample  p_open_features(42,)', per_sample_us(
            lambda: clf.p_open_features(one), 1, 20000)),
        ('numpy, single sample  predict_proba(1, 42)', per_sample_us(
            lambda: clf.predict_proba(row), 1, 10000)),
        ('numpy, batch of 1024  predict_proba', per_sample_us(
            lambda: clf.predict_proba(batch), len(batch), 200)),
        ('torch, single sample  no_grad forward', per_sample_us(
            lambda: torch_raw(tensor_one), 1, 3000)),
        ('torch, batch of 1024  no_grad forward', per_sample_us(
            lambda: torch_raw(tensor_batch), len(batch), 200)),
        ('preprocess_landmarks (21, 2) px', per_sample_us(
            lambda: preprocess_landmarks(pixels), 1, 10000)),
        ('hand_openness (21, 2) px', per_sample_us(
            lambda: hand_openness(pixels), 1, 10000)),
        ('classifier with preprocessing: predict_proba_open (21, 2) px', per_sample_us(
            lambda: clf.predict_proba_open(pixels), 1, 10000)),
        ('node per frame: predict_proba_open + openness', per_sample_us(
            lambda: (clf.predict_proba_open(pixels), hand_openness(pixels)), 1, 5000)),
        ('node: hand/landmarks bytes -> pixels, rclpy PoseArray', per_sample_us(
            lambda: rclpy_pixels(landmarks_bytes), 1, 2000)),
        ('node: hand/landmarks bytes -> pixels, raw (landmarks_cdr)', per_sample_us(
            lambda: raw_pixels(landmarks_bytes), 1, 5000)),
    ]
    for name, us in rows:
        print(f'  {name:<60} {us:8.2f} us')
    goal = rows[-4][1]
    print(f'goal: the classifier with its preprocessing under 15 us per sample -> '
          f'{"met" if goal < 15.0 else "NOT met"} ({goal:.2f} us, median of 7 repeats; load '
          f'{" ".join(f"{v:.2f}" for v in os.getloadavg())})')


def rclpy_pixels(data: bytes) -> np.ndarray:
    """Read them as gesture_node did before: an rclpy PoseArray, 21 poses read in Python."""
    from geometry_msgs.msg import PoseArray
    from rclpy.serialization import deserialize_message
    msg = deserialize_message(data, PoseArray)
    return np.array([(p.position.x, p.position.y) for p in msg.poses])


def raw_pixels(data: bytes) -> np.ndarray:
    """Read them as gesture_node does: the raw bytes, by landmarks_cdr."""
    from rov_teleop_perception.landmarks_cdr import parse_pose_array
    _, poses = parse_pose_array(data)
    return np.ascontiguousarray(poses[:, :2])


if __name__ == '__main__':
    main()
