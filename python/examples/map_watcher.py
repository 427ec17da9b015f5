"""Saves a robot's bird's-eye-view map as a PNG each time mapping publishes it, until it
has saved ``--count`` of them (0: until interrupted).

    python python/examples/map_watcher.py --out bev.png --connect tcp/127.0.0.1:7447

Cells are grey where unexplored, white where free and black where occupied; north (the
map's +y) is up.
"""
import argparse
import queue
import struct
import zlib

from cmar.node import Node

SHADE = {0: 128, 1: 255, 2: 0}  # Cell: Unexplored, Free, Occupied


def png(width: int, height: int, rows: list) -> bytes:
    """A greyscale PNG of ``rows`` (top row first, one byte a pixel)."""
    def chunk(kind: bytes, data: bytes) -> bytes:
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))
    raw = b"".join(b"\0" + bytes(r) for r in rows)
    header = struct.pack(">IIBBBBB", width, height, 8, 0, 0, 0, 0)
    return b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", header) + chunk(b"IDAT", zlib.compress(raw)) + chunk(b"IEND", b"")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--out", default="bev.png")
    ap.add_argument("--count", type=int, default=0)
    ap.add_argument("--robot", default="fetch")
    ap.add_argument("--connect", default="tcp/127.0.0.1:7447")
    args = ap.parse_args()
    maps = queue.Queue()
    with Node("map-watcher", robot=args.robot, connect=args.connect) as node:
        node.subscribe("map/bev", maps.put)
        saved = 0
        while args.count == 0 or saved < args.count:
            bev = maps.get(timeout=120).body
            w, h, cells = bev["width"], bev["height"], bev["cells"]
            # Row 0 of the grid is the map's south edge: the image's bottom row.
            rows = [[SHADE.get(c, 64) for c in cells[y * w:(y + 1) * w]] for y in reversed(range(h))]
            with open(args.out, "wb") as f:
                f.write(png(w, h, rows))
            saved += 1
            explored = sum(c != 0 for c in cells) * bev["resolution"] ** 2
            print(f"{args.out}: {w} x {h} cells at {bev['resolution']} m, {explored:.1f} m² explored", flush=True)


if __name__ == "__main__":
    main()
