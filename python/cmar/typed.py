"""The typed path: message bodies as the dataclasses of ``cmar.schemas`` rather than plain
dicts. This module owns their base classes and the conversion both ways between a
dataclass and the codec's plain data (``cmar.wire``), driven by the same registry.

    from cmar import schemas

    msg = schemas.decode(encoding, payload)        # msg.body is a schemas.Odometry
    print(msg.body.pose.x)
    body = schemas.CmdVel(linear=0.2, angular=0.0)
    encoding, payload = schemas.encode(Stamped("cmar.CmdVel", 0, 0, "me", body))

A struct is a dataclass of its fields (a field named as a Python keyword gets a trailing
``_``: ``PathRequest.from_``); an enum is a class whose variants are its dataclass
subclasses, reached as attributes: ``TaskState.Running()``, ``TaskState.Done(instance=3)``,
``TaskState.Failed("why")`` (a newtype variant's one field is ``value``, a tuple
variant's ``item0``, ``item1``...). Sequences of numbers stay as the codec gives them
(``array.array``; numpy arrays go out as they are); fixed-size arrays are lists, tuples
tuples.
"""

from __future__ import annotations

import keyword
import reprlib
from dataclasses import replace
from typing import Any, ClassVar

from cmar.wire import Stamped, WireError, contract

__all__ = ["Enum", "Struct", "decode", "encode", "layout", "plain", "py_name", "schema_class",
           "typed"]

_NUMBERS = {"U8", "U16", "U32", "U64", "I8", "I16", "I32", "I64", "F32", "F64"}
# Registry type name -> its dataclass (an enum's base class), filled as classes are made.
_CLASSES: dict[str, type] = {}


def py_name(name: str) -> str:
    """The Python attribute for a field or variant named ``name`` in the registry."""
    return name + "_" if keyword.iskeyword(name) else name


def _class(name: str) -> type:
    if name not in _CLASSES:
        import cmar.schemas  # noqa: F401  (its classes register themselves)
    try:
        return _CLASSES[name]
    except KeyError:
        raise WireError(f"type {name} has no dataclass: regenerate cmar/schemas.py "
                        "(python -m cmar.gen)") from None


def _walk(f, v, on_type, tuple_as) -> Any:
    """``v`` of format ``f`` with every value of a registry type replaced by
    ``on_type(name, value)`` and every tuple made a ``tuple_as``."""
    if isinstance(f, str) or v is None:
        return v
    (kind, inner), = f.items()
    if kind == "TYPENAME":
        return on_type(inner, v)
    if kind == "OPTION":
        return _walk(inner, v, on_type, tuple_as)
    if kind == "SEQ" and isinstance(inner, str) and inner in _NUMBERS:
        return v
    if kind in ("SEQ", "TUPLEARRAY"):
        item = inner["CONTENT"] if kind == "TUPLEARRAY" else inner
        return list(v) if isinstance(item, str) else [_walk(item, x, on_type, tuple_as) for x in v]
    if kind == "TUPLE":
        return tuple_as(_walk(fx, x, on_type, tuple_as) for fx, x in zip(inner, v))
    if kind == "MAP":
        return {k: _walk(inner["VALUE"], x, on_type, tuple_as) for k, x in v.items()}
    return v


def _from(f, v) -> Any:
    """Plain data of format ``f`` -> typed."""
    return _walk(f, v, lambda name, x: _class(name).from_body(x), tuple)


def _to(f, v) -> Any:
    """Typed -> plain data of format ``f`` (plain data inside is passed through)."""
    return _walk(f, v, lambda _, x: plain(x), list)


def _fields(fields: list) -> list[tuple[str, str, Any]]:
    """(wire name, Python name, format) of a registry field list."""
    return [(k, py_name(k), fv) for field in fields for k, fv in field.items()]


def layout(container) -> tuple[str, list]:
    """(kind, fields) of a struct or a variant's payload in the registry: STRUCT with its
    named fields, NEWTYPE with ``value``, TUPLE with ``item0``, ``item1``... or UNIT; each
    field as (wire name or None, Python name, format)."""
    if container == "UNIT":
        return "UNIT", []
    (kind, inner), = container.items()
    if kind == "STRUCT":
        return "STRUCT", _fields(inner)
    if kind in ("NEWTYPESTRUCT", "NEWTYPE"):
        return "NEWTYPE", [(None, "value", inner)]
    if kind in ("TUPLESTRUCT", "TUPLE"):
        return "TUPLE", [(None, f"item{i}", fx) for i, fx in enumerate(inner)]
    if kind == "UNITSTRUCT":
        return "UNIT", []
    raise WireError(f"container {kind} has no dataclass layout")


def _make(cls, kind: str, fields, v, what: str):
    try:
        if kind == "STRUCT":
            return cls(**{p: _from(fv, v[k]) for k, p, fv in fields})
        if kind == "NEWTYPE":
            return cls(_from(fields[0][2], v))
        if kind == "TUPLE":
            return cls(*(_from(fv, x) for (_, _, fv), x in zip(fields, v, strict=True)))
        return cls()
    except (KeyError, TypeError, ValueError) as e:
        raise WireError(f"{reprlib.repr(v)} does not fit {what}: {e}") from None


def _unmake(obj, kind: str, fields) -> Any:
    if kind == "STRUCT":
        return {k: _to(fv, getattr(obj, p)) for k, p, fv in fields}
    if kind == "NEWTYPE":
        return _to(fields[0][2], obj.value)
    if kind == "TUPLE":
        return [_to(fv, getattr(obj, p)) for _, p, fv in fields]
    return None


class Struct:
    """A Rust struct's dataclass; ``_rust`` names it in the registry."""

    _rust: ClassVar[str]

    def __init_subclass__(cls, **kw):
        super().__init_subclass__(**kw)
        _CLASSES[cls._rust] = cls

    @classmethod
    def _shape(cls):
        shape = cls.__dict__.get("_shape_cache")
        if shape is None:
            shape = layout(contract().types[cls._rust])
            cls._shape_cache = shape
        return shape

    @classmethod
    def from_body(cls, body: Any):
        """The dataclass of a body in the codec's plain shape."""
        kind, fields = cls._shape()
        return _make(cls, kind, fields, body, cls._rust)

    def to_body(self) -> Any:
        """The body in the codec's plain shape."""
        kind, fields = self._shape()
        return _unmake(self, kind, fields)


class Enum:
    """A Rust enum: the class itself, with one dataclass subclass per variant (whose
    ``_variant`` names it), reached as an attribute of the enum."""

    _rust: ClassVar[str]
    _variant: ClassVar[str]
    _variants: ClassVar[dict[str, type]]

    def __init_subclass__(cls, **kw):
        super().__init_subclass__(**kw)
        variant = cls.__dict__.get("_variant")
        if variant is None:
            cls._variants = {}
            _CLASSES[cls._rust] = cls
            return
        enum = _CLASSES[cls._rust]
        enum._variants[variant] = cls
        setattr(enum, py_name(variant), cls)
        cls.__qualname__ = f"{enum.__qualname__}.{py_name(variant)}"

    @classmethod
    def _shapes(cls) -> dict:
        enum = _CLASSES[cls._rust]
        shapes = enum.__dict__.get("_shapes_cache")
        if shapes is None:
            shapes = {name: layout(vf) for entry in contract().types[cls._rust]["ENUM"].values()
                      for name, vf in entry.items()}
            enum._shapes_cache = shapes
        return shapes

    @classmethod
    def from_body(cls, body: Any):
        """The variant's dataclass of a body in the codec's plain shape: a unit variant's
        name, or ``{name: payload}``."""
        if isinstance(body, str):
            name, value = body, None
        elif isinstance(body, dict) and len(body) == 1:
            (name, value), = body.items()
        else:
            raise WireError(f"{cls._rust}: {reprlib.repr(body)} is not a variant")
        variants = _CLASSES[cls._rust]._variants
        if name not in variants:
            raise WireError(f"{cls._rust} has no variant {name!r}")
        kind, fields = cls._shapes()[name]
        if (kind == "UNIT") != isinstance(body, str):
            raise WireError(f"{reprlib.repr(body)} does not fit {cls._rust}::{name}")
        return _make(variants[name], kind, fields, value, f"{cls._rust}::{name}")

    def to_body(self) -> Any:
        """The body in the codec's plain shape."""
        kind, fields = self._shapes()[self._variant]
        if kind == "UNIT":
            return self._variant
        return {self._variant: _unmake(self, kind, fields)}


def schema_class(schema: str) -> type:
    """The dataclass of schema ``schema``'s body (``cmar.Odometry`` -> ``Odometry``)."""
    return _class(contract()._body_type(schema))


def typed(msg: Stamped) -> Stamped:
    """``msg`` with its body as its schema's dataclass."""
    return replace(msg, body=schema_class(msg.schema).from_body(msg.body))


def plain(body: Any) -> Any:
    """A dataclass body in the codec's plain shape; plain data as it is."""
    return body.to_body() if isinstance(body, (Struct, Enum)) else body


def decode(encoding: str, payload: bytes, expected: str | None = None) -> Stamped:
    """``cmar.wire``'s decode, the body as its schema's dataclass."""
    return typed(contract().decode(encoding, payload, expected))


def encode(msg: Stamped, fmt: str = "bincode") -> tuple[str, bytes]:
    """``cmar.wire``'s encode of a message whose body is a dataclass (or plain data)."""
    return contract().encode(replace(msg, body=plain(msg.body)), fmt)
