"""The bridge's node logic, transport-free: the headless `SimNode` (`node.rs`) over the
pybullet world. It applies actuation's commands of tick k-1 at tick k, publishes odometry
every tick with the head's joint states, a camera frame by the render rule (after 0.25 m
or 10° of motion, when something was opened, or when the head came to rest somewhere
new) followed by its ground-truth detections (`detections.py`),
container views when an inspection shows something new, and the task request at tick 0;
it serves `sim/control` and `sim/ground_truth` and freezes the ground truth when a
terminal task status arrives. `on_tick` returns `(key, schema, body)` outputs in
publication order; the zenoh shell (`node.py`) stamps and sends them. Schemas are the
contract's names (`cmar.Odometry`) and bodies the plain data `cmar.wire` reads and
writes (unit enum variants by name, others as `{variant: payload}`); a camera frame's
depth and segmentation stay numpy arrays, which the codec writes in one copy.
"""

from __future__ import annotations

import logging
import math
import time

import numpy as np
from cmar.keys import Keys as ContractKeys

from . import navgrid
from .detections import ground_truth_detections
from .physics import PhysicsWorld
from .scene import Episode, SceneError, wrap_angle
from .world import ArticulateError, World

log = logging.getLogger("cmar.pybullet")

NODE_NAME = "sim"
REACH_FACING_DEG = 60.0
# The Fetch's head and torso ranges (`types.rs`): rad, tilt positive down; metres.
HEAD_PAN_LIMIT = 1.57
HEAD_TILT_MIN = -0.76
HEAD_TILT_MAX = 1.45
TORSO_MAX = 0.386


def clamped_head(cmd):
    """A head command clamped into the joints' ranges (`HeadCommand::clamped`)."""
    return {
        "pan": min(max(cmd["pan"], -HEAD_PAN_LIMIT), HEAD_PAN_LIMIT),
        "tilt": min(max(cmd["tilt"], HEAD_TILT_MIN), HEAD_TILT_MAX),
        "torso": min(max(cmd["torso"], 0.0), TORSO_MAX),
    }


def _toward(a, b, step):
    d = b - a
    return b if abs(d) <= step else a + math.copysign(step, d)


class Head:
    """The head's pan and tilt and the torso lift (`head.rs`): each joint moves toward its
    clamped target at its speed limit, one tick at a time."""

    def __init__(self, rest, head_speed, torso_speed):
        self.now = dict(rest)
        self.goal = dict(rest)
        self.head_speed = head_speed
        self.torso_speed = torso_speed

    def command(self, goal):
        self.goal = clamped_head(goal)

    def settled(self):
        return self.now == self.goal

    def step(self, dt):
        """Moves the joints for `dt` seconds; returns whether any moved."""
        before = dict(self.now)
        for j in ("pan", "tilt"):
            self.now[j] = _toward(self.now[j], self.goal[j], self.head_speed * dt)
        self.now["torso"] = _toward(self.now["torso"], self.goal["torso"], self.torso_speed * dt)
        return before != self.now


class Keys(ContractKeys):
    """The robot's keys the bridge uses, from the contract (`cmar.keys`)."""

    def __init__(self, robot: str):
        super().__init__(robot)
        key = self.key
        self.odom = key("sensors/odom")
        self.frame = key("sensors/head_camera/frame")
        self.detections = key("sensors/head_camera/detections")
        self.container_view = key("sensors/container_view")
        self.task_request = key("task/request")
        self.joints = key("sensors/joints")
        self.head = key("actuation/head")
        self.cmd_vel = key("actuation/cmd_vel")
        self.articulate = key("actuation/articulate")
        self.task_status = key("task/status")
        self.sim_control = key("sim/control")
        self.ground_truth = key("sim/ground_truth")
        self.tick_all = f"{self.root}/tick/*"
        self.alive_all = f"{self.root}/alive/*"

    def tick(self, node):
        return self.node("tick", node)

    def alive(self, node):
        return self.node("alive", node)

    def subscribes(self):
        return [self.cmd_vel, self.articulate, self.head, self.task_status]

    def publishes(self):
        return [self.joints, self.odom, self.frame, self.detections, self.container_view, self.task_request]

    def request_schema(self, key):
        """The request schema of the queryable `key` (None: no payload), or KeyError."""
        return self.contract.queries[key.removeprefix(self.root + "/")][0]


class Run:
    """One running (or finished) episode."""

    def __init__(self, episode: Episode, params: dict, gui: bool):
        fetch = params["fetch"]
        self.targets = episode.accepted
        self.task_request = episode.task_request(params["planner"]["step_limit"])
        scene = episode.scene
        self.physics = None
        self.world = World(scene, episode.start, fetch, params["sim"]["dt"], self._intrusion)
        self.physics = PhysicsWorld(scene, self.world.ids, params["camera"], fetch, gui=gui)
        self.physics.fetch.place(episode.start)
        self.ticks = 0
        self.last_frame = None
        self.frame_seq = 0
        self.frames_rendered = 0
        self.render_seconds = 0.0
        self.cmd = {"linear": 0.0, "angular": 0.0}
        self.articulate = []
        rest = {"pan": 0.0, "tilt": math.radians(params["camera"]["tilt_deg"]), "torso": 0.0}
        self.head = Head(rest, fetch.get("head_speed", 1.57), fetch.get("torso_speed", 0.1))
        self.head_cmd = None
        self.last_frame_joints = dict(rest)
        self.geometry_stale = False
        self.shortest_path = navgrid.shortest_path(scene, episode.start, self.targets, fetch["radius"], fetch["reach"])
        self.shown = {}
        self.finished = False
        self.frozen = None

    def _intrusion(self, pose):
        return self.physics.intrusion_at(pose)

    def close(self):
        if self.physics is not None:
            self.physics.close()

    def labels(self, present):
        w, sc, ids = self.world, self.world.scene, self.world.ids
        out = []
        for iid in present:
            e = ids.entity(iid)
            if e is None:
                continue
            kind, k = e
            if kind == "object":
                o = sc.objects[k]
                out.append({"instance": iid, "category": o.category, "openable": o.is_articulated(), "open": w.object_open[k]})
            elif kind == "door":
                d = sc.doors[k]
                out.append({"instance": iid, "category": "door", "openable": bool(d["openable"]), "open": w.door_open[k]})
            elif kind == "wall":
                out.append({"instance": iid, "category": "wall", "openable": False, "open": False})
            else:
                out.append({"instance": iid, "category": "floor", "openable": False, "open": False})
        return out

    def view_of(self, i):
        w = self.world
        opened = w.object_open[i]
        children = [(c, "OnTop") for c in w.children(i, "on_top")]
        if opened:
            children += [(c, "Inside") for c in w.children(i, "inside")]
        objects = [
            {
                "instance": w.ids.object(c),
                "category": w.scene.objects[c].category,
                "bbox": w.scene.objects[c].aabb(),
                "relation": rel,
            }
            for c, rel in children
        ]
        shown = (opened, tuple((o["instance"], o["relation"]) for o in objects))
        return shown, objects

    def inspect(self, i, stamp, out):
        shown, objects = self.view_of(i)
        if self.shown.get(i) == shown:
            return
        for o in objects:
            e = self.world.ids.entity(o["instance"])
            if e is not None and e[0] == "object":
                self.world.seen.add(e[1])
        out.append({"stamp": stamp, "container": self.world.ids.object(i), "opened": shown[0], "objects": objects})
        self.shown[i] = shown


class SimCore:
    def __init__(self, params: dict, gui: bool = False):
        self.params = params
        self.keys = Keys(params["robot"]["id"])
        self.gui = gui
        self.run: Run | None = None

    def reset(self, episode: Episode):
        old, self.run = self.run, None
        if old is not None:
            old.close()
        run = Run(episode, self.params, self.gui)
        x, y, _ = episode.start
        if run.physics.collides_at(episode.start):
            run.close()
            raise SceneError(f"start: the robot's footprint collides at ({x:.2f}, {y:.2f})")
        run.physics.fetch.place(episode.start)
        self.run = run

    def close(self):
        if self.run is not None:
            self.run.close()
            self.run = None

    def is_idle(self) -> bool:
        return self.run is None or self.run.finished

    def ground_truth(self):
        run = self.run
        if run is None:
            return None
        if run.frozen is not None:
            return run.frozen
        w = run.world
        x, y, yaw = w.pose
        return {
            "tick": max(run.ticks - 1, 0),
            "robot": {"x": x, "y": y, "yaw": yaw},
            "distance_travelled": w.distance,
            "object_interactions": w.interactions,
            "seen": w.seen_ids(),
            "target_seen": any(w.category_seen(t) for t in run.targets),
            "shortest_path": run.shortest_path,
            "collisions": w.collisions,
            "opened": w.opened_ids(),
            "finished": run.finished,
        }

    def finish(self):
        if self.run is not None:
            self.run.finished = True
            if self.run.frozen is None:
                self.run.frozen = self.ground_truth()

    # --- node callbacks --------------------------------------------------------------
    def on_input(self, key: str, schema: str, body) -> None:
        k = self.keys
        if key == k.cmd_vel and schema == "cmar.CmdVel":
            if not (math.isfinite(body["linear"]) and math.isfinite(body["angular"])):
                raise ValueError(f"cmd_vel must be finite, got {body}")
            if self.run is not None:
                self.run.cmd = body
        elif key == k.head and schema == "cmar.HeadCommand":
            if not all(math.isfinite(body[j]) for j in ("pan", "tilt", "torso")):
                raise ValueError(f"head command must be finite, got {body}")
            if self.run is not None:
                self.run.head_cmd = body
        elif key == k.articulate and schema == "cmar.Articulate":
            if self.run is not None:
                self.run.articulate.append((body["instance"], body["action"]))
        elif key == k.task_status and schema == "cmar.TaskStatus":
            if body["state"] != "Running":
                self.finish()
        else:
            raise ValueError(f"unexpected {schema} on `{key}`")

    def on_tick(self):
        """Runs one tick; returns `(outputs, stop_requested)`."""
        run = self.run
        out = []
        if run is None or run.finished:
            return out, False
        params, k = self.params, self.keys
        cam = params["camera"]
        tick = run.ticks
        stamp = tick * params["sim"]["dt"]
        views = []
        w = run.world
        if tick > 0:
            for instance, action in run.articulate:
                try:
                    e = w.articulate(instance, action)
                except ArticulateError as err:
                    log.debug("articulate %s refused: %s", instance, err)
                    continue
                run.geometry_stale = True
                kind, i = e
                if kind == "object":
                    run.physics.set_object(i, w.object_open[i])
                    if action == "Open":
                        run.inspect(i, stamp, views)
                else:
                    run.physics.set_door(i, w.door_open[i])
            run.articulate = []
            cmd, run.cmd = run.cmd, {"linear": 0.0, "angular": 0.0}
            w.step(cmd)
            run.physics.fetch.place(w.pose)
            run.physics.fetch.roll_wheels(w.linear, w.angular, params["sim"]["dt"])
            if run.head_cmd is not None:
                run.head.command(run.head_cmd)
        else:
            run.articulate = []
            run.cmd = {"linear": 0.0, "angular": 0.0}
        run.head_cmd = None
        # The head holds its target: a joint without new commands stays where it is.
        head_moved = run.head.step(params["sim"]["dt"] if tick > 0 else 0.0)
        joints = dict(run.head.now)
        if head_moved:
            run.physics.fetch.set_joint("head_pan_joint", joints["pan"])
            run.physics.fetch.set_joint("head_tilt_joint", joints["tilt"])
            run.physics.fetch.set_joint("torso_lift_joint", joints["torso"])
        x, y, yaw = w.pose
        out.append((k.odom, "cmar.Odometry", {"stamp": stamp, "pose": {"x": x, "y": y, "yaw": yaw}, "linear": w.linear, "angular": w.angular}))
        if tick == 0:
            out.append((k.task_request, "cmar.TaskRequest", run.task_request))
        out.append((k.joints, "cmar.JointState", {"stamp": stamp, **joints}))
        last = run.last_frame
        due = (
            last is None
            or math.hypot(last[0] - x, last[1] - y) >= cam["render_every_m"]
            or abs(math.degrees(wrap_angle(yaw - last[2]))) >= cam["render_every_deg"]
            or run.geometry_stale
            # A head that has just come to rest somewhere new: the look it was sent for.
            or (head_moved and run.head.settled() and joints != run.last_frame_joints)
        )
        if due:
            t0 = time.perf_counter()
            fields, _ = run.physics.render(run.labels)
            run.render_seconds += time.perf_counter() - t0
            run.frames_rendered += 1
            run.geometry_stale = False
            frame = {"seq": run.frame_seq, "stamp": stamp, **fields}
            run.frame_seq += 1
            run.last_frame = w.pose
            run.last_frame_joints = joints
            for iid in seen_instances(frame, cam["seen_min_pixels"], cam["seen_max_depth"]):
                e = w.ids.entity(iid)
                if e is not None and e[0] == "object":
                    w.seen.add(e[1])
            out.append((k.frame, "cmar.CameraFrame", frame))
            # Every frame has its ground truth next to it, in the same tick (so TickDone
            # counts both keys), as the headless sim publishes it: perception reads
            # objects from detections whichever the camera.
            out.append((k.detections, "cmar.Detections", ground_truth_detections(frame)))
        if w.is_stopped():
            facing = math.radians(REACH_FACING_DEG)
            for i, o in enumerate(w.scene.objects):
                if o.kind != "movable" and w.has_reached(i, facing):
                    run.inspect(i, stamp, views)
        for v in views:
            out.append((k.container_view, "cmar.ContainerView", v))
        run.ticks += 1
        stop = False
        if run.ticks >= params["sim"]["max_ticks"]:
            self.finish()
            stop = True
        return out, stop

    def on_query(self, key: str, request):
        """Returns `(schema, body)` of the reply to `request` (a `cmar.wire.Stamped` or
        None); raises ValueError for an error reply."""
        k = self.keys
        if key == k.sim_control:
            if request is None or request.schema != "cmar.SimControl":
                raise ValueError(f"`{key}` needs a cmar.SimControl request")
            if isinstance(request.body, dict) and "Reset" in request.body:
                try:
                    self.reset(Episode.from_json(request.body["Reset"]["episode_json"]))
                except (SceneError, RuntimeError) as e:
                    return "cmar.SimReply", {"Error": str(e)}
                return "cmar.SimReply", "Ok"
            self.finish()
            return "cmar.SimReply", "Ok"
        if key == k.ground_truth:
            gt = self.ground_truth()
            if gt is None:
                raise ValueError("no episode has been started")
            return "cmar.GroundTruth", gt
        raise ValueError(f"no queryable on `{key}`")


def seen_instances(frame, min_pixels, max_depth):
    """Instances with at least `min_pixels` pixels within `max_depth`: the seen rule."""
    seg, depth = frame["segmentation"], frame["depth"]
    mask = (seg != 0) & (depth > 0) & (depth <= max_depth)
    ids, counts = np.unique(seg[mask], return_counts=True)
    return [int(i) for i, c in zip(ids, counts) if c >= min_pixels]
