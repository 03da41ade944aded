# SPDX-License-Identifier: Apache-2.0
"""Scripted pick-and-place: a pymavlink GCS flies the simulated BlueROV2 over TCP.

The simulator runs in this process (its own thread, real sockets); the GCS arms, dives in
ALT_HOLD with depth targets, turns, drives to the object, tilts the camera, grasps the
object with MAV_CMD_DO_GRIPPER, carries it to the drop zone, releases it and surfaces.
Prints a summary and writes <out>/sim_demo.png and <out>/summary.json.
"""
from __future__ import annotations

import argparse
from dataclasses import dataclass
import json
import math
from pathlib import Path
import sys
import threading
import time

from rov_common.processes import free_port

from rov_sim.config import load_yaml, make_config, SPECS
from rov_sim.gcs import Gcs, mavutil
from rov_sim.sim_server import SimServer
from rov_sim.simulator import Snapshot

M = mavutil.mavlink
CRUISE_DEPTH = 2.0
# --speed 0, "as fast as possible", for a closed loop: the pilot steers from telemetry in
# passes of about 10 ms wall time, so the simulator may only run as fast as each pass
# covers at most SIM_PER_PASS simulated seconds (--speed 10 was the tested factor), and
# never above FASTEST. An unthrottled simulator ran a thousand times faster than the
# pilot could react, and the first depth hold timed out.
SIM_PER_PASS = 0.1
FASTEST = 40.0


@dataclass
class Sample:
    t: float
    x: float
    y: float
    depth: float
    yaw: float
    tilt_deg: float
    gripper: float
    held: bool
    obj_x: float
    obj_y: float
    obj_depth: float


class MissionError(RuntimeError):
    pass


class Mission:
    """The pilot's script; every wait is bounded in simulated seconds."""

    def __init__(self, server: SimServer, gcs: Gcs, adaptive: bool = False) -> None:
        self.server = server
        self.gcs = gcs
        self.log: list[str] = []
        # --speed 0: pace the simulator to what the pilot's control passes keep up with.
        self.adaptive = adaptive
        self._pass_wall = 0.0
        self._last_pass: float | None = None
        self.speeds: list[float] = []

    def pace(self) -> None:
        """Set the simulator's speed from the measured wall time of a control pass."""
        now = time.monotonic()
        if self._last_pass is not None:
            dt = now - self._last_pass
            self._pass_wall = dt if not self._pass_wall else 0.9 * self._pass_wall + 0.1 * dt
            want = max(1.0, min(FASTEST, SIM_PER_PASS / max(self._pass_wall, 1e-4)))
            current = float(self.server.config.speed)
            if current <= 0 or abs(want - current) > 0.1 * current:
                self.server.set_speed(want)
                self.speeds.append(want)
        self._last_pass = now

    def now(self) -> float:
        return self.server.snapshot().time

    def truth(self) -> Snapshot:
        return self.server.snapshot()

    def say(self, text: str) -> None:
        line = f't={self.now():6.1f} s  {text}'
        self.log.append(line)
        print(line, flush=True)

    def until(self, predicate, sim_timeout: float, what: str, control=None) -> None:
        end = self.now() + sim_timeout
        while self.now() < end:
            if self.adaptive:
                self.pace()
            if predicate():
                return
            failsafe = self.text_with('failsafe')
            if failsafe is not None:
                # Nothing the script does brings a disarmed vehicle back: say why at once.
                raise MissionError(f'{failsafe} while waiting to {what}')
            if control is not None:
                control()
            time.sleep(0.01)
        raise MissionError(f'timed out: {what}')

    def pose(self) -> tuple[float, float, float, float]:
        """East, north, depth, yaw (ENU) from the vehicle's telemetry."""
        pos = self.gcs.get('LOCAL_POSITION_NED')
        att = self.gcs.get('ATTITUDE')
        return pos.y, pos.x, pos.z, math.pi / 2 - att.yaw

    def turn_to(self, yaw_enu: float) -> None:
        def error() -> float:
            return math.remainder(yaw_enu - self.pose()[3], 2 * math.pi)

        def control() -> None:
            self.gcs.sticks = (0, 0, 500, int(max(-500, min(500, -900 * error()))))
        self.until(lambda: abs(error()) < 0.03 and abs(self.gcs.get('ATTITUDE').yawspeed)
                   < 0.05, 60, f'turn to {math.degrees(yaw_enu):.0f} deg', control)
        self.gcs.sticks = (0, 0, 500, 0)

    def goto_jaws(self, east: float, north: float, tolerance: float = 0.08) -> None:
        """Bring the point between the jaws over (east, north): heading, then surge+sway."""
        offset = self.server.config.gripper_offset_x

        def body_errors() -> tuple[float, float, float, float]:
            x, y, _, yaw = self.pose()
            c, s = math.cos(yaw), math.sin(yaw)
            dx, dy = east - (x + offset * c), north - (y + offset * s)
            pos = self.gcs.get('LOCAL_POSITION_NED')
            ve, vn = pos.vy, pos.vx
            # ahead, left (FLU) position errors and body speeds
            return dx * c + dy * s, -dx * s + dy * c, ve * c + vn * s, -ve * s + vn * c

        x, y, _, _ = self.pose()
        self.turn_to(math.atan2(north - y, east - x))

        def control() -> None:
            ahead, left, u, v = body_errors()
            surge = max(-400, min(400, 600 * ahead - 500 * u))
            sway = max(-400, min(400, 800 * left - 700 * v))
            self.gcs.sticks = (int(surge), int(-sway), 500, 0)  # MANUAL_CONTROL y: right +

        def arrived() -> bool:
            ahead, left, u, v = body_errors()
            return math.hypot(ahead, left) < tolerance and math.hypot(u, v) < 0.03
        self.until(arrived, 120, f'reach ({east:.1f}, {north:.1f})', control)
        self.gcs.sticks = (0, 0, 500, 0)

    def hold_depth(self, depth: float, tolerance: float = 0.05) -> None:
        self.gcs.depth_target = depth
        self.until(lambda: abs(self.pose()[2] - depth) < tolerance, 60,
                   f'reach depth {depth:.1f} m')

    def text_with(self, needle: str) -> str | None:
        """Return the first STATUSTEXT from the vehicle that contains needle, or None."""
        return next((t for t in self.gcs.texts if needle in t), None)

    def run(self) -> None:
        gcs = self.gcs
        cfg = self.server.config
        obj = cfg.objects()[0]
        gcs.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_LOCAL_POSITION_NED, 50_000)
        gcs.sticks = (0, 0, 500, 0)
        if gcs.arm().result != M.MAV_RESULT_ACCEPTED:
            raise MissionError('arming refused')
        self.until(gcs.armed, 10, 'armed heartbeat')
        self.say('armed')
        gcs.set_mode('ALT_HOLD')
        self.hold_depth(CRUISE_DEPTH)
        self.say(f'holding {CRUISE_DEPTH:.1f} m in ALT_HOLD')
        self.turn_to(math.radians(-45))
        self.say('turned right 45 deg')
        self.goto_jaws(obj.x, obj.y)
        self.say(f'over the object {obj.id!r}')
        gcs.tilt(-35)
        floor = cfg.sea_floor_depth - cfg.floor_clearance
        self.hold_depth(floor, tolerance=0.03)
        self.say(f'down at {floor:.2f} m, camera tilted -35 deg')
        gcs.gripper(True)
        self.until(lambda: self.text_with(f'grasped {obj.id}'), 10, 'grasp')
        self.say('grasped (DO_GRIPPER grab)')
        gcs.tilt(0)
        self.hold_depth(CRUISE_DEPTH)
        self.say(f'carrying it at {CRUISE_DEPTH:.1f} m')
        self.goto_jaws(cfg.drop_zone_x, cfg.drop_zone_y)
        self.say('over the drop zone')
        gcs.gripper(False)
        self.until(lambda: self.text_with(f'released {obj.id}'), 10, 'release')
        self.say('released (DO_GRIPPER release)')
        self.until(lambda: self.text_with(f'delivered {obj.id}'), 60, 'object on the floor in the '
                   'zone')
        self.say('object delivered')
        gcs.depth_target = None
        gcs.set_mode('SURFACE')
        self.until(lambda: self.pose()[2] < 0.05, 60, 'surface')
        gcs.arm(False)
        self.say('surfaced and disarmed')


def plot(samples: list[Sample], cfg, path: Path) -> None:
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    t = [s.t for s in samples]
    fig, axes = plt.subplots(2, 2, figsize=(11, 8))
    ax = axes[0][0]
    ax.plot([s.x for s in samples], [s.y for s in samples], label='vehicle')
    ax.plot([s.obj_x for s in samples], [s.obj_y for s in samples], '--', label='object')
    ax.add_patch(plt.Circle((cfg.drop_zone_x, cfg.drop_zone_y), cfg.drop_zone_radius,
                            fill=False, color='green', label='drop zone'))
    ax.plot(samples[0].obj_x, samples[0].obj_y, 'ko', label='object start')
    ax.set(xlabel='east (m)', ylabel='north (m)', title='trajectory (ENU)')
    ax.set_aspect('equal', adjustable='datalim')
    ax.legend(fontsize=8)
    ax = axes[0][1]
    ax.plot(t, [s.depth for s in samples], label='vehicle')
    ax.plot(t, [s.obj_depth for s in samples], '--', label='object')
    ax.invert_yaxis()
    ax.set(xlabel='t (s)', ylabel='depth (m)', title='depth')
    ax.legend(fontsize=8)
    ax = axes[1][0]
    ax.plot(t, [s.tilt_deg for s in samples])
    ax.set(xlabel='t (s)', ylabel='camera tilt (deg, + up)', title='camera tilt')
    ax = axes[1][1]
    ax.plot(t, [s.gripper for s in samples], label='jaw opening (0 closed, 1 open)')
    ax.plot(t, [1.0 if s.held else 0.0 for s in samples], ':', label='object held')
    ax.set(xlabel='t (s)', title='gripper', ylim=(-0.05, 1.1))
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def summarise(samples: list[Sample], mission: Mission, wall: float, ok: bool) -> dict:
    distance = sum(math.hypot(b.x - a.x, b.y - a.y) for a, b in zip(samples, samples[1:],
                                                                      strict=False))
    snap = mission.truth()
    obj = snap.objects[0]
    return {'completed': ok, 'sim_duration_s': round(snap.time, 2), 'wall_s': round(wall, 2),
            'distance_m': round(distance, 2),
            'max_depth_m': round(max(s.depth for s in samples), 2),
            'object': obj.id, 'object_grasped': any(s.held for s in samples),
            'object_delivered': obj.delivered,
            'object_final': [round(obj.x, 2), round(obj.y, 2), round(obj.depth, 2)],
            'events': mission.log}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog='sim_demo', description='Scripted MAVLink pick-and-place '
                                'on the simulated BlueROV2; writes a plot and a summary.')
    p.add_argument('--speed', type=float, default=8.0,
                   help='real-time factor (default 8); 0: as fast as the scripted pilot '
                   f'keeps control (paced from its control passes, at most {FASTEST:.0f})')
    p.add_argument('--out', default='out/sim_demo', help='output folder')
    p.add_argument('--config', default=None, help='simulator settings YAML (as sim_server)')
    p.add_argument('--port', type=int, default=0, help='TCP port (default: a free one)')
    args = p.parse_args(argv)
    if args.speed < 0:
        p.error('--speed must be 0 (as fast as possible) or a positive real-time factor')
    adaptive = args.speed == 0
    overrides = {k: v for k, v in (load_yaml(args.config) if args.config else {}).items()
                 if k in SPECS}
    overrides.update({'tcp_port': args.port or free_port(), 'udp_port': 0,
                      'speed': FASTEST if adaptive else args.speed})
    cfg = make_config(overrides)
    server = SimServer(cfg)
    server.open()
    samples: list[Sample] = []
    every = max(1, round(0.1 / server.sim.dt))

    def record(snap: Snapshot) -> None:
        if server.steps % every:
            return
        o = snap.objects[0]
        samples.append(Sample(snap.time, snap.body.x, snap.body.y, snap.body.depth,
                              snap.body.yaw, snap.tilt_deg, snap.gripper_opening,
                              bool(snap.held_object), o.x, o.y, o.depth))
    server.on_step = record
    thread = threading.Thread(target=server.run, daemon=True)
    thread.start()
    print(server.ready_line(), flush=True)
    wall0 = time.monotonic()
    # Paced, the GCS keeps its rates for the fastest factor the simulator may reach.
    gcs = Gcs(f'tcp:127.0.0.1:{server.tcp_port}', speed=FASTEST if adaptive else args.speed)
    mission = Mission(server, gcs, adaptive=adaptive)
    ok = True
    try:
        mission.run()
    except MissionError as exc:
        ok = False
        print(f'mission failed: {exc}', file=sys.stderr)
    finally:
        gcs.close()
        server.stop()
        thread.join(5)
        server.close()
    wall = time.monotonic() - wall0
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    summary = summarise(samples, mission, wall, ok)
    if adaptive and mission.speeds:
        summary['paced_speed'] = {'min': round(min(mission.speeds), 1),
                                  'max': round(max(mission.speeds), 1)}
    plot(samples, cfg, out / 'sim_demo.png')
    (out / 'summary.json').write_text(json.dumps(summary, indent=2))
    print(f"summary: distance {summary['distance_m']} m, max depth {summary['max_depth_m']} m, "
          f"grasped {summary['object_grasped']}, delivered {summary['object_delivered']}, "
          f"{summary['sim_duration_s']} s simulated in {summary['wall_s']} s")
    print(f'wrote {out / "sim_demo.png"} and {out / "summary.json"}')
    return 0 if ok and summary['object_delivered'] else 1


if __name__ == '__main__':
    sys.exit(main())
