"""The node helper and the examples against a real episode: `cmar episode --executor
zenoh` (every node in its own zenoh session, through its own router), followed to its
end by `python/examples/task_client.py` while `map_watcher.py` saves its map; and two Python nodes over a `cmar router`, with
garbage under a valid encoding string counted and dropped. Needs the `cmar` binary that
`cargo test --profile ci` builds (skipped outside CI without it)."""

import os
import socket
import struct
import subprocess
import sys
import time
import zlib
from pathlib import Path

import pytest
import zenoh

from cmar.node import Node

REPO = Path(__file__).resolve().parents[2]
CMAR = REPO / "target" / "ci" / "cmar"


def need_cmar():
    if not CMAR.is_file():
        assert os.environ.get("CI") != "true", f"{CMAR} is missing under CI=true"
        pytest.skip(f"{CMAR} is not built (cargo test --profile ci builds it)")


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def wait_listening(port: int, proc: subprocess.Popen, limit: float = 30.0) -> None:
    deadline = time.monotonic() + limit
    while time.monotonic() < deadline:
        assert proc.poll() is None, "cmar exited before its router listened"
        try:
            socket.create_connection(("127.0.0.1", port), timeout=0.2).close()
            return
        except OSError:
            time.sleep(0.1)
    raise AssertionError(f"nothing listens on {port}")


def test_the_task_client_example_follows_a_zenoh_episode_to_its_end():
    need_cmar()
    port = free_port()
    episode = subprocess.Popen(
        [str(CMAR), "episode", "--executor", "zenoh", "--endpoint", f"tcp/127.0.0.1:{port}",
         "--planner", "cmar", "--target", "fork", "--seed", "2"],
        cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    png = Path(os.environ.get("TMPDIR", "/tmp")) / f"cmar-bev-{os.getpid()}.png"
    env = {**os.environ, "PYTHONPATH": str(REPO / "python")}
    try:
        wait_listening(port, episode)
        watcher = subprocess.Popen(
            [sys.executable, str(REPO / "python/examples/map_watcher.py"), "--count", "2",
             "--out", str(png), "--connect", f"tcp/127.0.0.1:{port}"],
            cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
        client = subprocess.run(
            [sys.executable, str(REPO / "python/examples/task_client.py"), "fork", "--no-ask",
             "--connect", f"tcp/127.0.0.1:{port}"],
            cwd=REPO, capture_output=True, text=True, timeout=240, env=env)
        out, _ = episode.communicate(timeout=120)
        saved, err = watcher.communicate(timeout=30)
    finally:
        episode.kill()
    assert client.returncode == 0, client.stdout + client.stderr
    lines = client.stdout.strip().splitlines()
    assert lines[-1].startswith("step ") and "Done" in lines[-1], lines
    # The watcher left mid-episode: a node outside the graph, which the episode outlives.
    assert "success true" in out, out
    # The map watcher saved the BEV twice; the PNG is the size it said, every row there.
    assert watcher.returncode == 0, saved + err
    said = saved.strip().splitlines()
    assert len(said) == 2, said
    w, h = (int(x) for x in said[-1].split(": ")[1].split(" cells")[0].split(" x "))
    data = png.read_bytes()
    assert data.startswith(b"\x89PNG\r\n\x1a\n")
    assert struct.unpack(">II", data[16:24]) == (w, h)
    idat = data.index(b"IDAT")
    (length,) = struct.unpack(">I", data[idat - 4:idat])
    assert len(zlib.decompress(data[idat + 4:idat + 4 + length])) == (w + 1) * h
    png.unlink()


def test_two_python_nodes_over_a_router_and_garbage_dropped():
    need_cmar()
    port = free_port()
    router = subprocess.Popen([str(CMAR), "router", "--endpoint", f"tcp/127.0.0.1:{port}"],
                              cwd=REPO, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        wait_listening(port, router)
        ep = f"tcp/127.0.0.1:{port}"
        got = []
        with Node("watcher", connect=ep) as a, Node("teleop", connect=ep) as b:
            a.subscribe("actuation/cmd_vel", got.append)
            time.sleep(0.5)
            b.publish("actuation/cmd_vel", {"linear": 0.25, "angular": -0.5})
            # Random bytes under the key's own encoding string: dropped and counted.
            b.session.put("cmar/fetch/actuation/cmd_vel", os.urandom(7),
                          encoding="application/bincode;cmar.CmdVel/2")
            deadline = time.monotonic() + 5
            while (not got or not a.dropped) and time.monotonic() < deadline:
                time.sleep(0.05)
            alive = [str(r.ok.key_expr) for r in
                     a.session.liveliness().get("cmar/fetch/alive/**", timeout=2) if r.ok]
        assert [m.body for m in got] == [{"linear": 0.25, "angular": -0.5}]
        assert got[0].source == "teleop" and got[0].schema == "cmar.CmdVel"
        assert a.dropped == {"cmar/fetch/actuation/cmd_vel": 1}
        assert "cmar/fetch/alive/teleop" in alive, alive
    finally:
        router.terminate()
        router.wait(timeout=10)
