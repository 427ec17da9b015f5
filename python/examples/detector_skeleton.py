"""The shape of a detector node: each head-camera frame in, what was found in it out.

    python python/examples/detector_skeleton.py --connect tcp/127.0.0.1:7447

Put a model in ``detect``. ``examples/detector/detector.py`` is the full node: backends,
the newest frame only, every answer checked as the Rust side checks it.
"""
import argparse
import itertools
import queue

from cmar.node import Node


def detect(frame: dict) -> list:
    """The objects in ``frame`` (a cmar.CameraFrame body) as cmar.Detection bodies:
    ``{"id", "instance", "category", "score", "bbox", "openable", "open"}``."""
    return []


ap = argparse.ArgumentParser(description=__doc__)
ap.add_argument("--robot", default="fetch")
ap.add_argument("--connect", default="tcp/127.0.0.1:7447")
ap.add_argument("--count", type=int, default=0, help="stop after this many frames (0: never)")
args = ap.parse_args()

frames = queue.Queue()
with Node("detector", robot=args.robot, connect=args.connect, announce=False) as node:
    node.subscribe("sensors/head_camera/frame", frames.put)
    node.announce()  # once subscribed: whoever waits for the token misses no frame
    for _ in itertools.count() if args.count == 0 else range(args.count):
        msg = frames.get()
        frame, k = msg.body, msg.body["intrinsics"]
        node.publish("sensors/head_camera/detections", tick=msg.tick, body={
            "seq": frame["seq"], "stamp": frame["stamp"], "width": k["width"],
            "height": k["height"], "detector": "skeleton", "mask": [],
            "detections": detect(frame)})
