"""The cmar wire format in Python: bincode's legacy layout (fixed-width little-endian,
u64 lengths, u32 enum variant indices, 1-byte Option tags) and serde_json's externally
tagged JSON, for the schemas the bridge speaks. Mirrors `runtime/msgs/src/codec.rs` and
`types.rs`: a payload is `(tick u64, seq u64, source String, body)` and the encoding string
is `application/bincode;cmar.<Schema>/2` (or `application/json;...`).

Values are plain Python: a struct is a dict, a fixed array or tuple a list/tuple, an
enum value a `(variant, payload)` pair with payload None for unit variants. Vec<f32> and
Vec<u32> fields (a camera frame's depth and segmentation, a detection mask) also accept
numpy arrays (and decode to numpy arrays), so an image is written without a call per pixel.
"""

from __future__ import annotations

import json
import struct
from typing import Any

import numpy as np

CONTRACT_VERSION = 2


class WireError(ValueError):
    """A payload or encoding string that does not fit the contract."""


# --- type descriptions ------------------------------------------------------------------
# Primitive names: u8 u32 u64 f32 f64 bool str bytes (serde_bytes Vec<u8>).
def vec(t):
    return ("vec", t)


def opt(t):
    return ("opt", t)


def arr(t, n):
    """A fixed-size array `[T; n]`: serde writes it as a tuple, without a length."""
    return ("arr", t, n)


def tup(*ts):
    return ("tup", list(ts))


def struct_(*fields):
    return ("struct", list(fields))


def enum(*variants):
    """Variants in declaration order: `(name, payload type or None)`."""
    return ("enum", list(variants))


POSE2 = struct_(("x", "f64"), ("y", "f64"), ("yaw", "f64"))
POSE3 = struct_(("translation", arr("f64", 3)), ("rotation", arr("f64", 4)))
AABB3 = struct_(("min", arr("f64", 3)), ("max", arr("f64", 3)))
INTRINSICS = struct_(
    ("width", "u32"), ("height", "u32"), ("fx", "f64"), ("fy", "f64"), ("cx", "f64"), ("cy", "f64")
)
INSTANCE_LABEL = struct_(("instance", "u32"), ("category", "str"), ("openable", "bool"), ("open", "bool"))
DETECTION = struct_(
    ("id", "u32"),
    ("instance", opt("u32")),
    ("category", "str"),
    ("score", "f32"),
    ("bbox", arr("u32", 4)),
    ("openable", "bool"),
    ("open", "bool"),
)
RELATION = enum(("Inside", None), ("OnTop", None))
ARTICULATE_ACTION = enum(("Open", None), ("Close", None))

SCHEMAS: dict[str, Any] = {
    "CameraFrame": struct_(
        ("seq", "u64"),
        ("stamp", "f64"),
        ("intrinsics", INTRINSICS),
        ("camera_pose", POSE3),
        ("rgb", "bytes"),
        ("depth", vec("f32")),
        ("segmentation", vec("u32")),
        ("labels", vec(INSTANCE_LABEL)),
    ),
    "Detections": struct_(
        ("seq", "u64"),
        ("stamp", "f64"),
        ("width", "u32"),
        ("height", "u32"),
        ("detector", "str"),
        # `Pixels<u32>` is serialised exactly like a Vec<u32>; empty when boxes only.
        ("mask", vec("u32")),
        ("detections", vec(DETECTION)),
    ),
    "Odometry": struct_(("stamp", "f64"), ("pose", POSE2), ("linear", "f64"), ("angular", "f64")),
    "ContainerView": struct_(
        ("stamp", "f64"),
        ("container", "u32"),
        ("opened", "bool"),
        (
            "objects",
            vec(struct_(("instance", "u32"), ("category", "str"), ("bbox", AABB3), ("relation", RELATION))),
        ),
    ),
    "CmdVel": struct_(("linear", "f64"), ("angular", "f64")),
    "HeadCommand": struct_(("pan", "f64"), ("tilt", "f64"), ("torso", "f64")),
    "JointState": struct_(("stamp", "f64"), ("pan", "f64"), ("tilt", "f64"), ("torso", "f64")),
    "Articulate": struct_(("instance", "u32"), ("action", ARTICULATE_ACTION)),
    "TaskRequest": struct_(
        ("task", enum(("Ios", None), ("Nts", None), ("Tr", None))),
        ("target", enum(("Category", "str"), ("Instruction", "str"))),
        ("step_limit", "u32"),
    ),
    "TaskStatus": struct_(
        (
            "state",
            enum(("Running", None), ("Done", struct_(("instance", opt("u32")))), ("Failed", "str")),
        ),
        ("steps", "u32"),
        ("reasoner_calls", "u32"),
        ("tokens", "u64"),
        ("fallbacks", "u32"),
    ),
    "SimControl": enum(("Reset", struct_(("episode_json", "str"))), ("Stop", None)),
    "SimReply": enum(("Ok", None), ("Error", "str")),
    "GroundTruth": struct_(
        ("tick", "u64"),
        ("robot", POSE2),
        ("distance_travelled", "f64"),
        ("object_interactions", "u32"),
        ("seen", vec("str")),
        ("target_seen", "bool"),
        ("shortest_path", opt("f64")),
        ("collisions", "u32"),
        ("opened", vec("str")),
        ("finished", "bool"),
    ),
    "TickDone": struct_(("node", "str"), ("counts", vec(tup("str", "u32")))),
}

_FIXED = {"u8": "<B", "u32": "<I", "u64": "<Q", "f32": "<f", "f64": "<d"}
_NUMPY = {"f32": "<f4", "u32": "<u4", "u64": "<u8", "f64": "<f8", "u8": "u1"}


# --- bincode (legacy) -------------------------------------------------------------------
def _write(t, v, out: list) -> None:
    if isinstance(t, str):
        if t in _FIXED:
            out.append(struct.pack(_FIXED[t], v))
        elif t == "bool":
            out.append(b"\x01" if v else b"\x00")
        elif t == "str":
            b = v.encode("utf-8")
            out.append(struct.pack("<Q", len(b)))
            out.append(b)
        elif t == "bytes":
            b = bytes(v)
            out.append(struct.pack("<Q", len(b)))
            out.append(b)
        else:
            raise WireError(f"unknown primitive {t}")
        return
    kind = t[0]
    if kind == "vec":
        inner = t[1]
        out.append(struct.pack("<Q", len(v)))
        if isinstance(inner, str) and inner in _NUMPY and isinstance(v, np.ndarray):
            out.append(np.ascontiguousarray(v, dtype=_NUMPY[inner]).tobytes())
        else:
            for x in v:
                _write(inner, x, out)
    elif kind == "opt":
        if v is None:
            out.append(b"\x00")
        else:
            out.append(b"\x01")
            _write(t[1], v, out)
    elif kind == "arr":
        if len(v) != t[2]:
            raise WireError(f"expected {t[2]} elements, got {len(v)}")
        for x in v:
            _write(t[1], x, out)
    elif kind == "tup":
        for ti, x in zip(t[1], v, strict=True):
            _write(ti, x, out)
    elif kind == "struct":
        for name, ti in t[1]:
            _write(ti, v[name], out)
    elif kind == "enum":
        name, payload = v
        for i, (vn, vt) in enumerate(t[1]):
            if vn == name:
                out.append(struct.pack("<I", i))
                if vt is not None:
                    _write(vt, payload, out)
                return
        raise WireError(f"unknown variant {name}")
    else:
        raise WireError(f"unknown type {t!r}")


class _Reader:
    def __init__(self, data: bytes):
        self.data = memoryview(data)
        self.at = 0

    def take(self, n: int) -> memoryview:
        if self.at + n > len(self.data):
            raise WireError(f"payload ends at byte {len(self.data)}, needed {self.at + n}")
        b = self.data[self.at : self.at + n]
        self.at += n
        return b

    def fixed(self, fmt: str):
        return struct.unpack(fmt, self.take(struct.calcsize(fmt)))[0]

    def count(self, min_size: int = 1) -> int:
        """A length prefix, refused unless that many elements of at least `min_size`
        bytes fit in what is left (so nothing is allocated for a forged length)."""
        n = self.fixed("<Q")
        left = len(self.data) - self.at
        if n * min_size > left:
            raise WireError(f"length {n} at byte {self.at - 8} is more than the {left} bytes left")
        return n


def _read(t, r: _Reader):
    if isinstance(t, str):
        if t in _FIXED:
            return r.fixed(_FIXED[t])
        if t == "bool":
            b = r.take(1)[0]
            if b > 1:
                raise WireError(f"bool byte {b}")
            return b == 1
        if t in ("str", "bytes"):
            n = r.count()
            b = bytes(r.take(n))
            if t == "bytes":
                return b
            try:
                return b.decode("utf-8")
            except UnicodeDecodeError as e:
                raise WireError(f"string is not UTF-8: {e}") from e
        raise WireError(f"unknown primitive {t}")
    kind = t[0]
    if kind == "vec":
        inner = t[1]
        if isinstance(inner, str) and inner in _NUMPY and inner != "u8":
            dt = np.dtype(_NUMPY[inner])
            n = r.count(dt.itemsize)
            return np.frombuffer(bytes(r.take(n * dt.itemsize)), dtype=dt)
        n = r.count()
        return [_read(inner, r) for _ in range(n)]
    if kind == "opt":
        tag = r.take(1)[0]
        if tag == 0:
            return None
        if tag == 1:
            return _read(t[1], r)
        raise WireError(f"option tag {tag}")
    if kind == "arr":
        return [_read(t[1], r) for _ in range(t[2])]
    if kind == "tup":
        return tuple(_read(ti, r) for ti in t[1])
    if kind == "struct":
        return {name: _read(ti, r) for name, ti in t[1]}
    if kind == "enum":
        i = r.fixed("<I")
        if i >= len(t[1]):
            raise WireError(f"variant index {i} of {len(t[1])}")
        name, vt = t[1][i]
        return (name, None if vt is None else _read(vt, r))
    raise WireError(f"unknown type {t!r}")


# --- JSON (serde_json, externally tagged enums) -------------------------------------------
def _to_json(t, v):
    if isinstance(t, str):
        if t in ("f32", "f64"):
            return float(v)
        if t in ("u8", "u32", "u64"):
            return int(v)
        if t == "bool":
            return bool(v)
        if t == "str":
            return v
        if t == "bytes":
            return list(bytes(v))
    kind = t[0]
    if kind in ("vec", "arr"):
        return [_to_json(t[1], x) for x in (v.tolist() if isinstance(v, np.ndarray) else v)]
    if kind == "opt":
        return None if v is None else _to_json(t[1], v)
    if kind == "tup":
        return [_to_json(ti, x) for ti, x in zip(t[1], v, strict=True)]
    if kind == "struct":
        return {name: _to_json(ti, v[name]) for name, ti in t[1]}
    if kind == "enum":
        name, payload = v
        vt = dict(t[1]).get(name, "missing")
        if vt == "missing":
            raise WireError(f"unknown variant {name}")
        return name if vt is None else {name: _to_json(vt, payload)}
    raise WireError(f"unknown type {t!r}")


def _from_json(t, j):
    if isinstance(t, str):
        if t in ("f32", "f64"):
            return float(j)
        if t in ("u8", "u32", "u64"):
            if not isinstance(j, int):
                raise WireError(f"expected an integer, got {j!r}")
            return j
        if t == "bool":
            return bool(j)
        if t == "str":
            return str(j)
        if t == "bytes":
            return bytes(j)
    kind = t[0]
    if kind == "vec":
        inner = t[1]
        if isinstance(inner, str) and inner in _NUMPY and inner != "u8":
            return np.asarray(j, dtype=_NUMPY[inner])
        return [_from_json(inner, x) for x in j]
    if kind == "arr":
        return [_from_json(t[1], x) for x in j]
    if kind == "opt":
        return None if j is None else _from_json(t[1], j)
    if kind == "tup":
        return tuple(_from_json(ti, x) for ti, x in zip(t[1], j, strict=True))
    if kind == "struct":
        return {name: _from_json(ti, j[name]) for name, ti in t[1]}
    if kind == "enum":
        variants = dict(t[1])
        if isinstance(j, str):
            if variants.get(j, "missing") is not None:
                raise WireError(f"`{j}` is not a unit variant")
            return (j, None)
        if isinstance(j, dict) and len(j) == 1:
            ((name, payload),) = j.items()
            vt = variants.get(name, "missing")
            if vt == "missing" or vt is None:
                raise WireError(f"unknown variant {name}")
            return (name, _from_json(vt, payload))
        raise WireError(f"bad enum value {j!r}")
    raise WireError(f"unknown type {t!r}")


# --- envelope ----------------------------------------------------------------------------
def encoding_string(schema: str, fmt: str = "bincode") -> str:
    return f"application/{fmt};cmar.{schema}/{CONTRACT_VERSION}"


def parse_encoding(text: str) -> tuple[str, str]:
    """`(format, schema)` of an encoding string; refuses other versions and schemas."""
    mime, _, rest = text.partition(";")
    fmt = {"application/bincode": "bincode", "application/json": "json"}.get(mime)
    name, _, version = rest.partition("/")
    if fmt is None or not name.startswith("cmar."):
        raise WireError(f"unknown encoding `{text}`")
    schema = name[len("cmar.") :]
    if schema not in SCHEMAS:
        raise WireError(f"schema {name} is not spoken by the bridge")
    if version != str(CONTRACT_VERSION):
        raise WireError(f"schema version {version} of {name}, this bridge speaks {CONTRACT_VERSION}")
    return fmt, schema


def encode(schema: str, tick: int, seq: int, source: str, body, fmt: str = "bincode") -> tuple[str, bytes]:
    """Encodes a stamped message; returns `(encoding string, payload)`."""
    t = SCHEMAS[schema]
    if fmt == "bincode":
        out: list = [struct.pack("<QQQ", tick, seq, len(source.encode("utf-8"))), source.encode("utf-8")]
        _write(t, body, out)
        return encoding_string(schema), b"".join(out)
    if fmt == "json":
        doc = {"tick": tick, "seq": seq, "source": source, "body": _to_json(t, body)}
        return encoding_string(schema, "json"), json.dumps(doc, separators=(",", ":")).encode("utf-8")
    raise WireError(f"unknown format {fmt}")


# The Rust codec's limit (`codec::MAX_PAYLOAD_BYTES`).
MAX_PAYLOAD_BYTES = 256 << 20


def decode(encoding: str, payload: bytes, expected: str | None = None) -> dict:
    """Decodes a payload into `{tick, seq, source, schema, body}`. `expected` is the schema
    the key's contract names: another schema is refused before the bytes are read."""
    fmt, schema = parse_encoding(encoding)
    if expected is not None and schema != expected:
        raise WireError(f"schema cmar.{schema} where the contract says cmar.{expected}")
    t = SCHEMAS[schema]
    if fmt == "bincode":
        if len(payload) > MAX_PAYLOAD_BYTES:
            raise WireError(f"payload of {len(payload)} bytes is over the {MAX_PAYLOAD_BYTES}-byte limit")
        r = _Reader(payload)
        tick = r.fixed("<Q")
        seq = r.fixed("<Q")
        source = _read("str", r)
        body = _read(t, r)
        if r.at != len(payload):
            raise WireError(f"{len(payload) - r.at} trailing bytes after the message")
    else:
        if len(payload) > MAX_PAYLOAD_BYTES:
            raise WireError(f"payload of {len(payload)} bytes is over the {MAX_PAYLOAD_BYTES}-byte limit")
        try:
            doc = json.loads(payload)
            tick, seq, source = int(doc["tick"]), int(doc["seq"]), str(doc["source"])
            body = _from_json(t, doc["body"])
        # RecursionError: nesting deeper than the interpreter's stack (serde_json stops at 128).
        except (KeyError, TypeError, ValueError, IndexError, RecursionError) as e:
            raise WireError(f"payload does not decode as cmar.{schema}: {e}") from e
    return {"tick": tick, "seq": seq, "source": source, "schema": schema, "body": body}
