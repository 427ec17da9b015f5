"""The pybullet world of one episode: the scene builder and the simulator's services to
the bridge (base collisions, joint articulation, the head camera).

Scene builder (Z-up, metres, the headless sim's derivation in `scene.Structure`):
- a floor slab; every wall piece and door frame as a static box (frames carry the door's
  instance id, so an open door stays visible, as in the headless sim);
- every openable door as a generated URDF with a revolute panel hinged at the wall face,
  0..π: an open door lies flat against its wall;
- every articulated container as a generated URDF: a box carcass open at its front
  (local +x) whose collision is the full box, and a revolute door (hinge at the front
  right edge) or a prismatic drawer tray (front, bottom, sides) that slides out by 60 %
  of the depth; movables inside a drawer ride on the tray as fixed links. An opened
  door swings as far as the room lets it, up to a half turn (`door_swing`): flat beside
  the carcass or resting on a neighbour's front, or stopped by a wall or furniture in
  its way (the fridge beside the kitchen wall: 100°), never less than a quarter turn.
  The headless sim shows an open container without its front; a door swung flat is the
  physical counterpart that does not stand out into the room and hide the floor (a
  quarter turn did). Container parts never block the base;
- fixtures, non-articulated containers and the other movables as static boxes.

Segmentation maps pybullet's (body, link) ids to the scene's instance ids (`InstanceIds`:
objects, doors, walls, floor); pixels of the robot itself, of nothing, and beyond the
camera's max depth are 0 with depth 0, as in the headless sim's frames.
"""

from __future__ import annotations

import math
import tempfile
from pathlib import Path

import numpy as np
import pybullet as p

from .fetch import Fetch, optical_from_link
from .scene import Scene, Structure

SHELL = 0.02  # wall thickness of a container's carcass and moving parts (headless: shell)
# A drawer slides out by this fraction of the container's depth: far enough that the
# camera sees into the tray, not so far that it runs into the robot standing at reach.
DRAWER_TRAVEL = 0.6
# A container door swings out up to a half turn (flat beside the carcass, resting on a
# neighbour's front) and stops earlier where a wall or furniture is in the way; never less
# than a quarter turn. Swept in steps of DOOR_SWING_STEP; touching (within
# DOOR_REST_TOLERANCE of contact) is resting against it, not blocked.
DOOR_SWING_MAX = math.pi
DOOR_SWING_MIN = 0.5 * math.pi
DOOR_SWING_STEP = math.radians(2.0)
DOOR_REST_TOLERANCE = 0.005
NEAR = 0.05


def category_colour(category: str):
    """`camera::category_colour`: FNV-1a of the category, fixed colours for structure."""
    fixed = {"floor": (150, 140, 125), "wall": (220, 215, 200), "door": (140, 90, 50)}
    if category in fixed:
        return fixed[category]
    h = 0x811C9DC5
    for b in category.encode():
        h ^= b
        h = (h * 0x01000193) & 0xFFFFFFFF
    return (64 + (h & 0x7F) + 32, 64 + ((h >> 8) & 0x7F) + 32, 64 + ((h >> 16) & 0x7F) + 32)


def _rgba(category):
    c = category_colour(category)
    return [c[0] / 255, c[1] / 255, c[2] / 255, 1.0]


def _box_xml(centre, half, rgba=None, collision=True, visual=True):
    size = " ".join(f"{2 * h:.6f}" for h in half)
    xyz = " ".join(f"{c:.6f}" for c in centre)
    out = ""
    if visual:
        colour = "" if rgba is None else f'<material name="m"><color rgba="{" ".join(f"{v:.4f}" for v in rgba)}"/></material>'
        out += f'<visual><origin xyz="{xyz}"/><geometry><box size="{size}"/></geometry>{colour}</visual>'
    if collision:
        out += f'<collision><origin xyz="{xyz}"/><geometry><box size="{size}"/></geometry></collision>'
    return out


_INERTIAL = '<inertial><mass value="1"/><inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial>'


def articulated_urdf(name, base_xml, link_xml, joint_type, origin, axis, lower, upper, extra_links=()):
    """A two-part articulated body: a fixed carcass, one moving part, and optional fixed
    children of the moving part (movables that ride along)."""
    links = [f'<link name="base">{_INERTIAL}{base_xml}</link>', f'<link name="part">{_INERTIAL}{link_xml}</link>']
    joints = [
        f'<joint name="hinge" type="{joint_type}"><parent link="base"/><child link="part"/>'
        f'<origin xyz="{origin[0]:.6f} {origin[1]:.6f} {origin[2]:.6f}"/><axis xyz="{axis[0]} {axis[1]} {axis[2]}"/>'
        f'<limit lower="{lower:.6f}" upper="{upper:.6f}" effort="100" velocity="2"/></joint>'
    ]
    for k, (xml, xyz) in enumerate(extra_links):
        links.append(f'<link name="ride{k}">{_INERTIAL}{xml}</link>')
        joints.append(
            f'<joint name="ride{k}" type="fixed"><parent link="part"/><child link="ride{k}"/>'
            f'<origin xyz="{xyz[0]:.6f} {xyz[1]:.6f} {xyz[2]:.6f}"/></joint>'
        )
    return f'<?xml version="1.0"?><robot name="{name}">{"".join(links)}{"".join(joints)}</robot>'


class PhysicsWorld:
    """Builds the scene and the Fetch in one pybullet client; owns the body-to-instance map."""

    def __init__(self, scene: Scene, ids, camera: dict, fetch_params: dict, gui: bool = False):
        self.scene = scene
        self.ids = ids
        self.cam = camera
        self.radius = fetch_params["radius"]
        self._tmp = tempfile.TemporaryDirectory(prefix="cmar-pybullet-")
        self.workdir = Path(self._tmp.name)
        mode = p.GUI if gui else p.DIRECT
        self.client = p.connect(mode)
        if self.client < 0:
            raise RuntimeError("pybullet: cannot connect (no display for --gui?)")
        p.setGravity(0, 0, -9.81, physicsClientId=self.client)
        self.seg_map: dict[int, int] = {}  # body + ((link + 1) << 24) -> instance id
        self.obstacles: list[tuple[int, int]] = []  # (body, link) pairs that stop the base
        self.obstacle_boxes: list[tuple] = []  # their 2-D AABBs, for a cheap prefilter
        self.door_bodies: dict[int, int] = {}  # door index -> body
        self.object_bodies: dict[int, tuple] = {}  # object index -> (body, joint travel)
        self.structure = Structure(scene)
        self._build()
        self.fetch = Fetch(self.client, self.workdir, math.radians(camera["tilt_deg"]), hide_from_camera=not gui)
        self._robot_keys = {self.fetch.body + ((link + 1) << 24) for link in range(-1, p.getNumJoints(self.fetch.body, physicsClientId=self.client))}
        self._lookup()
        w, h = camera["width"], camera["height"]
        fx = 0.5 * w / math.tan(0.5 * math.radians(camera["hfov_deg"]))
        self.intrinsics = {"width": w, "height": h, "fx": fx, "fy": fx, "cx": 0.5 * w, "cy": 0.5 * h}
        vfov = math.degrees(2.0 * math.atan(0.5 * h / fx))
        # The far plane a little beyond max depth: depth past it is cut to 0 below.
        self.far = camera["max_depth"] * 1.2
        projection = list(p.computeProjectionMatrixFOV(vfov, w / h, NEAR, self.far, physicsClientId=self.client))
        # A frame promises the pinhole convention of `CameraFrame` (and of perception's
        # and mapping's back-projection): pixel (u, v) is the ray through (u + 0.5, v + 0.5).
        # The TinyRenderer samples pixel (u, v) at (u, v + 1) instead, half a pixel left of
        # and below the centre, so shift the principal point by half a pixel in each axis
        # (1/w and 1/h in normalised device coordinates; entries 8 and 9 of the
        # column-major matrix are its x and y offsets). Without it a thin edge seen in
        # the top row - a wall cabinet's underside across a room - is lost.
        projection[8] += 1.0 / w
        projection[9] += 1.0 / h
        self.projection = projection

    def close(self):
        if p.isConnected(self.client):
            p.disconnect(self.client)
        self._tmp.cleanup()

    # --- building ----------------------------------------------------------------------
    def _static_box(self, centre, half, yaw, instance, category, obstacle=True):
        col = p.createCollisionShape(p.GEOM_BOX, halfExtents=half, physicsClientId=self.client)
        vis = p.createVisualShape(p.GEOM_BOX, halfExtents=half, rgbaColor=_rgba(category), physicsClientId=self.client)
        body = p.createMultiBody(
            0, col, vis, basePosition=centre, baseOrientation=p.getQuaternionFromEuler([0, 0, yaw]), physicsClientId=self.client
        )
        self.seg_map[body] = instance
        if obstacle:
            self.obstacles.append((body, -1))
        return body

    def _load(self, name, xml, position, yaw):
        path = self.workdir / f"{name}.urdf"
        path.write_text(xml)
        return p.loadURDF(
            str(path), position, p.getQuaternionFromEuler([0, 0, yaw]), useFixedBase=True, physicsClientId=self.client
        )

    def _build(self):
        sc, ids = self.scene, self.ids
        lo, hi = sc.bounds()
        self._static_box(
            [0.5 * (lo[0] + hi[0]), 0.5 * (lo[1] + hi[1]), -0.01],
            [0.5 * (hi[0] - lo[0]) + 1.0, 0.5 * (hi[1] - lo[1]) + 1.0, 0.01],
            0.0,
            ids.floor(),
            "floor",
            obstacle=False,
        )
        for s in self.structure.walls:
            kind, k = s.entity
            iid = ids.wall(k) if kind == "wall" else ids.door(k)
            f = s.footprint
            self._static_box([f.centre[0], f.centre[1], 0.5 * s.height], [f.half[0], f.half[1], 0.5 * s.height], f.yaw, iid, kind)
        for j, d in enumerate(sc.doors):
            if not d["openable"]:
                continue  # an opening without a panel
            self._door(j, d)
        for i, o in enumerate(sc.objects):
            if o.is_articulated():
                self._container(i, o)
            elif not self._rides_on_drawer(i):
                self._static_box(o.position, [0.5 * v for v in o.size], o.yaw, ids.object(i), o.category, obstacle=o.kind != "movable")
        # Door swings once everything they could hit is built.
        for i, (body, travel) in list(self.object_bodies.items()):
            if travel is None:
                self.object_bodies[i] = (body, -self.door_swing(body))
            self.set_object(i, sc.objects[i].open)

    def door_swing(self, body) -> float:
        """How far a container's door (joint 0 of `body`) opens: the widest angle up to
        DOOR_SWING_MAX at which the panel clears every wall and fixed piece of furniture
        but its own carcass (pybullet's closest points), at least DOOR_SWING_MIN. The
        joint is left closed."""
        others = [b for b, link in self.obstacles if b != body and link == -1]
        q = DOOR_SWING_MAX
        while q > DOOR_SWING_MIN:
            p.resetJointState(body, 0, -q, physicsClientId=self.client)
            hit = any(
                pt[8] < -DOOR_REST_TOLERANCE
                for b in others
                for pt in p.getClosestPoints(body, b, 0.0, linkIndexA=0, linkIndexB=-1, physicsClientId=self.client)
            )
            if not hit:
                break
            q -= DOOR_SWING_STEP
        p.resetJointState(body, 0, 0.0, physicsClientId=self.client)
        return max(q, DOOR_SWING_MIN)

    def _rides_on_drawer(self, i):
        o = self.scene.objects[i]
        parent = self.scene.parent_of(i)
        return o.relation == "inside" and parent is not None and self.scene.objects[parent].articulation == "prismatic"

    def _door(self, j, d):
        host = self.scene.host_wall(d)
        wall_t = self.scene.walls[host]["thickness"] if host is not None else 0.04
        panel = self.structure.panels[j]
        length = 2.0 * panel.footprint.half[0]
        t = 2.0 * panel.footprint.half[1]
        a, b = d["segment"]
        yaw = math.atan2(b[1] - a[1], b[0] - a[0])
        n = (-math.sin(yaw), math.cos(yaw))
        # Hinge on the wall face at the segment's first end: rotating the panel by π about
        # it lays the panel flat against the wall, outside the wall's thickness.
        hinge = [a[0] + n[0] * 0.5 * wall_t, a[1] + n[1] * 0.5 * wall_t, 0.0]
        h = panel.height
        part = _box_xml([0.5 * length, -0.5 * t, 0.5 * h], [0.5 * length, 0.5 * t, 0.5 * h], _rgba("door"))
        xml = articulated_urdf(f"door{j}", "", part, "revolute", (0, 0, 0), (0, 0, 1), 0.0, math.pi)
        body = self._load(f"door{j}", xml, hinge, yaw)
        self.seg_map[body] = self.ids.door(j)
        self.seg_map[body + (1 << 24)] = self.ids.door(j)
        self.obstacles.append((body, 0))
        self.door_bodies[j] = body
        self.set_door(j, bool(d["open"]))

    def _container(self, i, o):
        iid = self.ids.object(i)
        hx, hy, hz = (0.5 * v for v in o.size)
        t = min(SHELL, 0.5 * min(hx, hy, hz))
        ht = 0.5 * t
        rgba = _rgba(o.category)
        shell = [
            ([-hx + ht, 0, 0], [ht, hy, hz]),
            ([0, hy - ht, 0], [hx, ht, hz]),
            ([0, -hy + ht, 0], [hx, ht, hz]),
            ([0, 0, hz - ht], [hx, hy, ht]),
            ([0, 0, -hz + ht], [hx, hy, ht]),
        ]
        # Visual: the open-front carcass. Collision: the whole box, the footprint that
        # blocks the base (as in the headless sim), whatever is open.
        base = "".join(_box_xml(c, hh, rgba, collision=False) for c, hh in shell)
        base += _box_xml([0, 0, 0], [hx, hy, hz], visual=False)
        rides = []
        if o.articulation == "revolute":
            part = _box_xml([-ht, hy, 0], [ht, hy, hz], rgba)
            # Hinge at the front right edge (local +x face, -y side); opening swings the
            # door outwards, as far as the room lets it (`door_swing`, after the build).
            xml = articulated_urdf(f"obj{i}", base, part, "revolute", (hx, -hy, 0), (0, 0, 1), -DOOR_SWING_MAX, 0.0)
            travel = None
        else:
            it = hx - t  # the tray fits inside the carcass
            part = _box_xml([hx - ht, 0, 0], [ht, hy - t, hz - t], rgba)  # front
            part += _box_xml([0, 0, -hz + t + ht], [it, hy - t, ht], rgba)  # bottom
            part += _box_xml([0, hy - t - ht, 0], [it, ht, hz - t], rgba)  # sides
            part += _box_xml([0, -hy + t + ht, 0], [it, ht, hz - t], rgba)
            for k, child in enumerate(self.scene.objects):
                if child.parent == o.id and child.relation == "inside":
                    # The child's centre in the container's frame: it rides on the tray.
                    s, cs = math.sin(o.yaw), math.cos(o.yaw)
                    dx, dy = child.position[0] - o.position[0], child.position[1] - o.position[1]
                    local = (cs * dx + s * dy, -s * dx + cs * dy, child.position[2] - o.position[2])
                    rel_yaw = child.yaw - o.yaw
                    half = [0.5 * v for v in child.size]
                    # Approximate a yawed child by its box rotated about z in the URDF origin.
                    xml_c = (
                        f'<visual><origin xyz="0 0 0" rpy="0 0 {rel_yaw:.6f}"/><geometry><box size="{2*half[0]:.6f} {2*half[1]:.6f} {2*half[2]:.6f}"/></geometry>'
                        f'<material name="m"><color rgba="{" ".join(f"{v:.4f}" for v in _rgba(child.category))}"/></material></visual>'
                    )
                    rides.append((k, xml_c, local))
            travel = DRAWER_TRAVEL * 2 * hx
            xml = articulated_urdf(
                f"obj{i}", base, part, "prismatic", (0, 0, 0), (1, 0, 0), 0.0, travel,
                extra_links=[(x, l) for _, x, l in rides],
            )
        body = self._load(f"obj{i}", xml, o.position, o.yaw)
        self.seg_map[body] = iid
        self.seg_map[body + (1 << 24)] = iid
        for n, (k, _, _) in enumerate(rides):
            self.seg_map[body + ((2 + n) << 24)] = self.ids.object(k)
        self.obstacles.append((body, -1))
        self.object_bodies[i] = (body, travel)

    def _lookup(self):
        """A sorted key array for mapping a segmentation image with one searchsorted."""
        keys = sorted(self.seg_map)
        self._keys = np.array(keys, dtype=np.int64)
        self._vals = np.array([self.seg_map[k] for k in keys], dtype=np.uint32)
        self.obstacle_boxes = []
        for body, link in self.obstacles:
            lo, hi = p.getAABB(body, link, physicsClientId=self.client)
            self.obstacle_boxes.append((lo[0], lo[1], hi[0], hi[1]))

    # --- services ------------------------------------------------------------------------
    def set_door(self, j, open_: bool):
        body = self.door_bodies.get(j)
        if body is not None:
            q = math.pi if open_ else 0.0
            p.resetJointState(body, 0, q, physicsClientId=self.client)
            p.setJointMotorControl2(body, 0, p.POSITION_CONTROL, targetPosition=q, physicsClientId=self.client)
            self._refresh_box(body, 0)

    def set_object(self, i, open_: bool):
        entry = self.object_bodies.get(i)
        if entry is not None:
            body, travel = entry
            q = travel if open_ else 0.0
            p.resetJointState(body, 0, q, physicsClientId=self.client)
            p.setJointMotorControl2(body, 0, p.POSITION_CONTROL, targetPosition=q, physicsClientId=self.client)

    def _refresh_box(self, body, link):
        if not self.obstacle_boxes:
            return
        k = self.obstacles.index((body, link))
        lo, hi = p.getAABB(body, link, physicsClientId=self.client)
        self.obstacle_boxes[k] = (lo[0], lo[1], hi[0], hi[1])

    def intrusion_at(self, pose) -> float:
        """How deep the Fetch base at `pose` reaches into the configured footprint radius
        of the nearest wall, door panel or piece of furniture (metres; 0 when clear):
        pybullet's closest-point query on the base's collision mesh (r 0.28 m), with the
        margin up to `fetch.radius`. Moving container parts are not obstacles (the
        grasp-free open of the paper). The robot is left at `pose`; the caller places it
        where the drive ends up."""
        self.fetch.place(pose)
        margin = max(self.radius - 0.28, 0.0)
        pad = self.radius + 0.05
        x, y = pose[0], pose[1]
        deepest = 0.0
        for (body, link), (x0, y0, x1, y1) in zip(self.obstacles, self.obstacle_boxes):
            if x < x0 - pad or x > x1 + pad or y < y0 - pad or y > y1 + pad:
                continue
            pts = p.getClosestPoints(self.fetch.body, body, margin, linkIndexA=-1, linkIndexB=link, physicsClientId=self.client)
            for q in pts:
                deepest = max(deepest, margin - q[8])
        return deepest

    def collides_at(self, pose) -> bool:
        """Whether the Fetch base at `pose` comes within the footprint radius of an
        obstacle."""
        return self.intrusion_at(pose) > 0.0

    def render(self, labels_of):
        """One head-camera frame at the robot's current placement: `(fields, ids present)`.
        `labels_of(ids)` gives the InstanceLabel dicts of the ids present."""
        pos, quat = self.fetch.camera_link_pose()
        rot, q = optical_from_link(pos, quat)
        fwd = [rot[0][2], rot[1][2], rot[2][2]]
        up = [-rot[0][1], -rot[1][1], -rot[2][1]]
        view = p.computeViewMatrix(pos, [pos[i] + fwd[i] for i in range(3)], up, physicsClientId=self.client)
        w, h = self.intrinsics["width"], self.intrinsics["height"]
        _, _, rgba, zbuf, seg = p.getCameraImage(
            w, h, view, self.projection,
            renderer=p.ER_TINY_RENDERER,
            flags=p.ER_SEGMENTATION_MASK_OBJECT_AND_LINKINDEX,
            physicsClientId=self.client,
        )
        zbuf = np.asarray(zbuf, dtype=np.float64).reshape(-1)
        seg = np.asarray(seg, dtype=np.int64).reshape(-1)
        # OpenGL depth buffer -> metres along the optical axis.
        depth = self.far * NEAR / (self.far - (self.far - NEAR) * zbuf)
        pos_idx = np.searchsorted(self._keys, seg)
        pos_idx = np.clip(pos_idx, 0, len(self._keys) - 1)
        known = (self._keys[pos_idx] == seg) & (seg >= 0)
        ids = np.where(known, self._vals[pos_idx], 0).astype(np.uint32)
        valid = known & (depth <= self.cam["max_depth"])
        ids = np.where(valid, ids, 0).astype(np.uint32)
        depth = np.where(valid, depth, 0.0).astype(np.float32)
        rgb = np.asarray(rgba, dtype=np.uint8).reshape(-1, 4)[:, :3].copy()
        rgb[~valid] = 0
        present = sorted(int(v) for v in np.unique(ids) if v != 0)
        fields = {
            "intrinsics": self.intrinsics,
            "camera_pose": {"translation": list(pos), "rotation": q},
            "rgb": rgb.tobytes(),
            "depth": depth,
            "segmentation": ids,
            "labels": labels_of(present),
        }
        return fields, present
