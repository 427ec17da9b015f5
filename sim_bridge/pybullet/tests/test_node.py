"""The bridge's zenoh protocol against a scripted peer (no Rust involved): liveliness
gating of tick 0, TickDone markers with per-key counts, waiting for the upstream's
TickDone(k-1) *and* the messages it counts before tick k, commands of tick k-1 applied at
tick k, JSON inputs accepted, and the sim/control and sim/ground_truth queryables."""

import json
import queue
import socket
import threading
import time

import pytest
import zenoh

from cmar.wire import Stamped, contract

from cmar_pybullet.node import BridgeNode
from cmar_pybullet.sim import SimCore

from conftest import REPO


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def config(mode, port):
    c = zenoh.Config()
    c.insert_json5("mode", f'"{mode}"')
    key = "listen/endpoints" if mode == "router" else "connect/endpoints"
    c.insert_json5(key, f'["tcp/127.0.0.1:{port}"]')
    c.insert_json5("scouting/multicast/enabled", "false")
    return c


@pytest.fixture()
def net(params):
    port = free_port()
    router = zenoh.open(config("router", port))
    core = SimCore(params)
    node = BridgeNode(core, config("client", port), upstreams=["actuation"], consumers=["actuation"],
                      members=["sim", "actuation"])
    stop = threading.Event()
    thread = threading.Thread(target=node.run, args=(stop.is_set,), daemon=True)
    thread.start()
    peer = zenoh.open(config("client", port))
    yield node, peer
    stop.set()
    thread.join(timeout=10)
    node.close()
    core.close()
    peer.close()
    router.close()


C = contract()


def collect(peer, key):
    q = queue.Queue()
    sub = peer.declare_subscriber(
        key, lambda s: q.put((str(s.key_expr), C.decode(str(s.encoding), s.payload.to_bytes())))
    )
    return sub, q


def drain(q, timeout):
    out, end = [], time.time() + timeout
    while time.time() < end:
        try:
            out.append(q.get(timeout=0.05))
        except queue.Empty:
            pass
    return out


def put(peer, key, schema, tick, seq, body, fmt="bincode"):
    enc, data = C.encode(Stamped(schema, tick, seq, "actuation", body), fmt)
    peer.put(key, data, encoding=enc)


def query(peer, key, schema=None, body=None):
    kw = {}
    if schema is not None:
        enc, data = C.encode(Stamped(schema, 0, 0, "supervisor", body))
        kw = {"payload": data, "encoding": enc}
    for reply in peer.get(key, timeout=20.0, **kw):
        assert reply.ok is not None, reply.err.payload.to_string()
        return C.decode(str(reply.ok.encoding), reply.ok.payload.to_bytes())
    raise AssertionError(f"no reply on {key}")


def test_the_tick_protocol_matches_the_zenoh_executor(net, house):
    node, peer = net
    k = node.keys
    sub, got = collect(peer, f"{k.root}/**")
    ep = {"scene": house, "start": {"x": 4.8, "y": 5.6, "yaw": 0.0}, "target": "toothbrush", "seed": 0, "task": "ios"}
    replies = []
    reset = threading.Thread(target=lambda: replies.append(
        query(peer, k.sim_control, "cmar.SimControl", {"Reset": {"episode_json": json.dumps(ep)}})))
    reset.start()
    # As a source, the bridge does nothing (not even serve the reset) before its
    # consumers are alive: none of them may miss tick 0.
    assert drain(got, 0.5) == []
    assert replies == []
    token = peer.liveliness().declare_token(k.alive("actuation"))
    reset.join(timeout=20)
    assert replies and replies[0].body == "Ok"
    tick0 = drain(got, 2.0)
    keys = [key for key, _ in tick0]
    assert keys[-1] == k.tick("sim"), keys
    done = tick0[-1][1]
    assert done.tick == 0 and done.seq == 0 and done.body["node"] == "sim"
    counts = dict(done.body["counts"])
    assert counts == {k.frame: 1, k.detections: 1, k.odom: 1, k.task_request: 1, k.joints: 1}
    assert list(done.body["counts"]) == sorted(done.body["counts"])
    assert all(m.tick == 0 and m.source == "sim" for _, m in tick0)
    # Tick 1 waits for actuation's TickDone(0) and the cmd_vel it counts, in any order.
    put(peer, k.tick("actuation"), "cmar.TickDone", 0, 0, {"node": "actuation", "counts": [(k.cmd_vel, 1)]})
    assert not any(m.source == "sim" for _, m in drain(got, 0.3))
    put(peer, k.cmd_vel, "cmar.CmdVel", 0, 0, {"linear": 1.0, "angular": 0.0})
    tick1 = [m for key, m in drain(got, 1.0) if m.source == "sim"]
    odom = [m for m in tick1 if m.schema == "cmar.Odometry"]
    assert [m.tick for m in odom] == [1] and odom[0].seq == 1
    assert odom[0].body["linear"] == pytest.approx(0.035)  # 0.35 m/s² for 0.1 s
    # JSON inputs are accepted too (as a non-Rust peer would send them).
    put(peer, k.cmd_vel, "cmar.CmdVel", 1, 1, {"linear": 1.0, "angular": 0.0}, fmt="json")
    put(peer, k.tick("actuation"), "cmar.TickDone", 1, 1, {"node": "actuation", "counts": [(k.cmd_vel, 1)]}, fmt="json")
    odom2 = [m for key, m in drain(got, 1.0) if m.source == "sim" and m.schema == "cmar.Odometry"]
    assert [m.tick for m in odom2] == [2]
    assert odom2[0].body["linear"] == pytest.approx(0.07)
    gt = query(peer, k.ground_truth)
    assert gt.schema == "cmar.GroundTruth" and gt.body["tick"] == 2 and not gt.body["finished"]
    assert gt.body["distance_travelled"] == pytest.approx(0.0105, abs=1e-3)
    stop = query(peer, k.sim_control, "cmar.SimControl", "Stop")
    assert stop.body == "Ok"
    assert query(peer, k.ground_truth).body["finished"]
    token.undeclare()
    sub.undeclare()
