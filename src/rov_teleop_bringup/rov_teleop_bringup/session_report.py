"""Summarise a recorded chain run and plot it.

Reads the run's rosbag2 bag (ground truth from the simulator, the hand state, the
commands and the bridge's command latency) and answers what a pilot asks after a dive:
how far did it go, how deep, what did it pick up and where did it put it, how quickly did
the vehicle get told.
"""
from dataclasses import dataclass, field
import math
from pathlib import Path
from typing import Any

from rosbags.highlevel import AnyReader
from rosbags.typesys import get_typestore, Stores

from rov_teleop_bringup.golden import EXTRACTORS, load_series, Series


@dataclass
class RunSummary:
    duration: float = 0.0
    distance: float = 0.0
    max_depth: float = 0.0
    final_position: tuple[float, float, float] = (0.0, 0.0, 0.0)
    # None: unknown. Only the simulator's ground truth says what the jaws hold; a real
    # vehicle (or SITL) reports no such thing over MAVLink.
    grasped: list[str] | None = field(default_factory=list)
    moved_objects: dict[str, float] = field(default_factory=dict)
    delivered: list[str] | None = field(default_factory=list)
    latency_ms: dict[str, float] = field(default_factory=dict)
    engaged_share: float = 0.0
    source: str = 'simulator ground truth'
    # The run's own ROS graph, and how often the runner had to start the bridge again.
    domain_id: int | None = None
    domain_source: str = ''
    bridge_respawns: int = 0

    @property
    def ground_truth(self) -> bool:
        return self.source == 'simulator ground truth'

    def text(self) -> str:
        unknown = 'unknown (no simulator ground truth from this vehicle)'
        grasped = unknown if self.grasped is None else ', '.join(self.grasped) or 'none'
        delivered = unknown if self.delivered is None else (
            (', '.join(self.delivered) or 'none') + ' (in the drop zone at the end)')
        lines = [
            f'positions from      {self.source}',
            f'session time        {self.duration:8.1f} s',
            f'distance covered    {self.distance:8.2f} m (horizontal path length)',
            f'depth reached       {self.max_depth:8.2f} m',
            'final position      ({:.2f}, {:.2f}, {:.2f}) m (x, y, z in odom, ENU)'.format(
                *self.final_position),
            f'operator engaged    {self.engaged_share:8.0%} of the session',
            f'objects grasped     {grasped}',
        ]
        for name, dist in self.moved_objects.items():
            lines.append(f'object moved        {name}: {dist:.2f} m from where it lay')
        lines.append(f'objects delivered   {delivered}')
        if self.latency_ms:
            lines.append('command latency     p50 {p50:.2f} ms, p99 {p99:.2f} ms, max '
                         '{max:.2f} ms (input stamp to MAVLink send, n={n:.0f})'.format(
                             **self.latency_ms))
        else:
            lines.append('command latency     not reported by the bridge')
        if self.domain_id is not None:
            lines.append(f'ROS domain          {self.domain_id} ({self.domain_source})')
        lines.append(f'bridge respawns     {self.bridge_respawns}')
        return '\n'.join(lines)


def _percentile(values: list[float], q: float) -> float:
    ordered = sorted(values)
    index = min(len(ordered) - 1, max(0, int(round(q * (len(ordered) - 1)))))
    return ordered[index]


def _raw_topic(bag: Path, *suffixes: str) -> list[tuple[float, Any]]:
    """Return (receive time s, message) of the topics ending in any of the suffixes."""
    store = get_typestore(Stores.ROS2_JAZZY)
    out = []
    with AnyReader([bag], default_typestore=store) as reader:
        conns = [c for c in reader.connections if c.topic.endswith(suffixes)]
        if not conns:
            return out  # (an empty selection means every topic to rosbags)
        for conn, stamp, raw in reader.messages(connections=conns):
            out.append((stamp * 1e-9, reader.deserialize(raw, conn.msgtype)))
    return out


def _vehicle_odom(bag: Path) -> Series:
    """Return the bridge's /odom on the session clock, as load_series puts ground truth."""
    extract = EXTRACTORS['sim_node/odom'][1]
    references = _raw_topic(bag, 'head/pose')
    odom = Series('resampled')
    if not references:
        return odom
    t0 = references[0][0]
    for t, msg in _raw_topic(bag, '/odom'):
        odom.times.append(t - t0)
        odom.stamps.append(None)
        odom.values.append(extract(msg))
    return odom


def _latencies(bag: Path) -> list[float]:
    # Velocity, tilt and gripper commands carry the stamp of the camera frame (or bag
    # message) that caused them; depth setpoints follow telemetry, so they are left out.
    samples = _raw_topic(bag, *(f'command_latency/{kind}' for kind in
                                ('velocity', 'tilt', 'gripper')))
    return [msg.data for _, msg in samples if math.isfinite(msg.data)]


@dataclass
class World:
    """What the simulator was told about its objects and the drop zone."""

    object_ids: list[str] = field(default_factory=list)
    drop_zone: tuple[float, float, float] | None = None  # x, y, radius (m)
    # Every sim_node parameter the files set (the ROV camera strip renders the world).
    params: dict[str, Any] = field(default_factory=dict)

    @classmethod
    def from_params(cls, *files: Path | None) -> 'World':
        """Read sim_node parameters from parameter files; later files win."""
        import yaml
        values: dict[str, Any] = {}
        for path in files:
            if path is None or not Path(path).is_file():
                continue
            data = yaml.safe_load(Path(path).read_text()) or {}
            values.update((data.get('sim_node') or {}).get('ros__parameters') or {})
        zone = None
        if 'drop_zone_x' in values:
            zone = (float(values['drop_zone_x']), float(values['drop_zone_y']),
                    float(values.get('drop_zone_radius', 0.75)))
        return cls([str(i) for i in values.get('object_ids', [])], zone, values)


def summarise(bag: Path, world: World | None = None
              ) -> tuple[RunSummary, dict[str, Series]]:
    world = world or World()
    series = load_series(bag)
    summary = RunSummary()
    odom = series.get('sim_node/odom')
    if not (odom and odom.values):
        # A real vehicle (or SITL) has no simulator ground truth: use what the bridge
        # reports from the vehicle's own navigation.
        odom = _vehicle_odom(bag)
        if odom.values:
            series['sim_node/odom'] = odom
            summary.source = 'vehicle telemetry (bridge odom)'
    if odom and odom.values:
        pts = [(v['x'], v['y'], v['z']) for v in odom.values]
        summary.distance = sum(math.dist(a[:2], b[:2]) for a, b in zip(pts, pts[1:]))
        summary.max_depth = max(0.0, -min(p[2] for p in pts))
        summary.final_position = pts[-1]
        summary.duration = odom.times[-1]
    grasped = series.get('sim_node/grasped')
    if not summary.ground_truth:
        summary.grasped = summary.delivered = None
    elif grasped:
        seen = []
        for value in grasped.values:
            name = value['grasped']
            if name and name not in seen:
                seen.append(name)
        summary.grasped = seen
    objects = _raw_topic(bag, 'sim_node/objects')
    held_at_end = grasped.values[-1]['grasped'] if grasped and grasped.values else ''
    if objects:
        first, last = objects[0][1].poses, objects[-1][1].poses
        for i, (a, b) in enumerate(zip(first, last)):
            name = world.object_ids[i] if i < len(world.object_ids) else f'object {i}'
            moved = math.dist((a.position.x, a.position.y, a.position.z),
                              (b.position.x, b.position.y, b.position.z))
            if moved > 0.25:
                summary.moved_objects[name] = moved
            if world.drop_zone and name != held_at_end and summary.delivered is not None:
                zx, zy, radius = world.drop_zone
                if math.dist((b.position.x, b.position.y), (zx, zy)) <= radius:
                    summary.delivered.append(name)
        series['objects_first'] = Series('points', values=[
            {'x': p.position.x, 'y': p.position.y} for p in first])
        series['objects_last'] = Series('points', values=[
            {'x': p.position.x, 'y': p.position.y} for p in last])
    engaged = series.get('engaged')
    if engaged and engaged.values:
        summary.engaged_share = engaged_share(engaged, summary.duration)
    lat = _latencies(bag)
    if lat:
        summary.latency_ms = {'p50': _percentile(lat, 0.5) * 1e3,
                              'p99': _percentile(lat, 0.99) * 1e3,
                              'max': max(lat) * 1e3, 'n': float(len(lat))}
    return summary, series


def engaged_share(engaged: Series, end: float) -> float:
    """Return the share of the session the operator was engaged, weighted by time.

    `engaged` is latched and published on change: each value holds until the next one,
    the last until the session's end (when known), so counting messages would weigh a
    short disengage as much as a long engaged stretch.
    """
    times, values = engaged.times, [bool(v['engaged']) for v in engaged.values]
    end = max(end, times[-1])
    span = end - times[0]
    if span <= 0.0:
        return float(values[-1])
    held = [(b - a) for a, b in zip(times, [*times[1:], end])]
    return sum(h for h, on in zip(held, values) if on) / span


def plot(series: dict[str, Series], out_png: Path, title: str = 'teleoperation run',
         world: World | None = None, strip: list[tuple[str, Any]] | None = None) -> Path:
    """Trajectory, depth, camera tilt, gripper and hand state over time, in one PNG.

    strip: (caption, RGB image) of ROV camera frames (camera_strip), in a row below.
    """
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.patches
    import matplotlib.pyplot as plt

    fig = plt.figure(figsize=(13, 13 if strip else 9))
    grid = fig.add_gridspec(5 if strip else 4, 2, width_ratios=[1, 1.4],
                            height_ratios=[1, 1, 1, 1, 2.6] if strip else None)
    ax_xy = fig.add_subplot(grid[:4, 0])
    if strip:
        cells = grid[4, :].subgridspec(1, len(strip))
        for i, (caption, image) in enumerate(strip):
            ax_cam = fig.add_subplot(cells[0, i])
            ax_cam.imshow(image)
            ax_cam.set_title(f'ROV camera: {caption}', fontsize='small')
            ax_cam.axis('off')
    ax_depth = fig.add_subplot(grid[0, 1])
    ax_tilt = fig.add_subplot(grid[1, 1], sharex=ax_depth)
    ax_grip = fig.add_subplot(grid[2, 1], sharex=ax_depth)
    ax_hand = fig.add_subplot(grid[3, 1], sharex=ax_depth)

    def pick(key: str, name: str) -> tuple[list[float], list[float]]:
        s = series.get(key)
        if not s:
            return [], []
        pairs = [(t, v[name]) for t, v in zip(s.times, s.values) if name in v]
        return [p[0] for p in pairs], [p[1] for p in pairs]

    _, xs = pick('sim_node/odom', 'x')
    _, ys = pick('sim_node/odom', 'y')
    ax_xy.plot(xs, ys, color='tab:blue', label='vehicle (ground truth)')
    if xs:
        ax_xy.plot(xs[0], ys[0], 'go', label='start')
        ax_xy.plot(xs[-1], ys[-1], 'rs', label='end')
    for key, style, label in (('objects_first', 'kx', 'object at start'),
                              ('objects_last', 'm*', 'object at end')):
        points = series.get(key)
        if points and points.values:
            ax_xy.plot([p['x'] for p in points.values], [p['y'] for p in points.values],
                       style, markersize=10, label=label)
    if world and world.drop_zone:
        zx, zy, radius = world.drop_zone
        ax_xy.add_patch(matplotlib.patches.Circle((zx, zy), radius, fill=False,
                                                  linestyle='--', color='tab:green',
                                                  label='drop zone'))
    ax_xy.set_xlabel('x east (m)')
    ax_xy.set_ylabel('y north (m)')
    ax_xy.set_aspect('equal', adjustable='datalim')
    ax_xy.legend(loc='best')
    ax_xy.set_title('trajectory')

    t, z = pick('sim_node/odom', 'z')
    ax_depth.plot(t, [-v for v in z], label='depth (sim)')
    t, cz = pick('cmd_depth', 'z')
    ax_depth.step(t, [-v for v in cz], where='post', alpha=0.7, label='depth setpoint')
    ax_depth.invert_yaxis()
    ax_depth.set_ylabel('depth (m)')
    ax_depth.legend(loc='best', fontsize='small')

    t, tilt = pick('sim_node/joint_states', 'camera_tilt')
    ax_tilt.plot(t, [math.degrees(v) for v in tilt], label='camera tilt (sim)')
    t, ct = pick('cmd_camera_tilt', 'camera_tilt')
    ax_tilt.plot(t, [math.degrees(v) for v in ct], alpha=0.7, label='command')
    ax_tilt.set_ylabel('tilt (deg)')
    ax_tilt.legend(loc='best', fontsize='small')

    t, jaw = pick('sim_node/joint_states', 'gripper')
    ax_grip.plot(t, jaw, label='jaw opening (sim)')
    t, gv = pick('cmd_gripper', 'gripper')
    ax_grip.plot(t, gv, alpha=0.7, label='gripper speed command')
    grasped = series.get('sim_node/grasped')
    if grasped:
        held = [1.0 if v['grasped'] else 0.0 for v in grasped.values]
        ax_grip.step(grasped.times, held, where='post', label='object held')
    ax_grip.set_ylabel('gripper')
    ax_grip.legend(loc='best', fontsize='small')

    t, openness = pick('hand/state', 'hand_openness')
    ax_hand.plot(t, openness, label='hand openness')
    t, state = pick('hand/state', 'hand_open')
    ax_hand.step(t, state, where='post', alpha=0.7, label='hand open (debounced)')
    ax_hand.set_ylabel('hand')
    ax_hand.set_xlabel('session time (s)')
    ax_hand.legend(loc='best', fontsize='small')

    fig.suptitle(title)
    fig.tight_layout()
    out_png.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out_png, dpi=90)
    plt.close(fig)
    return out_png
