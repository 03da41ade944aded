# SPDX-License-Identifier: Apache-2.0
"""The ROV camera's geometry: what the renderer draws lands where CameraInfo projects it."""
import hashlib
import math

import numpy as np
import pytest
from rov_sim.camera_model import (
    body_points_to_world,
    camera_pose,
    Intrinsics,
    Mount,
    project,
    project_with_camera_info,
)
from rov_sim.gripper import GripperParams, NewtonGripper
from rov_sim.kinematics import BodyState
from rov_sim.render import (
    JAW_HEIGHT,
    JAW_TIP_LENGTH,
    ObjectView,
    Renderer,
    Scene,
    View,
    ZONE_LINE,
)
from rov_sim.world import DropZone, JawGeometry, World

pytestmark = pytest.mark.unit

FLOOR = 1.85
INTR = Intrinsics.from_fov(640, 480)
K = INTR.camera_info_fields()['k']


def changed(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.abs(a.astype(int) - b.astype(int)).sum(axis=2) > 6


def centroid(mask: np.ndarray) -> tuple[float, float]:
    vs, us = np.nonzero(mask)
    assert len(us) > 10, 'nothing drawn'
    return float(us.mean()), float(vs.mean())


def test_camera_info_is_the_blue_robotics_camera_in_water():
    info = INTR.camera_info_fields()
    assert info['distortion_model'] == 'plumb_bob' and info['d'] == [0.0] * 5
    assert (info['width'], info['height']) == (640, 480)
    assert INTR.hfov_deg == pytest.approx(80.0)
    assert INTR.vfov_deg == pytest.approx(64.0, abs=0.5)   # Blue Robotics: 80 x 64 deg
    k = np.array(info['k']).reshape(3, 3)
    p = np.array(info['p']).reshape(3, 4)
    np.testing.assert_allclose(p[:, :3], k)
    big = Intrinsics.from_fov(1280, 720)
    assert big.fx == pytest.approx(2 * INTR.fx) and big.cx == pytest.approx(639.5)
    with pytest.raises(ValueError):
        Intrinsics.from_fov(640, 480, 179.0)


def test_optical_frame_axes_rep_103_105():
    pose = camera_pose(1.0, 2.0, 3.0, math.pi / 2, 0.0, Mount(0.2, 0.0, 0.1))
    # Facing north (yaw 90 deg): the mount is 0.2 m north of the vehicle, 0.1 m up.
    np.testing.assert_allclose(pose.position, [1.0, 2.2, -2.9], atol=1e-12)
    ahead = pose.position + [0.0, 2.0, 0.0]
    left = ahead + [-0.5, 0.0, 0.0]     # west is to the left when facing north
    up = ahead + [0.0, 0.0, 0.5]
    uv, z = project(INTR, pose, np.array([ahead, left, up]))
    np.testing.assert_allclose(uv[0], [INTR.cx, INTR.cy], atol=1e-9)
    assert z[0] == pytest.approx(2.0)
    assert uv[1, 0] < INTR.cx and uv[1, 1] == pytest.approx(INTR.cy)   # x right
    assert uv[2, 1] < INTR.cy and uv[2, 0] == pytest.approx(INTR.cx)   # y down
    behind = project(INTR, pose, pose.position - [0.0, 1.0, 0.0])[0]
    assert np.isnan(behind).all()


@pytest.mark.parametrize('view', [
    View(0.0, 0.0, 1.0, 0.0, 0.0),
    View(2.6, 0.92, 1.62, 0.29, -0.29),
    View(-1.0, 3.0, 0.6, 2.5, math.radians(-30)),
    View(0.5, -0.5, 1.2, -1.0, math.radians(10)),
])
def test_object_lands_where_camera_info_projects_it(view):
    scene = Scene(floor_depth=FLOOR, draw_jaws=False)
    renderer = Renderer(scene, INTR)
    pose = renderer.pose(view)
    # An object 1.5 m ahead, a little to the right of the camera and below it.
    heading = view.yaw - 0.15
    obj = ObjectView('sample', view.x + 1.5 * math.cos(heading),
                     view.y + 1.5 * math.sin(heading), view.depth + 0.2, 0.1)
    empty = renderer.render(view)
    drawn = renderer.render(View(**{**view.__dict__, 'objects': (obj,)}))
    u, v = project_with_camera_info(K, pose, [obj.x, obj.y, -obj.depth])
    assert 0 < u < 640 and 0 < v < 480
    cu, cv = centroid(changed(empty, drawn))
    assert math.hypot(cu - u, cv - v) <= 2.0


def test_drop_zone_ring_lands_where_projected():
    scene = Scene(floor_depth=FLOOR, drop_zone=(2.0, 0.3, 0.75), draw_jaws=False)
    view = View(0.0, 0.0, 1.0, 0.0, math.radians(-25))
    with_zone = Renderer(scene, INTR).render(view)
    without = Renderer(Scene(floor_depth=FLOOR, draw_jaws=False), INTR).render(view)
    mask = changed(with_zone, without)
    a = np.linspace(0, 2 * np.pi, 200, endpoint=False)
    r = 0.75 - ZONE_LINE / 2
    ring = np.stack([2.0 + r * np.cos(a), 0.3 + r * np.sin(a), np.full_like(a, -FLOOR)], 1)
    uv, _ = project(INTR, camera_pose(0, 0, 1.0, 0, math.radians(-25)), ring)
    inside = [p for p in uv if 2 <= p[0] < 638 and 2 <= p[1] < 478]
    assert len(inside) > 100
    hits = [mask[int(round(v)) - 2:int(round(v)) + 3, int(round(u)) - 2:int(round(u)) + 3].any()
            for u, v in inside]
    assert np.mean(hits) > 0.97


def textured_rows(frame: np.ndarray) -> np.ndarray:
    """Rows showing the seabed's texture (the water and the surface are smooth)."""
    grey = frame.astype(float).mean(axis=2)
    return np.nonzero(np.abs(np.diff(grey, axis=1)).mean(axis=1) > 1.0)[0]


def test_tilting_up_moves_the_seabed_down():
    scene = Scene(floor_depth=6.0, draw_jaws=False)
    renderer = Renderer(scene, INTR)
    obj = ObjectView('rock', 3.0, 0.0, 5.9, 0.2)
    tops, rows = [], []
    for tilt_deg in (-20.0, 0.0, 15.0):
        view = View(0.0, 0.0, 5.3, 0.0, math.radians(tilt_deg), objects=(obj,))
        frame = renderer.render(view)
        base = renderer.render(View(0.0, 0.0, 5.3, 0.0, math.radians(tilt_deg)))
        rows.append(centroid(changed(frame, base))[1])
        tops.append(textured_rows(frame).min())
    assert rows[0] < rows[1] < rows[2]
    assert tops[0] < tops[1] < tops[2]


def jaw_gap_px(renderer: Renderer, view: View, row: int) -> tuple[float, float]:
    with_jaws = renderer.render(view)
    renderer.scene = Scene(**{**renderer.scene.__dict__, 'draw_jaws': False})
    try:
        bare = renderer.render(view)
    finally:
        renderer.scene = Scene(**{**renderer.scene.__dict__, 'draw_jaws': True})
    cols = np.nonzero(changed(with_jaws, bare)[row])[0]
    centre = INTR.cx
    left, right = cols[cols < centre], cols[cols > centre]
    return float(left.max()), float(right.min())


def test_jaw_opening_in_the_image_follows_the_gripper():
    scene = Scene(floor_depth=FLOOR)
    renderer = Renderer(scene, INTR)
    gaps = []
    for opening in (0.1, 0.5, 1.0):
        view = View(0.0, 0.0, 1.0, 0.0, math.radians(-20), opening)
        # The fingers' inner bottom edges (the camera looks down between the fingers, so
        # their inner faces show above these edges), half way along their reach beyond
        # the grasp point, projected: the drawn gap at that row must match.
        half = scene.max_opening * opening / 2
        x = scene.jaw_offset_x + JAW_TIP_LENGTH / 2
        z = scene.jaw_offset_z - JAW_HEIGHT / 2
        pose = renderer.pose(view)
        pts = np.array([[x, half, z], [x, -half, z]])
        uv, _ = project(INTR, pose, body_points_to_world(pts, 0.0, 0.0, 1.0, 0.0))
        row = int(round(uv[0, 1]))
        left, right = jaw_gap_px(renderer, view, row)
        assert abs(left - uv[0, 0]) <= 2.0 and abs(right - uv[1, 0]) <= 2.0
        gaps.append(right - left)
    assert gaps[0] < gaps[1] < gaps[2]


def test_grasped_object_moves_with_the_vehicle_in_the_view():
    jaws = JawGeometry()
    world = World([], DropZone(0, 0, 1), jaws, FLOOR, 0.3)
    scene = Scene(floor_depth=FLOOR)
    renderer = Renderer(scene, INTR)
    tilt = math.radians(-20)
    free = ObjectView('other', 2.5, 0.1, FLOOR - 0.05, 0.1)
    held_at, free_at = [], []
    for x, y, yaw in ((0.0, 0.0, 0.0), (0.8, 0.3, 0.3), (1.0, -0.2, -0.2)):
        jx, jy, jd = world.jaw_position(BodyState(x=x, y=y, depth=1.4, yaw=yaw))
        held = ObjectView('sample', jx, jy, jd, 0.05, held=True)
        opening = 0.05 / scene.max_opening
        none = renderer.render(View(x, y, 1.4, yaw, tilt, opening))
        both = renderer.render(View(x, y, 1.4, yaw, tilt, opening, (held, free)))
        only_free = renderer.render(View(x, y, 1.4, yaw, tilt, opening, (free,)))
        held_at.append(centroid(changed(only_free, both)))
        free_at.append(centroid(changed(none, only_free)))
    for point in held_at[1:]:
        assert math.dist(point, held_at[0]) <= 1.0
    assert min(math.dist(p, free_at[0]) for p in free_at[1:]) > 20.0
    # The held object shows between the jaws, at the bottom of the image.
    assert held_at[0][1] > 480 * 0.6 and abs(held_at[0][0] - INTR.cx) < 3.0


def test_gripper_gap_matches_the_simulated_gripper():
    # The renderer's jaw gap is the simulator's: opening x max_opening.
    gripper = NewtonGripper(GripperParams(), opening=0.4)
    scene = Scene(max_opening=gripper.params.max_opening)
    box = Renderer(scene, INTR).jaw_boxes(View(opening=gripper.opening))[0]
    assert box[:, 1].min() * 2 == pytest.approx(gripper.gap)


def test_water_reddens_near_and_surface_brightens_above():
    renderer = Renderer(Scene(floor_depth=4.0, draw_jaws=False), INTR)
    frame = renderer.render(View(0.0, 0.0, 3.2, 0.0, math.radians(-45))).astype(float)
    near, far = frame[460:480], frame[100:120]   # about 1 m and 3 m away
    # Red is absorbed first: its share of the light falls with distance.
    assert (near[..., 2] / near[..., 1]).mean() > (far[..., 2] / far[..., 1]).mean() + 0.05
    up = renderer.render(View(0.0, 0.0, 0.4, 0.0, math.radians(45))).astype(float)
    down = renderer.render(View(0.0, 0.0, 0.4, 0.0, math.radians(-45))).astype(float)
    assert up[:120].mean() > down[:120].mean() + 40   # Snell's window


def test_sizes_and_determinism():
    scene = Scene(floor_depth=FLOOR, drop_zone=(1.0, 1.0, 0.5))
    view = View(0.3, 0.2, 1.0, 0.4, -0.2, 0.7, (ObjectView('s', 1.2, 0.6, 1.8, 0.05),))
    big = Renderer(scene, Intrinsics.from_fov(1280, 720))
    frame = big.render(view)
    assert frame.shape == (720, 1280, 3) and frame.dtype == np.uint8
    again = Renderer(scene, Intrinsics.from_fov(1280, 720)).render(view)
    assert hashlib.sha256(frame).hexdigest() == hashlib.sha256(again).hexdigest()
