"""`python -m cmar_pybullet`: run the pybullet bridge as the graph node `sim`, connected
to a cmar router, until SIGINT/SIGTERM. `cmar up --bridge pybullet` starts it this way."""

from __future__ import annotations

import argparse
import logging
import signal
import sys
import tomllib
from pathlib import Path

import zenoh
from cmar import node as cmar_node

from .node import DEFAULT_CONSUMERS, DEFAULT_MEMBERS, DEFAULT_UPSTREAMS, BridgeNode
from .sim import SimCore

REQUIRED = {
    "robot": ["id"],
    "sim": ["dt", "max_ticks"],
    "camera": ["width", "height", "hfov_deg", "max_depth", "render_every_m", "render_every_deg",
               "seen_min_pixels", "seen_max_depth", "tilt_deg"],
    "fetch": ["radius", "max_linear", "max_angular", "accel_linear", "accel_angular", "reach"],
    "planner": ["step_limit"],
}


class ParamsError(ValueError):
    pass


def load_params(path: Path) -> dict:
    """The fields of `config/cmar.toml` the bridge reads; a missing one is named."""
    try:
        params = tomllib.loads(path.read_text())
    except (OSError, tomllib.TOMLDecodeError) as e:
        raise ParamsError(f"{path}: {e}") from e
    for section, fields in REQUIRED.items():
        for f in fields:
            if f not in params.get(section, {}):
                raise ParamsError(f"{path}: [{section}] {f} is missing")
    return params


def zenoh_config(path: Path, endpoint: str | None) -> zenoh.Config:
    """The node config file's settings, connected to `endpoint` when given."""
    try:
        return cmar_node.zenoh_config(endpoint, config_file=path)
    except zenoh.ZError as e:
        raise ParamsError(f"{path}: {e}") from e


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="cmar_pybullet", description=__doc__)
    ap.add_argument("--params", type=Path, default=Path("config/cmar.toml"))
    ap.add_argument("--zenoh-config", type=Path, default=Path("config/zenoh/robot-peer.json5"))
    ap.add_argument("--endpoint", help="router endpoint, e.g. tcp/127.0.0.1:7447")
    ap.add_argument("--upstreams", default=",".join(DEFAULT_UPSTREAMS))
    ap.add_argument("--consumers", default=",".join(DEFAULT_CONSUMERS))
    ap.add_argument("--members", default=",".join(DEFAULT_MEMBERS))
    ap.add_argument("--gui", action="store_true", help="open the pybullet window (needs a display)")
    ap.add_argument("--log", default="warning")
    args = ap.parse_args(argv)
    logging.basicConfig(level=args.log.upper(), stream=sys.stderr, format="%(name)s %(levelname)s %(message)s")
    try:
        params = load_params(args.params)
        config = zenoh_config(args.zenoh_config, args.endpoint)
    except ParamsError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    stopping = []
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stopping.append(True))
    core = SimCore(params, gui=args.gui)
    split = lambda s: [x for x in s.split(",") if x]
    node = BridgeNode(core, config, split(args.upstreams), split(args.consumers), split(args.members))
    try:
        node.run(lambda: bool(stopping))
    finally:
        run = core.run
        if run is not None and run.frames_rendered:
            print(
                f"cmar_pybullet: {run.frames_rendered} frames in {run.render_seconds:.2f} s "
                f"({run.frames_rendered / max(run.render_seconds, 1e-9):.0f} frames/s of the camera)",
                file=sys.stderr,
            )
        core.close()
        node.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
