"""cmar for Python: the wire contract of the cmar robot runtime.

``cmar.wire.contract()`` reads and writes every message of the contract, in bincode
and JSON, from the schema registry generated from the Rust types (``cmar contract``);
``docs/CONTRACT.md`` in the repository says which key carries which schema. Bodies are
plain data shaped as serde's JSON; ``cmar.schemas`` has a dataclass per struct and enum,
generated from the same registry (``python -m cmar.gen``), for a typed path
(``cmar.typed``). ``cmar.node.Node`` is a node over eclipse-zenoh.
"""

from cmar.wire import Contract, Stamped, WireError, contract

__all__ = ["Contract", "Stamped", "WireError", "contract"]
