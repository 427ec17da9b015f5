"""End to end through zenoh: `cmar up --bridge pybullet` runs the Rust robot nodes and this
bridge as a separate process over one router. An IOS episode on the fixture house
succeeds (remote/3: the remote is in the closed TV-stand drawer, behind closed doors
on the way); three seeded episodes agree with the headless sim (`cmar episode
--executor zenoh`, its camera on the same Fetch head mount) within the tolerance below; a
bridge killed mid-episode ends the episode as a failure naming it, and nothing hangs.

toothbrush/5 is not the success episode: the toothbrush is in the bathroom cabinet hung
at 1.2-1.9 m, whose underside enters the real head camera's view (1.04 m up, 20° tilt,
top ray 2.6° above the horizon) only from more than 3.5 m away, i.e. from outside the
bathroom; whether it is ever detected hangs on the top pixel row (toothbrush/2, say, is
seen there by the headless renderer and not by pybullet's). Both stacks fail seed 5, so
it stays in the agreement set, where both fail.

The `cmar` binary is `$CMAR_BIN`, else `target/ci/cmar` (build it first); it runs from the
repo root and uses the venv's Python for the bridge (`$CMAR_VENV`, else `.venv`).
"""

import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[3]
CMAR = Path(os.environ.get("CMAR_BIN", REPO / "target" / "ci" / "cmar"))

# pybullet vs headless: success must agree. When the headless episode succeeds, the same
# decisions are expected (the same containers opened, so OI agrees within 1) and distance
# within 30 %. The headless run renders from the real Fetch head-camera mount that the
# pybullet camera has (0.17 m ahead of the base centre, 1.039 m up, 20° tilt: see
# `fetch_mount_params`); with its default mount at the base centre one different early
# sighting reroutes a whole episode (greedy spoon/1: OI 12 / 57.7 m vs 7 / 17.1 m). What
# is left differs a little: pybullet's Fetch collision cylinder (0.300 +- 0.005 m against
# the headless 0.30 m circle), its renderer and its kinematics; pybullet's distances come
# out up to a fifth longer with the same containers opened (the cause is not isolated:
# it grew with the shorter pure-pursuit lookahead, which turns in place more often). A
# failed episode's OI and DT only say where the stack gave up (SPL is 0 either way), so
# they are not compared. Both sides run with the look at each place off
# (`inspection.look_up_deg = 0`): with it on (the default), toothbrush/5 succeeds headless
# (OI 4, 20.98 m) and ends "nothing left to explore" in pybullet (OI 12, 83.95 m), and
# remote/3 opens 11 containers against 9; how the look composes with each camera's mount
# tilt is not yet the same in the two bridges.
# Measured (greedy, look off; headless with the Fetch mount vs pybullet; success, OI, DT):
#   toothbrush/5  False 12 68.85 m  vs  False 12 77.95 m  (both fail: compared on success)
#   spoon/1       True   7 15.73 m  vs  True   7 18.79 m  (+19.4 % DT)
#   remote/3      True  10 24.66 m  vs  True  10 24.03 m  (-2.6 % DT)
OI_TOLERANCE = 1
DT_TOLERANCE = 0.30
EPISODE_TIMEOUT = 240


def cmar(*args, timeout=EPISODE_TIMEOUT):
    if not CMAR.is_file():
        pytest.fail(f"{CMAR} not found: build it (cargo build --profile ci) or set CMAR_BIN")
    done = subprocess.run(
        [str(CMAR), *args], cwd=REPO, capture_output=True, text=True, timeout=timeout
    )
    assert done.returncode == 0, f"cmar {' '.join(args)} failed:\n{done.stderr[-3000:]}"
    lines = [l for l in done.stdout.splitlines() if l.startswith("{")]
    assert lines, f"no JSON outcome in:\n{done.stdout}\n{done.stderr[-3000:]}"
    return json.loads(lines[-1]), done.stderr


def pybullet(target, seed, params=None):
    extra = ["--params", str(params)] if params else []
    return cmar("up", "--bridge", "pybullet", "--target", target, "--seed", str(seed), "--planner", "greedy", "--json", *extra)


def with_values(tmp_path, name, values):
    """config/cmar.toml with each `key = value` line of `values` replaced."""
    text = (REPO / "config" / "cmar.toml").read_text()
    for key, value in values:
        lines = [l for l in text.splitlines() if l.startswith(f"{key} =")]
        assert len(lines) == 1, f"config/cmar.toml: expected one `{key} =` line"
        text = text.replace(lines[0], f"{key} = {value}")
    path = tmp_path / name
    path.write_text(text)
    return path


def fetch_mount_params(tmp_path):
    """config/cmar.toml with the headless camera on the real Fetch head mount, look off."""
    return with_values(tmp_path, "fetch-mount.toml",
                       (("forward_m", "0.17"), ("height_m", "1.039"), ("look_up_deg", "0.0")))


def headless(target, seed, params=None):
    extra = ["--params", str(params)] if params else []
    return cmar("episode", "--executor", "zenoh", "--target", target, "--seed", str(seed), "--planner", "greedy", "--json", *extra)


def camera_rate(stderr):
    lines = [l for l in stderr.splitlines() if "frames/s of the camera" in l]
    return lines[-1] if lines else "(no camera report)"


def test_an_ios_episode_in_pybullet_succeeds_through_zenoh():
    out, err = pybullet("remote", 3)
    print(f"\npybullet remote/3: {out}\n  {camera_rate(err)}")
    assert out["success"], out
    assert out["failure"] is None
    assert out["oi"] >= 1, "the remote is in a closed drawer"
    assert "tv_stand" in out["opened"]
    assert out["dt"] > 1.0 and out["ticks"] > 10
    assert 0.0 < out["spl"] <= 1.0
    assert out["shortest_path"] is not None and out["shortest_path"] > 0


SEEDED = [("toothbrush", 5), ("spoon", 1), ("remote", 3)]


@pytest.mark.parametrize("target,seed", SEEDED, ids=[f"{t}-{s}" for t, s in SEEDED])
def test_seeded_episodes_agree_with_the_headless_sim(target, seed, tmp_path):
    hb, _ = headless(target, seed, fetch_mount_params(tmp_path))
    pb, err = pybullet(target, seed, with_values(tmp_path, "look-off.toml", (("look_up_deg", "0.0"),)))
    print(f"\n{target}/{seed}")
    for name, o in (("headless", hb), ("pybullet", pb)):
        print(f"  {name:9} success {o['success']}  OI {o['oi']}  DT {o['dt']:.2f} m  SPL {o['spl']:.3f}"
              f"  steps {o['steps']}  ticks {o['ticks']}  wall {o['wall_s']:.2f} s  {o['failure'] or ''}")
    print(f"  {camera_rate(err)}")
    # The ground-truth shortest path is the same computation on the same grid.
    assert pb["shortest_path"] == pytest.approx(hb["shortest_path"], abs=1e-6)
    assert pb["success"] == hb["success"]
    if not hb["success"]:
        return  # see OI_TOLERANCE: a failure's OI and DT are where the stack gave up
    assert abs(pb["oi"] - hb["oi"]) <= OI_TOLERANCE
    assert pb["dt"] == pytest.approx(hb["dt"], rel=DT_TOLERANCE)


def children(pid):
    out = []
    for task in Path(f"/proc/{pid}/task").iterdir():
        text = (task / "children").read_text().split()
        out += [int(c) for c in text]
    return out


def test_a_bridge_killed_mid_episode_fails_the_episode_and_nothing_hangs():
    proc = subprocess.Popen(
        [str(CMAR), "up", "--bridge", "pybullet", "--target", "toothbrush", "--seed", "5", "--json"],
        cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )
    err_lines = []
    threading.Thread(target=lambda: err_lines.extend(proc.stderr), daemon=True).start()
    try:
        bridge = None
        deadline = time.time() + 60
        while bridge is None and time.time() < deadline:
            kids = [c for c in children(proc.pid) if "cmar_pybullet" in Path(f"/proc/{c}/cmdline").read_text()]
            bridge = kids[0] if kids else None
            time.sleep(0.1)
        assert bridge is not None, "the bridge process never started"
        # Let the episode get going (reset, world build, some ticks), then kill -9.
        time.sleep(6.0)
        assert proc.poll() is None, "the episode ended before the bridge could be killed"
        os.kill(bridge, signal.SIGKILL)
        started = time.time()
        out, _ = proc.communicate(timeout=60)
        took = time.time() - started
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    print(f"\nexit {proc.returncode} {took:.1f} s after the kill: {out.strip()}")
    assert proc.returncode == 0, "".join(err_lines)[-3000:]
    outcome = json.loads([l for l in out.splitlines() if l.startswith("{")][-1])
    assert not outcome["success"]
    assert "`sim` lost its liveliness" in outcome["failure"]
    assert took < 30, "the peers must notice the loss promptly"
