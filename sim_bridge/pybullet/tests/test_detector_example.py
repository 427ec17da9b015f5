"""The example detector node (`examples/detector/detector.py`) over zenoh on loopback: two
sessions in this process, one listening and one connecting (the detector's `cmar.node.Node`).
Ground truth on the sim key is relayed as the frame's detections whether it arrives
before or after the frame, a frame without ground truth is skipped, a backend's faulty
answer is refused, and the command line refuses missing certificates by name."""

import importlib.util
import queue
import socket
import threading
import time

import numpy as np
import pytest
import zenoh

from cmar.node import Node
from cmar.wire import Stamped, contract

from conftest import REPO

ROBOT = "testbot"


def load_example():
    spec = importlib.util.spec_from_file_location("cmar_example_detector", REPO / "examples" / "detector" / "detector.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


det = load_example()


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def config(key, endpoint):
    c = zenoh.Config()
    c.insert_json5("mode", '"peer"')
    c.insert_json5(key, f'["{endpoint}"]')
    if key == "connect/endpoints":
        # Loopback only: the connecting side does not listen anywhere.
        c.insert_json5("listen/endpoints", "[]")
    c.insert_json5("scouting/multicast/enabled", "false")
    return c


def frame(seq, stamp, w=4, h=3):
    return {
        "seq": seq,
        "stamp": stamp,
        "intrinsics": {"width": w, "height": h, "fx": 2.0, "fy": 2.0, "cx": w / 2, "cy": h / 2},
        "camera_pose": {"translation": [0.0, 0.0, 1.0], "rotation": [0.0, 0.0, 0.0, 1.0]},
        "rgb": bytes(3 * w * h),
        "depth": np.ones(w * h, dtype=np.float32),
        "segmentation": np.zeros(0, dtype=np.uint32),
        "labels": [],
    }


def truth(seq, stamp):
    return {
        "seq": seq,
        "stamp": stamp,
        "width": 4,
        "height": 3,
        "detector": "ground-truth",
        "mask": np.array([0, 1, 0, 3] * 3, dtype=np.uint32),
        "detections": [
            {"id": 1, "instance": 1, "category": "fridge", "score": 1.0, "bbox": [1, 0, 2, 3],
             "openable": True, "open": False},
            {"id": 3, "instance": 3, "category": "mug", "score": 1.0, "bbox": [3, 0, 4, 3],
             "openable": False, "open": False},
        ],
    }


@pytest.fixture()
def net():
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    sim = zenoh.open(config("listen/endpoints", endpoint))
    robot = Node(det.SOURCE, ROBOT, config=config("connect/endpoints", endpoint),
                 announce=False, block=True)
    relay = det.GroundTruthRelay(wait=0.5)
    node = det.DetectorNode(robot, relay)
    stop = threading.Event()
    thread = threading.Thread(target=node.run, args=(stop.is_set,), daemon=True)
    thread.start()
    try:
        yield sim, node
    finally:
        stop.set()
        thread.join(timeout=5)
        node.close()
        robot.close()
        sim.close()


def wait_alive(session, key, timeout=5.0):
    end = time.time() + timeout
    while time.time() < end:
        if any(r.ok is not None for r in session.liveliness().get(key, timeout=0.5)):
            return
        time.sleep(0.05)
    raise AssertionError(f"no liveliness token on {key}")


def put(session, key, schema, tick, seq, body):
    enc, data = contract().encode(Stamped(f"cmar.{schema}", tick, seq, "sim", body))
    session.put(key, data, encoding=enc)


def test_ground_truth_is_relayed_as_the_frames_detections(net):
    sim, node = net
    k = det.Keys(ROBOT)
    got = queue.Queue()
    sub = sim.declare_subscriber(
        k.detections,
        lambda s: got.put(contract().decode(str(s.encoding), s.payload.to_bytes(), expected="cmar.Detections")),
    )
    wait_alive(sim, k.alive)
    time.sleep(0.2)  # the subscription above reaching the other session
    # Truth before its frame, then a frame before its truth. The truth's stamp is in
    # another clock (the emulator's ROS time): only the seq pairs them.
    put(sim, k.sim_detections, "Detections", 7, 0, truth(5, 1_800_000_000.25))
    time.sleep(0.1)
    put(sim, k.frame, "CameraFrame", 7, 0, frame(5, 1.5))
    first = got.get(timeout=3)
    put(sim, k.frame, "CameraFrame", 9, 1, frame(6, 1.7))
    time.sleep(0.1)
    put(sim, k.sim_detections, "Detections", 9, 1, truth(6, 1.7))
    second = got.get(timeout=3)
    for msg, tick, seq, fseq, stamp in ((first, 7, 0, 5, 1.5), (second, 9, 1, 6, 1.7)):
        assert (msg.tick, msg.seq, msg.source) == (tick, seq, "detector")
        body = msg.body
        assert (body["seq"], body["stamp"], body["width"], body["height"]) == (fseq, stamp, 4, 3)
        assert body["detector"] == "ground-truth (relayed)"
        assert body["mask"].tolist() == [0, 1, 0, 3] * 3
        assert body["detections"] == truth(fseq, stamp)["detections"]
    # A frame whose truth never comes is skipped.
    put(sim, k.frame, "CameraFrame", 11, 2, frame(42, 9.9))
    end = time.time() + 3.0
    while node.skipped == 0 and time.time() < end:
        time.sleep(0.05)
    assert node.published == 2 and node.skipped == 1
    with pytest.raises(queue.Empty):
        got.get(timeout=0.2)
    sub.undeclare()


def test_a_faulty_answer_is_refused_and_defaults_are_filled():
    f = frame(1, 0.1)
    body = det.detections_message(f, "m", None, [{"category": "mug", "score": 0.5, "bbox": [0, 0, 4, 3]}])
    assert len(body["mask"]) == 0
    assert body["detections"] == [
        {"id": 1, "instance": None, "category": "mug", "score": 0.5, "bbox": [0, 0, 4, 3],
         "openable": False, "open": False}
    ]
    contract().encode(Stamped("cmar.Detections", 0, 0, "detector", body))
    bad = [
        (None, [{"category": "mug", "score": 1.5, "bbox": [0, 0, 1, 1]}], "score"),
        (None, [{"category": "mug", "score": 0.5, "bbox": [0, 0, 5, 1]}], "outside"),
        (None, [{"category": "mug", "score": 0.5, "bbox": [0, 0, 1.5, 1]}], "whole pixel"),
        (None, [{"id": 2, "category": "a", "score": 0.5, "bbox": [0, 0, 1, 1]},
                {"id": 2, "category": "b", "score": 0.5, "bbox": [0, 0, 1, 1]}], "twice"),
        (np.zeros(5), [], "mask has 5 pixels"),
    ]
    for mask, detections, match in bad:
        with pytest.raises(ValueError, match=match):
            det.detections_message(f, "m", mask, detections)


def test_the_command_line_names_a_missing_certificate(tmp_path, capsys):
    (tmp_path / "ca.pem").write_text("-----BEGIN-----\n")
    code = det.main(["--robot", ROBOT, "--connect", "tls/localhost:7447", "--certs", str(tmp_path)])
    err = capsys.readouterr().err
    assert code == 2
    assert "robot.pem is missing" in err and "cmar certs issue robot" in err, err
    assert det.main(["--robot", "no/robot"]) == 2
    assert "not a valid id" in capsys.readouterr().err
