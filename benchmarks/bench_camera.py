# SPDX-License-Identifier: Apache-2.0
"""Render time of the simulator's ROV camera (rov_sim.render), per frame, on one core.

Renders the bundled session's world along a dive past the sample and the drop zone, at
640x480 and 1280x720, and prints p50/p99/max per size (goal: p99 <= 8 ms at 640x480),
with the JPEG encode beside it, the machine, the date and the load. The render's own CPU
time (thread time) is printed too: on a shared machine the wall time also counts the
waits for a core.

Run: . tools/env.sh && python benchmarks/bench_camera.py [--frames N]
"""
import argparse
import datetime
import math
import os
from pathlib import Path
import sys
import time

import cv2
import numpy as np
from rov_sim.camera_model import Intrinsics
from rov_sim.render import ObjectView, Renderer, Scene, View

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_perception import machine


def views(count: int) -> list[View]:
    """Return a path through the session's world: approach, grasp, carry, look up."""
    out = []
    for i in range(count):
        s = i / max(1, count - 1)
        x, y = 2.6 + 2.0 * s, 0.9 + 1.8 * s
        depth = 1.62 - 0.6 * max(0.0, s - 0.5)
        tilt = math.radians(-25 + 50 * s ** 2)
        held = 0.3 < s < 0.8
        yaw = 0.29 + 0.85 * s
        sample = (ObjectView('sample', x + 0.3 * math.cos(yaw), y + 0.3 * math.sin(yaw),
                             depth + 0.15, 0.05, True) if held else
                  ObjectView('sample', 3.34, 1.06, 1.825, 0.05))
        out.append(View(x, y, depth, yaw, tilt, 0.5 if held else 1.0, (sample,), s * 40))
    return out


def bench(width: int, height: int, frames: int) -> tuple[np.ndarray, ...]:
    scene = Scene(floor_depth=1.85, drop_zone=(4.75, 2.8, 0.75))
    renderer = Renderer(scene, Intrinsics.from_fov(width, height))
    path = views(frames)
    renderer.render(path[0])   # the texture and the ray tables, once
    render_ms, cpu_ms, jpeg_ms = [], [], []
    for view in path:
        t0, c0 = time.perf_counter(), time.thread_time()
        frame = renderer.render(view)
        t1, c1 = time.perf_counter(), time.thread_time()
        cv2.imencode('.jpg', frame, [cv2.IMWRITE_JPEG_QUALITY, 80])
        t2 = time.perf_counter()
        render_ms.append((t1 - t0) * 1e3)
        cpu_ms.append((c1 - c0) * 1e3)
        jpeg_ms.append((t2 - t1) * 1e3)
    return np.array(render_ms), np.array(cpu_ms), np.array(jpeg_ms)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--frames', type=int, default=600)
    args = parser.parse_args()
    cv2.setNumThreads(1)   # as the simulator's camera thread runs it
    print(f'machine: {machine()} (before); '
          f'{datetime.datetime.now().astimezone():%Y-%m-%d %H:%M %Z}')
    for width, height in ((640, 480), (1280, 720)):
        render, cpu, jpeg = bench(width, height, args.frames)
        print(f'{width}x{height}: render p50 {np.percentile(render, 50):5.2f} ms, p99 '
              f'{np.percentile(render, 99):5.2f} ms, max {render.max():5.2f} ms (its CPU '
              f'time p50 {np.percentile(cpu, 50):5.2f}, p99 {np.percentile(cpu, 99):5.2f} '
              'ms); JPEG q80 '
              f'p50 {np.percentile(jpeg, 50):5.2f} ms, p99 {np.percentile(jpeg, 99):5.2f} ms '
              f'(n={len(render)}, one OpenCV thread)')
    print(f'load {" ".join(f"{v:.2f}" for v in os.getloadavg())} (after)')


if __name__ == '__main__':
    main()
