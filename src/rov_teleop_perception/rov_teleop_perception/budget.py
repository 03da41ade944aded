# SPDX-License-Identifier: Apache-2.0
"""The landmark node's frame budget: degrade in a fixed order instead of dropping frames.

The budget of a frame is the time until the next one arrives: the median spacing of the
recent arrivals. The work of a frame is the worker's time on it (decode, models,
publish). When the work no longer fits (its median is longer than the budget's, or the
node had to drop frames for newer ones within the window), the node takes the next step
of DEGRADATION, one at a time, each judged on a fresh window:

0. as configured;
1. Face Mesh on every 2nd frame (the head pose then lags by up to one frame more, 33 ms
   at 30 fps, 17 ms on average);
2. Face Mesh on every 3rd frame (up to two frames, 67 ms; 33 ms on average);
3. and the lite hand models: the lite palm detector (model_complexity 0; 20 of the 24
   real photos right instead of 24) and the lite landmark model where the full one was
   configured (landmark_complexity 0: 2 ms a hand here instead of 4).

It steps back one level once the work has been under half the budget, without a drop, for
three windows. A replay paced on the node's answers (bag_play --pace) sends a frame only
after the last one was answered, so its spacing is never shorter than the work: it never
degrades. ROS-free; the node feeds it (landmark_node.py) and reports it on /diagnostics.
"""
from __future__ import annotations

from collections import deque
from dataclasses import replace
import statistics

from rov_teleop_perception.hands import PerceptionConfig

# (what it does, the PerceptionConfig fields it sets at most/least): each level keeps the
# user's setting where that is already lower.
DEGRADATION = (
    ('as configured', {}),
    ('face every 2nd frame', {'face_interval': 2}),
    ('face every 3rd frame', {'face_interval': 3}),
    ('face every 3rd frame, lite hand models',
     {'face_interval': 3, 'model_complexity': 0, 'landmark_complexity': 0}),
)
# Over budget when the median work is longer than this share of the median spacing (a
# little room for jitter: in a paced replay the spacing is the work plus one hop).
OVER_SHARE = 1.05
# Recover when the work takes less than this share of the budget.
RECOVER_SHARE = 0.5


def degraded(config: PerceptionConfig, level: int) -> PerceptionConfig:
    """Return the configuration of a degradation level, starting from the user's."""
    changes = DEGRADATION[level][1]
    out = replace(config)
    if 'face_interval' in changes:
        out.face_interval = max(config.face_interval, changes['face_interval'])
    for name in ('model_complexity', 'landmark_complexity'):
        if name in changes:
            setattr(out, name, min(getattr(config, name), changes[name]))
    return out


class FrameBudget:
    """Decide the degradation level from frame arrivals, work times and drops."""

    def __init__(self, window: int = 30, levels: int = len(DEGRADATION)) -> None:
        self.window = max(2, int(window))
        self.top = levels - 1
        self.level = 0
        self.changes = 0
        self._arrivals: deque[float] = deque(maxlen=self.window + 1)
        self._work: deque[float] = deque(maxlen=self.window)
        self._drops = 0
        self._calm = 0          # consecutive windows with room to spare
        self._judged_work: float | None = None

    def arrived(self, t: float) -> None:
        """Note a frame's arrival (s, monotonic), processed or not."""
        self._arrivals.append(t)

    def dropped(self) -> None:
        """Note a frame replaced by a newer one before the worker took it."""
        self._drops += 1

    @property
    def budget_ms(self) -> float | None:
        """Median spacing of the recent arrivals (ms), None before two arrivals."""
        times = list(self._arrivals)
        if len(times) < 2:
            return None
        return statistics.median(b - a for a, b in zip(times, times[1:])) * 1e3

    @property
    def work_ms(self) -> float | None:
        """Median work of the frames of the last judgement (ms), None before one."""
        return self._judged_work

    def worked(self, ms: float) -> int | None:
        """Note a processed frame's work (ms); return the new level when it changes."""
        self._work.append(ms)
        if len(self._work) < self.window or len(self._arrivals) <= self.window // 2:
            return None
        budget, work = self.budget_ms, statistics.median(self._work)
        self._judged_work = work
        over = self._drops >= 2 or work > OVER_SHARE * budget
        new = None
        if over and self.level < self.top:
            new = self.level + 1
        elif not over and not self._drops and work < RECOVER_SHARE * budget:
            self._calm += 1
            if self._calm >= 3 and self.level > 0:
                new = self.level - 1
        else:
            self._calm = 0
        # A fresh window for the next judgement (and for the new level's own figures).
        self._work.clear()
        self._drops = 0
        if new is not None:
            self.level, self.changes, self._calm = new, self.changes + 1, 0
        return new

    def restart(self) -> None:
        """Forget the recent frames: after a rebuild of the models, what was dropped meanwhile.

        Those drops say nothing about the new level.
        """
        self._arrivals.clear()
        self._work.clear()
        self._drops = 0

    @property
    def description(self) -> str:
        return DEGRADATION[self.level][0]
