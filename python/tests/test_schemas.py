"""``cmar.schemas``, the dataclasses generated from the registry: the committed file is
what ``python -m cmar.gen`` writes for the committed registry (and stops being so when
the registry changes), every type and schema has its class, and every golden payload
decodes to its dataclass and back to the same plain body and the same bincode bytes."""

import copy
import json
from dataclasses import fields, is_dataclass
from importlib import resources

import pytest

from cmar import Stamped, WireError, contract, gen, schemas
from test_wire import GOLDEN, NAMES, same, schema_of

REGISTRY = json.loads(resources.files("cmar").joinpath("contract_registry.json").read_text())


def test_schemas_py_is_what_the_registry_generates():
    assert gen.main(["--check"]) == 0, "python/cmar/schemas.py is stale: run python -m cmar.gen"
    current = gen.render(REGISTRY)
    changed = copy.deepcopy(REGISTRY)
    changed["types"]["CmdVel"]["STRUCT"].append({"lateral": "F64"})
    assert gen.render(changed) != current


def test_every_type_and_schema_has_its_dataclass():
    for name, container in REGISTRY["types"].items():
        cls = getattr(schemas, name)
        assert is_dataclass(cls) and name in cls.__doc__
        (kind, inner), = container.items()
        if kind == "STRUCT":
            wire_names = [k for field in inner for k in field]
            assert [f.name.rstrip("_") for f in fields(cls)] == wire_names
        else:
            for entry in inner.values():
                (variant, _), = entry.items()
                assert issubclass(getattr(cls, variant), cls)
    assert set(schemas.SCHEMAS) == set(contract().bodies)
    for schema, cls in schemas.SCHEMAS.items():
        assert schemas.schema_class(schema) is cls


@pytest.mark.parametrize("stem", NAMES)
def test_every_golden_payload_goes_through_its_dataclass_and_back(stem):
    c = contract()
    schema = schema_of(stem)
    for fmt, suffix in (("bincode", "bin"), ("json", "json")):
        payload = (GOLDEN / f"{stem}.{suffix}").read_bytes()
        msg = schemas.decode(c.encoding(schema, fmt), payload, expected=schema)
        assert isinstance(msg.body, schemas.SCHEMAS[schema])
        back = msg.body.to_body()
        assert same(back, c.decode(c.encoding(schema, fmt), payload).body)
        if fmt == "bincode":
            _, again = schemas.encode(msg)
            assert again == payload


def test_a_typed_body_is_built_matched_and_sent():
    s = schemas
    status = s.TaskStatus(state=s.TaskState.Done(instance=40), steps=11, reasoner_calls=0,
                          tokens=0, fallbacks=0)
    match status.state:
        case s.TaskState.Done(instance=found):
            assert found == 40
    assert repr(s.TaskState.Running()) == "TaskState.Running()"
    assert s.ArticulateAction.Open() != s.ArticulateAction.Close()
    _, payload = s.encode(Stamped("cmar.TaskStatus", 30, 2, "reasoning", status))
    assert payload == (GOLDEN / "task_status_done.bin").read_bytes()
    # A keyword field keeps a trailing underscore in Python, its own name on the wire.
    request = s.PathRequest(from_=[1.0, 2.0], goal=s.PathGoal.Object(7))
    assert request.to_body() == {"from": [1.0, 2.0], "goal": {"Object": 7}}
    assert s.PathRequest.from_body(request.to_body()) == request
    # Plain data inside a dataclass goes out as it is.
    assert s.TaskRequest("Ios", {"Category": "mug"}, 50).to_body()["target"] == {"Category": "mug"}
    for bad, match in (("Paused", "no variant"), ({"Done": 3}, "does not fit"),
                       ({"Running": None}, "does not fit"), ([1], "is not a variant")):
        with pytest.raises(WireError, match=match):
            s.TaskState.from_body(bad)
    with pytest.raises(WireError, match="CmdVel"):
        s.CmdVel.from_body({"linear": 1.0})
