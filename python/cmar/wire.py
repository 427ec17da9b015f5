"""The cmar wire format, driven by the contract's schema registry.

Nothing here is written per schema: ``contract_registry.json`` (generated from the Rust
types by ``cmar contract``) says how every message body is laid out, and this module
reads and writes any of them from that description, in bincode (little-endian,
fixed-width integers) and in JSON.

A decoded body is plain Python data shaped as serde's JSON is: a struct is a ``dict``
of its fields in wire order, a sequence a ``list``, an option ``None`` or the value, a
fixed-size array a ``list``, a sequence of numbers an ``array.array`` (``list(a)`` or
``numpy.asarray(a)`` as you like), ``bytes`` fields are ``bytes``, a unit enum variant is its
name (``"Running"``) and any other variant a one-entry ``dict`` (``{"Failed": "why"}``).

To encode, a sequence of numbers may also be anything with the buffer protocol: a numpy
array (of any shape, read in C order; another dtype is cast as ``astype`` casts), a
``memoryview`` or ``bytes``-like of the element type. An image goes out in one copy.
"""

from __future__ import annotations

import array
import functools
import json
import reprlib
import struct
import sys
from dataclasses import dataclass
from importlib import resources
from typing import Any

__all__ = ["Contract", "Stamped", "WireError", "contract"]

_INTS = {
    "U8": "<B", "U16": "<H", "U32": "<I", "U64": "<Q",
    "I8": "<b", "I16": "<h", "I32": "<i", "I64": "<q",
    "F32": "<f", "F64": "<d",
}
_MIME = {"application/bincode": "bincode", "application/json": "json"}
# The Rust codec's limit (`codec::MAX_PAYLOAD_BYTES`): a larger payload is refused unread.
MAX_PAYLOAD_BYTES = 256 << 20
# A sequence of numbers decodes to an `array.array` of the type code with the same size
# (one C-speed copy, no per-element loop); numpy takes it as is (`numpy.asarray`).
_ARRAY = {
    f: code
    for f, code in {
        "U8": "B", "U16": "H", "U32": "I", "U64": "Q",
        "I8": "b", "I16": "h", "I32": "i", "I64": "q", "F32": "f", "F64": "d",
    }.items()
    if array.array(code).itemsize == struct.calcsize(_INTS[f])
}
# The kind of each struct format character, so that a buffer's elements are matched by
# what they are rather than by their letter (numpy's int64 is "l", array's "q").
_KIND = {**dict.fromkeys("efd", "f"), **dict.fromkeys("bhilqn", "i"),
         **dict.fromkeys("BHILQN", "u")}


def _number_bytes(v, f: str) -> tuple[int, bytes]:
    """(count, little-endian bytes) of a sequence of numbers of format ``f`` (``F32``,
    ``U32``, ...): an ``array.array``, a buffer (numpy array, memoryview) or an iterable."""
    code = _ARRAY[f]
    size = array.array(code).itemsize
    try:
        view = memoryview(v)
    except TypeError:
        view = None
    if view is not None:
        order, letter = view.format[:-1] or "@", view.format[-1:]
        little = order == "<" or (order in "@=" and sys.byteorder == "little")
        if little and _KIND.get(letter) == _KIND[code] and view.itemsize == size:
            # C order whatever the strides: one copy.
            return view.nbytes // size, view.tobytes()
        if hasattr(v, "astype") and hasattr(v, "tobytes"):
            # A numpy array of another dtype or byte order: one cast, at C speed.
            cast = v.astype(f"<{_KIND[code]}{size}")
            return cast.size, cast.tobytes()
    a = v if isinstance(v, array.array) and v.typecode == code else array.array(code, v)
    if sys.byteorder == "big":
        a = array.array(code, a)
        a.byteswap()
    return len(a), a.tobytes()


def _number_list(v, f: str) -> list:
    """The numbers of ``v`` as a list, read as :func:`_number_bytes` reads them."""
    if isinstance(v, (list, tuple)):
        return list(v)
    _, raw = _number_bytes(v, f)
    a = array.array(_ARRAY[f])
    a.frombytes(raw)
    if sys.byteorder == "big":
        a.byteswap()
    return a.tolist()


def _json_default(v):
    """numpy scalars and arrays where JSON wants numbers and lists."""
    if hasattr(v, "tolist"):
        return v.tolist()
    if hasattr(v, "__index__"):
        return v.__index__()
    if hasattr(v, "__float__"):
        return float(v)
    raise TypeError(f"{type(v).__name__} is not JSON")


class WireError(ValueError):
    """A payload, encoding string or body that does not fit the contract."""


@dataclass
class Stamped:
    """One message as it travels: its envelope and its body."""

    schema: str
    """The schema's name, e.g. ``cmar.Odometry``."""
    tick: int
    seq: int
    source: str
    body: Any


class _Reader:
    def __init__(self, data: bytes, schema: str):
        self.data = memoryview(data)
        self.at = 0
        self.schema = schema

    def take(self, n: int) -> memoryview:
        if n > len(self.data) - self.at:
            raise WireError(
                f"{self.schema}: payload ends at byte {len(self.data)}, "
                f"{n} more bytes wanted at byte {self.at}"
            )
        out = self.data[self.at:self.at + n]
        self.at += n
        return out

    def unpack(self, fmt: str):
        return struct.unpack(fmt, self.take(struct.calcsize(fmt)))[0]

    def length(self, size: int) -> int:
        n = self.unpack("<Q")
        left = len(self.data) - self.at
        if size and n * size > left:
            raise WireError(
                f"{self.schema}: length {n} at byte {self.at - 8} is more than the "
                f"{left // size} elements left"
            )
        return n


class Contract:
    """The schemas of one contract version, from its registry."""

    def __init__(self, registry: dict):
        self.version: int = registry["contract_version"]
        self.types: dict = registry["types"]
        # Keys under cmar/<robot>/ → schema; queryables → [request, reply] schemas.
        self.keys: dict[str, str] = {
            k: s.partition("/")[0] for k, s in registry.get("keys", {}).items()
        }
        self.queries: dict[str, list] = {
            k: [s and s.partition("/")[0] for s in v]
            for k, v in registry.get("queries", {}).items()
        }
        self.liveliness: str = registry.get("liveliness", "alive/<node>")
        self.bodies: dict[str, str] = {}
        for key, body in registry["schemas"].items():
            name, _, version = key.partition("/")
            self.bodies[name] = body
            if int(version) != self.version:
                raise WireError(f"{key}: not of contract version {self.version}")

    # -- encoding strings ---------------------------------------------------------

    def encoding(self, schema: str, fmt: str = "bincode") -> str:
        """The zenoh encoding string of ``schema`` in ``fmt`` (bincode or json)."""
        self._body_type(schema)
        mime = {v: k for k, v in _MIME.items()}[fmt]
        return f"{mime};{schema}/{self.version}"

    def parse_encoding(self, encoding: str) -> tuple[str, str]:
        """(format, schema) of an encoding string; a WireError naming what is wrong."""
        mime, sep, rest = encoding.partition(";")
        if not sep or mime not in _MIME:
            raise WireError(f"encoding {encoding!r} is not a cmar encoding")
        schema, sep, version = rest.partition("/")
        if not sep or not version.isdigit():
            raise WireError(f"encoding {encoding!r} has no schema version")
        self._body_type(schema)
        if int(version) != self.version:
            raise WireError(
                f"{schema}/{version}: this package speaks contract version {self.version}"
            )
        return _MIME[mime], schema

    def _body_type(self, schema: str) -> str:
        try:
            return self.bodies[schema]
        except KeyError:
            raise WireError(f"unknown schema {schema!r}") from None

    # -- payloads -----------------------------------------------------------------

    def decode(self, encoding: str, payload: bytes, expected: str | None = None) -> Stamped:
        """A payload received under ``encoding``; ``expected`` refuses other schemas."""
        fmt, schema = self.parse_encoding(encoding)
        if expected is not None and schema != expected:
            raise WireError(f"{schema} where {expected} was expected")
        body_type = self._body_type(schema)
        if len(payload) > MAX_PAYLOAD_BYTES:
            raise WireError(f"{schema}: {len(payload)} bytes is over the "
                            f"{MAX_PAYLOAD_BYTES}-byte limit")
        if fmt == "json":
            try:
                doc = json.loads(bytes(payload))
                tick, seq, source = (self._read_json(doc[k], f, schema)
                                     for k, f in (("tick", "U64"), ("seq", "U64"), ("source", "STR")))
                body = doc["body"]
            # RecursionError: nesting deeper than the interpreter's stack (serde_json stops
            # at 128 levels).
            except (ValueError, KeyError, TypeError, RecursionError) as e:
                raise WireError(f"{schema}: not a JSON envelope: {e}") from None
            try:
                body = self._read_json(body, {"TYPENAME": body_type}, schema)
            except RecursionError:
                raise WireError(f"{schema}: the JSON body nests too deep") from None
            return Stamped(schema, tick, seq, source, body)
        r = _Reader(payload, schema)
        tick, seq = r.unpack("<Q"), r.unpack("<Q")
        source = self._read_str(r)
        body = self._read(r, {"TYPENAME": body_type})
        if r.at != len(r.data):
            raise WireError(f"{schema}: {len(r.data) - r.at} trailing bytes after the message")
        return Stamped(schema, tick, seq, source, body)

    def encode(self, msg: Stamped, fmt: str = "bincode") -> tuple[str, bytes]:
        """(encoding string, payload) of ``msg``."""
        body_type = self._body_type(msg.schema)
        enc = self.encoding(msg.schema, fmt)
        if fmt == "json":
            # The bincode writer checks every field's type and range: a body it refuses
            # would be refused by the Rust side too, so JSON is held to the same.
            self._write(bytearray(), {"TYPENAME": body_type}, msg.body, msg.schema)
            body = self._to_json(body_type, msg.body)
            doc = {"tick": msg.tick, "seq": msg.seq, "source": msg.source, "body": body}
            try:
                text = json.dumps(doc, separators=(",", ":"), default=_json_default)
            except (TypeError, ValueError) as e:
                raise WireError(f"{msg.schema}: the body is not JSON: {e}") from None
            return enc, text.encode()
        out = bytearray(struct.pack("<QQ", msg.tick, msg.seq))
        self._write_str(out, msg.source)
        self._write(out, {"TYPENAME": body_type}, msg.body, msg.schema)
        return enc, bytes(out)

    # -- bincode, by format ---------------------------------------------------------

    def _read_str(self, r: _Reader) -> str:
        raw = r.take(r.length(1))
        try:
            return str(raw, "utf-8")
        except UnicodeDecodeError as e:
            raise WireError(f"{r.schema}: a string is not UTF-8: {e}") from None

    def _read(self, r: _Reader, f) -> Any:
        if isinstance(f, str):
            if f in _INTS:
                return r.unpack(_INTS[f])
            if f == "BOOL":
                b = r.unpack("<B")
                if b > 1:
                    raise WireError(f"{r.schema}: {b} is not a bool at byte {r.at - 1}")
                return b == 1
            if f == "STR":
                return self._read_str(r)
            if f == "BYTES":
                return bytes(r.take(r.length(1)))
            if f == "UNIT":
                return None
            raise WireError(f"{r.schema}: format {f} is not supported")
        (kind, inner), = f.items()
        if kind == "TYPENAME":
            return self._read_container(r, inner)
        if kind == "OPTION":
            tag = r.unpack("<B")
            if tag > 1:
                raise WireError(f"{r.schema}: option tag {tag} at byte {r.at - 1}")
            return self._read(r, inner) if tag else None
        if kind == "SEQ":
            n = r.length(max(1, self._min_size(inner)))
            if isinstance(inner, str) and inner in _ARRAY:
                # Numbers in one copy: a 160 × 120 depth image is 19 200 of them.
                a = array.array(_ARRAY[inner])
                a.frombytes(r.take(n * a.itemsize))
                if sys.byteorder == "big":
                    a.byteswap()
                return a
            return [self._read(r, inner) for _ in range(n)]
        if kind == "MAP":
            n = r.length(2)
            return {self._key(self._read(r, inner["KEY"])): self._read(r, inner["VALUE"])
                    for _ in range(n)}
        if kind == "TUPLE":
            return [self._read(r, x) for x in inner]
        if kind == "TUPLEARRAY":
            return [self._read(r, inner["CONTENT"]) for _ in range(inner["SIZE"])]
        raise WireError(f"{r.schema}: format {kind} is not supported")

    def _min_size(self, f, depth: int = 0) -> int:
        """The fewest bytes one value of format ``f`` takes: bounds a sequence's length
        by the bytes left before anything is allocated."""
        if isinstance(f, str):
            if f in _INTS:
                return struct.calcsize(_INTS[f])
            return {"BOOL": 1, "STR": 8, "BYTES": 8}.get(f, 0)
        (kind, inner), = f.items()
        if kind == "OPTION":
            return 1
        if kind in ("SEQ", "MAP"):
            return 8
        if kind == "TUPLEARRAY":
            return inner["SIZE"] * self._min_size(inner["CONTENT"], depth)
        if kind == "TUPLE":
            return sum(self._min_size(x, depth) for x in inner)
        if kind == "TYPENAME" and depth < 8:
            (ck, ci), = self.types.get(inner, {"UNITSTRUCT": None}).items()
            if ck == "STRUCT":
                return sum(self._min_size(v, depth + 1) for fd in ci for v in fd.values())
            if ck == "ENUM":
                return 4
            if ck == "NEWTYPESTRUCT":
                return self._min_size(ci, depth + 1)
        return 0

    @staticmethod
    def _key(k):
        return k if isinstance(k, (str, int)) else json.dumps(k)

    def _container(self, name: str, schema: str):
        try:
            return self.types[name]
        except KeyError:
            raise WireError(f"{schema}: type {name} is not in the registry") from None

    def _read_container(self, r: _Reader, name: str) -> Any:
        (kind, inner), = self._container(name, r.schema).items()
        if kind == "STRUCT":
            return {k: self._read(r, v) for field in inner for k, v in field.items()}
        if kind == "NEWTYPESTRUCT":
            return self._read(r, inner)
        if kind == "TUPLESTRUCT":
            return [self._read(r, x) for x in inner]
        if kind == "UNITSTRUCT":
            return None
        if kind == "ENUM":
            index = r.unpack("<I")
            try:
                (variant, vf), = inner[str(index)].items()
            except KeyError:
                raise WireError(f"{r.schema}: {name} has no variant {index}") from None
            if vf == "UNIT":
                return variant
            (vkind, vinner), = vf.items()
            if vkind == "NEWTYPE":
                value = self._read(r, vinner)
            elif vkind == "TUPLE":
                value = [self._read(r, x) for x in vinner]
            else:
                value = {k: self._read(r, v) for field in vinner for k, v in field.items()}
            return {variant: value}
        raise WireError(f"{r.schema}: container {kind} is not supported")

    def _write_str(self, out: bytearray, s: str) -> None:
        raw = s.encode()
        out += struct.pack("<Q", len(raw)) + raw

    def _write(self, out: bytearray, f, v, schema: str) -> None:
        try:
            self._write_inner(out, f, v, schema)
        except WireError:
            raise
        except (struct.error, TypeError, AttributeError, OverflowError, ValueError) as e:
            raise WireError(f"{schema}: {reprlib.repr(v)} does not fit {f}: {e}") from None

    def _write_inner(self, out: bytearray, f, v, schema: str) -> None:
        w = lambda f2, v2: self._write_inner(out, f2, v2, schema)  # noqa: E731
        if isinstance(f, str):
            if f in _INTS:
                out += struct.pack(_INTS[f], v)
            elif f == "BOOL":
                out += struct.pack("<B", 1 if v else 0)
            elif f == "STR":
                self._write_str(out, v)
            elif f == "BYTES":
                raw = bytes(v)
                out += struct.pack("<Q", len(raw)) + raw
            elif f != "UNIT":
                raise WireError(f"{schema}: format {f} is not supported")
            return
        (kind, inner), = f.items()
        if kind == "TYPENAME":
            (ck, ci), = self._container(inner, schema).items()
            if ck == "STRUCT":
                for field in ci:
                    for k, fv in field.items():
                        if k not in v:
                            raise WireError(f"{schema}: {inner} has no field {k!r}")
                        w(fv, v[k])
            elif ck == "NEWTYPESTRUCT":
                w(ci, v)
            elif ck == "TUPLESTRUCT":
                for x, item in zip(ci, v, strict=True):
                    w(x, item)
            elif ck == "ENUM":
                name = v if isinstance(v, str) else next(iter(v))
                for index, entry in ci.items():
                    if name in entry:
                        out += struct.pack("<I", int(index))
                        vf = entry[name]
                        if vf != "UNIT":
                            (vk, vi), = vf.items()
                            value = v[name]
                            if vk == "NEWTYPE":
                                w(vi, value)
                            elif vk == "TUPLE":
                                for x, item in zip(vi, value, strict=True):
                                    w(x, item)
                            else:
                                for field in vi:
                                    for k, fv in field.items():
                                        w(fv, value[k])
                        return
                raise WireError(f"{schema}: {inner} has no variant {name!r}")
        elif kind == "OPTION":
            if v is None:
                out += b"\0"
            else:
                out += b"\1"
                w(inner, v)
        elif kind == "SEQ" and isinstance(inner, str) and inner in _ARRAY:
            n, raw = _number_bytes(v, inner)
            out += struct.pack("<Q", n) + raw
        elif kind in ("SEQ", "TUPLE", "TUPLEARRAY"):
            if kind == "SEQ":
                out += struct.pack("<Q", len(v))
            elif kind == "TUPLEARRAY" and len(v) != inner["SIZE"]:
                raise WireError(f"{schema}: {len(v)} values where {inner['SIZE']} are wanted")
            items = inner if kind == "TUPLE" else [inner["CONTENT"] if kind == "TUPLEARRAY" else inner] * len(v)
            for x, item in zip(items, v):
                w(x, item)
        elif kind == "MAP":
            out += struct.pack("<Q", len(v))
            for k, item in v.items():
                w(inner["KEY"], k)
                w(inner["VALUE"], item)
        else:
            raise WireError(f"{schema}: format {kind} is not supported")

    # -- JSON: serde's own shape, but bytes as bytes --------------------------------

    def _to_json(self, name: str, value: Any) -> Any:
        return self._json(value, {"TYPENAME": name})

    def _json(self, v: Any, f) -> Any:
        """A checked body in serde_json's shape: only bytes and number sequences differ
        (lists of numbers in JSON)."""
        if isinstance(f, str):
            return list(v) if f == "BYTES" and v is not None else v
        (kind, inner), = f.items()
        if v is None:
            return None
        if kind == "TYPENAME":
            (ck, ci), = self.types[inner].items()
            if ck == "STRUCT":
                return {k: self._json(v[k], fv) for field in ci for k, fv in field.items()}
            if ck == "NEWTYPESTRUCT":
                return self._json(v, ci)
            if ck == "TUPLESTRUCT":
                return [self._json(x, fx) for fx, x in zip(ci, v)]
            if ck == "ENUM" and isinstance(v, dict):
                (name, value), = v.items()
                vf = next(e[name] for e in ci.values() if name in e)
                (vk, vi), = vf.items()
                if vk == "NEWTYPE":
                    return {name: self._json(value, vi)}
                if vk == "TUPLE":
                    return {name: [self._json(x, fx) for fx, x in zip(vi, value)]}
                return {name: {k: self._json(value[k], fv) for field in vi for k, fv in field.items()}}
            return v
        if kind == "OPTION":
            return self._json(v, inner)
        if kind == "SEQ" and isinstance(inner, str) and inner in _ARRAY:
            return _number_list(v, inner)
        if kind == "SEQ":
            return [self._json(x, inner) for x in v]
        if kind == "TUPLEARRAY":
            return [self._json(x, inner["CONTENT"]) for x in v]
        if kind == "TUPLE":
            return [self._json(x, fx) for fx, x in zip(inner, v)]
        if kind == "MAP":
            return {k: self._json(x, inner["VALUE"]) for k, x in v.items()}
        return v

    def _read_json(self, v: Any, f, schema: str) -> Any:
        """A parsed JSON value of format ``f`` in the decoded shape, checked as serde_json
        checks it: the type of every value, integer ranges, every field present (unknown
        ones ignored, as serde does), enum variants by name."""
        def bad(why: str = "") -> WireError:
            return WireError(f"{schema}: {reprlib.repr(v)} is not {_describe(f)}{why}")

        r = lambda x, fx: self._read_json(x, fx, schema)  # noqa: E731
        if isinstance(f, str):
            if f in _INTS:
                if isinstance(v, bool) or not isinstance(v, (int, float)):
                    raise bad()
                if f[0] == "F":
                    return float(v)
                if not isinstance(v, int):
                    raise bad()
                try:
                    struct.pack(_INTS[f], v)
                except struct.error:
                    raise bad(" (out of range)") from None
                return v
            want = {"BOOL": bool, "STR": str, "BYTES": list, "UNIT": type(None)}.get(f)
            if want is None:
                raise WireError(f"{schema}: format {f} is not supported")
            if not isinstance(v, want):
                raise bad()
            if f == "BYTES":
                try:
                    return bytes(v)
                except (TypeError, ValueError):
                    raise bad() from None
            return v
        (kind, inner), = f.items()
        if kind == "OPTION":
            return None if v is None else r(v, inner)
        if kind in ("SEQ", "TUPLE", "TUPLEARRAY") and not isinstance(v, list):
            raise bad()
        if kind == "SEQ" and isinstance(inner, str) and inner in _ARRAY:
            if any(isinstance(x, bool) for x in v):
                raise bad()
            try:
                return array.array(_ARRAY[inner], v)
            except (TypeError, OverflowError):
                raise bad() from None
        if kind == "SEQ":
            return [r(x, inner) for x in v]
        if kind == "TUPLE":
            if len(v) != len(inner):
                raise bad()
            return [r(x, fx) for fx, x in zip(inner, v)]
        if kind == "TUPLEARRAY":
            if len(v) != inner["SIZE"]:
                raise bad()
            return [r(x, inner["CONTENT"]) for x in v]
        if kind == "MAP":
            if not isinstance(v, dict):
                raise bad()
            return {k: r(x, inner["VALUE"]) for k, x in v.items()}
        if kind != "TYPENAME":
            raise WireError(f"{schema}: format {kind} is not supported")
        (ck, ci), = self._container(inner, schema).items()
        if ck == "STRUCT":
            return self._read_json_fields(v, ci, inner, schema)
        if ck == "NEWTYPESTRUCT":
            return r(v, ci)
        if ck == "TUPLESTRUCT":
            return r(v, {"TUPLE": ci})
        if ck == "UNITSTRUCT":
            return r(v, "UNIT")
        # An enum: a unit variant by its name, any other as {name: payload}.
        variants = {name: vf for entry in ci.values() for name, vf in entry.items()}
        if isinstance(v, str):
            if variants.get(v) != "UNIT":
                raise bad(f" (no unit variant {v!r})")
            return v
        if not (isinstance(v, dict) and len(v) == 1):
            raise bad()
        (name, value), = v.items()
        vf = variants.get(name)
        if vf is None or vf == "UNIT":
            raise bad(f" (no variant {name!r} with a payload)")
        (vk, vi), = vf.items()
        if vk == "NEWTYPE":
            return {name: r(value, vi)}
        if vk == "TUPLE":
            return {name: r(value, {"TUPLE": vi})}
        return {name: self._read_json_fields(value, vi, f"{inner}::{name}", schema)}

    def _read_json_fields(self, v: Any, fields: list, name: str, schema: str) -> dict:
        if not isinstance(v, dict):
            raise WireError(f"{schema}: {reprlib.repr(v)} is not a {name}")
        out = {}
        for field in fields:
            for k, fv in field.items():
                if k not in v:
                    raise WireError(f"{schema}: {name} has no field {k!r}")
                out[k] = self._read_json(v[k], fv, schema)
        return out


def _describe(f) -> str:
    if isinstance(f, str):
        return {"BOOL": "a bool", "STR": "a string", "BYTES": "a list of bytes",
                "UNIT": "null"}.get(f, f"a {f.lower()}")
    (kind, inner), = f.items()
    if kind == "TYPENAME":
        return f"a {inner}"
    return f"a {kind.lower()}"


@functools.cache
def contract() -> Contract:
    """The contract this package was generated with (``contract_registry.json``)."""
    text = resources.files(__package__).joinpath("contract_registry.json").read_text()
    return Contract(json.loads(text))
