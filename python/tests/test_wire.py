"""The Python codec against the Rust one: every golden payload that `cargo test --test
golden_bytes` writes to `tests/golden/` (bincode and JSON of the same message) decodes
to the same body both ways and encodes back to the same bincode bytes; broken payloads
are WireErrors that say what is wrong."""

import array
import json
import struct
from pathlib import Path

import pytest

from cmar import Stamped, WireError, contract

GOLDEN = Path(__file__).resolve().parents[2] / "tests" / "golden"
NAMES = sorted({p.stem for p in GOLDEN.glob("*.bin")})


def schema_of(stem: str) -> str:
    """The schema a golden file holds: its name's longest prefix that is a schema
    (`task_status_done` holds a cmar.TaskStatus)."""
    words = stem.removeprefix("sample_").split("_")
    for n in range(len(words), 0, -1):
        name = "cmar." + "".join(w.capitalize() for w in words[:n])
        if name in contract().bodies:
            return name
    raise AssertionError(f"{stem}: no schema")


def same(a, b) -> bool:
    """Equal, floats compared as the f32 or f64 they were (JSON prints an f32 shortest)."""
    if isinstance(a, float) or isinstance(b, float):
        return a == b or struct.pack("<f", a) == struct.pack("<f", b)
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(same(a[k], b[k]) for k in a)
    if isinstance(a, array.array):
        a = list(a)
    if isinstance(b, array.array):
        b = list(b)
    if isinstance(a, list) and isinstance(b, list):
        return len(a) == len(b) and all(same(x, y) for x, y in zip(a, b))
    return a == b


def test_every_golden_file_is_covered():
    held = {schema_of(n) for n in NAMES}
    assert held == set(contract().bodies), set(contract().bodies) - held


@pytest.mark.parametrize("stem", NAMES)
def test_golden_bincode_and_json_decode_alike_and_bincode_round_trips(stem):
    c = contract()
    schema = schema_of(stem)
    binary = (GOLDEN / f"{stem}.bin").read_bytes()
    text = (GOLDEN / f"{stem}.json").read_bytes()
    from_bin = c.decode(c.encoding(schema), binary, expected=schema)
    from_json = c.decode(c.encoding(schema, "json"), text, expected=schema)
    assert (from_bin.tick, from_bin.seq, from_bin.source) == (
        from_json.tick, from_json.seq, from_json.source)
    assert same(from_bin.body, from_json.body), (from_bin.body, from_json.body)
    enc, again = c.encode(from_bin)
    assert enc == f"application/bincode;{schema}/{c.version}"
    assert again == binary, f"{stem}: python wrote {len(again)} bytes, rust {len(binary)}"
    # JSON out reads back to the same body.
    enc, doc = c.encode(from_bin, "json")
    assert same(c.decode(enc, doc).body, from_bin.body)
    assert json.loads(doc)["source"] == from_bin.source


def test_broken_payloads_are_refused_with_their_reason():
    c = contract()
    binary = (GOLDEN / "task_request.bin").read_bytes()
    enc = c.encoding("cmar.TaskRequest")
    with pytest.raises(WireError, match="payload ends"):
        c.decode(enc, binary[:-3])
    with pytest.raises(WireError, match="trailing bytes"):
        c.decode(enc, binary + b"\0")
    # The source's length prefix made far larger than the payload.
    huge = binary[:16] + struct.pack("<Q", 1 << 60) + binary[24:]
    with pytest.raises(WireError, match="more than"):
        c.decode(enc, huge)
    with pytest.raises(WireError, match="unknown schema"):
        c.decode("application/bincode;cmar.Nope/2", binary)
    with pytest.raises(WireError, match="contract version"):
        c.decode(f"application/bincode;cmar.TaskRequest/{c.version + 1}", binary)
    with pytest.raises(WireError, match="was expected"):
        c.decode(enc, binary, expected="cmar.Odometry")
    with pytest.raises(WireError, match="not a cmar encoding"):
        c.decode("text/plain", binary)


def test_a_message_built_in_python_reaches_the_wire():
    c = contract()
    msg = Stamped("cmar.CmdVel", tick=11, seq=4, source="actuation",
                  body={"linear": 0.5, "angular": -1.25})
    _, payload = c.encode(msg)
    assert payload == (GOLDEN / "cmd_vel.bin").read_bytes()
    with pytest.raises(WireError, match="no field"):
        c.encode(Stamped("cmar.CmdVel", 0, 0, "x", {"linear": 0.5}))


def test_the_frame_benchmark_runs(capsys):
    from cmar import bench

    bench.main(["--runs", "3", "--width", "16", "--height", "12"])
    assert "decode p50" in capsys.readouterr().out


def test_a_decoded_frame_holds_its_numbers_in_arrays():
    from cmar import bench

    c = contract()
    enc, payload = c.encode(bench.frame(16, 12))
    body = c.decode(enc, payload).body
    assert isinstance(body["depth"], array.array) and body["depth"].typecode == "f"
    assert len(body["segmentation"]) == 16 * 12 and body["segmentation"][8] == 1


def test_numbers_go_out_from_numpy_and_buffers_in_one_copy():
    np = pytest.importorskip("numpy")
    from cmar import bench

    c = contract()
    msg = bench.frame(8, 6)
    _, want = c.encode(msg)
    depth, seg = msg.body["depth"], msg.body["segmentation"]
    as_numpy = [
        (np.asarray(depth, dtype=np.float32), np.asarray(seg, dtype=np.uint32)),
        # Another dtype is cast; a 2-D image is read in C order; strides are followed.
        (np.asarray(depth, dtype=np.float64).reshape(6, 8), np.asarray(seg, dtype=np.int64)),
        (np.asarray(depth, dtype=">f4"), np.repeat(np.asarray(seg, dtype=np.uint32), 2)[::2]),
        (memoryview(array.array("f", depth)), bytearray(array.array("I", seg).tobytes())),
    ]
    for d, s in as_numpy:
        body = {**msg.body, "depth": d, "segmentation": s}
        if isinstance(s, bytearray):
            # Raw bytes are one number a byte: only a buffer of the element type fits.
            body["segmentation"] = memoryview(s).cast("I")
        _, got = c.encode(Stamped(msg.schema, msg.tick, msg.seq, msg.source, body))
        assert got == want
        _, doc = c.encode(Stamped(msg.schema, msg.tick, msg.seq, msg.source, body), "json")
        back = c.decode(c.encoding(msg.schema, "json"), doc).body
        assert list(back["segmentation"]) == list(seg)
    # numpy scalars where the schema wants numbers, in both formats.
    scalars = {"linear": np.float32(0.5), "angular": np.float64(-1.25)}
    _, payload = c.encode(Stamped("cmar.CmdVel", 11, 4, "actuation", scalars))
    assert payload == (GOLDEN / "cmd_vel.bin").read_bytes()
    _, doc = c.encode(Stamped("cmar.CmdVel", 11, 4, "actuation", scalars), "json")
    assert json.loads(doc)["body"] == {"linear": 0.5, "angular": -1.25}


def test_a_value_that_does_not_fit_is_a_wire_error():
    c = contract()
    frame = {"instance": -1, "action": "Open"}
    with pytest.raises(WireError, match="does not fit"):
        c.encode(Stamped("cmar.Articulate", 0, 0, "x", frame))
    with pytest.raises(WireError, match="no variant"):
        c.encode(Stamped("cmar.Articulate", 0, 0, "x", {"instance": 1, "action": "Ajar"}))
    with pytest.raises(WireError, match="no field"):
        c.encode(Stamped("cmar.CmdVel", 0, 0, "x", {"linear": 0.5}), "json")


def test_a_json_body_is_checked_as_serde_checks_it():
    c = contract()

    def body(schema, value):
        doc = json.dumps({"tick": 1, "seq": 0, "source": "x", "body": value}).encode()
        return c.decode(c.encoding(schema, "json"), doc, expected=schema).body

    assert body("cmar.CmdVel", {"linear": 1, "angular": 0.5, "extra": 3}) == {
        "linear": 1.0, "angular": 0.5}
    status = {"state": {"Done": {"instance": None}}, "steps": 3, "reasoner_calls": 0,
              "tokens": 0, "fallbacks": 0}
    assert body("cmar.TaskStatus", status)["state"] == {"Done": {"instance": None}}
    refused = [
        ("cmar.CmdVel", {"linear": "fast", "angular": 0.0}, "is not a f64"),
        ("cmar.CmdVel", {"linear": True, "angular": 0.0}, "is not a f64"),
        ("cmar.CmdVel", {"linear": 0.0}, "no field 'angular'"),
        ("cmar.Articulate", {"instance": 2**32, "action": "Open"}, "out of range"),
        ("cmar.Articulate", {"instance": 1.5, "action": "Open"}, "is not a u32"),
        ("cmar.Articulate", {"instance": 1, "action": "Ajar"}, "no unit variant"),
        ("cmar.TaskStatus", {**status, "state": {"Running": None}}, "with a payload"),
        ("cmar.TaskStatus", {**status, "state": {"Done": 3}}, "is not a TaskState::Done"),
        ("cmar.Blob", {"bytes": [1, 256]}, "list of bytes"),
        ("cmar.TickDone", {"node": "a", "counts": [["k", 1, 2]]}, "is not a tuple"),
        ("cmar.Detections", {"seq": 0, "stamp": 0, "width": 1, "height": 1, "detector": "d",
                             "mask": [1.5], "detections": []}, "is not a seq"),
    ]
    for schema, value, match in refused:
        with pytest.raises(WireError, match=match):
            body(schema, value)
    with pytest.raises(WireError, match="not a JSON envelope"):
        c.decode(c.encoding("cmar.TickDone", "json"), b"[" * 100_000)


def test_a_payload_over_the_rust_codecs_limit_is_refused_unread(monkeypatch):
    from cmar import wire

    c = contract()
    binary = (GOLDEN / "cmd_vel.bin").read_bytes()
    monkeypatch.setattr(wire, "MAX_PAYLOAD_BYTES", len(binary) - 1)
    for fmt in ("bincode", "json"):
        with pytest.raises(WireError, match="byte limit"):
            c.decode(c.encoding("cmar.CmdVel", fmt), binary)
