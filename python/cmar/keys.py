"""Key builders for one robot, from the contract's registry: every key under
``cmar/<robot>/`` and the schema its payloads carry (see ``docs/CONTRACT.md``)."""

from __future__ import annotations

from cmar.wire import Contract, WireError, contract

_FORBIDDEN = set("/*$#?") | {" "}


def check_id(name: str) -> str:
    """A robot or node id: one non-empty key chunk, no wildcards."""
    if not name or any(c in _FORBIDDEN for c in name):
        raise WireError(f"{name!r} is not a valid id (one key chunk, no wildcards)")
    return name


class Keys:
    """The keys of robot ``robot``: ``keys.key("sensors/odom")`` is
    ``cmar/<robot>/sensors/odom``; ``keys.node("tick", "mapping")`` a per-node key."""

    def __init__(self, robot: str, c: Contract | None = None):
        self.robot = check_id(robot)
        self.root = f"cmar/{robot}"
        self.contract = c or contract()

    def key(self, suffix: str) -> str:
        if suffix not in self.contract.keys and suffix not in self.contract.queries:
            raise WireError(f"{suffix!r} is not a key of the contract")
        return f"{self.root}/{suffix}"

    def node(self, kind: str, node: str) -> str:
        """A per-node key: ``tick``, ``memory``, ``diag`` or ``alive``."""
        template = f"{kind}/<node>"
        if template not in self.contract.keys and self.contract.liveliness != template:
            raise WireError(f"{kind!r} is not a per-node key of the contract")
        return f"{self.root}/{kind}/{check_id(node)}"

    def schema_of(self, key: str) -> str | None:
        """The schema payloads on ``key`` carry, None for a key outside the contract."""
        rest = key.removeprefix(self.root + "/")
        if rest == key:
            return None
        if rest in self.contract.keys:
            return self.contract.keys[rest]
        head, _, tail = rest.partition("/")
        return self.contract.keys.get(f"{head}/<node>") if tail and "/" not in tail else None
