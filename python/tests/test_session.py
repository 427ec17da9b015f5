"""Sessions without a cmar router. ``cmar.node.zenoh_config``: a plain client, a config
file with its endpoint replaced, and mutual TLS with the user/password of a ``cmar certs``
identity, a missing or empty file named with the command that makes it. ``Node`` over
two loopback sessions: a token held back until ``announce()``, publishing with
``block=True``, plain and dataclass bodies in, dataclasses out with ``typed=True``."""

import json
import socket
import time
from pathlib import Path

import pytest

pytest.importorskip("zenoh")

import zenoh  # noqa: E402

from cmar import schemas  # noqa: E402
from cmar.node import Node, zenoh_config  # noqa: E402
from cmar.wire import WireError  # noqa: E402

REPO = Path(__file__).resolve().parents[2]


def test_a_plain_client_and_a_config_file():
    c = zenoh_config("tcp/10.0.0.2:7447")
    assert c.get_json("mode") == '"client"'
    assert "tcp/10.0.0.2:7447" in c.get_json("connect/endpoints")
    f = zenoh_config("tcp/10.0.0.3:7447", config_file=REPO / "config/zenoh/robot-peer.json5")
    assert "tcp/10.0.0.3:7447" in f.get_json("connect/endpoints")
    # The file's own settings stay: it retries for ever.
    assert f.get_json("connect/timeout_ms") == "-1"
    kept = zenoh_config(None, config_file=REPO / "config/zenoh/robot-peer.json5")
    assert "tcp/127.0.0.1:7447" in kept.get_json("connect/endpoints")
    with pytest.raises(WireError, match="needs an endpoint"):
        zenoh_config(None)


def test_certs_make_a_mutual_tls_client_and_a_missing_file_is_named(tmp_path):
    for name in ("ca.pem", "robot.pem", "robot.key"):
        (tmp_path / name).write_text("-----BEGIN-----\n")
    (tmp_path / "robot.password").write_text("0123abcd\n")
    config = zenoh_config("tls/localhost:7447", tmp_path, "robot")
    assert "tls/localhost:7447" in config.get_json("connect/endpoints")
    tls = "transport/link/tls/"
    assert config.get_json(tls + "enable_mtls") == "true"
    assert config.get_json(tls + "verify_name_on_connect") == "true"
    assert str(tmp_path / "robot.key") in config.get_json(tls + "connect_private_key")
    assert str(tmp_path / "robot.pem") in config.get_json(tls + "connect_certificate")
    assert str(tmp_path / "ca.pem") in config.get_json(tls + "root_ca_certificate")
    assert config.get_json("transport/auth/usrpwd/user") == '"robot"'
    assert config.get_json("transport/auth/usrpwd/password") == '"0123abcd"'
    with pytest.raises(WireError, match="laptop.pem is missing.*cmar certs issue laptop"):
        zenoh_config("tls/localhost:7447", tmp_path, "laptop")
    (tmp_path / "robot.password").write_text("\n")
    with pytest.raises(WireError, match="robot.password is empty"):
        zenoh_config("tls/localhost:7447", tmp_path, "robot")


def loopback(key: str, endpoint: str) -> zenoh.Config:
    c = zenoh.Config()
    c.insert_json5("mode", '"peer"')
    c.insert_json5(key, json.dumps([endpoint]))
    if key == "connect/endpoints":
        c.insert_json5("listen/endpoints", "[]")
    c.insert_json5("scouting/multicast/enabled", "false")
    return c


def tokens(node: Node) -> list:
    return sorted(str(r.ok.key_expr) for r in
                  node.session.liveliness().get("cmar/fetch/alive/**", timeout=1) if r.ok)


def test_a_node_announces_when_told_and_publishes_blocking():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        endpoint = f"tcp/127.0.0.1:{s.getsockname()[1]}"
    with Node("watcher", config=loopback("listen/endpoints", endpoint)) as a, \
            Node("teleop", config=loopback("connect/endpoints", endpoint),
                 announce=False, block=True) as b:
        got, typed = [], []
        a.subscribe("actuation/cmd_vel", got.append)
        a.subscribe("actuation/cmd_vel", typed.append, typed=True)
        time.sleep(0.3)
        assert tokens(a) == ["cmar/fetch/alive/watcher"]
        b.announce()
        b.announce()
        time.sleep(0.3)
        assert tokens(a) == ["cmar/fetch/alive/teleop", "cmar/fetch/alive/watcher"]
        for n in range(2):
            b.publish("actuation/cmd_vel", {"linear": 0.25 * n, "angular": 0.0}, tick=n)
        b.publish("actuation/cmd_vel", schemas.CmdVel(linear=0.5, angular=-1.0), tick=2)
        deadline = time.monotonic() + 5
        while len(typed) < 3 and time.monotonic() < deadline:
            time.sleep(0.05)
    assert [(m.tick, m.seq, m.source) for m in got] == [(0, 0, "teleop"), (1, 1, "teleop"),
                                                       (2, 2, "teleop")]
    assert got[2].body == {"linear": 0.5, "angular": -1.0}
    assert [m.body for m in typed] == [schemas.CmdVel(0.0, 0.0), schemas.CmdVel(0.25, 0.0),
                                       schemas.CmdVel(0.5, -1.0)]
