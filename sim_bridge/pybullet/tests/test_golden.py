"""Golden bytes: the bridge's values, as it builds them (numpy depth and segmentation),
go through the `cmar` package's codec to exactly the bytes the Rust codec wrote into
`tests/golden/` (by `cargo test --test golden_bytes`), and read back to the same values,
in bincode and in JSON. The values below mirror `golden()` in that Rust test."""

import array
import json
import math
from pathlib import Path

import numpy as np
import pytest
from cmar.wire import Stamped, WireError, contract

GOLDEN = Path(__file__).resolve().parents[3] / "tests" / "golden"


def intrinsics(w, h, hfov_deg):
    fx = 0.5 * w / math.tan(0.5 * math.radians(hfov_deg))
    return {"width": w, "height": h, "fx": fx, "fy": fx, "cx": 0.5 * w, "cy": 0.5 * h}


FRAME = {
    "seq": 5,
    "stamp": 1.5,
    "intrinsics": intrinsics(4, 3, 58.0),
    "camera_pose": {"translation": [1.0, -2.0, 1.06], "rotation": [0.5, -0.5, 0.5, -0.5]},
    "rgb": bytes((i * 7) % 256 for i in range(36)),
    "depth": np.arange(12, dtype=np.float32) * np.float32(0.25),
    "segmentation": (np.arange(12) % 4).astype(np.uint32),
    "labels": [
        {"instance": 1, "category": "fridge", "openable": True, "open": False},
        {"instance": 3, "category": "mug", "openable": False, "open": False},
    ],
}

# The ground truth of FRAME as the simulators publish it, with the second detection as a
# model would give it (no instance, a score below 1).
DETECTIONS = {
    "seq": 5,
    "stamp": 1.5,
    "width": 4,
    "height": 3,
    "detector": "ground-truth",
    "mask": np.array([0, 1, 0, 3] * 3, dtype=np.uint32),
    "detections": [
        {"id": 1, "instance": 1, "category": "fridge", "score": 1.0, "bbox": [1, 0, 2, 3],
         "openable": True, "open": False},
        {"id": 3, "instance": None, "category": "mug", "score": 0.75, "bbox": [3, 0, 4, 3],
         "openable": False, "open": False},
    ],
}

CASES = [
    ("camera_frame", "CameraFrame", 15, 5, "sim", FRAME),
    ("detections", "Detections", 15, 5, "sim", DETECTIONS),
    (
        "odometry",
        "Odometry",
        7,
        7,
        "sim",
        {"stamp": 0.7, "pose": {"x": 1.25, "y": -2.5, "yaw": 0.5}, "linear": 0.35, "angular": -0.08},
    ),
    (
        "container_view",
        "ContainerView",
        9,
        0,
        "sim",
        {
            "stamp": 0.9,
            "container": 2,
            "opened": True,
            "objects": [
                {
                    "instance": 10,
                    "category": "spoon",
                    "bbox": {"min": [0.26, 1.28, 0.69], "max": [0.44, 1.32, 0.71]},
                    "relation": "Inside",
                }
            ],
        },
    ),
    (
        "task_request",
        "TaskRequest",
        0,
        0,
        "sim",
        {"task": "Ios", "target": {"Category": "toothbrush"}, "step_limit": 50},
    ),
    (
        "tick_done",
        "TickDone",
        12,
        12,
        "sim",
        {
            "node": "sim",
            "counts": [("cmar/fetch/sensors/head_camera/frame", 1), ("cmar/fetch/sensors/odom", 1)],
        },
    ),
    ("head_command", "HeadCommand", 12, 2, "actuation", {"pan": 0.25, "tilt": -0.35, "torso": 0.125}),
    ("joint_state", "JointState", 12, 9, "sim", {"stamp": 1.2, "pan": 0.25, "tilt": 0.5, "torso": 0.0625}),
    ("cmd_vel", "CmdVel", 11, 4, "actuation", {"linear": 0.5, "angular": -1.25}),
    ("articulate", "Articulate", 20, 1, "actuation", {"instance": 40, "action": "Open"}),
    (
        "task_status_done",
        "TaskStatus",
        30,
        2,
        "reasoning",
        {"state": {"Done": {"instance": 40}}, "steps": 11, "reasoner_calls": 0, "tokens": 0, "fallbacks": 0},
    ),
    (
        "task_status_failed",
        "TaskStatus",
        31,
        3,
        "reasoning",
        {"state": {"Failed": "step limit"}, "steps": 50, "reasoner_calls": 2, "tokens": 1234, "fallbacks": 1},
    ),
    ("sim_control_reset", "SimControl", 0, 0, "supervisor", {"Reset": {"episode_json": '{"seed": 2}'}}),
    ("sim_reply_error", "SimReply", 3, 0, "sim", {"Error": "start: the robot's footprint collides"}),
    (
        "ground_truth",
        "GroundTruth",
        698,
        0,
        "sim",
        {
            "tick": 698,
            "robot": {"x": 6.4, "y": 9.0, "yaw": 1.5},
            "distance_travelled": 21.94,
            "object_interactions": 4,
            "seen": ["bathroom_cabinet", "toothbrush"],
            "target_seen": True,
            "shortest_path": 10.66,
            "collisions": 0,
            "opened": ["door_bathroom"],
            "finished": True,
        },
    ),
]


def normalise(v):
    """Comparable form: numpy arrays and number arrays as lists, tuples as lists."""
    if isinstance(v, (np.ndarray, array.array)):
        return v.tolist()
    if isinstance(v, dict):
        return {k: normalise(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [normalise(x) for x in v]
    return v


C = contract()


def stamped(schema, tick, seq, source, body):
    return Stamped(f"cmar.{schema}", tick, seq, source, body)


@pytest.mark.parametrize("name,schema,tick,seq,source,body", CASES, ids=[c[0] for c in CASES])
def test_python_bincode_is_byte_identical_to_rust(name, schema, tick, seq, source, body):
    golden = (GOLDEN / f"{name}.bin").read_bytes()
    enc, payload = C.encode(stamped(schema, tick, seq, source, body))
    # Contract 2: CONTRACT_VERSION of runtime/msgs/src/keys.rs.
    assert enc == f"application/bincode;cmar.{schema}/2"
    assert payload == golden, f"{name}: python wrote {len(payload)} bytes, rust {len(golden)}"
    back = C.decode(enc, golden, expected=f"cmar.{schema}")
    assert (back.tick, back.seq, back.source) == (tick, seq, source)
    assert normalise(back.body) == normalise(body)


@pytest.mark.parametrize("name,schema,tick,seq,source,body", CASES, ids=[c[0] for c in CASES])
def test_python_json_matches_rust_json(name, schema, tick, seq, source, body):
    golden = (GOLDEN / f"{name}.json").read_bytes()
    enc = C.encoding(f"cmar.{schema}", "json")
    back = C.decode(enc, golden, expected=f"cmar.{schema}")
    assert normalise(back.body) == normalise(body)
    # The same document (f32 digits aside, which serde prints as the shortest f32).
    _, mine = C.encode(stamped(schema, tick, seq, source, body), "json")
    assert normalise(C.decode(enc, mine).body) == normalise(back.body)
    if schema != "CameraFrame":
        assert json.loads(mine) == json.loads(golden)


def test_bad_payloads_are_refused():
    enc, payload = C.encode(stamped("CmdVel", 1, 0, "actuation", {"linear": 0.0, "angular": 0.0}))
    with pytest.raises(WireError):
        C.decode(enc, payload + b"\x00")
    with pytest.raises(WireError):
        C.decode(enc, payload[:-1])
    with pytest.raises(WireError):
        C.decode(enc, payload, expected="cmar.Articulate")
    with pytest.raises(WireError):
        C.decode("application/bincode;cmar.CmdVel/9", payload)
    with pytest.raises(WireError):
        C.decode("text/plain", payload)


@pytest.mark.parametrize("name,schema,tick,seq,source,body", CASES, ids=[c[0] for c in CASES])
def test_forged_lengths_and_random_bytes_are_refused_not_allocated(name, schema, tick, seq, source, body):
    """Every 8-byte window of a golden payload set to a huge count, every truncation, and
    random bytes: each decodes or raises WireError, never anything else (nor a MemoryError)."""
    import random

    golden = (GOLDEN / f"{name}.bin").read_bytes()
    schema = f"cmar.{schema}"
    enc = C.encoding(schema)
    for i in range(0, len(golden) - 7):
        for forged in (2**64 - 1, len(golden) - i + 1):
            b = bytearray(golden)
            b[i : i + 8] = forged.to_bytes(8, "little")
            try:
                C.decode(enc, bytes(b), expected=schema)
            except WireError:
                pass
    b = bytearray(golden)
    b[16:24] = (2**64 - 1).to_bytes(8, "little")
    with pytest.raises(WireError, match="more than the"):
        C.decode(enc, bytes(b), expected=schema)
    for n in range(len(golden)):
        with pytest.raises(WireError):
            C.decode(enc, golden[:n], expected=schema)
    rng = random.Random(3)
    for _ in range(200):
        junk = bytes(rng.getrandbits(8) for _ in range(rng.randrange(0, 600)))
        for fmt in ("bincode", "json"):
            try:
                C.decode(C.encoding(schema, fmt), junk, expected=schema)
            except WireError:
                pass


def test_deep_json_is_refused():
    with pytest.raises(WireError):
        C.decode(C.encoding("cmar.TickDone", "json"), b"[" * 100_000)
