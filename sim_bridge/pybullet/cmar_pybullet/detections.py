"""The simulator's ground-truth detections of a camera frame (`cmar.Detections`), by the
rule the headless simulator applies (`plugins/perception/src/ground_truth.rs`), so that
perception gets the same message from either bridge and has one code path for simulated
and real frames.

The rule: `seq`, `stamp`, `width` and `height` are the frame's; the detector is
`ground-truth`; the mask is the frame's segmentation itself (its values are instance ids,
and each detection's id is its instance id, so the segmentation already is the mask: a
pixel whose id names no detection, a wall's or the floor's, belongs to none); one
detection per labelled instance other than 0, walls and floors (case-insensitive) with at
least one pixel, in increasing instance order, with score 1, the instance as its
persistent id, and the pixel box `[min u, min v, max u + 1, max v + 1]` of its pixels.
"""

from __future__ import annotations

import numpy as np

DETECTOR = "ground-truth"

# Structure, not objects: perception never gets them as detections.
_STRUCTURE = ("wall", "floor")


def _is_structure(category: str) -> bool:
    # ASCII-only case folding, as Rust's `eq_ignore_ascii_case` does.
    return category.isascii() and category.lower() in _STRUCTURE


def pixel_boxes(segmentation, width: int) -> dict[int, list[int]]:
    """`{id: [u0, v0, u1, v1]}` (u1, v1 exclusive) of every non-zero id in a row-major
    segmentation `width` pixels wide, computed per id over sorted pixels (no per-pixel
    Python loop)."""
    seg = np.asarray(segmentation).ravel()
    at = np.flatnonzero(seg)
    if at.size == 0:
        return {}
    ids = seg[at]
    order = np.argsort(ids, kind="stable")
    ids, at = ids[order], at[order]
    u, v = at % width, at // width
    starts = np.flatnonzero(np.r_[True, ids[1:] != ids[:-1]])
    u0, u1 = np.minimum.reduceat(u, starts), np.maximum.reduceat(u, starts) + 1
    v0, v1 = np.minimum.reduceat(v, starts), np.maximum.reduceat(v, starts) + 1
    return {
        int(i): [int(a), int(b), int(c), int(d)]
        for i, a, b, c, d in zip(ids[starts], u0, v0, u1, v1)
    }


def ground_truth_detections(frame: dict) -> dict:
    """The `cmar.Detections` body of a `cmar.CameraFrame` body (both plain data, as
    `cmar.wire` reads and writes them; the segmentation an array or a list)."""
    k = frame["intrinsics"]
    width, height = int(k["width"]), int(k["height"])
    seg = frame["segmentation"]
    boxes = pixel_boxes(seg, width) if len(seg) and width > 0 else {}
    labels = {}
    for label in frame["labels"]:
        iid = int(label["instance"])
        # Structure is dropped before duplicates are: should a frame label an instance
        # twice, its first object label names it (as `ground_truth.rs` dedups).
        if iid != 0 and not _is_structure(label["category"]):
            labels.setdefault(iid, label)
    detections = [
        {
            "id": iid,
            "instance": iid,
            "category": label["category"],
            "score": 1.0,
            "bbox": boxes[iid],
            "openable": bool(label["openable"]),
            "open": bool(label["open"]),
        }
        for iid, label in sorted(labels.items())
        if iid in boxes
    ]
    return {
        "seq": frame["seq"],
        "stamp": frame["stamp"],
        "width": width,
        "height": height,
        "detector": DETECTOR,
        "mask": seg,
        "detections": detections,
    }
