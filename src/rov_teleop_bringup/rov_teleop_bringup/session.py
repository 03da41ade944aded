# SPDX-License-Identifier: Apache-2.0
"""Generate the scripted operator session bag (landmark level), deterministically.

A scripted operator approaches, dives, tilts the camera, grasps an object, carries it and
releases it, over 72 s. The bag holds what the perception front end and the joystick
would publish (docs/interfaces.md): `hand/landmarks` (geometry_msgs/PoseArray, 21
MediaPipe landmarks in pixels of a mirrored 640x480 image), `head/pose`
(geometry_msgs/PoseStamped) at the 30 Hz camera rate, and `joy` (sensor_msgs/Joy) at
25 Hz. It includes a face-loss and a hand-loss episode and one NaN glitch. ROS-free:
messages are serialized with the rosbags typestore.

The same seed gives the same values on any machine: the geometry is scalar Python float
arithmetic (IEEE 754, one rounding per operation), not numpy's vectorised kernels, whose
last bits differ by CPU (a matrix product once changed 641 of 6,123 messages in the last
bit of a double). The noise comes from numpy's PCG64 generator, which is bit-stable.
The compressed bytes depend on the zstd build, so sessions are compared by their decoded
messages, not byte for byte (see `compare_sessions`).
"""
from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from itertools import zip_longest
import json
import math
from pathlib import Path
import shutil

import numpy as np
from rov_bag_tools.bagio import BagError, BagReader, BagWriter, jazzy_typestore, SENSOR_QOS
from rov_common.angles import quaternion_from_euler

# 2026-01-01T12:00:00Z: a fixed epoch keeps the bag byte for byte reproducible.
EPOCH_NS = 1_767_268_800 * 10**9
DURATION = 72.0

# (start s, end s, what): the script, also stored in the bag's custom_data.
EPISODES = [
    (0.0, 2.0, 'idle: face seen, no hand, enable released'),
    (2.0, 66.0, 'enable button held'),
    (3.0, 14.0, 'approach: forward stick 0.6, head looks left then right'),
    (15.0, 24.0, 'dive: depth stick down (-0.7)'),
    (25.0, 30.0, 'tilt the camera down: head pitch +0.3 rad (nod down)'),
    (31.0, 32.2, 'face loss: head/pose orientation all zeros'),
    (33.0, 40.5, 'hand raised, open; slow approach (forward 0.2)'),
    (40.5, 41.5, 'grasp: hand closes to a fist'),
    (41.5, 55.0, 'carry: fist held, forward 0.5, head yaw left, rise (depth stick +0.5)'),
    (47.0, 47.8, 'hand loss: hand/landmarks poses empty'),
    (50.0, 50.034, 'NaN glitch: one camera frame with NaN in head pose and one landmark'),
    (55.0, 56.0, 'release: hand opens'),
    (56.5, 60.0, 'look up (head pitch -0.2 rad), back off (forward -0.3)'),
    (60.0, 72.0, 'hand lowered (no hand)'),
    (66.0, 72.0, 'enable released, idle'),
]

# MediaPipe order: wrist, then thumb (CMC MCP IP TIP), index, middle, ring, pinky.
# Finger bases (x right, y toward the fingers) in palm lengths, for a right hand with the
# palm toward the camera as the mirrored image shows it: the thumb is on the image's left.
_BASES = {'index': (-0.24, 0.93), 'middle': (-0.06, 1.0), 'ring': (0.12, 0.94),
          'pinky': (0.28, 0.83)}
_SEGMENTS = {'index': (0.45, 0.27, 0.22), 'middle': (0.50, 0.30, 0.23),
             'ring': (0.46, 0.28, 0.22), 'pinky': (0.36, 0.22, 0.20)}
_SPREAD = {'index': -0.12, 'middle': 0.0, 'ring': 0.1, 'pinky': 0.22}  # rad, open hand
_FIST = (math.radians(85), math.radians(105), math.radians(65))  # MCP, PIP, DIP
_OPEN = (math.radians(4), math.radians(5), math.radians(3))


def smoothstep(t: float, t0: float, t1: float) -> float:
    """0 before t0, 1 after t1, a smooth ramp between."""
    if t <= t0:
        return 0.0
    if t >= t1:
        return 1.0
    x = (t - t0) / (t1 - t0)
    return x * x * (3 - 2 * x)


def pulse(t: float, t0: float, t1: float, ramp: float = 0.5) -> float:
    """1 inside [t0, t1] with smooth ramps of `ramp` seconds, 0 outside."""
    return smoothstep(t, t0, t0 + ramp) * (1.0 - smoothstep(t, t1 - ramp, t1))


def hand_model(openness: float) -> np.ndarray:
    """21 landmarks (x right, y up, z toward the camera) in palm lengths, wrist at 0.

    openness 1 is a flat open hand, 0 a fist; the joints blend between the two poses.
    """
    c = 1.0 - float(np.clip(openness, 0.0, 1.0))
    points = np.zeros((21, 3))
    # Thumb: swings across the palm and toward the camera as the hand closes.
    base = np.array([-0.20, 0.22, 0.0])
    heading = math.radians(140 - 75 * c)  # direction in the image plane, from +x
    lift = math.radians(10 + 35 * c)  # toward the camera
    bend = (0.0, math.radians(5 + 35 * c), math.radians(5 + 45 * c))
    lengths = (0.34, 0.30, 0.25)
    points[1] = base
    p = base
    for j in range(3):
        ang = heading - bend[j] * 1.2
        d = (math.cos(ang) * math.cos(lift), math.sin(ang) * math.cos(lift),
             math.sin(lift + bend[j]))
        norm = math.sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2])
        p = p + np.array([lengths[j] * d[0] / norm, lengths[j] * d[1] / norm,
                          lengths[j] * d[2] / norm])
        points[2 + j] = p
    for k, name in enumerate(('index', 'middle', 'ring', 'pinky')):
        bx, by = _BASES[name]
        spread = _SPREAD[name] * (1.0 - 0.7 * c)
        p = np.array([bx, by, 0.0])
        points[5 + 4 * k] = p
        theta = 0.0
        for j, length in enumerate(_SEGMENTS[name]):
            theta += _OPEN[j] + (_FIST[j] - _OPEN[j]) * c
            d = np.array([math.sin(spread) * math.cos(theta), math.cos(spread) * math.cos(theta),
                          math.sin(theta)])
            p = p + length * d
            points[6 + 4 * k + j] = p
    return points


def quaternion(yaw: float, pitch: float, roll: float = 0.0) -> tuple[float, float, float, float]:
    """(x, y, z, w) of Rz(yaw) Ry(pitch) Rx(roll), in the session's argument order."""
    return quaternion_from_euler(roll, pitch, yaw)


@dataclass
class SessionConfig:
    """Knobs of the generator; defaults make the committed bag."""

    seed: int = 7
    camera_rate: float = 30.0
    joy_rate: float = 25.0
    width: int = 640
    height: int = 480
    forward_axis: int = 1
    depth_axis: int = 4
    enable_button: int = 4
    num_axes: int = 6
    num_buttons: int = 11
    palm_px: float = 95.0  # wrist to middle-finger base in pixels, hand about 0.5 m away
    jitter_px: float = 1.2
    latency_s: float = 0.02  # camera frame to landmarks: the receive time in the bag
    frame_id: str = 'camera'


class OperatorScript:
    """The operator's inputs as functions of time (s from the session start)."""

    def __init__(self, config: SessionConfig) -> None:
        self.config = config
        rng = np.random.default_rng(config.seed)
        self.rng = rng
        self.phases = rng.uniform(0, 2 * math.pi, 12)

    def _wander(self, t: float, k: int, amp: float, freq: float) -> float:
        return amp * math.sin(2 * math.pi * freq * t + self.phases[k])

    def enable(self, t: float) -> bool:
        return 2.0 <= t < 66.0

    def forward(self, t: float) -> float:
        return (0.6 * pulse(t, 3.0, 14.0, 1.0) + 0.2 * pulse(t, 34.0, 40.0, 0.5)
                + 0.5 * pulse(t, 43.0, 54.0, 1.0) - 0.3 * pulse(t, 57.0, 61.0, 0.7))

    def depth(self, t: float) -> float:
        """Depth stick, + up (shallower), - down (deeper)."""
        return -0.7 * pulse(t, 15.0, 24.0, 1.0) + 0.5 * pulse(t, 48.0, 53.0, 0.8)

    def yaw(self, t: float) -> float:
        return (0.35 * pulse(t, 6.0, 9.0, 0.6) - 0.3 * pulse(t, 10.0, 12.5, 0.6)
                + 0.25 * pulse(t, 45.0, 50.5, 0.8) + self._wander(t, 0, 0.02, 0.3))

    def pitch(self, t: float) -> float:
        return (0.3 * pulse(t, 25.0, 30.0, 1.0) + 0.2 * pulse(t, 29.0, 43.0, 1.0)
                - 0.2 * pulse(t, 56.5, 60.0, 0.8) + self._wander(t, 1, 0.015, 0.23))

    def face_seen(self, t: float) -> bool:
        return not 31.0 <= t < 32.2

    def hand_seen(self, t: float) -> bool:
        return 33.0 <= t < 60.0 and not 47.0 <= t < 47.8

    def openness(self, t: float) -> float:
        closed = smoothstep(t, 40.5, 41.5) * (1.0 - smoothstep(t, 55.0, 56.0))
        return 1.0 - 0.95 * closed

    def glitch(self, t: float, dt: float) -> bool:
        return 50.0 <= t < 50.0 + dt


class SessionGenerator:
    """Turn the script into serialized messages: (topic, receive ns, CDR bytes)."""

    def __init__(self, config: SessionConfig | None = None) -> None:
        self.config = config or SessionConfig()
        self.script = OperatorScript(self.config)
        self.store = jazzy_typestore()
        t = self.store.types
        self.Header, self.Time = t['std_msgs/msg/Header'], t['builtin_interfaces/msg/Time']
        self.Pose, self.Point = t['geometry_msgs/msg/Pose'], t['geometry_msgs/msg/Point']
        self.Quat = t['geometry_msgs/msg/Quaternion']
        self.PoseArray = t['geometry_msgs/msg/PoseArray']
        self.PoseStamped = t['geometry_msgs/msg/PoseStamped']
        self.Joy = t['sensor_msgs/msg/Joy']

    def header(self, stamp_ns: int, frame_id: str):
        sec, nsec = divmod(stamp_ns, 10**9)
        return self.Header(stamp=self.Time(sec=sec, nanosec=nsec), frame_id=frame_id)

    def serialize(self, msg) -> bytes:
        return bytes(self.store.serialize_cdr(msg, msg.__msgtype__))

    def landmarks_px(self, t: float) -> np.ndarray:
        """Return the 21 landmarks in pixels (x right, y down, z: MediaPipe depth x width)."""
        cfg, s = self.config, self.script
        rng = s.rng
        pts = hand_model(s.openness(t))
        roll = 0.15 + s._wander(t, 2, 0.08, 0.17)
        c, n = math.cos(roll), math.sin(roll)
        # The roll about the camera axis, one point at a time (see the module docstring).
        pts = np.array([(x * c - y * n, x * n + y * c, z) for x, y, z in pts.tolist()])
        scale = cfg.palm_px * (1.0 + s._wander(t, 3, 0.05, 0.11))
        cx = 0.62 * cfg.width + s._wander(t, 4, 14.0, 0.21) + s._wander(t, 5, 5.0, 0.9)
        cy = 0.78 * cfg.height + s._wander(t, 6, 10.0, 0.17) + s._wander(t, 7, 4.0, 1.1)
        px = np.empty((21, 3))
        px[:, 0] = cx + scale * pts[:, 0]
        px[:, 1] = cy - scale * pts[:, 1]
        # MediaPipe z: smaller is nearer the camera, relative to the wrist, in x's scale.
        px[:, 2] = -scale * pts[:, 2]
        px += rng.normal(0.0, cfg.jitter_px, px.shape) * np.array([1.0, 1.0, 2.0])
        return px

    def camera_messages(self, k: int) -> list[tuple[str, int, bytes]]:
        cfg, s = self.config, self.script
        dt = 1.0 / cfg.camera_rate
        t = k * dt
        stamp = EPOCH_NS + round(t * 1e9)
        received = stamp + round(cfg.latency_s * 1e9)
        glitch = s.glitch(t, dt)
        poses = []
        if s.hand_seen(t):
            px = self.landmarks_px(t)
            if glitch:
                px[8, 0] = float('nan')
            ident = self.Quat(x=0.0, y=0.0, z=0.0, w=1.0)
            poses = [self.Pose(position=self.Point(x=float(x), y=float(y), z=float(z)),
                               orientation=ident) for x, y, z in px]
        hand = self.PoseArray(header=self.header(stamp, cfg.frame_id), poses=poses)
        rng = s.rng
        if s.face_seen(t):
            q = quaternion(s.yaw(t) + rng.normal(0, 0.006), s.pitch(t) + rng.normal(0, 0.006),
                           rng.normal(0, 0.01))
            position = self.Point(x=0.02 + s._wander(t, 8, 0.01, 0.1),
                                  y=-0.05 + s._wander(t, 9, 0.008, 0.13),
                                  z=0.65 + s._wander(t, 10, 0.02, 0.07))
        else:
            q = (0.0, 0.0, 0.0, 0.0)
            position = self.Point(x=0.0, y=0.0, z=0.0)
        if glitch:
            q = (float('nan'), q[1], q[2], q[3])
        head = self.PoseStamped(
            header=self.header(stamp, cfg.frame_id),
            pose=self.Pose(position=position,
                           orientation=self.Quat(x=q[0], y=q[1], z=q[2], w=q[3])))
        return [('/hand/landmarks', received, self.serialize(hand)),
                ('/head/pose', received, self.serialize(head))]

    def joy_at(self, t: float, forward: float, depth: float, enabled: bool
               ) -> tuple[str, int, bytes]:
        """Return the Joy message of a gamepad at session time t (s) in this layout."""
        cfg = self.config
        stamp = EPOCH_NS + round(t * 1e9)
        axes = np.zeros(cfg.num_axes, dtype=np.float32)
        if cfg.num_axes > 5:  # triggers rest at +1 with the SDL game-controller layout
            axes[2] = axes[5] = 1.0
        axes[cfg.forward_axis] = forward
        axes[cfg.depth_axis] = depth
        axes = np.clip(axes, -1.0, 1.0)
        buttons = [0] * cfg.num_buttons
        buttons[cfg.enable_button] = int(enabled)
        joy = self.Joy(header=self.header(stamp, 'joy'), axes=axes,
                       buttons=np.array(buttons, dtype=np.int32))
        return '/joy', stamp + 1_000_000, self.serialize(joy)

    def joy_message(self, k: int) -> tuple[str, int, bytes]:
        s = self.script
        t = k / self.config.joy_rate
        forward, depth = s.forward(t), s.depth(t)
        # A thumb on a stick is never perfectly still while it holds a deflection.
        forward += s.rng.normal(0, 0.01) if forward else 0.0
        depth += s.rng.normal(0, 0.01) if depth else 0.0
        return self.joy_at(t, forward, depth, s.enable(t))

    def messages(self) -> list[tuple[str, int, bytes]]:
        """Every message of the session in receive-time order."""
        cfg = self.config
        out = []
        for k in range(int(DURATION * cfg.camera_rate) + 1):
            out += self.camera_messages(k)
        for k in range(int(DURATION * cfg.joy_rate) + 1):
            out.append(self.joy_message(k))
        out.sort(key=lambda item: (item[1], item[0]))
        return out


TOPICS = {'/hand/landmarks': 'geometry_msgs/msg/PoseArray',
          '/head/pose': 'geometry_msgs/msg/PoseStamped',
          '/joy': 'sensor_msgs/msg/Joy'}


def clear_output(out: Path, force: bool) -> None:
    """Make room for a new bag at out: only an existing bag, and only with force."""
    if out.exists():
        if not force:
            raise BagError(f'{out} exists; pass --force to regenerate it')
        if not (out / 'metadata.yaml').exists():
            raise BagError(f'{out} exists and is not a bag; not removing it')
        shutil.rmtree(out)


def write_session(out: str | Path, config: SessionConfig | None = None,
                  force: bool = False) -> dict[str, int]:
    """Write the session bag (mcap, zstd chunks); returns the message count per topic."""
    out = Path(out)
    config = config or SessionConfig()
    clear_output(out, force)
    generator = SessionGenerator(config)
    writer = BagWriter(out, storage='mcap', compress=True, flush_interval=3600.0)
    for name, msgtype in TOPICS.items():
        writer.add_topic(name, msgtype, [SENSOR_QOS])
    writer.set_custom_data('rov_sim.session', json.dumps(
        {'seed': config.seed, 'forward_axis': config.forward_axis,
         'depth_axis': config.depth_axis, 'depth_axis_up': 'shallower',
         'enable_button': config.enable_button, 'image': [config.width, config.height],
         'episodes': EPISODES}, sort_keys=True))
    for topic, stamp, data in generator.messages():
        writer.write(topic, stamp, data)
    writer.close()
    return dict(writer.counts)


def _flatten(value, prefix: str = '') -> Iterator[tuple[str, object]]:
    """Yield (field path, leaf value) of a decoded message, arrays element by element."""
    if hasattr(value, '__dataclass_fields__'):
        for name in value.__dataclass_fields__:
            yield from _flatten(getattr(value, name), f'{prefix}.{name}' if prefix else name)
    elif isinstance(value, (list, tuple, np.ndarray)):
        for i, item in enumerate(value):
            yield from _flatten(item, f'{prefix}[{i}]')
    else:
        yield prefix, value.item() if isinstance(value, np.generic) else value


def _same(a: object, b: object, tolerance: float) -> bool:
    if isinstance(a, float) and isinstance(b, float):
        if math.isnan(a) or math.isnan(b):
            return math.isnan(a) and math.isnan(b)
        return abs(a - b) <= tolerance * max(1.0, abs(a), abs(b))
    return a == b


def compare_sessions(a: str | Path, b: str | Path, tolerance: float = 1e-12) -> list[str]:
    """Compare two session bags message by message; return the differences (empty: same).

    Topics, types, order, receive times and every integer and string field must be
    equal; floats may differ by `tolerance` relative (1e-12: last-bit differences of a
    double, about 1e-16 relative, pass; any change of the script fails). At most the
    first ten differences are listed, each naming the message and the field.
    """
    store = jazzy_typestore()
    problems: list[str] = []
    with BagReader(a) as ra, BagReader(b) as rb:
        types_a = {n: t.msgtype for n, t in ra.topics.items()}
        types_b = {n: t.msgtype for n, t in rb.topics.items()}
        if types_a != types_b:
            return [f'topics differ: {types_a} != {types_b}']
        count = 0
        for ma, mb in zip_longest(ra.messages(), rb.messages()):
            if ma is None or mb is None:
                problems.append(f'message {count}: one bag ends here '
                                f'({ra.message_count} vs {rb.message_count} messages)')
                break
            where = f'message {count} ({ma.topic} at {ma.stamp_ns} ns)'
            if (ma.topic, ma.stamp_ns) != (mb.topic, mb.stamp_ns):
                problems.append(f'{where}: the other bag has {mb.topic} at {mb.stamp_ns} ns')
            elif ma.data != mb.data:
                fa = list(_flatten(store.deserialize_cdr(ma.data, ma.msgtype)))
                fb = list(_flatten(store.deserialize_cdr(mb.data, mb.msgtype)))
                if [k for k, _ in fa] != [k for k, _ in fb]:
                    problems.append(f'{where}: different fields or array lengths')
                else:
                    for (key, va), (_, vb) in zip(fa, fb):
                        if not _same(va, vb, tolerance):
                            problems.append(f'{where}: {key} {va!r} != {vb!r}')
                            break
            count += 1
            if len(problems) >= 10:
                break
    return problems


def mapping_defaults(path: str | Path | None = None) -> dict[str, int]:
    """Joy indices from rov_teleop_mapping's mapping.yaml (installed or given), if found."""
    if path is None:
        try:
            from ament_index_python.packages import get_package_share_directory
            path = Path(get_package_share_directory('rov_teleop_mapping')) / 'config' / \
                'mapping.yaml'
        except Exception:  # noqa: BLE001 - no ament index or package: keep our defaults
            return {}
    path = Path(path)
    if not path.is_file():
        return {}
    import yaml
    try:
        params = yaml.safe_load(path.read_text())['mapping_node']['ros__parameters']
    except (yaml.YAMLError, KeyError, TypeError) as err:
        raise BagError(f'cannot read Joy indices from {path}: {err}') from None
    keys = {'axis_forward': 'forward_axis', 'axis_depth': 'depth_axis',
            'enable_button': 'enable_button'}
    return {ours: int(params[theirs]) for theirs, ours in keys.items() if theirs in params}
