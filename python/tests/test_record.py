"""`cmar episode --executor zenoh --record FILE` read back by another implementation, the
`mcap` package: every message is present (the file's statistics, the recorder's own
count) and decodes by its schema with this package's codec; the schema records name the
cmar schemas and the attached registry the contract version; a file cut short reads up
to its last complete chunk. `cmar replay` publishes the recording again, byte for byte
and in order per key, leaving the robot's commands out, and refuses a recording of
another contract version by name. Needs the `cmar` binary that `cargo test --profile ci`
builds (skipped outside CI without it)."""

import io
import json
import os
import re
import socket
import subprocess
import threading
import time
from pathlib import Path

import pytest

mcap_reader = pytest.importorskip("mcap.reader")
from mcap.records import Chunk, Message  # noqa: E402
from mcap.stream_reader import StreamReader  # noqa: E402

from cmar import wire  # noqa: E402

REPO = Path(__file__).resolve().parents[2]
CMAR = REPO / "target" / "ci" / "cmar"


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    if not CMAR.is_file():
        assert os.environ.get("CI") != "true", f"{CMAR} is missing under CI=true"
        pytest.skip(f"{CMAR} is not built (cargo test --profile ci builds it)")
    path = tmp_path_factory.mktemp("record") / "fork2.mcap"
    run = subprocess.run(
        [str(CMAR), "episode", "--executor", "zenoh", "--planner", "cmar", "--target", "fork",
         "--seed", "2", "--record", str(path)],
        cwd=REPO, capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr[-2000:]
    assert "success true" in run.stdout, run.stdout
    said = re.search(r"recorded (\d+) messages on (\d+) keys", run.stderr)
    assert said, run.stderr[-2000:]
    return path, int(said.group(1)), int(said.group(2))


def stream_messages(data: bytes) -> list:
    """(topic, sequence, payload) in file order, as far as the bytes go."""
    channels, out = {}, []
    try:
        for record in StreamReader(io.BytesIO(data)).records:
            if hasattr(record, "topic") and hasattr(record, "message_encoding"):
                channels[record.id] = record.topic
            elif isinstance(record, Message):
                out.append((channels[record.channel_id], record.sequence, bytes(record.data)))
    except Exception:  # the cut: a record longer than the bytes left
        pass
    return out


def test_every_recorded_message_is_there_and_decodes_by_its_schema(recording):
    path, said, keys = recording
    contract = wire.contract()
    with open(path, "rb") as f:
        reader = mcap_reader.make_reader(f)
        header = reader.get_header()
        assert header.profile == "cmar"
        summary = reader.get_summary()
        assert summary.statistics.message_count == said
        assert len({c.topic for c in summary.channels.values()}) == keys
        attachments = list(reader.iter_attachments())
        registry = json.loads(bytes(attachments[0].data))
        assert attachments[0].name == "contract_registry.json"
        meta = {m.name: m.metadata for m in reader.iter_metadata()}
        assert meta["cmar"]["contract_version"] == str(registry["contract_version"])
        seen, topics = 0, {}
        for schema, channel, message in reader.iter_messages():
            stamped = contract.decode(channel.message_encoding, bytes(message.data))
            assert schema.encoding == "cmar-contract"
            assert schema.name.split("/")[0] == stamped.schema, (schema.name, stamped.schema)
            assert json.loads(schema.data)["contract_version"] == registry["contract_version"]
            topics[channel.topic] = stamped
            seen += 1
    assert seen == said
    root = "cmar/fetch"
    for key in ("sensors/odom", "sensors/head_camera/frame", "perception/objects", "map/bev",
                "reasoning/plan", "actuation/cmd_vel", "task/status"):
        assert any(t.startswith(f"{root}/{key}") for t in topics), (key, sorted(topics))
    final = topics[f"{root}/task/status"].body
    assert "Done" in json.dumps(final, default=str), final


def test_a_file_cut_short_reads_up_to_its_last_complete_chunk(recording):
    path, said, _ = recording
    data = path.read_bytes()
    with open(path, "rb") as f:
        chunks = sorted(mcap_reader.make_reader(f).get_summary().chunk_indexes,
                        key=lambda c: c.chunk_start_offset)
    assert len(chunks) >= 2, "the recorder closes a chunk every second"
    whole = stream_messages(data)
    assert len(whole) == said
    last = chunks[-2]
    end = last.chunk_start_offset + last.chunk_length
    upto = stream_messages(data[:end])
    assert 0 < len(upto) < said
    assert upto == whole[: len(upto)], "a prefix of the recording, in order"
    # Half of the next chunk adds nothing and loses nothing.
    nxt = chunks[-1]
    cut = nxt.chunk_start_offset + nxt.chunk_length // 2
    assert stream_messages(data[:cut]) == upto
    # What was read came out of zstd chunks.
    compressions = []
    try:
        for r in StreamReader(io.BytesIO(data[:end]), emit_chunks=True).records:
            if isinstance(r, Chunk):
                compressions.append(r.compression)
    except Exception:  # the cut
        pass
    assert compressions and set(compressions) == {"zstd"}, compressions


COMMANDS = ("actuation/cmd_vel", "actuation/head", "actuation/articulate", "actuation/goal",
            "task/request", "safety/estop")


def session(mode: str, key: str, endpoint: str):
    zenoh = pytest.importorskip("zenoh")
    c = zenoh.Config()
    c.insert_json5("mode", json.dumps(mode))
    c.insert_json5(key, json.dumps([endpoint]))
    c.insert_json5("scouting/multicast/enabled", "false")
    return zenoh.open(c)


def test_replay_publishes_every_recorded_message_but_the_robot_commands(recording):
    path, said, _ = recording
    with open(path, "rb") as f:
        recorded = [(c.topic, c.message_encoding, bytes(m.data))
                    for _, c, m in mcap_reader.make_reader(f).iter_messages(log_time_order=False)]
    assert len(recorded) == said
    expected = [r for r in recorded if not r[0].split("/", 2)[2] in COMMANDS]
    assert 0 < len(expected) < len(recorded), "an episode has commands and more"
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        endpoint = f"tcp/127.0.0.1:{s.getsockname()[1]}"
    router = session("router", "listen/endpoints", endpoint)
    got, lock = [], threading.Lock()

    def keep(sample):
        with lock:
            got.append((str(sample.key_expr), str(sample.encoding), sample.payload.to_bytes()))

    sub = router.declare_subscriber("cmar/**", keep)
    try:
        run = subprocess.run([str(CMAR), "replay", str(path), "--rate", "max", "--endpoint",
                              endpoint], cwd=REPO, capture_output=True, text=True, timeout=120)
        assert run.returncode == 0, run.stderr[-2000:]
        assert f"replayed {len(expected)} messages" in run.stdout, run.stdout
        assert f"{len(recorded) - len(expected)} robot commands left out" in run.stdout
        deadline = time.time() + 10
        while time.time() < deadline and len(got) < len(expected):
            time.sleep(0.05)
    finally:
        sub.undeclare()
        router.close()
    assert len(got) == len(expected)
    for topic in {t for t, _, _ in expected}:
        assert [g for g in got if g[0] == topic] == [e for e in expected if e[0] == topic], topic


def test_a_recording_of_another_contract_version_is_refused_by_name(tmp_path):
    from mcap.writer import Writer

    path = tmp_path / "old.mcap"
    with open(path, "wb") as f:
        w = Writer(f)
        w.start(profile="cmar")
        w.add_metadata("cmar", {"robot": "fetch", "contract_version": "999", "keys": "cmar/fetch/**"})
        schema = w.register_schema("cmar.Odometry/1", "cmar-contract", b"{}")
        channel = w.register_channel("cmar/fetch/sensors/odom", "application/bincode;cmar.Odometry/1",
                                     schema)
        w.add_message(channel, log_time=1, publish_time=1, data=b"\x00" * 8)
        w.finish()
    if not CMAR.is_file():
        pytest.skip(f"{CMAR} is not built")
    run = subprocess.run([str(CMAR), "replay", str(path), "--rate", "max"], cwd=REPO,
                         capture_output=True, text=True, timeout=60)
    assert run.returncode != 0
    assert "recorded under contract version 999" in run.stderr, run.stderr
    assert "replayed" not in run.stdout


def test_replay_into_mapping_reproduces_every_map_message_byte_for_byte(recording):
    path, _, _ = recording
    with open(path, "rb") as f:
        maps = sum(1 for _, c, _ in mcap_reader.make_reader(f).iter_messages()
                   if c.topic.endswith(("/map/bev", "/map/topology")))
    assert maps > 0
    run = subprocess.run([str(CMAR), "replay", str(path), "--into", "mapping"], cwd=REPO,
                         capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr[-2000:]
    assert f"mapping: {maps} of {maps} recorded outputs reproduced byte for byte" in run.stdout, \
        run.stdout
    refused = subprocess.run([str(CMAR), "replay", str(path), "--into", "actuation"], cwd=REPO,
                             capture_output=True, text=True, timeout=60)
    assert refused.returncode != 0
    assert "it queries cmar/fetch/map/path" in refused.stderr, refused.stderr


def test_replay_into_mapping_names_a_map_message_that_differs(recording, tmp_path):
    """One bit of one recorded map (the 5th BEV) flipped: the re-run says where."""
    from mcap.writer import Writer

    path, _, _ = recording
    changed = tmp_path / "changed.mcap"
    with open(path, "rb") as f, open(changed, "wb") as out:
        reader = mcap_reader.make_reader(f)
        header = reader.get_header()
        w = Writer(out)
        w.start(profile=header.profile, library="test")
        for name, meta in ((m.name, m.metadata) for m in reader.iter_metadata()):
            w.add_metadata(name, meta)
        schemas, channels, bevs = {}, {}, 0
        for schema, channel, message in reader.iter_messages(log_time_order=False):
            if schema.id not in schemas:
                schemas[schema.id] = w.register_schema(schema.name, schema.encoding, schema.data)
            if channel.id not in channels:
                channels[channel.id] = w.register_channel(channel.topic, channel.message_encoding,
                                                          schemas[schema.id])
            data = bytearray(message.data)
            if channel.topic.endswith("/map/bev"):
                bevs += 1
                if bevs == 5:
                    data[-1] ^= 1
            w.add_message(channels[channel.id], log_time=message.log_time,
                          publish_time=message.publish_time, data=bytes(data),
                          sequence=message.sequence)
        w.finish()
    run = subprocess.run([str(CMAR), "replay", str(changed), "--into", "mapping"], cwd=REPO,
                         capture_output=True, text=True, timeout=300)
    assert run.returncode != 0
    assert "mapping's output #5 on cmar/fetch/map/bev" in run.stderr, run.stderr
    assert "differs from the recording" in run.stderr, run.stderr


def test_replay_into_runs_the_node_with_the_parameters_the_episode_recorded(tmp_path):
    """An episode mapped at 8 cm re-runs exactly under `--into` with no `--params` (the
    default maps at 5 cm, which would differ in every grid): the recording carries the
    parameters, and the planner, it ran with."""
    if not CMAR.is_file():
        assert os.environ.get("CI") != "true", f"{CMAR} is missing under CI=true"
        pytest.skip(f"{CMAR} is not built")
    text = (REPO / "config" / "cmar.toml").read_text()
    assert "resolution = 0.05" in text
    params = tmp_path / "coarse.toml"
    params.write_text(text.replace("resolution = 0.05", "resolution = 0.08", 1))
    path = tmp_path / "coarse.mcap"
    run = subprocess.run(
        [str(CMAR), "episode", "--executor", "zenoh", "--planner", "greedy", "--target", "fork",
         "--seed", "2", "--params", str(params), "--record", str(path)],
        cwd=REPO, capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr[-2000:]
    with open(path, "rb") as f:
        reader = mcap_reader.make_reader(f)
        attached = {a.name: bytes(a.data).decode() for a in reader.iter_attachments()}
    assert "resolution = 0.08" in attached["params.toml"]
    assert attached["planner.txt"] == "greedy"
    with open(path, "rb") as f:
        maps = sum(1 for _, c, _ in mcap_reader.make_reader(f).iter_messages()
                   if c.topic.endswith(("/map/bev", "/map/topology")))
    again = subprocess.run([str(CMAR), "replay", str(path), "--into", "mapping"], cwd=REPO,
                           capture_output=True, text=True, timeout=300)
    assert again.returncode == 0, again.stderr[-2000:]
    assert "with the parameters recorded in" in again.stderr, again.stderr
    assert f"mapping: {maps} of {maps} recorded outputs reproduced byte for byte" in again.stdout
