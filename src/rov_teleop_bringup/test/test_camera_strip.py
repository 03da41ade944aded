# SPDX-License-Identifier: Apache-2.0
"""run.png's ROV camera strip, rendered from a recorded run's ground truth."""
from pathlib import Path

import numpy as np
import pytest
from rov_teleop_bringup.camera_strip import strip_frames, Track
from rov_teleop_bringup.session_report import plot, summarise, World

pytestmark = [pytest.mark.unit, pytest.mark.timeout(120)]

REPO = Path(__file__).resolve().parents[3]
GOLDEN = REPO / 'bags' / 'operator_session_golden'
WORLD = [REPO / 'src' / 'rov_sim' / 'config' / 'sim.yaml',
         REPO / 'src' / 'rov_teleop_bringup' / 'config' / 'operator_session_world.yaml']


def orange(image: np.ndarray) -> np.ndarray:
    """Pixels of the sample (orange, RGB), the only warm colour in the water."""
    r, g, b = (image[..., i].astype(int) for i in range(3))
    return (r > g + 25) & (r > b + 40)


def test_the_strip_shows_first_sight_grasp_and_release_of_the_golden_run(tmp_path):
    world = World.from_params(*WORLD)
    frames = strip_frames(GOLDEN, world.params)
    captions = [c for c, _ in frames]
    assert [c.split(',')[0] for c in captions] == [
        'sample first in view', 'grasp of sample', 'release in the drop zone']
    times = [float(c.split('t = ')[1].split(' ')[0]) for c in captions]
    grasp_event = [t for t, name in Track.read(GOLDEN).grasped if name]
    assert times[0] < times[1] < times[2]
    assert times[1] == pytest.approx(42.7, abs=1.6)   # the session grasps at about 42.7 s
    first, grasp, _ = (image for _, image in frames)
    assert first.shape == (240, 320, 3) and grasp_event
    # At the grasp the sample sits between the jaws, at the bottom centre of the view.
    vs, us = np.nonzero(orange(grasp))
    assert len(us) > 30 and abs(us.mean() - 160) < 20 and vs.mean() > 240 * 0.7
    summary, series = summarise(GOLDEN, world)
    png = plot(series, tmp_path / 'run.png', world=world, strip=frames)
    assert png.stat().st_size > 50_000
