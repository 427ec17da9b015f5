"""``python/examples/detector_skeleton.py`` as a process, through a zenoh router in this
process: once its liveliness token shows, the golden camera frame goes in
(``tests/golden/camera_frame.bin``, as the Rust codec wrote it) and its detections come
out under the frame's tick, seq, stamp and size."""

import json
import os
import queue
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

zenoh = pytest.importorskip("zenoh")

from cmar import contract  # noqa: E402

REPO = Path(__file__).resolve().parents[2]
GOLDEN = REPO / "tests" / "golden"


def session(mode: str, key: str, endpoint: str):
    c = zenoh.Config()
    c.insert_json5("mode", json.dumps(mode))
    c.insert_json5(key, json.dumps([endpoint]))
    c.insert_json5("scouting/multicast/enabled", "false")
    return zenoh.open(c)


def test_the_skeleton_answers_a_golden_frame():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        endpoint = f"tcp/127.0.0.1:{s.getsockname()[1]}"
    router = session("router", "listen/endpoints", endpoint)
    sim = session("client", "connect/endpoints", endpoint)
    got = queue.Queue()
    sub = sim.declare_subscriber("cmar/fetch/sensors/head_camera/detections",
                                 lambda s: got.put((str(s.encoding), s.payload.to_bytes())))
    env = {**os.environ, "PYTHONPATH": str(REPO / "python")}
    proc = subprocess.Popen(
        [sys.executable, str(REPO / "python/examples/detector_skeleton.py"), "--count", "1",
         "--connect", endpoint], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    try:
        deadline = time.monotonic() + 20
        while not any(r.ok for r in sim.liveliness().get("cmar/fetch/alive/detector", timeout=0.5)):
            assert proc.poll() is None, proc.communicate()
            assert time.monotonic() < deadline, "no liveliness token from the skeleton"
        sim.put("cmar/fetch/sensors/head_camera/frame", (GOLDEN / "camera_frame.bin").read_bytes(),
                encoding="application/bincode;cmar.CameraFrame/2")
        encoding, payload = got.get(timeout=10)
        out, err = proc.communicate(timeout=10)
    finally:
        proc.kill()
        sub.undeclare()
        sim.close()
        router.close()
    assert proc.returncode == 0, err
    c = contract()
    frame = c.decode("application/bincode;cmar.CameraFrame/2", (GOLDEN / "camera_frame.bin").read_bytes())
    msg = c.decode(encoding, payload, expected="cmar.Detections")
    assert (msg.tick, msg.seq, msg.source) == (frame.tick, 0, "detector")
    k = frame.body["intrinsics"]
    assert msg.body["seq"] == frame.body["seq"] and msg.body["stamp"] == frame.body["stamp"]
    assert (msg.body["width"], msg.body["height"]) == (k["width"], k["height"])
    assert msg.body["detector"] == "skeleton" and msg.body["detections"] == []
