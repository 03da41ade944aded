# SPDX-License-Identifier: Apache-2.0
"""The ROV video path: 1280x720 at 30 fps received and decoded, and sender -> video_node latency.

1. receiver core, 1280x720 at 30 fps: a pre-encoded stream (the fish footage scaled up
   where ../shared/data has it, else a synthetic moving scene) replayed in real time over
   UDP loopback into RtpH264Receiver; frames in and out, decode time p50/p99, CPU of the
   process (the replay costs next to nothing: its packets are made beforehand).
2. video_node, the same stream: the node as a process (events executor), frames decoded
   and published from its /diagnostics, its CPU from /proc.
3. latency at 640x480, 30 fps: RtpH264Sender here stamps each frame with time.time_ns()
   before encoding it; video_node publishes camera/image_raw and then camera/camera_info
   with that stamp; this process takes the CameraInfo's arrival minus the stamp (encode,
   RTP over UDP, decode, the Image's publish and a DDS hop of the CameraInfo).

Run: . tools/env.sh && python benchmarks/bench_video.py [--seconds 20]
"""
from __future__ import annotations

import argparse
import os
from pathlib import Path
import platform
import socket
import sys
import tempfile
import threading
import time

import cv2
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_perception import machine

REPO = Path(__file__).resolve().parents[1]
FOOTAGE = REPO.parent / 'shared' / 'data' / 'rov_videos' / 'kazuhito00_fish.mp4'


def pct(values: list[float], q: float) -> float:
    if not values:
        return float('nan')
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, round(q * (len(ordered) - 1)))]


def source_frames(width: int, height: int, count: int) -> tuple[list[np.ndarray], str]:
    frames = []
    if FOOTAGE.is_file():
        capture = cv2.VideoCapture(str(FOOTAGE))
        while len(frames) < count:
            ok, frame = capture.read()
            if not ok:
                capture.set(cv2.CAP_PROP_POS_FRAMES, 0)
                continue
            frames.append(cv2.resize(frame, (width, height), interpolation=cv2.INTER_LINEAR))
        capture.release()
        return frames, f'{FOOTAGE.name} scaled to {width}x{height}'
    y, x = np.mgrid[0:height, 0:width].astype(np.float32)
    for t in range(count):
        img = np.empty((height, width, 3), np.uint8)
        img[..., 0] = (127 + 100 * np.sin((x + 7 * t) / 31.0)).astype(np.uint8)
        img[..., 1] = (127 + 100 * np.cos((y - 5 * t) / 19.0)).astype(np.uint8)
        img[..., 2] = ((x + y + 9 * t) % 256).astype(np.uint8)
        frames.append(img)
    return frames, f'synthetic moving scene {width}x{height}'


def pre_encode(frames: list[np.ndarray], fps: float
               ) -> tuple[list[list[bytes]], int, list[float]]:
    """Return each frame's RTP datagrams (BlueOS-like: no capture-time extension)."""
    from rov_video.encoder import H264Encoder
    from rov_video.rtp_h264 import H264Packetizer
    encoder = H264Encoder(fps=fps, keyframe_interval=round(fps))
    packetizer = H264Packetizer(capture_time_extension_id=0)
    out, size, encode_ms = [], 0, []
    for i, frame in enumerate(frames):
        start = time.perf_counter()
        units = encoder.encode(frame)
        encode_ms.append((time.perf_counter() - start) * 1e3)
        datagrams = [d for u in units for d in packetizer.packetize(u.data, i * 3000)]
        size += sum(len(d) for d in datagrams)
        out.append(datagrams)
    return out, size, encode_ms


def replay(datagrams: list[list[bytes]], port: int, fps: float) -> None:
    """Send each frame's datagrams at its time, real time, as a camera does."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as tx:
        start = time.monotonic() + 0.2
        for i, frame in enumerate(datagrams):
            delay = start + i / fps - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            for d in frame:
                tx.sendto(d, ('127.0.0.1', port))


def phase_receiver(datagrams, fps: float) -> None:
    from rov_video.receiver import RtpH264Receiver
    rx = RtpH264Receiver(0, '127.0.0.1', queue_size=len(datagrams) + 1)
    rx.start()
    cpu0, wall0 = time.process_time(), time.monotonic()
    replay(datagrams, rx.address[1], fps)
    deadline = time.monotonic() + 5
    while rx.snapshot().frames_decoded < len(datagrams) and time.monotonic() < deadline:
        time.sleep(0.05)
    cpu, wall = time.process_time() - cpu0, time.monotonic() - wall0
    frames = rx.frames()
    decode_ms = [f.decode_ms for f in frames]
    # First packet in -> picture out: the wire time of a frame's burst, and its decode.
    work = [(f.decoded_monotonic_ns - f.arrival_monotonic_ns) / 1e6 for f in frames]
    snap = rx.snapshot()
    rx.close()
    print(f'  frames in {len(datagrams)}, decoded {snap.frames_decoded}, out {len(frames)}, '
          f'lost packets {snap.lost}, decode errors {snap.decode_errors}, '
          f'units dropped {snap.dropped_units}')
    print(f'  decode ms p50 {pct(decode_ms, 0.5):.2f}  p99 {pct(decode_ms, 0.99):.2f}  '
          f'max {max(decode_ms):.2f}; first packet -> decoded ms p50 {pct(work, 0.5):.2f} '
          f'p99 {pct(work, 0.99):.2f}')
    print(f'  CPU {100 * cpu / wall:.0f} % of one core over {wall:.1f} s '
          f'(receiver thread and the replay)')


def proc_cpu_s(pid: int) -> float:
    fields = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


def start_video_node(log: Path):
    from rov_common.processes import executable, Process
    return Process('video_node', [executable('rov_video', 'video_node'), '--ros-args',
                                  '-p', 'port:=0', '-p', 'address:=127.0.0.1',
                                  '-p', 'diagnostics_period:=0.5'], log)


class Probe:
    """An rclpy node here: /diagnostics of video_node and camera/camera_info arrivals."""

    def __init__(self) -> None:
        from diagnostic_msgs.msg import DiagnosticArray
        import rclpy
        from rov_common.qos import SENSOR
        from sensor_msgs.msg import CameraInfo
        rclpy.init()
        self.node = rclpy.create_node('bench_video_probe')
        self.diag: dict[str, str] = {}
        self.latency_ms: list[float] = []
        self.jpegs = 0
        self.node.create_subscription(DiagnosticArray, '/diagnostics', self._diag, 10)
        self.node.create_subscription(CameraInfo, 'camera/camera_info', self._info, SENSOR)
        from rclpy.executors import SingleThreadedExecutor
        self.executor = SingleThreadedExecutor()
        self.executor.add_node(self.node)
        self._run = True
        self.thread = threading.Thread(target=self._spin, daemon=True)
        self.thread.start()

    def watch_jpeg(self):
        from rov_common.qos import SENSOR
        from sensor_msgs.msg import CompressedImage
        self.jpegs = 0

        def count(_msg) -> None:
            self.jpegs += 1
        return self.node.create_subscription(CompressedImage, 'camera/image_raw/compressed',
                                             count, SENSOR)

    def _spin(self) -> None:
        while self._run:
            self.executor.spin_once(timeout_sec=0.05)

    def _diag(self, msg) -> None:
        for status in msg.status:
            if status.name.startswith('video_node'):
                self.diag = {kv.key: kv.value for kv in status.values}

    def _info(self, msg) -> None:
        stamp = msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec
        self.latency_ms.append((time.time_ns() - stamp) / 1e6)

    def wait(self, predicate, timeout: float) -> bool:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if predicate():
                return True
            time.sleep(0.05)
        return predicate()

    def close(self) -> None:
        import rclpy
        self._run = False
        self.thread.join()
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.shutdown()


def phase_node(probe: Probe, datagrams, fps: float, log_dir: Path, jpeg: bool) -> None:
    probe.diag = {}
    node = start_video_node(log_dir / f'video_node_720p_{jpeg}.log')
    subscription = probe.watch_jpeg() if jpeg else None
    try:
        if not probe.wait(lambda: probe.diag.get('packets') == '0', 60):
            print('  video_node did not come up:\n' + node.tail())
            return
        port = int(probe.diag['port'])
        cpu0, wall0 = proc_cpu_s(node.pid), time.monotonic()
        lag: list[int] = []  # frames sent but not yet published, at each diagnostics
        sent = threading.Thread(target=replay, args=(datagrams, port, fps))
        sent.start()
        while sent.is_alive():
            lag.append(round((time.monotonic() - wall0 - 0.2) * fps)
                       - int(probe.diag.get('frames_published', 0)))
            time.sleep(0.5)
        sent.join()
        end = time.monotonic()
        done = probe.wait(lambda: probe.diag.get('frames_published') == str(len(datagrams)),
                          60)
        behind = time.monotonic() - end
        cpu, wall = proc_cpu_s(node.pid) - cpu0, time.monotonic() - wall0
        d = probe.diag
        print(f'  frames in {len(datagrams)}, decoded {d.get("frames_decoded")}, published '
              f'{d.get("frames_published")}, lost packets {d.get("packets_lost")}, decode '
              f'errors {d.get("decode_errors")}, dropped {d.get("frames_dropped")}')
        print(f'  {"caught up" if done else "NOT caught up"} {behind:.1f} s after the last '
              f'frame; most frames behind during the stream: {max(lag, default=0)} (a '
              'diagnostics period is 15 frames)')
        what = ('decode, JPEG (quality 80) and CameraInfo; the JPEG topic subscribed here, '
                f'{probe.jpegs} received' if jpeg else
                'decode and CameraInfo; no Image or JPEG: nobody subscribed to them')
        print(f'  video_node CPU {100 * cpu / wall:.0f} % of one core ({what})')
    finally:
        node.stop()
        if subscription is not None:
            probe.node.destroy_subscription(subscription)


def phase_latency(probe: Probe, seconds: float, fps: float, log_dir: Path) -> None:
    from rov_video.sender import RtpH264Sender
    probe.diag = {}
    node = start_video_node(log_dir / 'video_node_latency.log')
    try:
        if not probe.wait(lambda: probe.diag.get('packets') == '0', 60):
            print('  video_node did not come up:\n' + node.tail())
            return
        port = int(probe.diag['port'])
        frames, _ = source_frames(640, 480, 60)
        count = int(seconds * fps)
        probe.latency_ms.clear()  # phase 2's CameraInfo
        send_ms = []
        with RtpH264Sender('127.0.0.1', port, fps=fps) as tx:
            start = time.monotonic() + 0.2
            for i in range(count):
                delay = start + i / fps - time.monotonic()
                if delay > 0:
                    time.sleep(delay)
                t0 = time.perf_counter()
                tx.send(frames[i % len(frames)], time.time_ns())
                send_ms.append((time.perf_counter() - t0) * 1e3)
        probe.wait(lambda: len(probe.latency_ms) >= count, 5)
        lat = probe.latency_ms[5:]  # the first frames meet a cold decoder and DDS
        print(f'  {count} frames sent, {len(probe.latency_ms)} CameraInfo received')
        print(f'  capture -> camera_info received ms p50 {pct(lat, 0.5):.1f}  p99 '
              f'{pct(lat, 0.99):.1f}  max {max(lat):.1f}')
        print(f'  of which encode + send in the sender: p50 {pct(send_ms, 0.5):.1f}  p99 '
              f'{pct(send_ms, 0.99):.1f} ms')
    finally:
        node.stop()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--seconds', type=float, default=20.0, help='length of each phase')
    args = parser.parse_args()
    fps = 30.0
    print(f'machine: {machine()}; {platform.system()} {platform.release()}\n'
          f'date: {time.strftime("%Y-%m-%d %H:%M:%S %Z")}\n'
          "the machine is shared with other engineers' work: figures vary with the load")
    count = int(args.seconds * fps)
    frames, what = source_frames(1280, 720, count)
    cpu0, wall0 = time.process_time(), time.monotonic()
    datagrams, size, encode_ms = pre_encode(frames, fps)
    cpu, wall = time.process_time() - cpu0, time.monotonic() - wall0
    del frames
    print(f"\n0. the sender's encoder, 1280x720 (ultrafast, zerolatency, as fast as it goes):"
          f' ms per frame p50 {pct(encode_ms, 0.5):.1f}  p99 {pct(encode_ms, 0.99):.1f}; '
          f'{count / wall:.0f} frames/s, {100 * cpu / wall:.0f} % of one core')
    print(f'\n1. receiver core, 1280x720 at 30 fps for {args.seconds:g} s ({what}; '
          f'{8 * size / args.seconds / 1e6:.1f} Mbit/s, '
          f'{sum(map(len, datagrams)) / count:.0f} packets/frame)')
    phase_receiver(datagrams, fps)
    probe = Probe()
    try:
        with tempfile.TemporaryDirectory() as log_dir:
            print('\n2. video_node process, the same stream')
            phase_node(probe, datagrams, fps, Path(log_dir), jpeg=False)
            print('\n2b. the same, with a subscriber to camera/image_raw/compressed (the '
                  "console's topic)")
            phase_node(probe, datagrams, fps, Path(log_dir), jpeg=True)
            print(f'\n3. latency at 640x480, 30 fps, {args.seconds:g} s: sender here -> '
                  'video_node -> camera_info here')
            phase_latency(probe, args.seconds, fps, Path(log_dir))
    finally:
        probe.close()
    sys.stdout.flush()


if __name__ == '__main__':
    main()
