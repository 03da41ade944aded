# SPDX-License-Identifier: Apache-2.0
"""The simulator's camera on a thread of its own: render at a fixed rate, hand out frames.

`CameraStream` takes snapshots of the running simulator (SimServer.snapshot), renders
what the camera sees (render.py) at `camera_fps` of wall time and gives each frame to its
sinks: sim_node's ROS publishers, and `VideoUdpSink`, which streams it as RTP/H.264 over
UDP the way a BlueROV2 does (rov_video.sender). The physics loop and a node's executor
never wait for it. ROS-free.
"""
from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
import logging
import math
import os
import threading
import time

import cv2
import numpy as np

from rov_sim.camera_model import Intrinsics, Mount
from rov_sim.config import SimConfig
from rov_sim.render import ObjectView, Renderer, Scene, View
from rov_sim.simulator import Snapshot

LOG = logging.getLogger('rov_sim.camera')
# The camera thread's nice value (Linux: per thread; the encoder's threads it starts
# inherit it). On a small machine the control chain must win the CPU over the video.
CAMERA_NICE = 10
# Settings that make a new renderer (the rest is read at every frame).
RENDER_KEYS = ('camera_width', 'camera_height', 'camera_hfov_deg', 'camera_mount_x',
               'camera_mount_z', 'sea_floor_depth', 'drop_zone_radius', 'gripper_offset_x',
               'gripper_offset_z', 'gripper_max_opening')


@dataclass
class CameraFrame:
    """One rendered frame: the picture, when it shows (clock ns and simulated s), the camera."""

    image: np.ndarray
    stamp_ns: int
    sim_time: float
    intrinsics: Intrinsics


@dataclass
class CameraStats:
    frames: int = 0
    skipped: int = 0        # frames that fell due while the previous one was still drawn
    sink_errors: int = 0
    last_error: str = ''
    render_ms: list[float] = field(default_factory=list)  # the last 100


def scene_from_config(config: SimConfig) -> Scene:
    """Return what the camera sees that does not move: floor, drop zone, jaws, mount."""
    return Scene(floor_depth=float(config.sea_floor_depth),
                 drop_zone=(float(config.drop_zone_x), float(config.drop_zone_y),
                            float(config.drop_zone_radius)),
                 jaw_offset_x=float(config.gripper_offset_x),
                 jaw_offset_z=float(config.gripper_offset_z),
                 max_opening=float(config.gripper_max_opening),
                 mount=Mount(float(config.camera_mount_x), 0.0, float(config.camera_mount_z)))


def intrinsics_from_config(config: SimConfig) -> Intrinsics:
    return Intrinsics.from_fov(int(config.camera_width), int(config.camera_height),
                               float(config.camera_hfov_deg))


def view_from_snapshot(snap: Snapshot, sizes: dict[str, float]) -> View:
    """Return the camera's view of a simulator snapshot (object sizes by id)."""
    b = snap.body
    objects = tuple(ObjectView(o.id, o.x, o.y, o.depth, sizes.get(o.id, 0.05), o.held)
                    for o in snap.objects)
    return View(b.x, b.y, b.depth, b.yaw, math.radians(snap.tilt_deg), snap.gripper_opening,
                objects, snap.time)


class CameraStream:
    """Render the simulator's camera at camera_fps on a daemon thread; frames go to sinks.

    `wanted()` is asked before each frame: nothing is drawn while no sink wants one.
    """

    def __init__(self, snapshot: Callable[[], Snapshot], config: SimConfig,
                 sinks: Sequence[Callable[[CameraFrame], None]] = (),
                 clock_ns: Callable[[], int] = time.time_ns,
                 wanted: Callable[[], bool] = lambda: True) -> None:
        self._snapshot = snapshot
        self._clock_ns = clock_ns
        self.sinks = list(sinks)
        self.wanted = wanted
        self.stats = CameraStats()
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.reconfigure(config)

    def reconfigure(self, config: SimConfig) -> None:
        """Take new settings; the next frame uses them (a new size makes a new renderer)."""
        renderer = Renderer(scene_from_config(config), intrinsics_from_config(config))
        sizes = {o.id: o.size for o in config.objects()}
        with self._lock:
            self.config = config
            self.renderer = renderer
            self._sizes = sizes

    @property
    def intrinsics(self) -> Intrinsics:
        return self.renderer.intrinsics

    def render_now(self) -> CameraFrame:
        """Render the simulator as it is now (any thread)."""
        with self._lock:
            renderer, sizes = self.renderer, self._sizes
        snap = self._snapshot()
        stamp = self._clock_ns()
        started = time.perf_counter()
        image = renderer.render(view_from_snapshot(snap, sizes))
        self.stats.render_ms = (self.stats.render_ms +
                                [(time.perf_counter() - started) * 1e3])[-100:]
        return CameraFrame(image, stamp, snap.time, renderer.intrinsics)

    def start(self) -> None:
        # One thread for OpenCV: on a small machine its worker pool would take the core the
        # control chain needs, and wait for a core at every frame.
        cv2.setNumThreads(1)
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, name='sim_camera', daemon=True)
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5.0)
            self._thread = None

    def _run(self) -> None:
        try:
            os.setpriority(os.PRIO_PROCESS, threading.get_native_id(), CAMERA_NICE)
        except (OSError, AttributeError):   # not Linux, or not allowed: run as it is
            pass
        due = time.monotonic()
        while not self._stop.is_set():
            period = 1.0 / float(self.config.camera_fps)
            now = time.monotonic()
            if now < due:
                self._stop.wait(due - now)
                continue
            due += period
            if due < now:   # late by more than a frame: drop what fell due, do not burst
                self.stats.skipped += int((now - due) / period) + 1
                due = now + period
            try:
                if not self.wanted():
                    continue
                frame = self.render_now()
            except Exception as exc:  # noqa: BLE001 - the camera must not kill the sim
                self.stats.sink_errors += 1
                self.stats.last_error = f'render: {exc!r}'
                LOG.error('camera: render failed: %r', exc)
                continue
            self.stats.frames += 1
            for sink in list(self.sinks):
                try:
                    sink(frame)
                except Exception as exc:  # noqa: BLE001 - one bad sink, not the stream
                    self.stats.sink_errors += 1
                    if str(exc) != self.stats.last_error:
                        LOG.warning('camera: %s failed: %r', getattr(sink, 'name', sink), exc)
                    self.stats.last_error = str(exc)


class VideoUdpSink:
    """Stream frames as RTP/H.264 over UDP to HOST:PORT, as BlueOS sends a BlueROV2's camera."""

    name = 'video_udp'

    def __init__(self, endpoint: str, fps: float) -> None:
        from rov_video.sender import parse_endpoint, RtpH264Sender
        host, port = parse_endpoint(endpoint)
        self.endpoint = f'{host}:{port}'
        self.sender = RtpH264Sender(host, port, fps)
        # One x264 thread (it opens on the first frame, in the camera's niced thread):
        # sliced threads would wake the other core at every frame.
        self.sender.encoder.threads = 1

    def __call__(self, frame: CameraFrame) -> None:
        self.sender.send(frame.image, frame.stamp_ns)

    def close(self) -> None:
        self.sender.close()


__all__ = ['CameraFrame', 'CameraStats', 'CameraStream', 'RENDER_KEYS', 'VideoUdpSink',
           'intrinsics_from_config', 'scene_from_config', 'view_from_snapshot']
