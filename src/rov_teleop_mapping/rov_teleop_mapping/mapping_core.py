# SPDX-License-Identifier: Apache-2.0
"""What the operator wants: inputs, engagement, safety and filters around the action map.

ROS-free: the node feeds it decoded inputs with their receipt times (s, node clock) and
stamps (ns), and calls step() at every input and on its timer.
"""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
import math

import numpy as np
from rov_common.angles import (
    euler_from_quaternion,
    quaternion_multiply,
    unit_quaternion,
    wrap_angle,
)

from rov_teleop_mapping.action_map import (
    ChannelFilter,
    check_box,
    check_gain,
    dead_band,
    DEFAULT_A_MAX,
    DEFAULT_A_MIN,
    DEFAULT_U_MAX,
    DEFAULT_U_MIN,
    DEPTH,
    DIM,
    FORWARD,
    GRIPPER,
    intuitive_gain,
    LinearMap,
    TILT,
    YAW,
)

HEAD, JOY, HAND = 'head', 'joy', 'hand'
# Which input feeds each operator action (column of G).
COLUMN_SOURCE = (HEAD, HEAD, JOY, JOY, HAND)
# Inputs that carry a camera frame's stamp: each new one is worth a command at once.
CAMERA_SOURCES = (HEAD, HAND)
TOPICS = ('cmd_vel', 'cmd_depth', 'cmd_camera_tilt', 'cmd_gripper')
YAW_MODES = ('rate', 'heading')


def _default_gain() -> list[float]:
    return [float(v) for v in intuitive_gain(DEFAULT_A_MIN, DEFAULT_A_MAX, DEFAULT_U_MIN,
                                             DEFAULT_U_MAX).reshape(-1)]


@dataclass
class MappingConfig:
    """Every tunable of the mapping; units in the comments, checked by validate()."""

    gain: list[float] = field(default_factory=_default_gain)   # 25, row-major
    a_min: list[float] = field(default_factory=lambda: list(DEFAULT_A_MIN))
    a_max: list[float] = field(default_factory=lambda: list(DEFAULT_A_MAX))
    u_min: list[float] = field(default_factory=lambda: list(DEFAULT_U_MIN))
    u_max: list[float] = field(default_factory=lambda: list(DEFAULT_U_MAX))
    # Dead band per operator action, in its own units (rad, rad, stick, stick, openness).
    dead_band: list[float] = field(default_factory=lambda: [0.05, 0.08, 0.05, 0.05, 0.15])
    # Low-pass time constants (s) and rate limits (units of u per s) per robot action.
    tau: list[float] = field(default_factory=lambda: [0.15, 0.2, 0.3, 0.3, 0.3])
    rate_limit: list[float] = field(default_factory=lambda: [1.5, 1.5, 0.5, 0.6, 2.0])
    head_timeout: float = 0.5     # s
    hand_timeout: float = 0.5     # s
    joy_timeout: float = 0.5      # s
    odom_timeout: float = 0.5     # s
    depth_timeout: float = 1.0    # s
    axis_forward: int = 1
    axis_depth: int = 4
    scale_forward: float = 1.0
    scale_depth: float = 1.0
    enable_button: int = 4
    recalibrate_button: int = 3
    mode_button: int = 2          # -1 disables
    yaw_mode: str = 'rate'
    heading_kp: float = 1.0       # 1/s
    heading_scale: float = 1.0    # s: heading offset (rad) per unit of u_yaw (rad/s)
    max_depth: float = 100.0      # m
    initial_depth: float = 0.0    # m
    # Without a depth measurement nobody knows where to hold: cmd_depth waits for one.
    wait_for_depth: bool = True
    quaternion_tolerance: float = 0.1
    max_dt: float = 0.2           # s, a longer gap between steps is taken as this

    def validate(self) -> str | None:
        """Return why this configuration is unusable, or None."""
        for reason in (check_gain(self.gain), check_box(self.a_min, self.a_max, 'a_min', 'a_max'),
                       check_box(self.u_min, self.u_max, 'u_min', 'u_max')):
            if reason:
                return reason
        for name in ('dead_band', 'tau', 'rate_limit'):
            values = getattr(self, name)
            if len(values) != DIM or not all(math.isfinite(v) for v in values):
                return f'{name} needs {DIM} finite values'
        if any(v < 0.0 for v in self.dead_band):
            return 'dead_band values must be >= 0'
        for i, width in enumerate(self.dead_band):
            if width >= min(self.a_max[i], -self.a_min[i]) and self.a_min[i] < 0 < self.a_max[i]:
                return (f'dead_band[{i}] = {width:g} swallows the whole operator range '
                        f'[a_min[{i}], a_max[{i}]] = [{self.a_min[i]:g}, {self.a_max[i]:g}]')
        if any(v <= 0.0 for v in self.tau):
            return 'tau (time constants) must be > 0 s'
        if any(v <= 0.0 for v in self.rate_limit):
            return 'rate_limit values must be > 0'
        for name in ('head_timeout', 'hand_timeout', 'joy_timeout', 'odom_timeout',
                     'depth_timeout', 'heading_kp', 'heading_scale', 'max_depth', 'max_dt',
                     'quaternion_tolerance'):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                return f'{name} must be finite and > 0, got {value}'
        if not (math.isfinite(self.initial_depth) and 0.0 <= self.initial_depth
                <= self.max_depth):
            return (f'initial_depth = {self.initial_depth:g} must lie in [0, max_depth] = '
                    f'[0, {self.max_depth:g}]')
        if self.yaw_mode not in YAW_MODES:
            return f'yaw_mode must be one of {YAW_MODES}, got {self.yaw_mode!r}'
        if self.axis_forward < 0 or self.axis_depth < 0:
            return 'axis indices must be >= 0'
        if self.enable_button < 0:
            return 'enable_button must be >= 0 (the deadman is mandatory)'
        return None


@dataclass
class Command:
    """One step of output: what the node publishes."""

    engaged: bool
    camera_tilt: float        # rad, + up
    yaw_rate: float           # rad/s, + left
    forward: float            # m/s
    vertical_rate: float      # m/s, z up
    depth: float              # m, setpoint (positive down)
    depth_known: bool         # False until the setpoint has a measured depth behind it
    gripper: float            # -1 .. 1, + opens
    yaw_mode: str
    a: np.ndarray             # operator action after dead bands (missing parts 0)
    u: np.ndarray             # robot action after the map, before filters
    valid: tuple[bool, ...]   # per robot action: all its inputs fresh
    stamps: dict[str, int | None]   # ns per output topic, None when no input fed it


@dataclass
class _Source:
    stamp_ns: int = 0
    received: float | None = None

    def fresh(self, now: float, timeout: float) -> bool:
        return self.received is not None and now - self.received <= timeout

    def clear(self) -> None:
        self.received = None


class MappingCore:
    """Turns head pose, hand state, joy (and odom for heading mode) into commands."""

    def __init__(self, config: MappingConfig | None = None) -> None:
        self.config = config or MappingConfig()
        reason = self.config.validate()
        if reason:
            raise ValueError(reason)
        self._build()
        self._sources = {HEAD: _Source(), JOY: _Source(), HAND: _Source()}
        # The newest message of each input, usable or not: "no face", "no hand" and a bad
        # message are inputs too, and the commands they turn neutral carry their stamp
        # (not the gamepad's, which may be a period older).
        self._heard = {HEAD: _Source(), JOY: _Source(), HAND: _Source()}
        self._odom = _Source()
        self._depth_meas = _Source()
        self._head_q: tuple[float, ...] | None = None
        self._neutral_inv: tuple[float, ...] = (0.0, 0.0, 0.0, 1.0)
        self._axes: tuple[float, float] = (0.0, 0.0)
        self._buttons: dict[str, bool] = {'enable': False, 'recal': False, 'mode': False}
        self._openness = 0.5
        self._odom_yaw = 0.0
        self._measured_depth = 0.0
        self.depth_setpoint = self.config.initial_depth
        self.depth_known = not self.config.wait_for_depth
        self.yaw_mode = self.config.yaw_mode
        self._heading_ref: float | None = None
        self._was_engaged = False
        self._last_step: float | None = None

    def _build(self) -> None:
        c = self.config
        self.map = LinearMap(c.gain, c.a_min, c.a_max, c.u_min, c.u_max)
        old = getattr(self, 'filters', None)
        self.filters = [ChannelFilter(c.tau[i], c.rate_limit[i]) for i in range(DIM)]
        if old:
            for new, previous in zip(self.filters, old, strict=True):
                new.reset(previous.value)
        # A robot action depends on a source when its row of G reads that source's columns.
        self._row_sources = [
            {COLUMN_SOURCE[j] for j in range(DIM) if self.map.gain[i, j] != 0.0}
            for i in range(DIM)]
        # An output's stamp is the newest among the inputs feeding it; joy always does,
        # because the deadman on it lets the command through.
        rows = {'cmd_vel': (YAW, FORWARD), 'cmd_depth': (DEPTH,),
                'cmd_camera_tilt': (TILT,), 'cmd_gripper': (GRIPPER,)}
        self._topic_sources = {
            topic: tuple(sorted({JOY}.union(*(self._row_sources[r] for r in rs))))
            for topic, rs in rows.items()}

    def topics_fed_by(self, source: str) -> tuple[str, ...]:
        """Return the output topics whose value depends on this input under G."""
        return tuple(topic for topic in TOPICS if source in self._topic_sources[topic])

    def reconfigure(self, config: MappingConfig) -> str | None:
        """Adopt a new configuration; returns the reason and keeps the old one if bad."""
        reason = config.validate()
        if reason:
            return reason
        self.config = config
        self._build()
        self.depth_setpoint = min(self.depth_setpoint, config.max_depth)
        return None

    # Inputs -------------------------------------------------------------------------

    def set_head(self, q: Sequence[float], stamp_ns: int, now: float) -> bool:
        """Head orientation (x, y, z, w). A non-unit or non-finite one means "no face"."""
        self._heard[HEAD] = _Source(stamp_ns, now)
        unit = unit_quaternion(q, self.config.quaternion_tolerance)
        if unit is None:
            self._sources[HEAD].clear()
            self._head_q = None
            return False
        self._head_q = unit
        self._sources[HEAD] = _Source(stamp_ns, now)
        return True

    def set_hand(self, names: Sequence[str], positions: Sequence[float], stamp_ns: int,
                 now: float) -> str | None:
        """Hand state named values; empty means "no hand". Returns an error or None."""
        self._heard[HAND] = _Source(stamp_ns, now)
        values = dict(zip(names, positions, strict=False))
        openness = values.get('hand_openness')
        if openness is None or not math.isfinite(openness):
            openness = values.get('hand_open')   # the binary state is the fallback
        if openness is None or not math.isfinite(openness):
            self._sources[HAND].clear()
            if not names:
                return None
            return f'hand/state without a finite hand_openness or hand_open: {values}'
        self._openness = min(max(float(openness), 0.0), 1.0)
        self._sources[HAND] = _Source(stamp_ns, now)
        return None

    def set_joy(self, axes: Sequence[float], buttons: Sequence[int], stamp_ns: int,
                now: float) -> tuple[str | None, list[str]]:
        """Decode a Joy message. Returns (error or None, events such as 'recalibrate')."""
        c = self.config
        events: list[str] = []
        self._heard[JOY] = _Source(stamp_ns, now)
        needed_axis = max(c.axis_forward, c.axis_depth)
        if len(axes) <= needed_axis or len(buttons) <= c.enable_button:
            self._sources[JOY].clear()
            return (f'joy has {len(axes)} axes and {len(buttons)} buttons; need axis '
                    f'{needed_axis} and button {c.enable_button}'), events
        forward = float(axes[c.axis_forward]) * c.scale_forward
        depth = float(axes[c.axis_depth]) * c.scale_depth
        if not (math.isfinite(forward) and math.isfinite(depth)):
            self._sources[JOY].clear()
            return 'joy axes not finite', events

        def pressed(index: int) -> bool:
            return 0 <= index < len(buttons) and bool(buttons[index])

        recal, mode = pressed(c.recalibrate_button), pressed(c.mode_button)
        if recal and not self._buttons['recal']:
            events.append('recalibrate')
        if mode and not self._buttons['mode']:
            events.append('mode')
        self._buttons = {'enable': pressed(c.enable_button), 'recal': recal, 'mode': mode}
        self._axes = (forward, depth)
        self._sources[JOY] = _Source(stamp_ns, now)
        return None, events

    def set_odom_yaw(self, yaw: float, stamp_ns: int, now: float) -> None:
        if math.isfinite(yaw):
            self._odom_yaw = yaw
            self._odom = _Source(stamp_ns, now)
        else:
            self._odom.clear()

    def set_measured_depth(self, depth: float, stamp_ns: int, now: float) -> None:
        if math.isfinite(depth):
            self._measured_depth = depth
            self._depth_meas = _Source(stamp_ns, now)
        else:
            self._depth_meas.clear()

    def recalibrate(self) -> tuple[bool, str]:
        """Take the current head orientation as neutral."""
        if self._head_q is None:
            return False, 'no face: nothing to take as neutral'
        x, y, z, w = self._head_q
        self._neutral_inv = (-x, -y, -z, w)
        self._heading_ref = None
        _, pitch, yaw = euler_from_quaternion(*self._head_q)
        return True, f'neutral head pose: pitch {pitch:.3f} rad, yaw {yaw:.3f} rad'

    def toggle_yaw_mode(self) -> str:
        self.yaw_mode = 'heading' if self.yaw_mode == 'rate' else 'rate'
        self._heading_ref = None
        return self.yaw_mode

    # Step ---------------------------------------------------------------------------

    def head_angles(self) -> tuple[float, float] | None:
        """Head (pitch, yaw) relative to neutral, REP 103, or None with no face."""
        if self._head_q is None:
            return None
        _, pitch, yaw = euler_from_quaternion(*quaternion_multiply(self._neutral_inv,
                                                                   self._head_q))
        return pitch, yaw

    def fresh(self, now: float) -> dict[str, bool]:
        c = self.config
        timeouts = {HEAD: c.head_timeout, JOY: c.joy_timeout, HAND: c.hand_timeout}
        return {name: src.fresh(now, timeouts[name]) for name, src in self._sources.items()}

    def next_expiry(self, now: float) -> float | None:
        """Return when (s) the first input that is fresh at `now` goes stale, or None.

        The node wakes up then, so that a lost input turns its outputs neutral at that
        moment, not at whatever step comes next.
        """
        c = self.config
        deadlines = [src.received + timeout for src, timeout in (
            (self._sources[HEAD], c.head_timeout), (self._sources[JOY], c.joy_timeout),
            (self._sources[HAND], c.hand_timeout),
            (self._odom, c.odom_timeout if self.yaw_mode == 'heading' else None))
            if timeout is not None and src.received is not None and src.fresh(now, timeout)]
        return min(deadlines, default=None)

    def step(self, now: float) -> Command:
        """Advance filters to time now (s) and return the command."""
        c = self.config
        dt = 0.0 if self._last_step is None else min(max(now - self._last_step, 0.0), c.max_dt)
        self._last_step = now
        fresh = self.fresh(now)
        engaged = fresh[JOY] and self._buttons['enable']

        raw = [0.0] * DIM
        angles = self.head_angles() if fresh[HEAD] else None
        if angles is not None:
            # Looking up is negative REP 103 pitch, and a camera tilt command is + up.
            raw[TILT], raw[YAW] = -angles[0], angles[1]
        if fresh[JOY]:
            raw[FORWARD], raw[DEPTH] = self._axes
        if fresh[HAND]:
            raw[GRIPPER] = self._openness - 0.5
        a = np.array([dead_band(min(max(raw[i], c.a_min[i]), c.a_max[i]), c.dead_band[i],
                                c.a_min[i], c.a_max[i]) for i in range(DIM)])
        u = self.map.apply(a)
        target_u = u.tolist()

        valid = [engaged and all(fresh[s] for s in self._row_sources[i]) for i in range(DIM)]
        heading_ok = self._odom.fresh(now, c.odom_timeout)
        if self.yaw_mode == 'heading':
            if engaged and heading_ok and (self._heading_ref is None or not self._was_engaged):
                self._heading_ref = self._odom_yaw
            valid[YAW] = valid[YAW] and heading_ok and self._heading_ref is not None
            if valid[YAW]:
                target = self._heading_ref + c.heading_scale * u[YAW]
                rate = c.heading_kp * wrap_angle(target - self._odom_yaw)
                u_yaw = min(max(rate, c.u_min[YAW]), c.u_max[YAW])
            else:
                u_yaw = 0.0
        else:
            u_yaw = target_u[YAW]
        target_u[YAW] = u_yaw

        out = [0.0] * DIM
        for i, filt in enumerate(self.filters):
            if valid[i]:
                out[i] = filt.step(target_u[i], dt)
            elif i == TILT:
                out[i] = filt.value   # no face or disengaged: the camera holds its tilt
                filt.reset(filt.value)
            else:
                filt.reset(0.0)        # rates stop at once; the filters restart from rest
                out[i] = 0.0

        measured = self._depth_meas.fresh(now, c.depth_timeout)
        if engaged and valid[DEPTH] and self.depth_known:
            self.depth_setpoint -= out[DEPTH] * dt    # u_z is z up: rising lowers depth
        elif measured and not (engaged and self.depth_known):
            # Disengaged, the setpoint follows the vehicle so engaging never jumps.
            self.depth_setpoint = self._measured_depth
            self.depth_known = True
        self.depth_setpoint = min(max(self.depth_setpoint, 0.0), c.max_depth)
        self._was_engaged = engaged

        stamps = {}
        timeouts = {HEAD: c.head_timeout, JOY: c.joy_timeout, HAND: c.hand_timeout}
        heard = {src: self._heard[src].stamp_ns for src in self._heard
                 if self._heard[src].fresh(now, timeouts[src])}
        for topic, sources in self._topic_sources.items():
            fed = [heard[src] for src in sources if heard.get(src, 0) > 0]
            stamps[topic] = max(fed) if fed else None
        return Command(engaged=engaged, camera_tilt=float(out[TILT]),
                       yaw_rate=float(out[YAW]), forward=float(out[FORWARD]),
                       vertical_rate=float(out[DEPTH]), depth=float(self.depth_setpoint),
                       depth_known=self.depth_known,
                       gripper=float(out[GRIPPER]), yaw_mode=self.yaw_mode, a=a,
                       u=np.array(target_u),
                       valid=tuple(valid), stamps=stamps)
