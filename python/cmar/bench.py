"""``python -m cmar.bench``: how long decoding a 160 × 120 head-camera frame takes (RGB,
depth, segmentation, as the benchmark camera gives), median and 90th percentile over
``--runs`` decodes, and the same for encoding."""

from __future__ import annotations

import argparse
import time

from cmar import Stamped, contract


def frame(width: int, height: int) -> Stamped:
    n = width * height
    body = {
        "seq": 1,
        "stamp": 0.5,
        "intrinsics": {"width": width, "height": height, "fx": 144.0, "fy": 144.0,
                       "cx": width / 2, "cy": height / 2},
        "camera_pose": {"translation": [0.0, 0.0, 1.1], "rotation": [0.5, -0.5, 0.5, -0.5]},
        "rgb": bytes(range(256)) * (3 * n // 256) + bytes(3 * n % 256),
        "depth": [0.5 + (i % 97) * 0.05 for i in range(n)],
        "segmentation": [i % 7 for i in range(n)],
        "labels": [{"instance": k, "category": "mug", "openable": False, "open": False}
                   for k in range(1, 7)],
    }
    return Stamped("cmar.CameraFrame", tick=1, seq=1, source="sim", body=body)


def timed(f, runs: int) -> tuple[float, float]:
    times = []
    for _ in range(runs):
        t = time.perf_counter()
        f()
        times.append(time.perf_counter() - t)
    times.sort()
    return times[len(times) // 2] * 1e3, times[int(len(times) * 0.9)] * 1e3


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--width", type=int, default=160)
    p.add_argument("--height", type=int, default=120)
    p.add_argument("--runs", type=int, default=500)
    args = p.parse_args(argv)
    c = contract()
    msg = frame(args.width, args.height)
    enc, payload = c.encode(msg)
    dec = timed(lambda: c.decode(enc, payload), args.runs)
    out = timed(lambda: c.encode(c.decode(enc, payload)), args.runs)
    print(f"{args.width} x {args.height} camera frame, {len(payload)} bytes, {args.runs} runs:")
    print(f"  decode p50 {dec[0]:.3f} ms, p90 {dec[1]:.3f} ms")
    print(f"  decode + encode p50 {out[0]:.3f} ms, p90 {out[1]:.3f} ms")


if __name__ == "__main__":
    main()
