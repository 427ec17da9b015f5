"""`cmar view` seen by another implementation of the Foxglove WebSocket protocol: a
`websockets` client connects before an episode starts, receives the advertised
channels, subscribes to all of them, and during a zenoh episode gets camera, grid,
scene and log messages, each decoded by the protobuf classes Foxglove publishes
(`foxglove-schemas-protobuf`). The `--mcap` file of the same channels is read back with
the `mcap` package. Needs the `cmar` binary that `cargo test --profile ci` builds
(skipped outside CI without it)."""

import json
import os
import signal
import socket
import struct
import subprocess
import threading
import time
from pathlib import Path

import pytest

websockets_client = pytest.importorskip("websockets.sync.client")
pytest.importorskip("foxglove_schemas_protobuf")
mcap_reader = pytest.importorskip("mcap.reader")
import importlib  # noqa: E402

REPO = Path(__file__).resolve().parents[2]
CMAR = REPO / "target" / "ci" / "cmar"
SUBPROTOCOL = "foxglove.sdk.v1"


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def message_class(schema_name: str):
    """`foxglove.RawImage` -> foxglove_schemas_protobuf.RawImage_pb2.RawImage."""
    name = schema_name.split(".", 1)[1]
    return getattr(importlib.import_module(f"foxglove_schemas_protobuf.{name}_pb2"), name)


@pytest.fixture(scope="module")
def viewed(tmp_path_factory):
    if not CMAR.is_file():
        assert os.environ.get("CI") != "true", f"{CMAR} is missing under CI=true"
        pytest.skip(f"{CMAR} is not built (cargo test --profile ci builds it)")
    zport, wport = free_port(), free_port()
    endpoint = f"tcp/127.0.0.1:{zport}"
    mcap_path = tmp_path_factory.mktemp("view") / "view.mcap"
    view = subprocess.Popen(
        [str(CMAR), "view", "--endpoint", endpoint, "--port", str(wport), "--mcap", str(mcap_path)],
        cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        line = view.stderr.readline()
        assert "Foxglove WebSocket server on" in line, line
        with websockets_client.connect(f"ws://127.0.0.1:{wport}", subprotocols=[SUBPROTOCOL],
                                       max_size=None, open_timeout=10) as ws:
            assert ws.subprotocol == SUBPROTOCOL
            channels, info = {}, None
            deadline = time.time() + 10
            # Every channel is advertised when the viewer starts, before any robot exists.
            while len(channels) < 14 and time.time() < deadline:
                msg = json.loads(ws.recv(timeout=10))
                if msg["op"] == "serverInfo":
                    info = msg
                elif msg["op"] == "advertise":
                    for ch in msg["channels"]:
                        channels[ch["id"]] = ch
            subs = {i + 1: cid for i, cid in enumerate(sorted(channels))}
            ws.send(json.dumps({"op": "subscribe", "subscriptions": [
                {"id": sid, "channelId": cid} for sid, cid in subs.items()]}))
            received, stop = [], threading.Event()

            def read():
                while not stop.is_set():
                    try:
                        frame = ws.recv(timeout=0.2)
                    except TimeoutError:
                        continue
                    except Exception:
                        return
                    if isinstance(frame, bytes) and frame[0] == 1:
                        sid, log_time = struct.unpack_from("<IQ", frame, 1)
                        received.append((channels[subs[sid]], log_time, frame[13:]))

            reader = threading.Thread(target=read)
            reader.start()
            # The episode's own router comes up at `endpoint`; the viewer is already waiting.
            episode = subprocess.run(
                [str(CMAR), "episode", "--executor", "zenoh", "--endpoint", endpoint,
                 "--target", "mug", "--seed", "0"],
                cwd=REPO, capture_output=True, text=True, timeout=300)
            time.sleep(1.0)
            stop.set()
            reader.join()
        view.send_signal(signal.SIGINT)
        out, err = view.communicate(timeout=30)
    finally:
        if view.poll() is None:
            view.kill()
    assert episode.returncode == 0, episode.stderr[-2000:]
    assert view.returncode == 0, err[-2000:]
    return info, channels, received, out, mcap_path, episode.stdout


def test_the_advertised_channels_name_foxgloves_schemas(viewed):
    info, channels, _, _, _, _ = viewed
    assert info is not None and info["name"].startswith("cmar")
    by_topic = {c["topic"]: c for c in channels.values()}
    expected = {
        "/camera/rgb": "foxglove.RawImage", "/camera/depth": "foxglove.RawImage",
        "/camera/calibration": "foxglove.CameraCalibration", "/tf": "foxglove.FrameTransforms",
        "/robot/path": "foxglove.PosesInFrame", "/map/bev": "foxglove.Grid",
        "/map/graph": "foxglove.SceneUpdate", "/map/rooms": "foxglove.SceneUpdate",
        "/map/frontiers": "foxglove.SceneUpdate", "/f3dsg": "foxglove.SceneUpdate",
        "/perception/objects": "foxglove.SceneUpdate", "/actuation/goal": "foxglove.SceneUpdate",
        "/planner/decisions": "foxglove.Log", "/status": "foxglove.Log",
    }
    assert {t: by_topic[t]["schemaName"] for t in expected} == expected
    assert all(c["encoding"] == "protobuf" for c in channels.values())


def test_an_episode_arrives_as_camera_grid_scene_and_log_messages(viewed):
    _, _, received, out, _, episode_out = viewed
    assert "success true" in episode_out, episode_out
    decoded = {}
    for ch, _, payload in received:
        msg = message_class(ch["schemaName"])()
        msg.ParseFromString(payload)
        decoded.setdefault(ch["topic"], []).append(msg)
    rgb = decoded["/camera/rgb"][-1]
    assert (rgb.width, rgb.height, rgb.encoding) == (160, 120, "rgb8")
    assert len(rgb.data) == 160 * 120 * 3
    depth = decoded["/camera/depth"][-1]
    assert depth.encoding == "16UC1" and len(depth.data) == 160 * 120 * 2
    grid = decoded["/map/bev"][-1]
    assert grid.cell_stride == 1 and [f.name for f in grid.fields] == ["occupancy"]
    assert len(grid.data) == grid.row_stride * (len(grid.data) // grid.row_stride)
    occupied = sum(1 for v in grid.data if v == 2)
    assert occupied > 100, "the map has walls"
    areas = [e for s in decoded["/f3dsg"] for e in s.entities]
    assert any(e.cubes and "area" in e.texts[0].text for e in areas if e.texts)
    rooms = [t.text for s in decoded["/map/rooms"] for e in s.entities for t in e.texts]
    assert any(":" in r for r in rooms), "rooms are named from the F3DSG"
    decisions = [m.message for m in decoded["/planner/decisions"]]
    # The viewer may join a few ticks late; every decision it saw names its step and reason.
    assert decisions and all(d.startswith("step ") and " — " in d for d in decisions), decisions
    status = [m.message for m in decoded["/status"]]
    assert any(s.startswith("task done") for s in status), status
    poses = decoded["/robot/path"][-1].poses
    assert len(poses) > 10
    assert "0 refused" in out, out


def test_the_mcap_file_holds_the_same_channels_for_offline_viewing(viewed):
    _, _, received, _, mcap_path, _ = viewed
    counts = {}
    with open(mcap_path, "rb") as f:
        reader = mcap_reader.make_reader(f)
        for schema, channel, message in reader.iter_messages():
            assert schema.encoding == "protobuf" and channel.message_encoding == "protobuf"
            msg = message_class(schema.name)()
            msg.ParseFromString(message.data)
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
    # The file has everything the viewer logged, the client what reached it after it
    # subscribed; both saw the whole episode.
    live = {}
    for ch, _, _ in received:
        live[ch["topic"]] = live.get(ch["topic"], 0) + 1
    for topic in ("/camera/rgb", "/map/bev", "/f3dsg", "/planner/decisions"):
        assert counts.get(topic, 0) >= live.get(topic, 0) > 0, (topic, counts, live)
