"""Benchmark: end-to-end latency from a camera frame's stamp to the MAVLink message it caused.

Run: . tools/env.sh && python benchmarks/bench_chain.py [--seconds 20] [--fps 30]

The whole chain runs as real processes with the models loaded: rov_sim (the vehicle),
the bridge, the mapping node, the gesture node and the landmark node (MediaPipe hands and
face mesh). This process plays the camera: it publishes frames that hold a real face (the portrait
shipped with matplotlib) beside the real hand video of ../shared/data, as
sensor_msgs/Image stamped with the clock at publication, and a gamepad holding the
dead-man button. Face and hand must both be seen: a command whose input is lost is
stamped by the mapping node with its own clock, and would measure nothing. The bridge measures,
for every MAVLink command it writes to the socket, (send time) - (stamp of the command
that caused it); the mapping node stamps each command with its newest contributing input,
so the figures are camera stamp to socket.

The gamepad is left unstamped (stamp 0, as many joystick drivers publish it): the
mapping node judges freshness by arrival time, so the Joy still holds the dead-man
button, but an unstamped input never stamps a command, so every sample measured is a
camera frame's latency.

--landmark-param name=value (repeatable) sets landmark_node parameters, e.g. the faster
configuration `--landmark-param max_num_hands=1 --landmark-param model_complexity=0`.
--composed runs the five nodes in one process (teleop_composed --landmarks) instead.
"""
import argparse
import os
from pathlib import Path
import statistics
import sys
import tempfile
import threading
import time

REPO = Path(__file__).resolve().parents[1]
VIDEO = REPO.parent / 'shared' / 'data' / 'hand_videos' / 'coderenko007_hand.mp4'


def operator_frames(width: int, height: int):
    """Yield BGR frames with a face and a hand, as an operator in front of the camera.

    The hand is the real video in ../shared/data (looped); the face is the portrait that
    ships with matplotlib (a real photograph). Without the video the hand side is blank.
    """
    import cv2
    from matplotlib import cbook
    import numpy as np
    face = cv2.imread(str(cbook.get_sample_data('grace_hopper.jpg', asfileobj=False)))
    face_w = width // 2
    face = cv2.resize(face, (face_w, height))
    cap = cv2.VideoCapture(str(VIDEO)) if VIDEO.is_file() else None
    if cap is None:
        print('note: real hand video absent, frames hold a face only')
    blank = np.full((height, width - face_w, 3), 90, np.uint8)
    while True:
        hand = blank
        if cap is not None:
            ok, frame = cap.read()
            if not ok:
                cap.set(cv2.CAP_PROP_POS_FRAMES, 0)
                continue
            hand = cv2.resize(frame, (width - face_w, height))
        yield np.ascontiguousarray(np.hstack([hand, face]))


def percentile(values: list[float], q: float) -> float:
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, int(round(q * (len(ordered) - 1))))]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--seconds', type=float, default=20.0)
    parser.add_argument('--fps', type=float, default=30.0)
    parser.add_argument('--width', type=int, default=640)
    parser.add_argument('--height', type=int, default=480)
    parser.add_argument('--landmark-param', action='append', default=[], metavar='NAME=VALUE',
                        help='a landmark_node parameter (repeatable)')
    parser.add_argument('--composed', action='store_true',
                        help='all five nodes in one process on one executor')
    opts = parser.parse_args()
    landmark_params = {}
    for item in opts.landmark_param:
        name, _, value = item.partition('=')
        landmark_params[name] = int(value) if value.lstrip('-').isdigit() else value

    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import qos_profile_sensor_data
    from rov_teleop_bringup.chain import (
        BRIDGE,
        ChainConfig,
        ChainRun,
        executable,
        EXECUTABLES,
        free_port,
        Process,
        SIM,
    )
    from sensor_msgs.msg import Image, Joy
    from std_msgs.msg import Float64

    out = Path(tempfile.mkdtemp(prefix='bench_chain_'))
    run = ChainRun(ChainConfig(session=out, out_dir=out, video='topic'))
    run.log_dir.mkdir(parents=True, exist_ok=True)
    params = run.node_params(free_port())
    params['landmark_node'] = landmark_params
    ros = ['--ros-args', '--params-file', str(run.write_params(params))]
    if opts.composed:
        run.processes.append(Process(
            'teleop_composed',
            [executable('rov_teleop_bringup', 'teleop_composed'), '--landmarks', *ros],
            run.log_dir / 'teleop_composed.log'))
    for node in [] if opts.composed else [SIM, BRIDGE, 'mapping_node', 'gesture_node',
                                          'landmark_node']:
        package, exe, _ = EXECUTABLES[node]
        run.processes.append(Process(node, [executable(package, exe), *ros],
                                     run.log_dir / f'{node}.log'))
    try:
        run.prepare_vehicle()
        rclpy.init()
        node = rclpy.create_node('bench_chain_camera')
        image_pub = node.create_publisher(Image, 'image_raw', qos_profile_sensor_data)
        joy_pub = node.create_publisher(Joy, 'joy', qos_profile_sensor_data)
        latencies: list[float] = []
        # Velocity (head yaw), tilt (head pitch) and gripper (hand) commands carry the
        # frame's stamp; depth setpoints follow depth telemetry and are left out.
        for kind in ('velocity', 'tilt', 'gripper'):
            node.create_subscription(Float64, f'/{BRIDGE}/command_latency/{kind}',
                                     lambda m: latencies.append(m.data), 100)
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        spinning = threading.Event()
        spinning.set()

        def spin() -> None:
            while spinning.is_set():
                executor.spin_once(timeout_sec=0.05)
        thread = threading.Thread(target=spin, daemon=True)
        thread.start()

        # Dead-man held (mapping.yaml's enable_button 4), sticks centred.
        joy = Joy(axes=[0.0] * 8, buttons=[0, 0, 0, 0, 1, 0, 0, 0, 0, 0, 0, 0])
        source = operator_frames(opts.width, opts.height)
        period = 1.0 / opts.fps
        start = time.monotonic()
        warmup = 5.0
        sent = 0
        next_t = start
        while time.monotonic() - start < opts.seconds + warmup:
            frame = next(source)
            msg = Image(height=opts.height, width=opts.width, encoding='bgr8',
                        step=opts.width * 3, data=frame.tobytes())
            msg.header.stamp = node.get_clock().now().to_msg()
            msg.header.frame_id = 'operator_camera'
            image_pub.publish(msg)
            joy_pub.publish(joy)
            sent += 1
            if time.monotonic() - start < warmup:
                latencies.clear()
            next_t += period
            time.sleep(max(0.0, next_t - time.monotonic()))
        time.sleep(0.5)
        spinning.clear()
        thread.join()
        samples = list(latencies)
        print(f'frames published: {sent} at {opts.fps:.0f} fps, {opts.width}x{opts.height}; '
              f'measured {opts.seconds:.0f} s after {warmup:.0f} s warm-up; landmark_node '
              f'parameters: {landmark_params or "defaults"}; '
              f'{"composed in one process" if opts.composed else "one process per node"}')
        if not samples:
            print('no latency samples: the bridge sent nothing caused by a frame', file=sys.stderr)
            sys.exit(1)
        ms = [s * 1e3 for s in samples]
        print(f'camera stamp -> MAVLink on the socket: n={len(ms)} p50 {percentile(ms, 0.5):.2f} '
              f'ms, p99 {percentile(ms, 0.99):.2f} ms, mean {statistics.fmean(ms):.2f} ms, '
              f'max {max(ms):.2f} ms (goal p99 < 20 ms)')
        node.destroy_node()
        rclpy.try_shutdown()
    finally:
        run.stop()
        if os.environ.get('BENCH_KEEP_LOGS'):
            print(f'logs: {run.log_dir}')


if __name__ == '__main__':
    main()
