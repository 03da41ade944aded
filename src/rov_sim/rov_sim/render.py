# SPDX-License-Identifier: Apache-2.0
"""The ROV camera's picture, drawn with numpy and OpenCV on the CPU (no GPU, no engine).

What it draws, in order:
1. the seabed: a flat plane at the sea floor depth is a homography of the image, so one
   `cv2.warpPerspective` lays a tileable, world-fixed texture on it (sand ripples, pebbles
   and a height field whose relief is baked into the texture as shading);
2. the drop zone, painted on the seabed as a ring (projected polygons);
3. the water: per channel, light is absorbed with distance (red first), scattered into a
   veil (haze, backscatter) and lit by daylight from above (dimmer and bluer with depth)
   and by the vehicle's lights, which fall off with distance and away from the optical
   axis. Where the camera looks up, the surface from below: Snell's window (the sky,
   bright, with ripples) inside 48.6 deg of the vertical, the dark reflection outside.
   These fields are smooth, so they are computed on a 4x coarser grid of precomputed
   rays and scaled up;
4. the objects (shaded discs at their projected size, nearest last) and the Newton
   gripper's jaws (boxes in the body frame, projected), each lit and absorbed at its
   own range. The held object sits between the jaws, so it moves with the vehicle.

Geometry is exact (camera_model.project gives the pixel every point is drawn at); light
is a plausible model, not a calibrated one.
"""
from __future__ import annotations

from dataclasses import dataclass, field
import functools
import math
from typing import Any

import cv2
import numpy as np

from rov_sim.camera_model import (
    body_points_to_world,
    camera_pose,
    CameraPose,
    Intrinsics,
    Mount,
    NEAR,
)

TEXEL = 0.01          # m per texel of the seabed texture
TEXTURE_SIZE = 1024   # texels: the texture repeats every 10.24 m
LOW_RES = 8           # the water's light fields are computed on a grid this much coarser
SNELL_WINDOW_COS = math.cos(math.asin(1.0 / 1.333))  # 48.6 deg from the vertical


@dataclass(frozen=True)
class Water:
    """Optical properties of the water and the lights, per channel in BGR order."""

    # Beam attenuation (absorption + scattering), 1/m: a green coastal harbour.
    attenuation: tuple[float, float, float] = (0.22, 0.16, 0.50)
    # Diffuse attenuation of daylight with depth, 1/m.
    daylight_extinction: tuple[float, float, float] = (0.10, 0.07, 0.40)
    # Colour of the veil of scattered light far away (0..1), at the surface.
    veil: tuple[float, float, float] = (0.50, 0.46, 0.16)
    daylight: float = 0.85
    # The vehicle's lights: gain at 1 m on the axis, range of the fall-off, cone.
    lamp: float = 0.9
    lamp_range: float = 1.2
    lamp_cone_deg: float = 40.0
    # Sky seen through Snell's window (0..1, BGR), and the reflection outside it.
    sky: tuple[float, float, float] = (1.0, 0.98, 0.85)
    reflection: float = 0.35


@dataclass(frozen=True)
class Scene:
    """What does not change from frame to frame."""

    floor_depth: float = 10.0
    drop_zone: tuple[float, float, float] | None = None  # x, y, radius (m)
    jaw_offset_x: float = 0.3     # the point between the jaws, body frame (m)
    jaw_offset_z: float = -0.15
    max_opening: float = 0.1      # jaw gap when fully open (m)
    mount: Mount = Mount()
    water: Water = Water()
    draw_jaws: bool = True


@dataclass(frozen=True)
class ObjectView:
    id: str
    x: float
    y: float
    depth: float
    size: float
    held: bool = False


@dataclass(frozen=True)
class View:
    """The state one frame shows: vehicle pose, tilt (rad, + up), jaw opening 0..1."""

    x: float = 0.0
    y: float = 0.0
    depth: float = 0.0
    yaw: float = 0.0
    tilt: float = 0.0
    opening: float = 1.0
    objects: tuple[ObjectView, ...] = field(default_factory=tuple)
    time: float = 0.0


# Colours (BGR, 0..1 albedo).
SAMPLE_ALBEDO = np.array([0.15, 0.45, 0.95])
ZONE_PAINT = np.array([235, 245, 250], dtype=np.float64)
JAW_ALBEDO = np.array([0.16, 0.16, 0.17])
JAW_TIP_LENGTH = 0.12   # m the fingers reach beyond the point between them
JAW_BACK_LENGTH = 0.10  # m they reach behind it
JAW_THICKNESS = 0.014
JAW_HEIGHT = 0.035
ZONE_LINE = 0.08        # m, width of the painted ring
ZONE_SEGMENTS = 96
# The six faces of a box whose corner i is at (x[i // 4], y[i // 2 % 2], z[i % 2]).
BOX_FACES = np.array([(0, 1, 3, 2), (4, 5, 7, 6), (0, 1, 5, 4), (2, 3, 7, 6), (0, 2, 6, 4),
                      (1, 3, 7, 5)])
BOX_TOP = 5   # the face at the higher z


@functools.lru_cache(maxsize=2)
def seabed_texture(seed: int = 7, size: int = TEXTURE_SIZE) -> np.ndarray:
    """Return a tileable BGR uint8 sand texture with relief shading (deterministic)."""
    rng = np.random.default_rng(seed)
    fy = np.fft.fftfreq(size)[:, None]
    fx = np.fft.rfftfreq(size)[None, :]
    radius = np.hypot(fx, fy)
    radius[0, 0] = 1.0
    noise = rng.standard_normal((size, size // 2 + 1)) + 1j * rng.standard_normal(
        (size, size // 2 + 1))
    height = np.fft.irfft2(noise / radius ** 1.6, s=(size, size))   # periodic: it tiles
    height = (height - height.mean()) / height.std()
    fine = np.fft.irfft2(noise / radius ** 0.8, s=(size, size))
    fine = (fine - fine.mean()) / fine.std()
    yy, xx = np.mgrid[0:size, 0:size] / size
    # Sand ripples, a whole number of wavelengths per tile (so it tiles), bent by the
    # height field.
    ripples = np.sin(2 * np.pi * (40 * xx + 14 * yy) + 1.5 * height)
    relief = 0.6 * height + 0.25 * ripples + 0.08 * fine
    # Pebbles: bumps of the relief, wrapped around the tile.
    bumps: np.ndarray = np.zeros((size, size), np.float32)
    for _ in range(260):
        cx, cy = rng.integers(0, size, 2)
        r = int(rng.integers(3, 14))
        for ox in (-size, 0, size):
            for oy in (-size, 0, size):
                cv2.circle(bumps, (int(cx + ox), int(cy + oy)), r,
                           (float(rng.uniform(0.6, 1.4)),), -1, cv2.LINE_AA)
    pad = 16   # blur across the tile's edges as if it wrapped
    bumps = cv2.GaussianBlur(np.pad(bumps, pad, mode='wrap'), (0, 0), 2.0)[pad:-pad, pad:-pad]
    relief = relief + 1.2 * bumps
    # Lambert shading of the relief under light from above and ahead.
    gx = (np.roll(relief, -1, 1) - np.roll(relief, 1, 1)) * 0.5
    gy = (np.roll(relief, -1, 0) - np.roll(relief, 1, 0)) * 0.5
    normal = np.stack([-gx * 0.35, -gy * 0.35, np.ones_like(gx)], axis=-1)
    normal /= np.linalg.norm(normal, axis=-1, keepdims=True)
    light = np.array([0.35, 0.25, 0.9])
    light /= np.linalg.norm(light)
    shade = np.clip(normal @ light, 0.0, 1.0)
    sand = np.array([0.55, 0.70, 0.78])            # BGR albedo of pale sand
    pebble = np.array([0.35, 0.42, 0.45])
    mix = np.clip(bumps, 0, 1)[..., None]
    albedo = sand * (1 - mix) + pebble * mix
    albedo = albedo * (0.85 + 0.15 * fine[..., None])
    img = albedo * (0.35 + 0.75 * shade[..., None])
    return np.clip(img * 255.0, 0, 255).astype(np.uint8)


@functools.lru_cache(maxsize=2)
def mip_levels(seed: int = 7) -> tuple[np.ndarray, ...]:
    """Return the seabed texture and three halvings of it (a mip chain that still tiles)."""
    levels = [seabed_texture(seed)]
    while len(levels) < 4:
        pad = 8
        wrapped = np.pad(levels[-1], ((pad, pad), (pad, pad), (0, 0)), mode='wrap')
        levels.append(cv2.pyrDown(wrapped)[pad // 2:-pad // 2, pad // 2:-pad // 2].copy())
    return tuple(levels)


def _inverse3(m: np.ndarray) -> np.ndarray | None:
    """Invert a 3x3 matrix by its adjugate (np.linalg.inv costs more for so small a one)."""
    adj = np.array([np.cross(m[1], m[2]), np.cross(m[2], m[0]), np.cross(m[0], m[1])])
    det = float(m[0] @ adj[0])
    if abs(det) < 1e-12:
        return None
    return adj.T / det


def clip_near(polygon: np.ndarray, near: float = NEAR) -> np.ndarray:
    """Clip a polygon given in the optical frame (N x 3) to z >= near."""
    out = []
    n = len(polygon)
    for i in range(n):
        a, b = polygon[i], polygon[(i + 1) % n]
        a_in, b_in = a[2] >= near, b[2] >= near
        if a_in:
            out.append(a)
        if a_in != b_in:
            t = (near - a[2]) / (b[2] - a[2])
            out.append(a + t * (b - a))
    return np.array(out).reshape(-1, 3)


def _clip_half_plane(points: list[tuple[float, float]], g) -> list[tuple[float, float]]:
    """Clip a 2D polygon to g(u, v) >= 0, g linear."""
    out = []
    for i in range(len(points)):
        a, b = points[i], points[(i + 1) % len(points)]
        ga, gb = g(*a), g(*b)
        if ga >= 0:
            out.append(a)
        if (ga >= 0) != (gb >= 0):
            t = ga / (ga - gb)
            out.append((a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])))
    return out


class Renderer:
    """Draws View states of one Scene at one image size."""

    def __init__(self, scene: Scene, intrinsics: Intrinsics) -> None:
        self.scene = scene
        self.intrinsics = intrinsics
        self.mips = mip_levels()
        self.texture = self.mips[0]
        w, h, k = intrinsics.width, intrinsics.height, intrinsics
        self.low_size = (max(2, -(-w // LOW_RES)), max(2, -(-h // LOW_RES)))
        lw, lh = self.low_size
        # Rays through the centres of the coarse cells, in full-resolution pixel units
        # (cv2.resize aligns cell centres that way).
        us = (np.arange(lw) + 0.5) * (w / lw) - 0.5
        vs = (np.arange(lh) + 0.5) * (h / lh) - 0.5
        uu, vv = np.meshgrid(us, vs)
        rays = np.stack([(uu - k.cx) / k.fx, (vv - k.cy) / k.fy, np.ones_like(uu)], axis=-1)
        rays /= np.linalg.norm(rays, axis=-1, keepdims=True)
        self.rays = rays.reshape(-1, 3).astype(np.float32)
        cone = math.radians(scene.water.lamp_cone_deg)
        angle = np.arccos(np.clip(self.rays[:, 2], -1.0, 1.0))
        self.lamp_cone = np.exp(-(angle / cone) ** 2).astype(np.float32)
        water = scene.water
        self.c = np.array(water.attenuation, np.float32)
        self.kd = np.array(water.daylight_extinction, np.float32)
        self.veil = np.array(water.veil, np.float32)
        self._base = np.empty((h, w, 3), np.uint8)
        self._camera_depth = 1.0   # of the frame being drawn (m)

    # -- light ---------------------------------------------------------------------
    def daylight(self, depth: float) -> np.ndarray:
        """Daylight reaching `depth` (per channel)."""
        return self.scene.water.daylight * np.exp(-self.kd * max(0.0, depth))

    def lamp(self, distance: float | np.ndarray) -> float | np.ndarray:
        water = self.scene.water
        return water.lamp / (1.0 + (np.asarray(distance) / water.lamp_range) ** 2)

    def shade_point(self, albedo: np.ndarray, depth: float, distance: float,
                    cos_axis: float = 1.0, facing: float = 1.0) -> tuple[float, ...]:
        """Colour (BGR 0..255) of a surface patch at `distance` from the camera."""
        cone = math.exp(-(math.acos(max(-1.0, min(1.0, cos_axis))) /
                          math.radians(self.scene.water.lamp_cone_deg)) ** 2)
        light = self.daylight(depth) * 0.8 + self.lamp(distance) * cone * max(0.2, facing)
        trans = np.exp(-self.c * distance)
        veil = self.veil * self.daylight(self._camera_depth)
        colour = albedo * light * trans + veil * (1.0 - trans)
        return tuple(float(v) for v in np.clip(colour * 255.0, 0, 255))

    def _fields(self, pose: CameraPose, view: View) -> tuple[np.ndarray, np.ndarray]:
        """Transmission x light (T) and veil (B) on the coarse grid, as uint8 images."""
        scene, water = self.scene, self.scene.water
        dirs = self.rays @ pose.rotation.astype(np.float32)   # world directions
        down = -dirs[:, 2]
        cam_depth = self._camera_depth
        below = down > 1e-4
        above = down < -1e-4
        height = max(1e-3, scene.floor_depth - cam_depth)
        with np.errstate(divide='ignore', invalid='ignore'):
            dist = np.where(below, height / down, np.where(above, cam_depth / -down, 1e4))
        dist = np.minimum(dist, 1e4).astype(np.float32)
        trans = np.exp(-dist[:, None] * self.c[None, :])
        lamp = self.lamp(dist) * self.lamp_cone
        # Seabed: daylight from above plus the lamps (Lambert on the flat floor).
        floor_light = self.daylight(scene.floor_depth)[None, :] + \
            (lamp * np.clip(down, 0.0, 1.0))[:, None]
        t_floor = floor_light * trans
        # The surface from below: Snell's window (with ripples) or the reflection.
        cos_up = np.clip(-down, 0.0, 1.0)
        window = np.clip((cos_up - SNELL_WINDOW_COS) / 0.05, 0.0, 1.0)
        pos = pose.position[None, :2] + dirs[:, :2] * dist[:, None]
        ripple = 1.0 + 0.12 * np.sin(pos[:, 0] * 9.0 + view.time * 1.7) * \
            np.sin(pos[:, 1] * 7.0 - view.time * 1.3)
        sky = np.array(water.sky, np.float32)[None, :] * (1.5 * ripple)[:, None]
        dark = self.veil[None, :] * water.reflection * self.daylight(cam_depth)[None, :]
        t_surf = (sky * window[:, None] + dark * (1.0 - window[:, None])) * trans
        t_all = np.where(below[:, None], t_floor, np.where(above[:, None], t_surf, 0.0))
        veil = self.veil * self.daylight(cam_depth)
        b_all = veil[None, :] * (1.0 - trans) + \
            (0.10 * self.lamp_cone * (1.0 - np.exp(-np.minimum(dist, 2.0))))[:, None]
        lw, lh = self.low_size
        t8 = np.clip(t_all * 128.0, 0, 255).astype(np.uint8).reshape(lh, lw, 3)
        b8 = np.clip(b_all * 255.0, 0, 255).astype(np.uint8).reshape(lh, lw, 3)
        return t8, b8

    # -- geometry ------------------------------------------------------------------
    def _warp_seabed(self, pose: CameraPose, out: np.ndarray) -> None:
        """Lay the texture on the floor plane: one homography per band of mip level.

        The vehicle neither rolls nor pitches, so a row of the image is a line of equal
        distance on the floor: rows far away read a smaller copy of the texture (less
        aliasing, and a copy small enough to stay in the CPU cache).
        """
        k = self.intrinsics.matrix()
        floor_z = -self.scene.floor_depth
        c = pose.position
        plane = np.column_stack([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0],
                                 [-c[0], -c[1], floor_z - c[2]]])
        img_to_world = _inverse3(k @ pose.rotation @ plane)
        if img_to_world is None:   # the camera on the floor plane: no seabed to draw
            out[:] = 255
            return
        height, width = out.shape[:2]
        # Texels per pixel down the centre column, row by row.
        rows = np.arange(height + 1, dtype=np.float64)
        col = np.stack([np.full_like(rows, (width - 1) / 2), rows, np.ones_like(rows)])
        ground = img_to_world @ col
        with np.errstate(divide='ignore', invalid='ignore'):
            xy = ground[:2] / ground[2]
            step = np.hypot(*np.diff(xy, axis=1)) / TEXEL
        intr, r = self.intrinsics, pose.rotation
        down = -(r[0, 2] * ((width - 1) / 2 - intr.cx) / intr.fx +
                 r[1, 2] * (rows - intr.cy) / intr.fy + r[2, 2])
        floor = (down[:-1] > 0) | (down[1:] > 0)
        step = np.where(np.isfinite(step) & floor, step, 1e9)
        levels = np.clip(np.floor(np.log2(np.maximum(step, 1.0) / 1.5)), 0,
                         len(self.mips) - 1).astype(int)
        period = TEXEL * self.texture.shape[1]
        x0, y0 = math.floor(c[0] / period) * period, math.floor(c[1] / period) * period
        # Rows above the horizon are not floor (they are whitened after): skip them.
        below = np.nonzero(step < 1e9)[0]
        if not len(below):
            return
        start, height = int(below[0]), int(below[-1]) + 1
        for row in range(start + 1, height + 1):
            if row < height and levels[row] == levels[start]:
                continue
            texture = self.mips[levels[start]]
            texel = period / texture.shape[1]
            to_texel = np.array([[1 / texel, 0, -x0 / texel], [0, 1 / texel, -y0 / texel],
                                 [0, 0, 1]])
            shift = np.array([[1.0, 0, 0], [0, 1.0, start], [0, 0, 1.0]])
            cv2.warpPerspective(texture, to_texel @ img_to_world @ shift,
                                (width, row - start), dst=out[start:row],
                                flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
                                borderMode=cv2.BORDER_WRAP)
            start = row

    def _fill_above_horizon(self, pose: CameraPose, out: np.ndarray) -> None:
        """Whiten every pixel whose ray does not go down (it is lit by the T field)."""
        k = self.intrinsics
        r = pose.rotation

        def up(u: float, v: float) -> float:
            return r[0, 2] * (u - k.cx) / k.fx + r[1, 2] * (v - k.cy) / k.fy + r[2, 2]

        w, h = k.width - 0.5, k.height - 0.5
        poly = _clip_half_plane([(-0.5, -0.5), (w, -0.5), (w, h), (-0.5, h)], up)
        if len(poly) >= 3:
            pts = np.round(np.array(poly) * 16).astype(np.int32)
            cv2.fillPoly(out, [pts], (255, 255, 255), cv2.LINE_AA, shift=4)

    def _polygons_to_pixels(self, pose: CameraPose, polys_world: np.ndarray
                            ) -> list[np.ndarray]:
        """Project world polygons (M x N x 3), clipped at the near plane, to pixels.

        Returns int32 arrays in 1/16 pixel (for cv2's shift=4), off-screen ones left out.
        """
        k = self.intrinsics
        m, n, _ = polys_world.shape
        opt = pose.to_optical(polys_world.reshape(-1, 3)).reshape(m, n, 3)
        crossing = (opt[:, :, 2] < NEAR).any(axis=1)
        out = []
        whole = opt[~crossing]
        if len(whole):
            pix = np.empty(whole.shape[:2] + (2,))
            pix[..., 0] = k.fx * whole[..., 0] / whole[..., 2] + k.cx
            pix[..., 1] = k.fy * whole[..., 1] / whole[..., 2] + k.cy
            lo, hi = pix.min(axis=1), pix.max(axis=1)
            seen = (hi[:, 0] >= -1) & (lo[:, 0] <= k.width) & (hi[:, 1] >= -1) & \
                (lo[:, 1] <= k.height)
            fixed = np.round(np.clip(pix[seen], -1e5, 1e5) * 16).astype(np.int32)
            out.extend(fixed)
        for poly in opt[crossing]:
            poly = clip_near(poly)
            if len(poly) < 3:
                continue
            pix = np.stack([k.fx * poly[:, 0] / poly[:, 2] + k.cx,
                            k.fy * poly[:, 1] / poly[:, 2] + k.cy], axis=1)
            lo, hi = pix.min(axis=0), pix.max(axis=0)
            if hi[0] < -1 or lo[0] > k.width or hi[1] < -1 or lo[1] > k.height:
                continue
            out.append(np.round(np.clip(pix, -1e5, 1e5) * 16).astype(np.int32))
        return out

    def _draw_zone(self, pose: CameraPose, out: np.ndarray) -> None:
        zone = self.scene.drop_zone
        if zone is None:
            return
        zx, zy, radius = zone
        a = np.linspace(0.0, 2 * np.pi, ZONE_SEGMENTS + 1)
        cos, sin = np.cos(a), np.sin(a)
        r_out, r_in = radius, max(0.0, radius - ZONE_LINE)
        z = -self.scene.floor_depth

        def ring(r: float) -> np.ndarray:
            return np.stack([zx + r * cos, zy + r * sin, np.full_like(a, z)], axis=1)

        outer, inner = ring(r_out), ring(r_in)
        quads = np.stack([outer[:-1], outer[1:], inner[1:], inner[:-1]], axis=1)
        # A cross at the centre, so the zone reads as a target from any side.
        half, arm = ZONE_LINE / 2, min(0.25, radius / 2)
        cross = np.array([
            [[zx - arm, zy - half, z], [zx + arm, zy - half, z],
             [zx + arm, zy + half, z], [zx - arm, zy + half, z]],
            [[zx - half, zy - arm, z], [zx + half, zy - arm, z],
             [zx + half, zy + arm, z], [zx - half, zy + arm, z]]])
        polys = self._polygons_to_pixels(pose, np.concatenate([quads, cross]))
        if polys:
            cv2.fillPoly(out, polys, tuple(float(c) for c in ZONE_PAINT), cv2.LINE_AA,
                         shift=4)

    def jaw_boxes(self, view: View) -> list[np.ndarray]:
        """Return the two fingers as 8 x 3 corner arrays in the body frame (FLU)."""
        s = self.scene
        gap = max(0.0, min(1.0, view.opening)) * s.max_opening
        x0, x1 = s.jaw_offset_x - JAW_BACK_LENGTH, s.jaw_offset_x + JAW_TIP_LENGTH
        z0, z1 = s.jaw_offset_z - JAW_HEIGHT / 2, s.jaw_offset_z + JAW_HEIGHT / 2
        boxes = []
        for side in (1.0, -1.0):
            y0, y1 = side * gap / 2, side * (gap / 2 + JAW_THICKNESS)
            boxes.append(np.array([[x, y, z] for x in (x0, x1) for y in (y0, y1)
                                   for z in (z0, z1)]))
        return boxes

    def _draw_box(self, pose: CameraPose, view: View, corners_body: np.ndarray,
                  albedo: np.ndarray, out: np.ndarray) -> None:
        """Fill the faces of a box (8 corners, index 4 ix + 2 iy + iz) that face the camera."""
        world = body_points_to_world(corners_body, view.x, view.y, view.depth, view.yaw)
        quads = world[BOX_FACES]
        centres = quads.mean(axis=1)
        normals = centres - world.mean(axis=0)
        to_cam = pose.position - centres
        dist = np.linalg.norm(to_cam, axis=1)
        facing = (normals * to_cam).sum(axis=1) / (np.linalg.norm(normals, axis=1) * dist +
                                                   1e-12)
        for i in np.nonzero(facing > 0.0)[0]:
            top = 1.3 if i == BOX_TOP else 1.0
            colour = self.shade_point(albedo * top, -float(centres[i, 2]), float(dist[i]),
                                      facing=float(facing[i]))
            polys = self._polygons_to_pixels(pose, quads[i:i + 1])
            if polys:
                cv2.fillConvexPoly(out, polys[0], colour, cv2.LINE_AA, shift=4)

    def _draw_object(self, pose: CameraPose, obj: ObjectView, out: np.ndarray) -> None:
        k = self.intrinsics
        opt = pose.to_optical(np.array([obj.x, obj.y, -obj.depth]))[0]
        if opt[2] <= NEAR + obj.size / 2:
            return
        u = k.fx * opt[0] / opt[2] + k.cx
        v = k.fy * opt[1] / opt[2] + k.cy
        radius = k.fx * (obj.size / 2) / opt[2]
        if not (-radius <= u <= k.width + radius and -radius <= v <= k.height + radius):
            return
        dist = float(np.linalg.norm(opt))
        colour = self.shade_point(SAMPLE_ALBEDO, obj.depth, dist, opt[2] / dist)
        shadow = tuple(0.6 * c for c in colour)
        centre = (int(round(u * 16)), int(round(v * 16)))
        cv2.circle(out, centre, max(1, int(round(radius * 16))), shadow, -1, cv2.LINE_AA, 4)
        lit = (int(round((u - 0.12 * radius) * 16)), int(round((v - 0.12 * radius) * 16)))
        cv2.circle(out, lit, max(1, int(round(radius * 0.8 * 16))), colour, -1, cv2.LINE_AA,
                   4)

    # -- the frame -----------------------------------------------------------------
    def pose(self, view: View) -> CameraPose:
        return camera_pose(view.x, view.y, view.depth, view.yaw, view.tilt, self.scene.mount)

    def render(self, view: View) -> np.ndarray:
        """Return the frame (height x width x 3, BGR uint8) the camera sees in `view`."""
        pose = self.pose(view)
        self._camera_depth = max(0.05, pose.depth)
        base = self._base
        self._warp_seabed(pose, base)
        self._fill_above_horizon(pose, base)
        self._draw_zone(pose, base)
        t8, b8 = self._fields(pose, view)
        size = (self.intrinsics.width, self.intrinsics.height)
        t_full = cv2.resize(t8, size, interpolation=cv2.INTER_LINEAR)
        b_full = cv2.resize(b8, size, interpolation=cv2.INTER_LINEAR)
        frame = cv2.multiply(base, t_full, scale=1.0 / 128.0)
        cv2.add(frame, b_full, dst=frame)
        # Objects and jaws, farthest first (the painter's depth test).
        items: list[tuple[float, str, Any]] = []
        for obj in view.objects:
            d = float(np.linalg.norm(np.array([obj.x, obj.y, -obj.depth]) - pose.position))
            items.append((d, 'object', obj))
        if self.scene.draw_jaws:
            for box in self.jaw_boxes(view):
                centre = body_points_to_world(box.mean(axis=0), view.x, view.y, view.depth,
                                              view.yaw)[0]
                items.append((float(np.linalg.norm(centre - pose.position)), 'jaw', box))
        for _, kind, item in sorted(items, key=lambda i: -i[0]):
            if kind == 'object':
                self._draw_object(pose, item, frame)
            else:
                self._draw_box(pose, view, item, JAW_ALBEDO, frame)
        return frame


__all__ = ['ObjectView', 'Renderer', 'Scene', 'View', 'Water', 'clip_near',
           'seabed_texture']
