"""The ground-truth detections rule (`cmar_pybullet.detections`): boxes, what is left out
(walls, floors, instance 0, labels without pixels, pixels without labels), the order, and
that the bridge publishes them with every camera frame it renders."""

import numpy as np
import pytest

from cmar.wire import Stamped, contract

from cmar_pybullet.detections import ground_truth_detections, pixel_boxes
from cmar_pybullet.sim import SimCore

from conftest import episode


def label(instance, category, openable=False, open_=False):
    return {"instance": instance, "category": category, "openable": openable, "open": open_}


def frame_of(seg, labels, seq=4, stamp=0.8):
    h, w = seg.shape
    return {
        "seq": seq,
        "stamp": stamp,
        "intrinsics": {"width": w, "height": h, "fx": 1.0, "fy": 1.0, "cx": w / 2, "cy": h / 2},
        "camera_pose": {"translation": [0.0, 0.0, 1.0], "rotation": [0.0, 0.0, 0.0, 1.0]},
        "rgb": bytes(3 * w * h),
        "depth": np.ones(w * h, dtype=np.float32),
        "segmentation": seg.astype(np.uint32).ravel(),
        "labels": labels,
    }


# 6 wide, 4 high: a wall (7) across the top, the floor (8) across the bottom, a fridge (5)
# in two separate patches, a mug (2) of one pixel, and 11, which no label names.
SEG = np.array(
    [
        [7, 7, 7, 7, 7, 7],
        [5, 5, 0, 2, 0, 11],
        [0, 0, 0, 0, 5, 11],
        [8, 8, 8, 8, 8, 8],
    ]
)
LABELS = [
    label(7, "Wall"),
    label(5, "fridge", openable=True, open_=True),
    label(9, "spoon"),  # labelled but not in the image
    label(8, "FLOOR"),
    label(0, "nothing"),
    label(2, "mug"),
]


def test_boxes_labels_and_order():
    frame = frame_of(SEG, LABELS)
    d = ground_truth_detections(frame)
    assert (d["seq"], d["stamp"], d["width"], d["height"]) == (4, 0.8, 6, 4)
    assert d["detector"] == "ground-truth"
    # The mask is the segmentation itself, not a copy.
    assert d["mask"] is frame["segmentation"]
    assert d["detections"] == [
        {"id": 2, "instance": 2, "category": "mug", "score": 1.0, "bbox": [3, 1, 4, 2],
         "openable": False, "open": False},
        {"id": 5, "instance": 5, "category": "fridge", "score": 1.0, "bbox": [0, 1, 5, 3],
         "openable": True, "open": True},
    ]


def test_a_twice_labelled_instance_is_named_by_its_first_object_label():
    labels = [label(2, "wall"), label(2, "cup"), label(2, "mug"), *LABELS]
    d = ground_truth_detections(frame_of(SEG, labels))
    assert [(x["id"], x["category"]) for x in d["detections"]] == [(2, "cup"), (5, "fridge")]


def test_boxes_agree_with_a_per_pixel_reference():
    rng = np.random.default_rng(1)
    seg = rng.integers(0, 6, size=(9, 13))
    ref = {}
    for v in range(seg.shape[0]):
        for u in range(seg.shape[1]):
            i = int(seg[v, u])
            if i:
                b = ref.setdefault(i, [u, v, u + 1, v + 1])
                ref[i] = [min(b[0], u), min(b[1], v), max(b[2], u + 1), max(b[3], v + 1)]
    assert pixel_boxes(seg.ravel(), 13) == ref


def test_no_pixels_no_detections_and_the_message_encodes():
    empty = frame_of(np.zeros((2, 3), dtype=np.uint32), [label(4, "mug")])
    d = ground_truth_detections(empty)
    assert d["detections"] == []
    # A camera without segmentation: an empty mask, boxes from nowhere.
    empty["segmentation"] = np.zeros(0, dtype=np.uint32)
    d = ground_truth_detections(empty)
    assert len(d["mask"]) == 0 and d["detections"] == []
    d = ground_truth_detections(frame_of(SEG, LABELS))
    enc, data = contract().encode(Stamped("cmar.Detections", 3, 0, "sim", d))
    back = contract().decode(enc, data, expected="cmar.Detections").body
    assert back["mask"].tolist() == SEG.ravel().tolist()
    assert back["detections"] == d["detections"]


def test_the_bridge_publishes_ground_truth_with_every_frame(params, house):
    c = SimCore(params)
    c.reset(episode(house, 4.8, 5.6, 0.0))
    try:
        k = c.keys
        assert k.detections in k.publishes() and k.schema_of(k.detections) == "cmar.Detections"
        pairs = 0
        for tick in range(10):
            # Turning on the spot: the 10° that render the next frame take 7 ticks from rest.
            c.run.cmd = {"linear": 0.0, "angular": 1.0}
            out, _ = c.on_tick()
            keys = [key for key, _, _ in out]
            assert keys.count(k.frame) == keys.count(k.detections)
            for i, (key, schema, body) in enumerate(out):
                if key != k.frame:
                    continue
                key2, schema2, det = out[i + 1]
                assert (key2, schema2) == (k.detections, "cmar.Detections")
                assert det["mask"] is body["segmentation"]
                assert det["detections"] == ground_truth_detections(body)["detections"]
                assert det["seq"] == body["seq"] and det["stamp"] == body["stamp"]
                categories = {x["category"] for x in det["detections"]}
                assert categories and not categories & {"wall", "floor"}
                contract().encode(Stamped("cmar.Detections", tick, pairs, "sim", det))
                pairs += 1
        assert pairs >= 2
    finally:
        c.close()
