"""The episode's world state and rules, as `sim_bridge/headless/src/world.rs` has them:
which objects and doors are open, the differential drive with the Fetch limits (clamp
the command, slew within the acceleration limits, integrate over dt with the midpoint
heading), the reach and "reached" rules, object interactions, collisions and the seen set.

What differs from the headless sim is only *where collisions come from*: `intrusion_at`
is supplied by the simulator (pybullet's closest-point queries on the Fetch base in
`physics`), so the base is driven kinematically by cmd_vel and stopped by the physics
engine's geometry rather than by 2-D rectangles. The real base's collision mesh is not a
perfect circle about the base frame, so a turn in place can swing it a few millimetres
into the footprint margin; from there a move that does not bring it closer is allowed,
or the base would be pinned for good (every small step back still inside the margin).
"""

from __future__ import annotations

import math
from typing import Callable

from .scene import InstanceIds, Scene, Structure, wrap_angle


class ArticulateError(Exception):
    """Why an open or close request was refused (logged, never fatal)."""


class World:
    def __init__(self, scene: Scene, start, fetch: dict, dt: float, intrusion_at: Callable[[tuple], float]):
        self.scene = scene
        self.ids = InstanceIds(scene)
        self.structure = Structure(scene)
        self.fetch = fetch
        self.dt = dt
        self.intrusion_at = intrusion_at
        self.object_open = [o.open for o in scene.objects]
        self.door_open = [bool(d["open"]) for d in scene.doors]
        self.pose = tuple(start)
        self.linear = 0.0
        self.angular = 0.0
        self.distance = 0.0
        self.interactions = 0
        self.collisions = 0
        self.seen: set[int] = set()

    def is_stopped(self) -> bool:
        return self.linear == 0.0 and self.angular == 0.0

    def step(self, cmd: dict) -> bool:
        """One tick of the drive; False when the translation was refused by a collision
        (the rotation still happens: the base is round to within millimetres)."""
        f = self.fetch
        dt = self.dt
        want_v = _clamp(_finite(cmd["linear"]), -f["max_linear"], f["max_linear"])
        want_w = _clamp(_finite(cmd["angular"]), -f["max_angular"], f["max_angular"])
        dv = f["accel_linear"] * dt
        dw = f["accel_angular"] * dt
        v = self.linear + _clamp(want_v - self.linear, -dv, dv)
        w = self.angular + _clamp(want_w - self.angular, -dw, dw)
        x, y, yaw = self.pose
        mid = yaw + 0.5 * w * dt
        nxt = (x + v * dt * math.cos(mid), y + v * dt * math.sin(mid), wrap_angle(yaw + w * dt))
        moved = v * dt
        half = (0.5 * (x + nxt[0]), 0.5 * (y + nxt[1]))
        if moved != 0.0 and self._refused([nxt, (half[0], half[1], nxt[2])]):
            self.pose = (x, y, wrap_angle(yaw + w * dt))
            self.linear = 0.0
            self.angular = w
            self.collisions += 1
            return False
        self.pose = nxt
        self.linear = v
        self.angular = w
        self.distance += abs(moved)
        return True

    def _refused(self, poses) -> bool:
        """A translation through `poses` is refused when one of them is in collision and
        deeper in than the base is now (a base already inside the margin may leave). The
        current pose is queried only when a pose collides."""
        now = None
        for q in poses:
            depth = self.intrusion_at(q)
            if depth > 0.0:
                if now is None:
                    now = self.intrusion_at(self.pose)
                if depth > now:
                    return True
        return False

    def footprint_of(self, entity):
        kind, i = entity
        if kind == "object":
            return self.scene.objects[i].footprint()
        if kind == "door":
            return self.structure.panels[i].footprint
        return None

    def reach_distance(self, entity):
        rect = self.footprint_of(entity)
        if rect is None:
            return None
        return max(rect.distance(self.pose[:2]) - self.fetch["radius"], 0.0)

    def articulate(self, instance: int, action: str):
        """Opens or closes a container or an openable door within reach; every successful
        open is an object interaction. Returns the entity; raises ArticulateError."""
        opening = action == "Open"
        e = self.ids.entity(instance)
        if e is None:
            raise ArticulateError(f"instance {instance} does not exist")
        kind, i = e
        if kind == "object":
            o = self.scene.objects[i]
            oid, articulated, state = o.id, o.is_articulated(), self.object_open[i]
        elif kind == "door":
            d = self.scene.doors[i]
            oid, articulated, state = d["id"], bool(d["openable"]), self.door_open[i]
        else:
            raise ArticulateError(f"`instance {instance}` cannot be opened or closed")
        if not articulated:
            raise ArticulateError(f"`{oid}` cannot be opened or closed")
        if state == opening:
            raise ArticulateError(f"`{oid}` is already in that state")
        distance = self.reach_distance(e)
        if distance is None or distance > self.fetch["reach"]:
            raise ArticulateError(f"`{oid}` is {distance:.2f} m from the footprint, beyond reach")
        if kind == "object":
            self.object_open[i] = opening
        else:
            if not opening and self.structure.panels[i].footprint.distance(self.pose[:2]) < self.fetch["radius"]:
                raise ArticulateError(f"closing `{oid}` would hit the robot")
            self.door_open[i] = opening
        if opening:
            self.interactions += 1
        return e

    def children(self, i: int, relation: str):
        oid = self.scene.objects[i].id
        return [k for k, o in enumerate(self.scene.objects) if o.parent == oid and o.relation == relation]

    def has_reached(self, i: int, facing_rad: float) -> bool:
        if not self.is_stopped():
            return False
        d = self.reach_distance(("object", i))
        if d is None or d > self.fetch["reach"]:
            return False
        p = self.scene.objects[i].footprint().closest_point(self.pose[:2])
        dx, dy = p[0] - self.pose[0], p[1] - self.pose[1]
        if math.hypot(dx, dy) < 1e-9:
            return True
        return abs(wrap_angle(math.atan2(dy, dx) - self.pose[2])) <= facing_rad

    def seen_ids(self):
        return sorted(self.scene.objects[i].id for i in self.seen)

    def category_seen(self, category: str) -> bool:
        return any(self.scene.objects[i].category == category for i in self.seen)

    def opened_ids(self):
        return [o.id for i, o in enumerate(self.scene.objects) if self.object_open[i] and not o.open]


def _clamp(v, lo, hi):
    return max(lo, min(hi, v))


def _finite(v):
    return v if math.isfinite(v) else 0.0
