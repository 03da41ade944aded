# SPDX-License-Identifier: Apache-2.0
"""What the ROV camera saw at the moments of a run that matter, drawn after the run.

The run's bag holds the simulator's ground truth (sim_node/odom, joint_states with the
camera tilt and the jaw opening, objects, grasped); rov_sim's camera renderer draws the
frame the camera showed at: the sample first in view, the grasp, and the release (in the
drop zone, where it was). Deterministic and cheap (a few small frames), so run.png does
not depend on the live video having been recorded, or on it at all.
"""
from bisect import bisect_right
from dataclasses import dataclass, field
import math
from pathlib import Path
from typing import Any

import numpy as np

from rov_teleop_bringup.golden import _stamp, _yaw, session_zero
from rov_teleop_bringup.run_bag import RunBag

STRIP_SIZE = (320, 240)
# Beyond this the water hides a small object: "in view" means closer.
VISIBLE_RANGE = 2.5
GRASP_DELAY = 0.2     # s after the grasp event: the jaws have closed on it
GRASP_LOOKBACK = 1.5  # s before it, where the closing jaws may still be in view
RELEASE_DELAY = 0.3  # s after the release event: the jaws have opened


@dataclass
class Track:
    """Ground truth of a run on the bag's receive clock (s)."""

    t0: float = 0.0
    odom: list[tuple[float, tuple[float, float, float, float]]] = field(default_factory=list)
    joints: list[tuple[float, dict[str, float]]] = field(default_factory=list)
    objects: list[tuple[float, list[tuple[float, float, float]]]] = field(
        default_factory=list)
    grasped: list[tuple[float, str]] = field(default_factory=list)

    @classmethod
    def read(cls, bag: Path | RunBag) -> 'Track':
        track = cls()
        bag = RunBag.of(bag)
        refs = bag.ending('head/pose')
        if refs:
            track.t0 = session_zero([(t, _stamp(m)) for t, m in refs])
        for t, m in bag.ending('sim_node/odom'):
            p = m.pose.pose.position
            track.odom.append((t, (p.x, p.y, -p.z, _yaw(m.pose.pose.orientation))))
        for t, m in bag.ending('sim_node/joint_states'):
            track.joints.append((t, dict(zip(m.name, m.position))))
        for t, m in bag.ending('sim_node/objects'):
            track.objects.append((t, [(p.position.x, p.position.y, -p.position.z)
                                      for p in m.poses]))
        track.grasped = [(t, m.data) for t, m in bag.ending('sim_node/grasped')]
        return track

    def fill_objects(self, config) -> None:
        """Rebuild the objects' track, for a bag without sim_node/objects (a golden run).

        As the simulator moves them: where they lie, in the jaws while held, and on the
        floor under the jaws once released.
        """
        specs = config.objects()
        rest = [config.sea_floor_depth - o.size / 2 for o in specs]
        where = [(o.x, o.y, r if o.depth < 0 else min(o.depth, r)) for o, r in zip(specs, rest)]
        for t, (x, y, depth, yaw) in self.odom:
            held = _at(self.grasped, t, '')
            for i, spec in enumerate(specs):
                if spec.id == held:
                    where[i] = (x + config.gripper_offset_x * math.cos(yaw),
                                y + config.gripper_offset_x * math.sin(yaw),
                                min(depth - config.gripper_offset_z, rest[i]))
                else:
                    where[i] = (where[i][0], where[i][1], rest[i])
            self.objects.append((t, list(where)))


def _at(series: list[tuple[float, Any]], t: float, default: Any) -> Any:
    i = bisect_right([s[0] for s in series], t) - 1
    return series[max(0, i)][1] if series else default


def view_at(track: Track, t: float, ids: list[str], sizes: dict[str, float]):
    """Return the camera's View at receive time t, from the ground truth before it."""
    from rov_sim.render import ObjectView, View
    x, y, depth, yaw = _at(track.odom, t, (0.0, 0.0, 0.0, 0.0))
    joints = _at(track.joints, t, {})
    held = _at(track.grasped, t, '')
    objects = []
    for i, (ox, oy, od) in enumerate(_at(track.objects, t, [])):
        name = ids[i] if i < len(ids) else f'object {i}'
        objects.append(ObjectView(name, ox, oy, od, sizes.get(name, 0.05), name == held))
    return View(x, y, depth, yaw, joints.get('camera_tilt', 0.0), joints.get('gripper', 1.0),
                tuple(objects), t - track.t0)


def in_view(track: Track, t: float, renderer, ids: list[str], index: int,
            margin: float = 0.05) -> bool:
    """Tell whether object `index` shows in the frame at t, near enough to be seen.

    margin: share of the width its centre keeps from the edges.
    """
    from rov_sim.camera_model import project
    view = view_at(track, t, ids, {})
    if index >= len(view.objects):
        return False
    obj = view.objects[index]
    pose = renderer.pose(view)
    point = np.array([[obj.x, obj.y, -obj.depth]])
    (u, v), = project(renderer.intrinsics, pose, point)[0]
    margin *= renderer.intrinsics.width
    return (math.isfinite(u) and margin <= u < renderer.intrinsics.width - margin and
            margin <= v < renderer.intrinsics.height - margin and
            float(np.linalg.norm(point[0] - pose.position)) <= VISIBLE_RANGE)


def moments(track: Track, renderer, ids: list[str], zone) -> list[tuple[str, float]]:
    """Return (label, receive time) of: the sample first in view, the grasp, the release."""
    out: list[tuple[str, float]] = []
    grasps = [(t, name) for t, name in track.grasped if name]
    target = grasps[0][1] if grasps else (ids[0] if ids else '')
    index = ids.index(target) if target in ids else 0
    times = [t for t, _ in track.odom]
    first = next((t for t in times if in_view(track, t, renderer, ids, index)), None)
    if first is not None:
        out.append((f'{target} first in view', first))
    if grasps:
        t_grasp = grasps[0][0]
        # The jaws closing on it: the last moment before the grasp (or just after) that
        # still shows it; the pilot often tilts the camera up as the jaws close.
        window = [t for t in times if t_grasp - GRASP_LOOKBACK <= t <= t_grasp + GRASP_DELAY]
        seen = [t for t in window if in_view(track, t, renderer, ids, index, 0.0)]
        out.append((f'grasp of {target}', seen[-1] if seen else t_grasp + GRASP_DELAY))
        releases = [t for t, name in track.grasped if t > t_grasp and not name]
        if releases:
            t_release = releases[0]
            where = ''
            last = track.objects[-1][1] if track.objects else []
            if zone and index < len(last):
                zx, zy, radius = zone
                inside = math.dist(last[index][:2], (zx, zy)) <= radius
                where = ' in the drop zone' if inside else ' outside the drop zone'
            out.append((f'release{where}', t_release + RELEASE_DELAY))
    return out


def strip_frames(bag: Path | RunBag, world_params: dict[str, Any],
                 size: tuple[int, int] = STRIP_SIZE) -> list[tuple[str, np.ndarray]]:
    """Return (caption, RGB frame) at the moments that matter; [] without ground truth."""
    import cv2
    from rov_sim.camera_model import Intrinsics
    from rov_sim.camera_stream import scene_from_config
    from rov_sim.render import Renderer

    from rov_sim.config import make_config, SPECS
    track = Track.read(bag)
    if not track.odom:
        return []
    config = make_config({k: v for k, v in world_params.items() if k in SPECS})
    if not track.objects:
        track.fill_objects(config)
    renderer = Renderer(scene_from_config(config),
                        Intrinsics.from_fov(*size, float(config.camera_hfov_deg)))
    ids = [o.id for o in config.objects()]
    sizes = {o.id: o.size for o in config.objects()}
    zone = (config.drop_zone_x, config.drop_zone_y, config.drop_zone_radius)
    frames = []
    for label, t in moments(track, renderer, ids, zone):
        image = renderer.render(view_at(track, t, ids, sizes))
        frames.append((f'{label}, t = {t - track.t0:.1f} s',
                       cv2.cvtColor(image, cv2.COLOR_BGR2RGB)))
    return frames
