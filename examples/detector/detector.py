"""An example detector node: it subscribes to a robot's head-camera frames
(`cmar/<robot>/sensors/head_camera/frame`, `cmar.CameraFrame`) and publishes what a
detector finds in each on `cmar/<robot>/sensors/head_camera/detections`
(`cmar.Detections`), the key perception reads objects from. It is the place to put an
open-vocabulary model between a real camera and cmar.

    python examples/detector/detector.py --robot fetch --connect tcp/127.0.0.1:7447

The node owns the zenoh side (subscriptions, the frame queue, stamping, checking and
publishing); a backend owns the looking. A backend is a `Detector`:

    class MyDetector(Detector):
        name = "my-model-v1"            # the message's `detector`: who detected

        def detect(self, frame):
            image = rgb_image(frame)        # (height, width, 3) uint8
            ...
            return mask, detections

`detect` returns `(mask, detections)`:

- `detections`, a list of dicts, one per object found: `category` (str, in the words the
  task uses: "mug", "fridge"), `score` (detector confidence in 0..=1), `bbox`
  (`[u0, v0, u1, v1]` pixels, `u1` and `v1` exclusive, inside the image), and optionally
  `id` (non-zero, unique in the frame; numbered 1, 2, ... when left out), `instance`
  (a persistent id, only if the backend tracks objects across frames; leave it out or
  None and perception associates the detection with a remembered object of the same
  category by its position), `openable` and `open` (False when left out);
- `mask`, None for a box-only detector, else `width * height` ids in row-major order
  (any shape that ravels to that), each pixel the `id` of the detection covering it or 0,
  which tells perception exactly which pixels (and so which depths) are the object's.

`detect` may raise `SkipFrame` to publish nothing for a frame. Frames arrive faster than
a model may run: the node keeps only the newest frame waiting, so a slow backend skips
frames rather than falling behind. Load a backend of your own with
`--backend package.module:ClassName` (constructed without arguments).

The one built-in backend, `GroundTruthRelay`, is no detector: it returns the ground
truth a simulator or emulator publishes on `cmar/<robot>/sim/head_camera/detections` for
the frame of the same seq, labelled `ground-truth (relayed)` so that nobody
mistakes it for a model. It exercises the node end to end without a model.

This node runs by the wall clock, outside the tick protocol (it announces no
`TickDone`): the envelope carries the frame's tick, a per-key seq and the source
`detector`. It declares the liveliness token `cmar/<robot>/alive/detector` once it is
subscribed, so whoever waits for the token knows no frame is missed from then on.

The session, the keys and the codec are the `cmar` package's (`cmar.node.Node`,
`cmar.keys`, `cmar.wire`); this file owns the backend interface, the frame queue and the
checks of a backend's answer.
"""

from __future__ import annotations

import argparse
import array
import collections
import importlib
import logging
import math
import queue
import signal
import sys
import threading
import time
from pathlib import Path

import numpy as np
import zenoh

try:
    from cmar.keys import Keys as ContractKeys
except ImportError:  # not installed: the package from this checkout
    sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "python"))
    from cmar.keys import Keys as ContractKeys
from cmar.node import Node, zenoh_config
from cmar.wire import Stamped

log = logging.getLogger("cmar.detector")

SOURCE = "detector"


class Keys(ContractKeys):
    """The keys the detector uses, from the contract (`cmar.keys`)."""

    def __init__(self, robot: str):
        super().__init__(robot)
        self.frame = self.key("sensors/head_camera/frame")
        self.detections = self.key("sensors/head_camera/detections")
        # Where a simulator publishes its ground truth when a detector, not the
        # simulator, owns `sensors/head_camera/detections`.
        self.sim_detections = self.key("sim/head_camera/detections")
        self.alive = self.node("alive", SOURCE)

    def suffix(self, key: str) -> str:
        """`key` below `cmar/<robot>/`, as `cmar.node.Node` names keys."""
        return key.removeprefix(self.root + "/")


# --- the backend interface ---------------------------------------------------------------
class SkipFrame(Exception):
    """Raised by `Detector.detect` to publish nothing for this frame."""


class Detector:
    """A detection backend. Subclass it and override `name` and `detect`."""

    #: The `detector` field of the messages: the model's name (and version).
    name = "unnamed"

    def detect(self, frame: dict):
        """`(mask or None, [detection dict, ...])` for a `CameraFrame` body (as
        `cmar.wire` decodes it, with `rgb` bytes, `depth` and `segmentation` as numpy
        arrays, which are empty when the camera has none). See the module docstring."""
        raise NotImplementedError

    def inputs(self, keys: Keys) -> dict:
        """Further keys the backend reads: `{key: (schema, handler(body))}`, the schema as
        the contract names it for the key (`Detections` or `cmar.Detections`), the body
        with its number sequences as numpy arrays. Handlers run on zenoh's threads, so
        they must be thread-safe."""
        return {}

    def close(self) -> None:
        pass


def rgb_image(frame: dict) -> np.ndarray:
    """The frame's colour image as a `(height, width, 3)` uint8 array (no copy)."""
    k = frame["intrinsics"]
    return np.frombuffer(frame["rgb"], dtype=np.uint8).reshape(k["height"], k["width"], 3)


def depth_image(frame: dict) -> np.ndarray:
    """The frame's depth in metres as a `(height, width)` float32 array, 0 where unknown."""
    k = frame["intrinsics"]
    return np.asarray(frame["depth"], dtype=np.float32).reshape(k["height"], k["width"])


class GroundTruthRelay(Detector):
    """Relays a simulator's ground truth (`sim/head_camera/detections`) as detections of
    the frame with the same seq. The ROS emulator (`cmar sim-ros`) numbers its truth with
    the image's ROS header seq, which the hardware bridge passes through as the frame's
    seq; the stamps differ (the emulator's are ROS time, the bridge's seconds of its run),
    so only the seq is compared, and the frame's own seq and stamp go out. Truth arriving
    before its frame is kept (the last `buffer` of them); a frame arriving first waits up
    to `wait` seconds for its truth, then is skipped."""

    name = "ground-truth (relayed)"

    def __init__(self, buffer: int = 8, wait: float = 0.5):
        self.buffer = buffer
        self.wait = wait
        self._truth: collections.OrderedDict = collections.OrderedDict()
        self._cond = threading.Condition()

    def inputs(self, keys: Keys) -> dict:
        return {keys.sim_detections: ("Detections", self.offer)}

    def offer(self, body: dict) -> None:
        with self._cond:
            self._truth.pop(body["seq"], None)
            self._truth[body["seq"]] = body
            while len(self._truth) > self.buffer:
                self._truth.popitem(last=False)
            self._cond.notify_all()

    def detect(self, frame: dict):
        seq = frame["seq"]
        deadline = time.monotonic() + self.wait
        with self._cond:
            while True:
                truth = self._truth.get(seq)
                if truth is not None:
                    break
                left = deadline - time.monotonic()
                if left <= 0:
                    raise SkipFrame(f"no ground truth for frame {seq} within {self.wait} s")
                self._cond.wait(left)
        k = frame["intrinsics"]
        if (truth["width"], truth["height"]) != (k["width"], k["height"]):
            raise SkipFrame(
                f"ground truth of frame {seq} is {truth['width']}x{truth['height']}, "
                f"the frame {k['width']}x{k['height']}"
            )
        mask = truth["mask"] if len(truth["mask"]) else None
        return mask, [dict(d) for d in truth["detections"]]


BACKENDS = {"ground-truth-relay": GroundTruthRelay}


def load_backend(spec: str) -> Detector:
    """A built-in backend by name, or `package.module:ClassName` constructed without
    arguments."""
    if spec in BACKENDS:
        return BACKENDS[spec]()
    module, _, cls = spec.partition(":")
    if not module or not cls:
        raise ValueError(f"backend `{spec}`: one of {sorted(BACKENDS)} or package.module:ClassName")
    return getattr(importlib.import_module(module), cls)()


# --- the message ---------------------------------------------------------------------------
def _pixel(x) -> int:
    # A model's float box must be rounded outwards by the backend (floor u0/v0, ceil u1/v1):
    # truncating here would cut the last row and column off.
    if int(x) != x:
        raise ValueError(f"bbox coordinate {x} is not a whole pixel")
    return int(x)


def detections_message(frame: dict, detector: str, mask, detections) -> dict:
    """The `Detections` body of a backend's answer for `frame`: defaults filled in and
    checked as the Rust side checks it (`validate.rs`), so a faulty backend is named here
    rather than its messages dropped by every subscriber. Raises ValueError."""
    k = frame["intrinsics"]
    width, height = int(k["width"]), int(k["height"])
    if mask is None:
        mask = np.zeros(0, dtype=np.uint32)
    else:
        mask = np.asarray(mask).ravel()
        if mask.size and (mask.min() < 0 or mask.max() > 0xFFFFFFFF):
            raise ValueError("mask values must be u32 detection ids")
        mask = mask.astype(np.uint32, copy=False)
        if mask.size != width * height:
            raise ValueError(f"mask has {mask.size} pixels, expected {width * height} or none")
    out, ids = [], set()
    for n, d in enumerate(detections, start=1):
        det = {
            "id": int(d.get("id", n)),
            "instance": None if d.get("instance") is None else int(d["instance"]),
            "category": str(d["category"]),
            "score": float(d["score"]),
            "bbox": [_pixel(x) for x in d["bbox"]],
            "openable": bool(d.get("openable", False)),
            "open": bool(d.get("open", False)),
        }
        if det["id"] <= 0 or det["id"] > 0xFFFFFFFF:
            raise ValueError(f"detection {n}: id {det['id']} is not a non-zero u32")
        if det["id"] in ids:
            raise ValueError(f"detection id {det['id']} appears twice")
        ids.add(det["id"])
        if not (math.isfinite(det["score"]) and 0.0 <= det["score"] <= 1.0):
            raise ValueError(f"detection {n}: score {det['score']} is not in 0..=1")
        if len(det["bbox"]) != 4:
            raise ValueError(f"detection {n}: bbox {det['bbox']} is not [u0, v0, u1, v1]")
        u0, v0, u1, v1 = det["bbox"]
        if not (0 <= u0 < u1 <= width and 0 <= v0 < v1 <= height):
            raise ValueError(f"detection {n}: bbox {det['bbox']} is empty or outside the {width}x{height} image")
        out.append(det)
    return {
        "seq": frame["seq"],
        "stamp": frame["stamp"],
        "width": width,
        "height": height,
        "detector": detector,
        "mask": mask,
        "detections": out,
    }


# --- the node ------------------------------------------------------------------------------
def with_numpy(body: dict) -> dict:
    """`body` with its number sequences (`array.array`, as `cmar.wire` decodes them) as
    numpy arrays over the same memory: what backends index and reshape."""
    for k, v in body.items():
        if isinstance(v, array.array):
            body[k] = np.frombuffer(v, dtype=v.typecode)
    return body


class DetectorNode:
    """The zenoh side over a `cmar.node.Node` made with `announce=False` (which the caller
    owns and closes): it subscribes, then announces the node."""

    def __init__(self, node: Node, detector: Detector):
        self.node = node
        self.keys = k = Keys(node.keys.robot)
        self.detector = detector
        self.published = 0
        self.skipped = 0
        # The newest frame only: see the module docstring.
        self._frames: queue.Queue = queue.Queue(maxsize=1)
        node.subscribe(k.suffix(k.frame), self._on_frame)
        for key, (schema, handler) in detector.inputs(k).items():
            want = k.schema_of(key)
            if want is None or schema not in (want, want.removeprefix("cmar.")):
                raise ValueError(f"backend input {key}: the contract carries {want} there, not {schema}")
            node.subscribe(k.suffix(key), lambda msg, handler=handler: handler(with_numpy(msg.body)))
        # Announced last: once peers see the token, every subscription above is in place.
        node.announce()
        log.info("detector %r up on %s", detector.name, k.frame)

    def _on_frame(self, msg: Stamped):
        # On a zenoh thread: hand over, replacing a frame not yet taken.
        with_numpy(msg.body)
        while True:
            try:
                self._frames.put_nowait(msg)
                return
            except queue.Full:
                try:
                    self._frames.get_nowait()
                    self.skipped += 1
                except queue.Empty:
                    pass

    def step(self, timeout: float) -> bool:
        """Detects in the newest waiting frame (waiting up to `timeout` seconds for one) and
        publishes the result; returns whether a message was published."""
        try:
            msg = self._frames.get(timeout=timeout)
        except queue.Empty:
            return False
        frame = msg.body
        try:
            mask, detections = self.detector.detect(frame)
            body = detections_message(frame, self.detector.name, mask, detections)
        except SkipFrame as e:
            log.info("frame %d skipped: %s", frame["seq"], e)
            self.skipped += 1
            return False
        except Exception as e:  # a faulty backend or frame costs that frame, not the node
            log.warning("frame %d: %s: %s", frame["seq"], type(e).__name__, e)
            self.skipped += 1
            return False
        self.node.publish(self.keys.suffix(self.keys.detections), body, tick=msg.tick)
        self.published += 1
        return True

    def run(self, stop) -> None:
        """Runs until `stop()` is true."""
        while not stop():
            self.step(0.05)

    def close(self) -> None:
        self.detector.close()


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--robot", required=True, help="the robot id: keys are under cmar/<robot>/")
    ap.add_argument("--connect", default="tcp/127.0.0.1:7447", help="the router's endpoint")
    ap.add_argument("--zenoh-config", type=Path, help="a zenoh config file instead of a plain client")
    ap.add_argument("--certs", type=Path,
                    help="a `cmar certs` directory: TLS with mutual authentication (connect to tls/HOST:PORT)")
    ap.add_argument("--identity", default="robot",
                    help="whose certificate in --certs to present (the detector runs on the robot)")
    ap.add_argument("--backend", default="ground-truth-relay",
                    help=f"one of {sorted(BACKENDS)}, or package.module:ClassName")
    ap.add_argument("--log", default="info")
    args = ap.parse_args(argv)
    logging.basicConfig(level=args.log.upper(), stream=sys.stderr, format="%(name)s %(levelname)s %(message)s")
    try:
        Keys(args.robot)
        detector = load_backend(args.backend)
        config = zenoh_config(args.connect, args.certs, args.identity, config_file=args.zenoh_config)
        # Detections are few (one per frame processed; frames are what a slow backend
        # skips): a congested link holds one back rather than losing it.
        node = Node(SOURCE, args.robot, config=config, announce=False, block=True)
    except (ValueError, ImportError, AttributeError, zenoh.ZError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    stopping = []
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stopping.append(True))
    try:
        detecting = DetectorNode(node, detector)
    except ValueError as e:
        node.close()
        print(f"error: {e}", file=sys.stderr)
        return 2
    try:
        detecting.run(lambda: bool(stopping))
    finally:
        detecting.close()
        node.close()
        print(f"detector: {detecting.published} messages published, {detecting.skipped} frames skipped",
              file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
