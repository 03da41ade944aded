# SPDX-License-Identifier: Apache-2.0
"""Objects on the sea floor, the drop zone, and grasping with the Newton gripper."""
from __future__ import annotations

from dataclasses import dataclass
import math

from rov_sim.config import ObjectSpec
from rov_sim.gripper import NewtonGripper
from rov_sim.kinematics import BodyState


@dataclass
class WorldObject:
    id: str
    x: float
    y: float
    depth: float
    size: float
    falling: bool = False


@dataclass(frozen=True)
class DropZone:
    x: float
    y: float
    radius: float

    def contains(self, x: float, y: float) -> bool:
        return math.hypot(x - self.x, y - self.y) <= self.radius


@dataclass(frozen=True)
class JawGeometry:
    offset_x: float = 0.3    # m ahead of the vehicle centre
    offset_z: float = -0.15  # m above (+) or below (-) the centre
    reach: float = 0.2       # m


class World:
    """Graspable objects; an object in the closed jaws moves with the vehicle."""

    def __init__(self, objects: list[ObjectSpec], zone: DropZone, jaws: JawGeometry,
                 sea_floor_depth: float, sink_rate: float) -> None:
        self.floor = sea_floor_depth
        self.zone = zone
        self.jaws = jaws
        self.sink_rate = sink_rate
        self.objects: list[WorldObject] = []
        for spec in objects:
            rest = self.rest_depth(spec.size)
            depth = rest if spec.depth < 0.0 else min(spec.depth, rest)
            self.objects.append(WorldObject(spec.id, spec.x, spec.y, depth, spec.size,
                                            falling=depth < rest))
        self.held: WorldObject | None = None
        self.delivered: set[str] = set()
        self.ever_grasped: set[str] = set()

    def rest_depth(self, size: float) -> float:
        return self.floor - size / 2.0

    def jaw_position(self, body: BodyState) -> tuple[float, float, float]:
        """Point between the jaws: east, north, depth."""
        c, s = math.cos(body.yaw), math.sin(body.yaw)
        return (body.x + self.jaws.offset_x * c, body.y + self.jaws.offset_x * s,
                body.depth - self.jaws.offset_z)

    def candidate(self, body: BodyState, gripper: NewtonGripper) -> WorldObject | None:
        """Find the nearest free object within reach of the jaws that fits between them."""
        if self.held is not None:
            return self.held
        jx, jy, jd = self.jaw_position(body)
        best, best_dist = None, self.jaws.reach
        for obj in self.objects:
            dist = math.dist((jx, jy, jd), (obj.x, obj.y, obj.depth))
            if dist <= best_dist and obj.size <= gripper.gap + 1e-9:
                best, best_dist = obj, dist
        return best

    def step(self, dt: float, body: BodyState, gripper: NewtonGripper) -> list[str]:
        """Move the jaws and the objects; returns event strings (grasped/released ...)."""
        events: list[str] = []
        obj = self.candidate(body, gripper)
        gripper.step(dt, None if obj is None else obj.size)
        if self.held is not None:
            if gripper.gap > self.held.size + 1e-6 and gripper.speed() > 0.0:
                events.append(f'released {self.held.id}')
                self.held.falling = True
                self.held = None
        elif obj is not None and gripper.closing_on(obj.size):
            self.held = obj
            obj.falling = False
            self.ever_grasped.add(obj.id)
            self.delivered.discard(obj.id)
            events.append(f'grasped {obj.id}')
        if self.held is not None:
            self.held.x, self.held.y, self.held.depth = self.jaw_position(body)
            self.held.depth = min(self.held.depth, self.rest_depth(self.held.size))
        for item in self.objects:
            if item is self.held or not item.falling:
                continue
            rest = self.rest_depth(item.size)
            item.depth = min(rest, item.depth + self.sink_rate * dt)
            if item.depth >= rest:
                item.falling = False
                if self.zone.contains(item.x, item.y):
                    self.delivered.add(item.id)
                    events.append(f'delivered {item.id}')
        return events

    @property
    def held_id(self) -> str:
        return '' if self.held is None else self.held.id
