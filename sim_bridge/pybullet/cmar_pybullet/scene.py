"""The scene spec as the headless sim reads it (`sim_bridge/headless/src/scene.rs`,
`structure.rs`, `geom2.rs`): Z-up JSON scenes and episodes, oriented footprint rectangles,
dense instance ids (objects, then doors, then walls, then the floor) and the walls with
their door openings cut out (jambs carry the door's id). Plain Python, no simulator.

Validation stays on the Rust side (`cmar scene validate`, and the supervisor sends only
episodes that the Rust `Episode::from_json_str` accepted); this module checks only what it
needs not to crash and reports a bad file as `SceneError`.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass

JAMB_WIDTH = 0.05
PANEL_THICKNESS = 0.04
DOOR_ON_WALL_TOLERANCE = 0.05


class SceneError(ValueError):
    """An episode or scene that cannot be used."""


def wrap_angle(a: float) -> float:
    """Wraps to (-pi, pi] like `geom2::wrap_angle` (Rust's `%` keeps the dividend's sign)."""
    a = math.fmod(a, math.tau)
    if a > math.pi:
        a -= math.tau
    elif a <= -math.pi:
        a += math.tau
    return a


@dataclass(frozen=True)
class Rect2:
    centre: tuple
    half: tuple
    yaw: float

    @staticmethod
    def from_segment(a, b, thickness: float) -> "Rect2":
        dx, dy = b[0] - a[0], b[1] - a[1]
        return Rect2(
            (0.5 * (a[0] + b[0]), 0.5 * (a[1] + b[1])),
            (0.5 * math.hypot(dx, dy), 0.5 * thickness),
            math.atan2(dy, dx),
        )

    def to_local(self, p):
        s, c = math.sin(self.yaw), math.cos(self.yaw)
        dx, dy = p[0] - self.centre[0], p[1] - self.centre[1]
        return (c * dx + s * dy, -s * dx + c * dy)

    def to_world(self, l):
        s, c = math.sin(self.yaw), math.cos(self.yaw)
        return (self.centre[0] + c * l[0] - s * l[1], self.centre[1] + s * l[0] + c * l[1])

    def closest_point(self, p):
        l = self.to_local(p)
        return self.to_world(
            (min(max(l[0], -self.half[0]), self.half[0]), min(max(l[1], -self.half[1]), self.half[1]))
        )

    def distance(self, p) -> float:
        l = self.to_local(p)
        dx = max(abs(l[0]) - self.half[0], 0.0)
        dy = max(abs(l[1]) - self.half[1], 0.0)
        return math.sqrt(dx * dx + dy * dy)

    def corners(self):
        hx, hy = self.half
        return [self.to_world(c) for c in ((-hx, -hy), (hx, -hy), (hx, hy), (-hx, hy))]

    def bounds(self):
        cs = self.corners()
        return (min(c[0] for c in cs), min(c[1] for c in cs)), (max(c[0] for c in cs), max(c[1] for c in cs))


def point_in_polygon(p, poly) -> bool:
    inside = False
    n = len(poly)
    for i in range(n):
        a, b = poly[i], poly[(i + 1) % n]
        if (a[1] > p[1]) != (b[1] > p[1]):
            x = a[0] + (p[1] - a[1]) / (b[1] - a[1]) * (b[0] - a[0])
            if p[0] < x:
                inside = not inside
    return inside


def segment_distance(p, a, b) -> float:
    dx, dy = b[0] - a[0], b[1] - a[1]
    l2 = dx * dx + dy * dy
    t = 0.0 if l2 == 0 else max(0.0, min(1.0, ((p[0] - a[0]) * dx + (p[1] - a[1]) * dy) / l2))
    return math.hypot(p[0] - (a[0] + t * dx), p[1] - (a[1] + t * dy))


class Obj:
    """One scene object (fields as in `scene::Object`)."""

    def __init__(self, d: dict):
        self.id = d["id"]
        self.category = d["category"]
        self.position = [float(v) for v in d["position"]]
        self.yaw = float(d.get("yaw", 0.0))
        self.size = [float(v) for v in d["size"]]
        self.kind = d["kind"]
        self.articulation = d.get("articulation", "none")
        self.open = bool(d.get("open", False))
        self.parent = d.get("parent")
        self.relation = d.get("relation")

    def is_articulated(self) -> bool:
        return self.articulation != "none"

    def footprint(self) -> Rect2:
        return Rect2((self.position[0], self.position[1]), (0.5 * self.size[0], 0.5 * self.size[1]), self.yaw)

    def bottom(self) -> float:
        return self.position[2] - 0.5 * self.size[2]

    def top(self) -> float:
        return self.position[2] + 0.5 * self.size[2]

    def aabb(self) -> dict:
        lo, hi = self.footprint().bounds()
        return {"min": [lo[0], lo[1], self.bottom()], "max": [hi[0], hi[1], self.top()]}


class Scene:
    def __init__(self, d: dict):
        try:
            self.name = d["name"]
            self.rooms = d["rooms"]
            self.walls = d.get("walls", [])
            self.doors = d.get("doors", [])
            self.objects = [Obj(o) for o in d.get("objects", [])]
        except (KeyError, TypeError, ValueError) as e:
            raise SceneError(f"scene: {e!r}") from e
        self._index = {o.id: i for i, o in enumerate(self.objects)}

    def object_index(self, oid):
        return self._index.get(oid)

    def parent_of(self, i):
        p = self.objects[i].parent
        return None if p is None else self._index.get(p)

    def room_at(self, p):
        for i, r in enumerate(self.rooms):
            if point_in_polygon(p, r["polygon"]):
                return i
        return None

    def host_wall(self, door):
        for w, wall in enumerate(self.walls):
            tol = 0.5 * wall["thickness"] + DOOR_ON_WALL_TOLERANCE
            if all(segment_distance(p, wall["from"], wall["to"]) <= tol for p in door["segment"]):
                return w
        return None

    def bounds(self):
        lo, hi = [math.inf, math.inf], [-math.inf, -math.inf]

        def grow(p, pad):
            for i in range(2):
                lo[i] = min(lo[i], p[i] - pad)
                hi[i] = max(hi[i], p[i] + pad)

        for r in self.rooms:
            for p in r["polygon"]:
                grow(p, 0.0)
        for w in self.walls:
            grow(w["from"], 0.5 * w["thickness"])
            grow(w["to"], 0.5 * w["thickness"])
        return lo, hi


class Episode:
    def __init__(self, d: dict):
        try:
            self.scene = Scene(d["scene"])
            s = d["start"]
            self.start = (float(s["x"]), float(s["y"]), float(s["yaw"]))
            self.target = d["target"]
            self.seed = int(d["seed"])
            self.task = d["task"]
            # An open-vocabulary instruction replaces the category the robot is told;
            # `accept` is its ground truth, never sent to the robot.
            self.instruction = d.get("instruction")
            accept = d.get("accept", [])
        except (KeyError, TypeError, ValueError) as e:
            raise SceneError(f"episode: {e!r}") from e
        if not all(math.isfinite(v) for v in self.start):
            raise SceneError("start: must be finite")
        if not isinstance(self.target, str):
            raise SceneError(f"target: must be a category name, got {self.target!r}")
        if self.instruction is not None and not isinstance(self.instruction, str):
            raise SceneError(f"instruction: must be text, got {self.instruction!r}")
        if not (isinstance(accept, list) and all(isinstance(a, str) for a in accept)):
            raise SceneError(f"accept: must be a list of category names, got {accept!r}")
        if not any(o.category == self.target for o in self.scene.objects):
            raise SceneError(f'target: no object of category "{self.target}" in the scene')
        # The categories whose sighting is success: the target, then the other accepted.
        self.accepted = [self.target] + [a for a in dict.fromkeys(accept) if a != self.target]

    @staticmethod
    def from_json(text: str) -> "Episode":
        try:
            return Episode(json.loads(text))
        except json.JSONDecodeError as e:
            raise SceneError(f"episode: {e}") from e

    def task_request(self, step_limit: int) -> dict:
        """The `cmar.TaskRequest` body (as `cmar.wire` reads it) that starts the search."""
        task = {"ios": "Ios", "nts": "Nts", "tr": "Tr"}.get(self.task)
        if task is None:
            raise SceneError(f"task: unknown kind {self.task!r}")
        if self.instruction is not None:
            target = {"Instruction": self.instruction}
        else:
            target = {"Category": self.target}
        return {"task": task, "target": target, "step_limit": step_limit}


class InstanceIds:
    """Objects `1..=n`, then doors, then walls, then the floor; 0 is "nothing"."""

    def __init__(self, scene: Scene):
        self.objects = len(scene.objects)
        self.doors = len(scene.doors)
        self.walls = len(scene.walls)

    def object(self, i):
        return 1 + i

    def door(self, j):
        return 1 + self.objects + j

    def wall(self, w):
        return 1 + self.objects + self.doors + w

    def floor(self):
        return 1 + self.objects + self.doors + self.walls

    def end(self):
        return self.floor() + 1

    def entity(self, iid: int):
        """`("object"|"door"|"wall", index)`, `("floor", 0)` or None."""
        k = iid - 1
        if k < 0:
            return None
        if k < self.objects:
            return ("object", k)
        k -= self.objects
        if k < self.doors:
            return ("door", k)
        k -= self.doors
        if k < self.walls:
            return ("wall", k)
        return ("floor", 0) if k == self.walls else None


@dataclass
class Slab:
    footprint: Rect2
    height: float
    entity: tuple  # ("wall", w) or ("door", j)


def _dist(a, b):
    return math.hypot(a[0] - b[0], a[1] - b[1])


def _along(a, b, p):
    return ((p[0] - a[0]) * (b[0] - a[0]) + (p[1] - a[1]) * (b[1] - a[1])) / _dist(a, b)


def _lerp(a, b, t):
    return (a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1]))


class Structure:
    """Wall pieces and door frames (always solid) and one panel per door: the same cut
    as `structure::Structure::new`, so collision and camera agree with the headless sim."""

    def __init__(self, scene: Scene):
        self.walls: list[Slab] = []
        self.panels: list[Slab] = []
        cuts = [[] for _ in scene.walls]
        for j, d in enumerate(scene.doors):
            host = scene.host_wall(d)
            if host is None:
                thickness, height = PANEL_THICKNESS, 2.0
            else:
                thickness, height = scene.walls[host]["thickness"], scene.walls[host]["height"]
            self.panels.append(
                Slab(Rect2.from_segment(d["segment"][0], d["segment"][1], min(thickness, PANEL_THICKNESS)), height, ("door", j))
            )
            if host is not None:
                w = scene.walls[host]
                s0 = _along(w["from"], w["to"], d["segment"][0])
                s1 = _along(w["from"], w["to"], d["segment"][1])
                cuts[host].append((min(s0, s1), max(s0, s1), j))
        for w, wall in enumerate(scene.walls):
            length = _dist(wall["from"], wall["to"])
            pieces = []
            at = 0.0
            for lo, hi, j in sorted(cuts[w], key=lambda c: c[0]):
                frame_lo = max(lo - JAMB_WIDTH, 0.0)
                frame_hi = min(hi + JAMB_WIDTH, length)
                if frame_lo > at:
                    pieces.append((at, frame_lo, ("wall", w)))
                pieces.append((max(frame_lo, at), max(lo, at), ("door", j)))
                pieces.append((max(hi, at), frame_hi, ("door", j)))
                at = max(at, frame_hi)
            if at < length:
                pieces.append((at, length, ("wall", w)))
            for a, b, entity in pieces:
                if b - a < 1e-4:
                    continue
                self.walls.append(
                    Slab(
                        Rect2.from_segment(
                            _lerp(wall["from"], wall["to"], a / length),
                            _lerp(wall["from"], wall["to"], b / length),
                            wall["thickness"],
                        ),
                        wall["height"],
                        entity,
                    )
                )
