"""The benchmark's ground-truth shortest path for SPL, as `sim_bridge/headless/src/episode.rs`
defines it: a 0.05 m grid inflated by the footprint radius with every door open (walls,
door frames and furniture whose box starts below 0.4 m block), 8-connected without corner
cutting, integer step costs 1000 / 1414, to any cell within reach of the nearest target's
footprint (its container's, for an object in or on one). Dijkstra over the whole grid
(scipy) gives the same optimal cost as the Rust A*.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra

from .scene import Scene, Structure

GT_CELL = 0.05
FOOTPRINT_MAX_BOTTOM = 0.4
STRAIGHT = 1000
DIAGONAL = 1414


def static_obstacles(scene: Scene, structure: Structure):
    """Footprints that block the base whatever is open (`world::static_obstacles`)."""
    rects = [s.footprint for s in structure.walls]
    rects += [o.footprint() for o in scene.objects if o.kind != "movable" and o.bottom() < FOOTPRINT_MAX_BOTTOM]
    return rects


def _rect_distance(rect, xs, ys):
    s, c = math.sin(rect.yaw), math.cos(rect.yaw)
    dx, dy = xs - rect.centre[0], ys - rect.centre[1]
    lx, ly = c * dx + s * dy, -s * dx + c * dy
    ex = np.maximum(np.abs(lx) - rect.half[0], 0.0)
    ey = np.maximum(np.abs(ly) - rect.half[1], 0.0)
    return np.sqrt(ex * ex + ey * ey)


class NavGrid:
    def __init__(self, scene: Scene, radius: float):
        structure = Structure(scene)
        lo, hi = scene.bounds()
        self.origin = (lo[0] - GT_CELL, lo[1] - GT_CELL)
        self.width = math.ceil((hi[0] - self.origin[0]) / GT_CELL) + 2
        self.height = math.ceil((hi[1] - self.origin[1]) / GT_CELL) + 2
        self.radius = radius
        xs = self.origin[0] + (np.arange(self.width) + 0.5) * GT_CELL
        ys = self.origin[1] + (np.arange(self.height) + 0.5) * GT_CELL
        self.cx, self.cy = np.meshgrid(xs, ys)  # [row y, column x]
        self.free = np.ones((self.height, self.width), dtype=bool)
        for rect in static_obstacles(scene, structure):
            self.free &= ~(_rect_distance(rect, self.cx, self.cy) < radius)

    def cell(self, p):
        x = math.floor((p[0] - self.origin[0]) / GT_CELL)
        y = math.floor((p[1] - self.origin[1]) / GT_CELL)
        if 0 <= x < self.width and 0 <= y < self.height:
            return (x, y)
        return None

    def centre(self, c):
        return (self.origin[0] + (c[0] + 0.5) * GT_CELL, self.origin[1] + (c[1] + 0.5) * GT_CELL)

    def free_cell_near(self, p):
        c = self.cell(p)
        if c is None:
            return None
        if self.free[c[1], c[0]]:
            return c
        best = None
        for dy in range(-2, 3):
            for dx in range(-2, 3):
                x, y = c[0] + dx, c[1] + dy
                if x < 0 or y < 0 or x >= self.width or y >= self.height:
                    continue
                q = self.centre((x, y))
                d = math.hypot(q[0] - p[0], q[1] - p[1])
                if self.free[y, x] and (best is None or d < best[0]):
                    best = (d, (x, y))
        return None if best is None else best[1]

    def graph(self):
        """The free cells' 8-connected step graph as a sparse matrix."""
        w, h = self.width, self.height
        idx = np.arange(w * h).reshape(h, w)
        rows, cols, costs = [], [], []
        f = self.free
        for dx, dy in [(1, 0), (-1, 0), (0, 1), (0, -1), (1, 1), (1, -1), (-1, 1), (-1, -1)]:
            ys0, ys1 = max(0, -dy), h - max(0, dy)
            xs0, xs1 = max(0, -dx), w - max(0, dx)
            a = f[ys0:ys1, xs0:xs1]
            b = f[ys0 + dy : ys1 + dy, xs0 + dx : xs1 + dx]
            ok = a & b
            if dx != 0 and dy != 0:
                # No corner cutting: both side cells must be free.
                ok &= f[ys0:ys1, xs0 + dx : xs1 + dx] & f[ys0 + dy : ys1 + dy, xs0:xs1]
            src = idx[ys0:ys1, xs0:xs1][ok]
            dst = idx[ys0 + dy : ys1 + dy, xs0 + dx : xs1 + dx][ok]
            rows.append(src)
            cols.append(dst)
            costs.append(np.full(src.shape, DIAGONAL if dx and dy else STRAIGHT, dtype=np.float64))
        return coo_matrix(
            (np.concatenate(costs), (np.concatenate(rows), np.concatenate(cols))), shape=(w * h, w * h)
        ).tocsr()


def goal_rects(scene: Scene, targets):
    """Footprints to reach for the categories `targets` (an object on or in another is
    reached at its parent)."""
    out = []
    for i, o in enumerate(scene.objects):
        if o.category not in targets:
            continue
        anchor = i
        if o.relation is not None:
            p = scene.parent_of(i)
            anchor = i if p is None else p
        out.append(scene.objects[anchor].footprint())
    return out


def shortest_path(scene: Scene, start, targets, radius: float, reach: float):
    """Metres from `start` to within reach of the nearest reachable object of a category
    in `targets`, or None."""
    goals = goal_rects(scene, targets)
    if not goals:
        return None
    grid = NavGrid(scene, radius)
    start_cell = grid.free_cell_near(start[:2])
    if start_cell is None:
        return None
    r = grid.radius + reach
    gap = np.full(grid.free.shape, np.inf)
    for g in goals:
        gap = np.minimum(gap, _rect_distance(g, grid.cx, grid.cy) - r)
    goal_mask = (gap <= 0.0) & grid.free
    if not goal_mask.any():
        return None
    dist = dijkstra(grid.graph(), directed=True, indices=start_cell[1] * grid.width + start_cell[0])
    best = dist.reshape(grid.free.shape)[goal_mask].min()
    if not math.isfinite(best):
        return None
    return best / STRAIGHT * GT_CELL
