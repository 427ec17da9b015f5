"""The bridge's node logic over pybullet, without a network: the real Fetch model, the
scene builder, the drive and its collisions, the camera (segmentation mapped to scene
instance ids, metric depth), articulation, container views and the ground truth."""

import math

import numpy as np
import pybullet as p
import pytest
from cmar.wire import Stamped

from cmar_pybullet.sim import SimCore, seen_instances
from cmar_pybullet import navgrid
from cmar_pybullet.scene import Episode, SceneError

from conftest import episode


@pytest.fixture()
def core(params, house):
    c = SimCore(params)
    # The hallway, facing +x along it (the hallway runs y 5.0..6.2).
    c.reset(episode(house, 4.8, 5.6, 0.0))
    yield c
    c.close()


def outputs_by_schema(out):
    got = {}
    for key, schema, body in out:
        got.setdefault(schema, []).append(body)
    return got


def test_the_real_fetch_loads_with_a_prismatic_torso_and_the_camera_at_the_head(core):
    f = core.run.physics.fetch
    torso = p.getJointInfo(f.body, f.joints["torso_lift_joint"], physicsClientId=f.client)
    assert torso[2] == p.JOINT_PRISMATIC
    assert torso[8] == pytest.approx(0.0) and torso[9] == pytest.approx(0.38615)
    assert p.getNumJoints(f.body, physicsClientId=f.client) == 24
    pos, _ = f.camera_link_pose()
    # REFERENCE §3: head camera ~1.06 m up with the torso down (a bit lower tilted 20°).
    assert 1.0 < pos[2] < 1.08
    assert math.hypot(pos[0] - 4.8, pos[1] - 5.6) < 0.25


def test_tick_zero_publishes_odometry_the_task_request_and_a_frame(core, params):
    out, stop = core.on_tick()
    got = outputs_by_schema(out)
    assert not stop
    assert [k for k, _, _ in out][:2] == [core.keys.odom, core.keys.task_request]
    assert got["cmar.TaskRequest"][0]["target"] == {"Category": "toothbrush"}
    frame = got["cmar.CameraFrame"][0]
    w, h = params["camera"]["width"], params["camera"]["height"]
    assert frame["intrinsics"]["width"] == w and frame["intrinsics"]["height"] == h
    assert len(frame["rgb"]) == 3 * w * h and frame["depth"].shape == (w * h,)
    ids = core.run.world.ids
    seg = frame["segmentation"].reshape(h, w)
    depth = frame["depth"].reshape(h, w)
    # Looking down the hallway: the floor fills the bottom rows, in metres, nearer at the
    # bottom; every id is a scene instance id with a label.
    assert (seg[-1, w // 4 : 3 * w // 4] == ids.floor()).all()
    assert 1.0 < depth[-1].mean() < 2.0 and depth[-1].mean() < depth[h // 2].mean()
    labelled = {l["instance"] for l in frame["labels"]}
    assert set(np.unique(seg)) - {0} == labelled
    assert depth.max() <= params["camera"]["max_depth"]
    assert ((seg == 0) == (depth == 0)).all()


def test_depth_is_metric_along_the_optical_axis(params, house):
    c = SimCore(params)
    # Facing the hallway's east wall (x = 12.0, thickness 0.1 -> face at 11.95), 1.5 m off.
    c.reset(episode(house, 10.3, 5.6, 0.0))
    out, _ = c.on_tick()
    frame = outputs_by_schema(out)["cmar.CameraFrame"][0]
    w, h = params["camera"]["width"], params["camera"]["height"]
    cam_x = frame["camera_pose"]["translation"][0]
    tilt = math.radians(params["camera"]["tilt_deg"])
    centre = frame["depth"].reshape(h, w)[h // 2, w // 2]
    # Along the tilted optical axis the wall is (face - camera x) / cos(tilt) away.
    assert centre == pytest.approx((11.95 - cam_x) / math.cos(tilt), abs=0.03)
    c.close()


def test_pixels_are_sampled_at_their_centres_as_the_intrinsics_say(core, params):
    # Perception and mapping back-project pixel (u, v) through (u + 0.5, v + 0.5); a
    # renderer sampling elsewhere shifts every point (and loses one-row edges). On the
    # flat floor the depth of row v is h / (sin(tilt) + y cos(tilt)), y = (v + 0.5 - cy) / fy:
    # half a pixel off would be ~7 mm at the bottom row.
    out, _ = core.on_tick()
    frame = outputs_by_schema(out)["cmar.CameraFrame"][0]
    w, h = params["camera"]["width"], params["camera"]["height"]
    k = frame["intrinsics"]
    seg = frame["segmentation"].reshape(h, w)
    depth = frame["depth"].reshape(h, w)
    floor = core.run.world.ids.floor()
    height = frame["camera_pose"]["translation"][2]
    tilt = math.radians(params["camera"]["tilt_deg"])
    for v in (h - 1, h - 20, h - 40):
        u = w // 2
        assert seg[v, u] == floor
        y = (v + 0.5 - k["cy"]) / k["fy"]
        assert depth[v, u] == pytest.approx(height / (math.sin(tilt) + y * math.cos(tilt)), abs=0.002)


def test_the_drive_obeys_the_fetch_limits_and_stops_at_walls(core, params):
    core.on_tick()
    f, dt = params["fetch"], params["sim"]["dt"]
    speeds = []
    for _ in range(40):
        core.on_input(core.keys.cmd_vel, "cmar.CmdVel", {"linear": 5.0, "angular": 0.0})
        out, _ = core.on_tick()
        speeds.append(outputs_by_schema(out)["cmar.Odometry"][0]["linear"])
    # Slewed within the acceleration limit, clamped to max speed.
    assert speeds[0] == pytest.approx(f["accel_linear"] * dt)
    assert all(b - a <= f["accel_linear"] * dt + 1e-9 for a, b in zip(speeds, speeds[1:]))
    assert max(speeds) <= f["max_linear"] + 1e-9
    # A missing command is a stop (the bridge never replays a stale command).
    out, _ = core.on_tick()
    assert outputs_by_schema(out)["cmar.Odometry"][0]["linear"] < speeds[-1]
    # Drive into the hallway's north wall (y = 6.2): refused by pybullet's contacts.
    c2 = SimCore(params)
    c2.reset(episode(house_dict(), 4.8, 5.6, math.pi / 2))
    c2.on_tick()
    for _ in range(40):
        c2.on_input(c2.keys.cmd_vel, "cmar.CmdVel", {"linear": 1.0, "angular": 0.0})
        c2.on_tick()
    w = c2.run.world
    assert w.collisions > 0
    assert w.pose[1] < 6.2 - 0.05 - params["fetch"]["radius"] + 0.02
    c2.close()


def house_dict():
    import json
    from conftest import REPO

    return json.loads((REPO / "config" / "scenes" / "fixture_house.json").read_text())


def test_opening_a_drawer_drives_its_joint_and_shows_its_contents(params, house):
    c = SimCore(params)
    # In front of kitchen_drawer_1 (front face at x = 0.65, y = 1.3), facing it.
    c.reset(episode(house, 1.3, 1.3, math.pi, target="spoon"))
    c.on_tick()
    sc = c.run.world.scene
    drawer = sc.object_index("kitchen_drawer_1")
    spoon = sc.object_index("spoon")
    iid = c.run.world.ids.object(drawer)
    body, travel = c.run.physics.object_bodies[drawer]
    c.on_input(c.keys.articulate, "cmar.Articulate", {"instance": iid, "action": "Open"})
    out, _ = c.on_tick()
    got = outputs_by_schema(out)
    q = p.getJointState(body, 0, physicsClientId=c.run.physics.client)[0]
    assert q == pytest.approx(travel) and travel > 0.3
    view = got["cmar.ContainerView"][0]
    assert view["container"] == iid and view["opened"]
    assert [o["instance"] for o in view["objects"]] == [c.run.world.ids.object(spoon)]
    # The open drawer is a new geometry: a frame is rendered at once, and the spoon rode
    # out on the tray where the camera sees it.
    frame = got["cmar.CameraFrame"][0]
    assert c.run.world.ids.object(spoon) in set(frame["segmentation"].tolist())
    gt = c.ground_truth()
    assert gt["object_interactions"] == 1 and "spoon" in gt["seen"] and gt["opened"] == ["kitchen_drawer_1"]
    # Opening again is refused (already open) and does not count.
    c.on_input(c.keys.articulate, "cmar.Articulate", {"instance": iid, "action": "Open"})
    c.on_tick()
    assert c.ground_truth()["object_interactions"] == 1
    c.close()


def test_doors_are_revolute_and_an_open_door_lies_against_its_wall(params, house):
    c = SimCore(params)
    c.reset(episode(house, 6.5, 5.6, math.pi / 2, target="toothbrush"))
    c.on_tick()
    sc = c.run.world.scene
    j = [d["id"] for d in sc.doors].index("door_bathroom")
    body = c.run.physics.door_bodies[j]
    assert p.getJointInfo(body, 0, physicsClientId=c.run.physics.client)[2] == p.JOINT_REVOLUTE
    # Closed: the base cannot pass; opened through articulate: it can.
    assert c.run.physics.collides_at((6.5, 6.2, math.pi / 2))
    c.on_input(c.keys.articulate, "cmar.Articulate", {"instance": c.run.world.ids.door(j), "action": "Open"})
    c.on_tick()
    assert c.run.world.door_open[j]
    assert p.getJointState(body, 0, physicsClientId=c.run.physics.client)[0] == pytest.approx(math.pi)
    assert not c.run.physics.collides_at((6.5, 6.2, math.pi / 2))
    c.close()


def test_a_base_turned_into_the_margin_of_an_opened_door_can_drive_away(params, house):
    # remote/3 in the bedroom: the door (x 2..3 on the wall y = 6.2) swung open lies flat
    # along the wall, its free end at (2.0, 6.29). The base stopped beside it and turned in
    # place, which swings Fetch's not quite round collision mesh 1-2 mm into the 2 cm
    # margin; every small step then "collided" and the base was pinned for good.
    c = SimCore(params)
    c.reset(episode(house, 2.5, 6.7, -math.pi / 2, target="remote"))
    c.on_tick()
    j = [d["id"] for d in c.run.world.scene.doors].index("door_bedroom")
    c.on_input(c.keys.articulate, "cmar.Articulate", {"instance": c.run.world.ids.door(j), "action": "Open"})
    c.on_tick()
    assert c.run.world.door_open[j]
    pinned = (2.2085727, 6.5051758, -0.9905706)
    physics = c.run.physics
    assert physics.collides_at(pinned), "the pose must start inside the margin"
    c.run.world.pose = pinned
    physics.fetch.place(pinned)
    # Forward (towards the door's end) stays refused; backing away is allowed.
    for _ in range(10):
        c.on_input(c.keys.cmd_vel, "cmar.CmdVel", {"linear": 0.3, "angular": 0.0})
        c.on_tick()
    assert c.run.world.pose[:2] == pinned[:2]
    for _ in range(20):
        c.on_input(c.keys.cmd_vel, "cmar.CmdVel", {"linear": -0.3, "angular": 0.0})
        c.on_tick()
    x, y, _ = c.run.world.pose
    assert math.hypot(x - pinned[0], y - pinned[1]) > 0.05
    assert not physics.collides_at(c.run.world.pose)
    c.close()


def test_a_terminal_status_freezes_the_ground_truth_and_stops_ticking(core):
    core.on_tick()
    core.on_input(core.keys.task_status, "cmar.TaskStatus",
                  {"state": {"Failed": "gave up"}, "steps": 3, "reasoner_calls": 0, "tokens": 0, "fallbacks": 0})
    gt = core.ground_truth()
    assert gt["finished"] and core.is_idle()
    out, _ = core.on_tick()
    assert out == []
    assert core.ground_truth() == gt


def test_a_start_in_collision_and_a_bad_episode_are_refused(params, house):
    c = SimCore(params)
    with pytest.raises(SceneError):
        c.reset(episode(house, 0.4, 0.6, 0.0))  # inside the fridge
    reset = Stamped("cmar.SimControl", 0, 0, "supervisor", {"Reset": {"episode_json": "{"}})
    _, reply = c.on_query(c.keys.sim_control, reset)
    assert list(reply) == ["Error"]
    with pytest.raises(ValueError):
        c.on_query(c.keys.ground_truth, None)


def test_seen_rule_counts_pixels_within_range():
    seg = np.array([3, 3, 3, 5, 5, 0], dtype=np.uint32)
    depth = np.array([1.0, 6.0, 6.0, 1.0, 1.0, 0.0], dtype=np.float32)
    assert seen_instances({"segmentation": seg, "depth": depth}, 2, 5.0) == [5]


def test_an_opened_container_door_swings_as_far_as_the_room_lets_it(params, house):
    c = SimCore(params)
    c.reset(episode(house, 1.3, 2.6, math.pi))
    c.on_tick()
    sc, ph = c.run.world.scene, c.run.physics
    swing = {o.id: -ph.object_bodies[i][1] for i, o in enumerate(sc.objects) if o.articulation == "revolute"}
    # Free in front: a half turn, flat beside the carcass (the kitchen cabinet's door rests
    # on the next drawer's front).
    assert swing["kitchen_cabinet"] == pytest.approx(math.pi)
    assert swing["wardrobe"] == pytest.approx(math.pi)
    # The fridge stands 0.15 m from the kitchen wall: its door stops against the wall.
    assert 0.5 * math.pi < swing["fridge"] < 0.65 * math.pi
    # The wall cabinet's door would run into the fridge's top: a quarter turn.
    assert swing["wall_cabinet"] == pytest.approx(0.5 * math.pi)
    # Opening drives the joint to that angle; closed again, it is shut.
    i = sc.object_index("kitchen_cabinet")
    body = ph.object_bodies[i][0]
    assert p.getJointState(body, 0, physicsClientId=ph.client)[0] == pytest.approx(0.0)
    c.on_input(c.keys.articulate, "cmar.Articulate", {"instance": c.run.world.ids.object(i), "action": "Open"})
    c.on_tick()
    assert p.getJointState(body, 0, physicsClientId=ph.client)[0] == pytest.approx(-math.pi)
    c.close()


def test_an_instruction_episode_announces_the_instruction_and_accepts_any_listed_category(params, house):
    text = "I am hungry, find me some food"
    d = {"scene": house, "start": {"x": 4.8, "y": 5.6, "yaw": 0.0}, "target": "cereal",
         "accept": ["milk", "cereal"], "instruction": text, "seed": 0, "task": "ios"}
    ep = Episode(d)
    assert ep.accepted == ["cereal", "milk"]
    c = SimCore(params)
    try:
        c.reset(ep)
        out, _ = c.on_tick()
        got = outputs_by_schema(out)
        # The robot is told the sentence, never the accepted categories.
        assert got["cmar.TaskRequest"][0]["target"] == {"Instruction": text}
        # SPL's shortest path goes to the nearest accepted object.
        fetch = params["fetch"]
        each = [navgrid.shortest_path(ep.scene, ep.start, [t], fetch["radius"], fetch["reach"])
                for t in ep.accepted]
        assert c.ground_truth()["shortest_path"] == pytest.approx(min(v for v in each if v is not None))
        w = c.run.world
        w.seen = set()
        assert not c.ground_truth()["target_seen"]
        w.seen = {next(i for i, o in enumerate(w.scene.objects) if o.category == "milk")}
        assert c.ground_truth()["target_seen"], "seeing an accepted non-target category is success"
    finally:
        c.close()
    with pytest.raises(SceneError):
        Episode(dict(d, accept="milk"))
    with pytest.raises(SceneError):
        Episode(dict(d, instruction=3))


def test_the_head_moves_at_its_speed_limits_poses_the_camera_and_frames_the_look(core, params):
    def step():
        out, _ = core.on_tick()
        return outputs_by_schema(out)

    first = step()
    rest = first["cmar.JointState"][0]
    assert rest["tilt"] == pytest.approx(math.radians(params["camera"]["tilt_deg"]))
    _, q0 = core.run.physics.fetch.camera_link_pose()
    # Tilt up past the joint's range: clamped to -0.76 rad, at 1.57 rad/s.
    core.on_input(core.keys.head, "cmar.HeadCommand", {"pan": 0.0, "tilt": -2.0, "torso": 0.2})
    dt = params["sim"]["dt"]
    ticks, frames_while_moving = 0, 0
    while True:
        got = step()
        ticks += 1
        j = got["cmar.JointState"][0]
        if j["tilt"] == -0.76 and j["torso"] == pytest.approx(0.2):
            assert "cmar.CameraFrame" in got, "no frame when the head came to rest"
            break
        frames_while_moving += "cmar.CameraFrame" in got
        assert ticks < 40, f"the head never settled: {j}"
    # The torso is the slow joint: 0.2 m at 0.1 m/s, 20 ticks of 0.1 s.
    assert ticks == round(0.2 / (params["fetch"].get("torso_speed", 0.1) * dt))
    assert frames_while_moving == 0
    pos, q1 = core.run.physics.fetch.camera_link_pose()
    # The camera rose with the torso and looks up now: its x axis points above the horizon.
    m = p.getMatrixFromQuaternion(q1)
    assert m[6] > 0.5, "the camera's forward axis does not point up"
    assert 1.2 < pos[2] < 1.4
    bad = {"pan": float("nan"), "tilt": 0.0, "torso": 0.0}
    with pytest.raises(ValueError):
        core.on_input(core.keys.head, "cmar.HeadCommand", bad)
