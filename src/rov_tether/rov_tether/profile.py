# SPDX-License-Identifier: Apache-2.0
"""Tether profiles: what the relay does to each direction of the link, read from YAML.

A profile file is a mapping. Keys at the top level apply to both directions; a `forward:`
or `reverse:` mapping overrides them for one direction (forward: from the relay's listen
side to its forward target; reverse: the replies). `extends: NAME` starts from another
profile (a preset name or a file) and overrides what the file sets.

    name: lossy
    description: 200 +- 50 ms, 5 % random loss
    seed: 12                 # the relay's random numbers (loss, jitter, ...) repeat per seed
    delay_ms: 200            # one-way propagation delay
    jitter_ms: 50            # +- this much (uniform) or one standard deviation (normal)
    jitter: uniform          # uniform | normal
    loss: 0.05               # independent loss probability per packet
    burst:                   # Gilbert-Elliott: two states, per-packet transitions
      p_enter: 0.01          # good -> bad
      p_leave: 0.3           # bad -> good (mean burst length 1 / p_leave packets)
      loss_good: 0.0
      loss_bad: 1.0
    duplicate: 0.0           # probability of a second copy
    reorder: 0.0             # probability a packet is held back by reorder_delay_ms
    reorder_delay_ms: 0      # so that packets sent after it overtake it
    bandwidth_bps: 0         # bit/s, 0 unlimited (serialisation delay, FIFO)
    queue_bytes: 4096        # bytes waiting for the bandwidth cap before tail drop
    overhead_bytes: 0        # per-packet framing counted against the cap
    outages:                 # dark periods, both directions, seconds after the schedule epoch
      - {start_s: 5, duration_s: 10}
"""
from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
import math
from pathlib import Path
from typing import Any

import yaml

PRESETS = ('clean', 'lossy', 'outage', 'thin', 'radio')
DIRECTIONS = ('forward', 'reverse')


class ProfileError(ValueError):
    """A profile is malformed; the message names the file, the key and the rule."""


@dataclass(frozen=True)
class Burst:
    """Gilbert-Elliott two-state loss: per packet, move between states, then maybe lose it."""

    p_enter: float
    p_leave: float
    loss_good: float = 0.0
    loss_bad: float = 1.0

    @property
    def mean_loss(self) -> float:
        """Long-run loss rate of the chain (stationary share of the bad state)."""
        if self.p_enter + self.p_leave == 0:
            return self.loss_good
        bad = self.p_enter / (self.p_enter + self.p_leave)
        return bad * self.loss_bad + (1.0 - bad) * self.loss_good


@dataclass(frozen=True)
class Outage:
    """The link is dark from start to start + duration (s after the schedule epoch)."""

    start: float
    duration: float

    @property
    def end(self) -> float:
        return self.start + self.duration


@dataclass(frozen=True)
class Impairment:
    """What one direction of the link does to a packet (seconds, bit/s, probabilities)."""

    delay: float = 0.0
    jitter: float = 0.0
    jitter_kind: str = 'uniform'
    loss: float = 0.0
    burst: Burst | None = None
    duplicate: float = 0.0
    reorder: float = 0.0
    reorder_delay: float = 0.0
    bandwidth: float = 0.0
    queue_bytes: int = 4096
    overhead_bytes: int = 0

    @property
    def is_clean(self) -> bool:
        return (self.delay == 0 and self.jitter == 0 and self.loss == 0 and self.burst is None
                and self.duplicate == 0 and self.reorder == 0 and self.bandwidth == 0)


@dataclass(frozen=True)
class Profile:
    name: str
    description: str = ''
    seed: int = 0
    forward: Impairment = field(default_factory=Impairment)
    reverse: Impairment = field(default_factory=Impairment)
    outages: tuple[Outage, ...] = ()
    source: str = ''

    def direction(self, name: str) -> Impairment:
        return self.forward if name == 'forward' else self.reverse

    def summary(self) -> dict[str, Any]:
        """Describe the profile briefly, for reports."""
        out: dict[str, Any] = {'name': self.name, 'seed': self.seed,
                               'outages': [{'start_s': o.start, 'duration_s': o.duration}
                                           for o in self.outages]}
        for name in DIRECTIONS:
            imp = self.direction(name)
            out[name] = {'delay_ms': imp.delay * 1e3, 'jitter_ms': imp.jitter * 1e3,
                         'loss': imp.loss, 'burst_mean_loss':
                         imp.burst.mean_loss if imp.burst else 0.0,
                         'duplicate': imp.duplicate, 'reorder': imp.reorder,
                         'bandwidth_bps': imp.bandwidth}
        return out


# Per-direction keys: YAML name -> (attribute, scale to SI, low, high, type).
_DIRECTION_KEYS: dict[str, tuple[str, float, float, float, type]] = {
    'delay_ms': ('delay', 1e-3, 0.0, 60_000.0, float),
    'jitter_ms': ('jitter', 1e-3, 0.0, 60_000.0, float),
    'loss': ('loss', 1.0, 0.0, 1.0, float),
    'duplicate': ('duplicate', 1.0, 0.0, 1.0, float),
    'reorder': ('reorder', 1.0, 0.0, 1.0, float),
    'reorder_delay_ms': ('reorder_delay', 1e-3, 0.0, 60_000.0, float),
    'bandwidth_bps': ('bandwidth', 1.0, 0.0, 1e10, float),
    'queue_bytes': ('queue_bytes', 1.0, 64, 1 << 26, int),
    'overhead_bytes': ('overhead_bytes', 1.0, 0, 1024, int),
}
_BURST_KEYS = ('p_enter', 'p_leave', 'loss_good', 'loss_bad')
_TOP_KEYS = {'name', 'description', 'seed', 'extends', 'outages', 'jitter', 'burst',
             *DIRECTIONS, *_DIRECTION_KEYS}


def profiles_dir() -> Path:
    """Return the presets' folder: share/rov_tether/profiles, else the source tree's."""
    try:
        from ament_index_python.packages import get_package_share_directory
        path = Path(get_package_share_directory('rov_tether')) / 'profiles'
        if path.is_dir():
            return path
    except Exception:  # noqa: BLE001 - not installed: fall back to the source tree
        pass
    return Path(__file__).resolve().parent.parent / 'profiles'


def resolve(name_or_path: str) -> Path:
    """Return the file of a preset name (clean, lossy, ...) or of a YAML path."""
    path = Path(name_or_path)
    if path.suffix in ('.yaml', '.yml') or path.exists():
        return path
    preset = profiles_dir() / f'{name_or_path}.yaml'
    if not preset.exists():
        known = sorted(p.stem for p in profiles_dir().glob('*.yaml'))
        raise ProfileError(f'no tether profile {name_or_path!r} (presets: '
                           f'{", ".join(known)}; or give a YAML file)')
    return preset


def load(name_or_path: str) -> Profile:
    """Load and validate a profile from a preset name or a file."""
    return from_mapping(_raw(resolve(name_or_path), set()), str(resolve(name_or_path)))


def _raw(path: Path, seen: set[Path]) -> dict[str, Any]:
    real = path.resolve()
    if real in seen:
        raise ProfileError(f'{path}: extends itself in a loop')
    try:
        data = yaml.safe_load(path.read_text(encoding='utf-8'))
    except OSError as err:
        raise ProfileError(f'cannot read tether profile {path}: {err.strerror}') from None
    except yaml.YAMLError as err:
        raise ProfileError(f'{path}: not valid YAML: {str(err).splitlines()[0]}') from None
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ProfileError(f'{path}: a tether profile must be a mapping')
    base = data.get('extends')
    if base is None:
        return data
    if not isinstance(base, str):
        raise ProfileError(f'{path}: extends must be a profile name or file')
    parent_path = resolve(base) if not Path(base).suffix else (path.parent / base)
    merged = _raw(parent_path, seen | {real})
    for key, value in data.items():
        if key in DIRECTIONS and isinstance(value, dict) and isinstance(merged.get(key), dict):
            merged[key] = {**merged[key], **value}
        elif key != 'extends':
            merged[key] = value
    merged['name'] = data.get('name', path.stem)  # a child is not its parent
    return merged


def _number(where: str, key: str, value: Any, low: float, high: float, kind: type) -> Any:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ProfileError(f'{where}: {key}={value!r} must be a number')
    if not math.isfinite(value) or value < low or value > high:
        raise ProfileError(f'{where}: {key}={value!r} must be in [{low:g}, {high:g}]')
    if kind is int and float(value) != int(value):
        raise ProfileError(f'{where}: {key}={value!r} must be a whole number')
    return kind(value)


def _direction(where: str, data: Mapping[str, Any]) -> Impairment:
    values: dict[str, Any] = {}
    for key, value in data.items():
        if key == 'jitter':
            if value not in ('uniform', 'normal'):
                raise ProfileError(f'{where}: jitter={value!r} must be uniform or normal')
            values['jitter_kind'] = value
        elif key == 'burst':
            values['burst'] = _burst(where, value)
        elif key in _DIRECTION_KEYS:
            attr, scale, low, high, kind = _DIRECTION_KEYS[key]
            number = _number(where, key, value, low, high, kind)
            values[attr] = number * scale if kind is float else number
    imp = Impairment(**values)
    if imp.reorder > 0 and imp.reorder_delay <= 0:
        raise ProfileError(f'{where}: reorder needs reorder_delay_ms > 0')
    return imp


def _burst(where: str, value: Any) -> Burst | None:
    if value in (None, False):
        return None
    if not isinstance(value, dict):
        raise ProfileError(f'{where}: burst must be a mapping of {", ".join(_BURST_KEYS)}')
    unknown = set(value) - set(_BURST_KEYS)
    if unknown:
        raise ProfileError(f'{where}: burst: unknown key {sorted(unknown)[0]!r} (known: '
                           f'{", ".join(_BURST_KEYS)})')
    for key in ('p_enter', 'p_leave'):
        if key not in value:
            raise ProfileError(f'{where}: burst needs {key}')
    numbers = {k: _number(where, f'burst.{k}', v, 0.0, 1.0, float) for k, v in value.items()}
    return Burst(**numbers)


def from_mapping(data: Mapping[str, Any], source: str = '<mapping>') -> Profile:
    """Validate a profile mapping (as loaded from YAML, `extends` already merged)."""
    unknown = set(data) - _TOP_KEYS
    if unknown:
        raise ProfileError(f'{source}: unknown key {sorted(unknown)[0]!r} (known: '
                           f'{", ".join(sorted(_TOP_KEYS))})')
    common = {k: v for k, v in data.items() if k in _DIRECTION_KEYS or k in ('jitter', 'burst')}
    directions = {}
    for name in DIRECTIONS:
        own = data.get(name) or {}
        if not isinstance(own, dict):
            raise ProfileError(f'{source}: {name} must be a mapping of per-direction keys')
        bad = set(own) - set(_DIRECTION_KEYS) - {'jitter', 'burst'}
        if bad:
            raise ProfileError(f'{source}: {name}: unknown key {sorted(bad)[0]!r}')
        directions[name] = _direction(f'{source} ({name})', {**common, **own})
    outages = []
    for i, item in enumerate(data.get('outages') or []):
        if not isinstance(item, dict) or set(item) != {'start_s', 'duration_s'}:
            raise ProfileError(f'{source}: outages[{i}] must be {{start_s: S, duration_s: S}}')
        start = _number(source, f'outages[{i}].start_s', item['start_s'], 0.0, 1e6, float)
        duration = _number(source, f'outages[{i}].duration_s', item['duration_s'], 0.0, 1e6,
                           float)
        outages.append(Outage(start, duration))
    outages.sort(key=lambda o: o.start)
    for a, b in zip(outages, outages[1:]):
        if b.start < a.end:
            raise ProfileError(f'{source}: outages overlap at {b.start:g} s')
    seed = data.get('seed', 0)
    if isinstance(seed, bool) or not isinstance(seed, int):
        raise ProfileError(f'{source}: seed={seed!r} must be an integer')
    name = data.get('name', Path(source).stem)
    return Profile(name=str(name), description=str(data.get('description', '')), seed=seed,
                   forward=directions['forward'], reverse=directions['reverse'],
                   outages=tuple(outages), source=source)
