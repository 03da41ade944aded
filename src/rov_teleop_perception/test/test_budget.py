# SPDX-License-Identifier: Apache-2.0
"""The frame budget core: the degradation order, one level a window, and the way back.

test_landmark_node.py has the node degrading under an injected slow model.
"""
from dataclasses import replace

import pytest
from rov_teleop_perception.budget import DEGRADATION, degraded, FrameBudget
from rov_teleop_perception.hands import PerceptionConfig

pytestmark = [pytest.mark.unit, pytest.mark.timeout(30)]


def test_the_levels_only_lower_what_the_user_set():
    user = PerceptionConfig()
    assert [(c.face_interval, c.model_complexity) for c in
            (degraded(user, level) for level in range(len(DEGRADATION)))] == [
        (1, 1), (2, 1), (3, 1), (3, 0)]
    # Already lite, and the face every 5th frame: no level raises either again.
    lean = replace(user, face_interval=5, model_complexity=0)
    assert all(degraded(lean, level) == lean for level in range(len(DEGRADATION)))


def feed(budget: FrameBudget, frames: int, spacing_ms: float, work_ms: float,
         drop_every: int = 0) -> list[int]:
    """Feed arrivals `spacing_ms` apart and frames that took `work_ms`; return the changes."""
    changes = []
    t = getattr(budget, '_t', 0.0)
    for i in range(frames):
        t += spacing_ms / 1e3
        budget.arrived(t)
        if drop_every and i % drop_every == 0:
            budget.dropped()
            continue
        changed = budget.worked(work_ms)
        if changed is not None:
            changes.append(changed)
    budget._t = t
    return changes


def test_over_budget_steps_down_one_level_a_window_and_back_up_with_room():
    budget = FrameBudget(window=10)
    assert feed(budget, 9, 33.3, 45.0) == []          # a window is needed first
    assert feed(budget, 31, 33.3, 45.0) == [1, 2, 3]  # one level per window, then the last
    assert budget.level == 3 and budget.description == DEGRADATION[3][0]
    assert feed(budget, 20, 33.3, 25.0) == []         # fits, but without room to spare
    assert feed(budget, 40, 33.3, 10.0) == [2]        # three calm windows: one level back
    assert budget.changes == 4


def test_drops_count_as_over_budget_and_a_paced_stream_never_degrades():
    budget = FrameBudget(window=10)
    assert feed(budget, 60, 33.3, 30.0, drop_every=4) == [1, 2, 3]
    paced = FrameBudget(window=10)
    # Paced on the answers: the next frame comes once the last was done (work + a hop).
    assert feed(paced, 300, 120.0, 118.0) == []
