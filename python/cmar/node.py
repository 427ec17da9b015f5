"""A cmar node in Python over ``eclipse-zenoh``: typed publish, subscribe and query on
one robot's keys, with the contract's codec, and the liveliness token every node holds.

    from cmar.node import Node

    with Node("dashboard", robot="fetch", connect="tcp/127.0.0.1:7447") as node:
        node.subscribe("task/status", lambda msg: print(msg.body))
        node.publish("task/request", {"task": "Ios", "target": {"Category": "mug"},
                                      "step_limit": 50})

Bodies are the codec's plain data (``cmar.wire``); ``typed=True`` hands them to the
callback as the dataclasses of ``cmar.schemas`` instead, and ``publish`` takes either.

A node of your own runs by the wall clock: it publishes when it likes, and the graph's
nodes take its messages as they come. ``tick_done`` publishes the tick marker a node
must send after each tick under the simulated clock (``docs/CONTRACT.md``, "Ticks").
"""

from __future__ import annotations

import json
import logging
from pathlib import Path
from typing import Any, Callable

import zenoh

from cmar.keys import Keys, check_id
from cmar.typed import plain, typed as to_typed
from cmar.wire import Stamped, WireError, contract

log = logging.getLogger("cmar.node")


def zenoh_config(connect: str | None, certs: Path | None = None, identity: str = "laptop",
                 config_file: Path | None = None) -> zenoh.Config:
    """A client of the robot's router at ``connect``; with ``certs`` (a ``cmar certs``
    directory) over TLS with mutual authentication and ``identity``'s password. With
    ``config_file`` (e.g. ``config/zenoh/robot-peer.json5``) the file's settings instead
    of a plain client's, its endpoints replaced by ``connect`` when that is given."""
    if config_file is not None:
        config = zenoh.Config.from_file(str(config_file))
        if connect:
            config.insert_json5("connect/endpoints", json.dumps([connect]))
    else:
        if not connect:
            raise WireError("a zenoh client needs an endpoint to connect to")
        config = zenoh.Config()
        config.insert_json5("mode", '"client"')
        config.insert_json5("scouting/multicast/enabled", "false")
        config.insert_json5("connect/endpoints", json.dumps([connect]))
        # Wait up to 10 s for the router (it may be starting too), then fail with the reason.
        config.insert_json5("connect/timeout_ms", "10000")
    if certs is not None:
        def need(name: str) -> str:
            path = Path(certs) / name
            if not path.is_file():
                raise WireError(f"{path} is missing (cmar certs issue {identity} --dir {certs})")
            return str(path)
        cert, key = need(f"{identity}.pem"), need(f"{identity}.key")
        tls = {"root_ca_certificate": need("ca.pem"), "enable_mtls": True,
               "verify_name_on_connect": True, "connect_private_key": key,
               "connect_certificate": cert, "listen_private_key": key,
               "listen_certificate": cert}
        password = Path(need(f"{identity}.password")).read_text().strip()
        if not password:
            raise WireError(f"{certs}/{identity}.password is empty")
        config.insert_json5("transport/link/tls", json.dumps(tls))
        config.insert_json5("transport/auth/usrpwd",
                            json.dumps({"user": identity, "password": password}))
    return config


class Node:
    """One node's zenoh session on robot ``robot``'s keys, as ``name``.

    ``config`` is a zenoh config of your own in place of a client of ``connect``.
    ``announce=False`` holds the liveliness token back until ``announce()``, to be called
    once every subscription is declared: whoever waits for the token then misses nothing.
    ``block=True`` makes a congested link hold a publication back rather than drop it, as
    the Rust nodes' publishers do under the simulated clock (by the wall clock they drop).
    """

    def __init__(self, name: str, robot: str = "fetch", connect: str = "tcp/127.0.0.1:7447",
                 certs: Path | None = None, identity: str = "laptop", *,
                 config: zenoh.Config | None = None, announce: bool = True, block: bool = False):
        self.name = check_id(name)
        self.keys = Keys(robot)
        self.contract = contract()
        self.session = zenoh.open(config if config is not None
                                  else zenoh_config(connect, certs, identity))
        self._token = None
        self._subs: list = []
        self._pubs: dict[str, Any] = {}
        self._congestion = zenoh.CongestionControl.BLOCK if block else zenoh.CongestionControl.DROP
        self._seqs: dict[str, int] = {}
        self.dropped: dict[str, int] = {}
        if announce:
            self.announce()

    def announce(self) -> None:
        """Declares the node's liveliness token ``cmar/<robot>/alive/<name>`` (once)."""
        if self._token is None:
            self._token = self.session.liveliness().declare_token(self.keys.node("alive", self.name))

    def __enter__(self) -> "Node":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        self._subs.clear()
        self._pubs.clear()
        if self._token is not None:
            self._token.undeclare()
            self._token = None
        self.session.close()

    def _put(self, key: str, payload: bytes, encoding: str) -> None:
        pub = self._pubs.get(key)
        if pub is None:
            pub = self._pubs[key] = self.session.declare_publisher(
                key, congestion_control=self._congestion)
        pub.put(payload, encoding=encoding)

    def _drop(self, key: str, e: Exception) -> None:
        n = self.dropped.get(key, 0)
        if n == 0:
            log.warning("dropping payload on %s: %s (further drops are counted)", key, e)
        self.dropped[key] = n + 1

    def subscribe(self, suffix: str, callback: Callable[[Stamped], Any], typed: bool = False) -> None:
        """``callback`` gets every message on ``cmar/<robot>/<suffix>``, decoded (with
        ``typed``, its body as its schema's dataclass); a payload that does not fit the
        key's schema is counted in ``dropped`` and logged once per key."""
        key = self.keys.key(suffix)
        schema = self.keys.schema_of(key)

        def on_sample(sample) -> None:
            try:
                msg = self.contract.decode(str(sample.encoding), sample.payload.to_bytes(), schema)
                if typed:
                    msg = to_typed(msg)
            except WireError as e:
                self._drop(key, e)
                return
            callback(msg)

        self._subs.append(self.session.declare_subscriber(key, on_sample))

    def publish(self, suffix: str, body: Any, tick: int = 0, fmt: str = "bincode") -> None:
        """Puts ``body`` (plain data or a ``cmar.schemas`` dataclass) on
        ``cmar/<robot>/<suffix>`` under the key's schema."""
        key = self.keys.key(suffix)
        schema = self.keys.schema_of(key)
        seq = self._seqs.get(key, 0)
        enc, payload = self.contract.encode(Stamped(schema, tick, seq, self.name, plain(body)), fmt)
        # Counted once encoded: a body that does not fit takes no seq.
        self._seqs[key] = seq + 1
        self._put(key, payload, enc)

    def query(self, suffix: str, body: Any = None, timeout: float = 10.0,
              typed: bool = False) -> Stamped:
        """Asks the queryable ``cmar/<robot>/<suffix>`` (e.g. ``map/path``) with ``body``
        (plain data or a dataclass) and returns its reply (with ``typed``, its body as a
        dataclass); a WireError when there is none or it does not decode."""
        key = self.keys.key(suffix)
        request, reply = self.contract.queries[suffix]
        kwargs = {}
        if request is not None:
            enc, payload = self.contract.encode(Stamped(request, 0, 0, self.name, plain(body)))
            kwargs = {"payload": payload, "encoding": enc}
        for r in self.session.get(key, timeout=timeout, **kwargs):
            if r.ok is not None:
                msg = self.contract.decode(str(r.ok.encoding), r.ok.payload.to_bytes(), reply)
                return to_typed(msg) if typed else msg
            raise WireError(f"{key}: {r.err.payload.to_bytes().decode(errors='replace')}")
        raise WireError(f"{key}: no reply within {timeout} s")

    def tick_done(self, tick: int, counts: dict[str, int]) -> None:
        """The tick marker after tick ``tick``: how many messages it put on each key."""
        key = self.keys.node("tick", self.name)
        body = {"node": self.name, "counts": [[k, n] for k, n in sorted(counts.items())]}
        enc, payload = self.contract.encode(Stamped("cmar.TickDone", tick, tick, self.name, body))
        self._put(key, payload, enc)
