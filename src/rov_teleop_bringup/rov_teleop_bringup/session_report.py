# SPDX-License-Identifier: Apache-2.0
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

from rov_teleop_bringup.golden import EXTRACTORS, load_series, Series
from rov_teleop_bringup.run_bag import RunBag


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
    # The vehicle's events, [time s from the session's start, what], and one line on why
    # the objects were or were not delivered (vehicle_events, delivery_reason).
    events: list[tuple[float, str]] = field(default_factory=list)
    delivery: str = ''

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
        if self.delivery:
            lines.append(f'delivery            {self.delivery}')
        if self.events:
            lines.append('vehicle events      (s from the session start)')
            lines += [f'  {t:8.1f} s  {text}' for t, text in self.events]
        if self.domain_id is not None:
            lines.append(f'ROS domain          {self.domain_id} ({self.domain_source})')
        lines.append(f'bridge respawns     {self.bridge_respawns}')
        return '\n'.join(lines)


def _percentile(values: list[float], q: float) -> float:
    ordered = sorted(values)
    index = min(len(ordered) - 1, max(0, int(round(q * (len(ordered) - 1)))))
    return ordered[index]


def _vehicle_odom(bag: RunBag) -> Series:
    """Return the bridge's /odom on the session clock, as load_series puts ground truth."""
    extract = EXTRACTORS['sim_node/odom'][1]
    references = bag.ending('head/pose')
    odom = Series('resampled')
    if not references:
        return odom
    t0 = references[0][0]
    for t, msg in bag.ending('/odom'):
        odom.times.append(t - t0)
        odom.stamps.append(None)
        odom.values.append(extract(msg))
    return odom


def _latencies(bag: RunBag) -> list[float]:
    # Velocity, tilt and gripper commands carry the stamp of the camera frame (or bag
    # message) that caused them; depth setpoints follow telemetry, so they are left out.
    samples = bag.ending(*(f'command_latency/{kind}' for kind in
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


def summarise(bag: Path | RunBag, world: World | None = None
              ) -> tuple[RunSummary, dict[str, Series]]:
    world = world or World()
    bag = RunBag.of(bag)    # one pass over the file for every question below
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
    objects = bag.ending('sim_node/objects')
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
    summary.events = vehicle_events(bag)
    summary.delivery = delivery_reason(summary, grasped, summary.events)
    lat = _latencies(bag)
    if lat:
        summary.latency_ms = {'p50': _percentile(lat, 0.5) * 1e3,
                              'p99': _percentile(lat, 0.99) * 1e3,
                              'max': max(lat) * 1e3, 'n': float(len(lat))}
    return summary, series


# The vehicle's STATUSTEXTs that are events of the summary: its failsafes raised and
# cleared (ArduSub's words, which rov_sim speaks; docs/rov_sim.md). Arming, disarming and
# the mode come from vehicle/state, which also sees what a cut link kept from us.
FAILSAFE_TEXTS = ('lost manual control', 'pilot input restored', 'heartbeat lost',
                  'failsafe', 'leak detected')


def _session_start(bag: RunBag) -> float | None:
    references = bag.ending('head/pose')
    return references[0][0] if references else None


def vehicle_events(bag: Path | RunBag) -> list[tuple[float, str]]:
    """Return the vehicle's events, (s from the session's start, text), in time order.

    From the bridge's vehicle/state (link lost and back, armed and disarmed, mode changes)
    and vehicle/status_text (failsafes raised and cleared). Before the session, only the
    last state counts (what the vehicle was when the session started).
    """
    bag = RunBag.of(bag)
    t0 = _session_start(bag)
    if t0 is None:
        return []
    events: list[tuple[float, str]] = []
    last: dict[str, str] = {}
    for t, msg in bag.ending('vehicle/state'):
        values = {kv.key: kv.value for kv in msg.values}
        connected = values.get('connected')
        if connected != last.get('connected'):
            last['connected'] = connected
            events.append((t - t0, 'vehicle connected' if connected == 'true'
                           else f'link lost ({msg.message})'))
        if connected != 'true':
            continue  # armed and mode as last heard: a lost link tells nothing new
        if values.get('armed') != last.get('armed'):
            last['armed'] = values.get('armed')
            events.append((t - t0, 'armed' if last['armed'] == 'true' else 'disarmed'))
        if values.get('mode') != last.get('mode'):
            last['mode'] = values.get('mode')
            events.append((t - t0, f'mode {str(last["mode"]).upper()}'))
    for t, msg in bag.ending('vehicle/status_text'):
        if any(key in msg.msg.lower() for key in FAILSAFE_TEXTS):
            events.append((t - t0, f'"{msg.msg}"'))
    events.sort(key=lambda e: e[0])
    before = [e for e in events if e[0] < 0.0]
    kept: dict[str, tuple[float, str]] = {}
    for t, text in before:  # the state at the start: the last of each kind, in order
        kind = ('mode' if text.startswith('mode') else 'arm' if text in ('armed', 'disarmed')
                else 'link' if text.startswith(('link', 'vehicle')) else text)
        kept.pop(kind, None)
        kept[kind] = (t, text)
    return [(0.0, text) for _, text in kept.values()] + [e for e in events if e[0] >= 0.0]


def delivery_reason(summary: 'RunSummary', grasped: Series | None,
                    events: list[tuple[float, str]]) -> str:
    """Say in one line why the objects were, or were not, delivered to the drop zone."""
    if summary.delivered is None:
        return 'unknown: no simulator ground truth says what the jaws hold'
    changes = list(zip(grasped.times, [v['grasped'] for v in grasped.values])) \
        if grasped else []
    grabs = [(t, name) for t, name in changes if name and t >= 0.0]
    if summary.delivered:
        released = [t for t, name in changes if not name and grabs and t > grabs[0][0]]
        when = f', released there at {released[-1]:.1f} s' if released else ''
        return (f'{", ".join(summary.delivered)} delivered: grasped at {grabs[0][0]:.1f} s'
                f'{when}' if grabs else f'{", ".join(summary.delivered)} in the drop zone')
    held = changes[-1][1] if changes else ''
    state = (f', with {held} still in the jaws' if held else
             ', before anything was grasped' if not grabs else '')
    disarms = [t for t, text in events if text == 'disarmed' and t >= 0.0]
    if disarms and not any(text == 'armed' and t > disarms[-1] for t, text in events):
        t = disarms[-1]
        lost = [e for e in events if e[1].startswith('link lost') and e[0] <= t]
        back = [e for e in events if e[1] == 'vehicle connected' and lost and
                lost[-1][0] <= e[0] <= t + 0.5]
        said = [text for s, text in events if text.startswith('"') and t - 1.0 <= s <= t + 0.5]
        if lost and back:
            why = (f'it came back disarmed at {back[-1][0]:.1f} s after the link was lost at '
                   f'{lost[-1][0]:.1f} s (its failsafes disarm it when pilot input and '
                   'heartbeats stop)')
        else:
            why = f'the vehicle disarmed at {t:.1f} s' + (f' ({said[0]})' if said else '')
        return f'not delivered: {why} and was not armed again{state}'
    if not grabs:
        return 'not delivered: nothing was grasped'
    return (f'not delivered: {held} still held at the end' if held else
            'not delivered: released outside the drop zone')


def engaged_share(engaged: Series, end: float) -> float:
    """Return the share of the session the operator was engaged, weighted by time.

    `engaged` is latched and published on change: each value holds until the next one,
    the last until the session's end (when known), so counting messages would weigh a
    short disengage as much as a long engaged stretch.
    """
    times, values = engaged.times, [bool(v['engaged']) for v in engaged.values]
    end = max(end, times[-1])
    # From the session's start (time 0, its first head pose), not from the recorder's:
    # the latched state before it covers the start-up, whose length is not the session's
    # (on simulated time a --rate 5 run's start-up counts five times).
    start = max(0.0, times[0]) if times[0] < end else times[0]
    span = end - start
    if span <= 0.0:
        return float(values[-1])
    held = [max(0.0, b - max(a, start)) for a, b in zip(times, [*times[1:], end])]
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
