# SPDX-License-Identifier: Apache-2.0
"""Training augmentation on preprocessed keypoint rows: the variation between recordings.

Each row is 21 wrist-relative (x, y) points divided by their largest absolute value
(preprocess.py). The transforms act on the points and the row is normalised again, so an
augmented row is one the preprocessing could have produced:

- ``mirror``: x -> -x, the other hand (a recording of right hands teaches left hands);
- ``rotation``: in-plane rotation about the wrist, uniform in +-rotation_deg;
- ``aspect``: x and y stretched against each other by up to a factor ``1 + aspect``
  (another camera's pixel aspect, a hand tilted toward or away from the camera);
- ``scale``: the hand redrawn at a random size in pixels (``scale_px``, its largest
  offset from the wrist) and truncated to integer pixels, as the recording app did. A
  uniform scale alone changes nothing after the division by the maximum; what differs
  between a hand 40 px and one 300 px across is the pixel grid;
- ``jitter``: Gaussian noise on every landmark, sigma = ``jitter`` times the hand size
  (MediaPipe's frame-to-frame noise).

Every row is augmented with probability ``probability`` (the rest stay as recorded); all
randomness comes from the numpy Generator passed in, so a seed gives the same rows.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass, fields, replace
import math
from typing import Any

import numpy as np

# Name -> the field values that switch one augmentation on (the recipe's magnitudes).
AUGMENTATIONS = ('mirror', 'rotation', 'aspect', 'scale', 'jitter')


@dataclass(frozen=True)
class AugmentConfig:
    """Which augmentations run and how strong; all off by default (plain training)."""

    mirror: bool = False
    rotation_deg: float = 0.0
    aspect: float = 0.0
    scale_px: tuple[float, float] | None = None
    jitter: float = 0.0
    probability: float = 0.5

    def validate(self) -> str | None:
        """Return why this configuration is unusable, or None."""
        for name in ('rotation_deg', 'aspect', 'jitter', 'probability'):
            value = getattr(self, name)
            if not math.isfinite(value) or value < 0.0:
                return f'{name} must be finite and >= 0, got {value}'
        if self.probability > 1.0:
            return f'probability must be <= 1, got {self.probability}'
        if self.rotation_deg > 180.0:
            return f'rotation_deg must be <= 180, got {self.rotation_deg}'
        if self.scale_px is not None:
            low, high = self.scale_px
            if not 2.0 <= low <= high:
                return f'scale_px must be (low, high) with 2 <= low <= high, got {self.scale_px}'
        return None

    @property
    def active(self) -> tuple[str, ...]:
        """Names of the augmentations switched on."""
        on = {'mirror': self.mirror, 'rotation': self.rotation_deg > 0.0,
              'aspect': self.aspect > 0.0, 'scale': self.scale_px is not None,
              'jitter': self.jitter > 0.0}
        return tuple(name for name in AUGMENTATIONS if on[name] and self.probability > 0.0)

    def to_dict(self) -> dict[str, Any]:
        out = asdict(self)
        out['scale_px'] = list(self.scale_px) if self.scale_px is not None else None
        return out

    @classmethod
    def from_dict(cls, values: dict[str, Any]) -> AugmentConfig:
        known = {f.name for f in fields(cls)}
        values = {k: v for k, v in values.items() if k in known}
        if values.get('scale_px') is not None:
            values['scale_px'] = tuple(float(v) for v in values['scale_px'])
        return cls(**values)


# The magnitudes each augmentation has when it is switched on by name (the ablation's
# and the recipe's). Rotation covers every in-plane angle: the recordings hold hands
# pointing every way, not only up.
STRENGTHS: dict[str, dict[str, Any]] = {
    'mirror': {'mirror': True},
    'rotation': {'rotation_deg': 180.0},
    'aspect': {'aspect': 0.2},
    'scale': {'scale_px': (25.0, 250.0)},
    'jitter': {'jitter': 0.03},
}


def config_with(names: tuple[str, ...] | list[str], probability: float = 0.5
                ) -> AugmentConfig:
    """Return an AugmentConfig with the named augmentations on at their STRENGTHS."""
    config = AugmentConfig(probability=probability)
    for name in names:
        if name not in STRENGTHS:
            raise ValueError(f'unknown augmentation {name!r}; known: {", ".join(AUGMENTATIONS)}')
        config = replace(config, **STRENGTHS[name])
    return config


def normalise_rows(points: np.ndarray) -> np.ndarray:
    """(N, 21, 2) points -> (N, 42) rows: relative to the wrist, divided by max |v|."""
    rel = points - points[:, :1]
    flat = rel.reshape(len(points), -1)
    scale = np.max(np.abs(flat), axis=1, keepdims=True)
    return flat / np.maximum(scale, 1e-12)


def augment_rows(rows: np.ndarray, config: AugmentConfig,
                 rng: np.random.Generator) -> np.ndarray:
    """Return an augmented copy of (N, 42) preprocessed rows (float64)."""
    rows = np.asarray(rows, dtype=np.float64)
    n = len(rows)
    if not config.active or n == 0:
        return rows.copy()
    pts = rows.reshape(n, 21, 2).copy()
    # Draw every random number whatever the row's fate, so that the stream (and so the
    # result) of one augmentation does not depend on which others are switched on.
    chosen = rng.random(n) < config.probability
    flip = rng.random(n) < 0.5
    angle = np.radians(rng.uniform(-1.0, 1.0, n) * config.rotation_deg)
    log_aspect = rng.uniform(-1.0, 1.0, n) * math.log1p(config.aspect)
    noise = rng.standard_normal((n, 21, 2))
    low, high = config.scale_px or (1.0, 1.0)
    size = np.exp(rng.uniform(math.log(low), math.log(high), n))
    sub_pixel = rng.random((n, 21, 2))

    if config.mirror:
        pts[:, :, 0] = np.where((chosen & flip)[:, None], -pts[:, :, 0], pts[:, :, 0])
    if config.rotation_deg > 0.0:
        a = np.where(chosen, angle, 0.0)
        cos, sin = np.cos(a)[:, None], np.sin(a)[:, None]
        x, y = pts[:, :, 0].copy(), pts[:, :, 1].copy()
        pts[:, :, 0] = cos * x - sin * y
        pts[:, :, 1] = sin * x + cos * y
    if config.aspect > 0.0:
        stretch = np.exp(np.where(chosen, log_aspect, 0.0))[:, None]
        pts[:, :, 0] *= stretch
        pts[:, :, 1] /= stretch
    if config.jitter > 0.0:
        pts += np.where(chosen[:, None, None], config.jitter * noise, 0.0)
    if config.scale_px is not None:
        # Redraw at `size` px (largest offset), then truncate like the app's int():
        # the wrist sits at a random sub-pixel position of a pixel well inside the image.
        peak = np.max(np.abs(pts - pts[:, :1]).reshape(n, -1), axis=1)
        factor = size / np.maximum(peak, 1e-12)
        pixels = np.trunc((pts - pts[:, :1]) * factor[:, None, None] + 1000.0
                          + sub_pixel[:, :1])
        pts = np.where(chosen[:, None, None], pixels, pts)
    out = normalise_rows(pts)
    # A row redrawn so small that every point fell on the wrist's pixel cannot be
    # classified: keep the recorded one.
    degenerate = ~np.all(np.isfinite(out), axis=1) | (np.max(np.abs(out), axis=1) < 0.5)
    out[degenerate] = rows[degenerate]
    return out
