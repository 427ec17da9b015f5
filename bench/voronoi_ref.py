"""Python reference of cmar's map pipeline (plugins/mapping), the way MoMa-LLM builds it:
numpy for the BEV update, scipy.ndimage for the distance transform and labelling,
scikit-image for thinning, networkx for the graph, its components and shortest paths.

It implements the same steps as plugins/mapping/src/{voronoi,rooms,frontier}.rs, so that
`cmar bench map` can time both on the same maps and check that they agree. Usage:

    python bench/voronoi_ref.py DIR       # DIR holds the snapshots cmar bench map wrote

Prints one JSON object per snapshot: timings (ms) and results (nodes, edges, rooms ...).
"""

import heapq
import json
import math
import sys
import time
from pathlib import Path

import networkx as nx
import numpy as np
from scipy import ndimage as ndi
from skimage.morphology import thin

UNEXPLORED, FREE, OCCUPIED = 0, 1, 2
INFLATE_PX = 1.1
NODE_SPACING_M = 0.6
SPUR_MIN_M = 0.3
CROP_MARGIN = 2
DOOR_SIGMA_M = 0.15
DOOR_CUT_FRACTION = 0.25
DOOR_SAMPLE_M = 0.02
MIN_ROOM_NODES = 3
MIN_ROOM_EDGE_M = 1.0
CONSTRICTION_MIN_M, CONSTRICTION_MAX_M, CONSTRICTION_STEP_M = 0.2, 1.5, 0.05
MIN_FRONTIER_CELLS = 6
MEDOID_CANDIDATES = 256
# E, NE, N, NW, W, SW, S, SE as (dc, dr); rows grow with y.
N8 = [(1, 0), (1, -1), (0, -1), (-1, -1), (-1, 0), (-1, 1), (0, 1), (1, 1)]


# ----------------------------------------------------------------------------- BEV
def bev_update(cells, points, classes, cam, origin, res, min_z, max_z):
    """One frame into the grid (numpy): hits occupy, floor frees, each ray's ground line
    from the camera to its target is passed (skimage-style line drawing per target)."""
    from skimage.draw import line

    cells = cells.copy()
    h, w = cells.shape
    cc = np.floor((points[:, 0] - origin[0]) / res).astype(np.int64)
    rr = np.floor((points[:, 1] - origin[1]) / res).astype(np.int64)
    z = points[:, 2]
    valid = classes != 3  # 3: beyond the depth cap, carved up to it but never marked
    wall = classes == 1
    hit = valid & (wall | ((classes == 0) & (z >= min_z) & (z <= max_z)))
    inside = (cc >= 0) & (rr >= 0) & (cc < w) & (rr < h)
    c0 = int(math.floor((cam[0] - origin[0]) / res))
    r0 = int(math.floor((cam[1] - origin[1]) / res))
    passed = np.zeros_like(cells, dtype=bool)
    targets = np.unique(np.stack([rr[inside], cc[inside]], 1), axis=0)
    for r, c in targets:
        lr, lc = line(r0, c0, int(r), int(c))
        ok = (lr >= 0) & (lc >= 0) & (lr < h) & (lc < w)
        passed[lr[ok], lc[ok]] = True
    free_now = passed & (cells != OCCUPIED)
    cells[free_now] = FREE
    m = inside & valid & ~hit
    cells[rr[m], cc[m]] = np.where(cells[rr[m], cc[m]] == OCCUPIED, OCCUPIED, FREE)
    m = inside & hit
    cells[rr[m], cc[m]] = OCCUPIED
    return cells


# ----------------------------------------------------------------------------- graph
def crop_of(cells):
    ys, xs = np.nonzero(cells != UNEXPLORED)
    if len(xs) == 0:
        return None
    h, w = cells.shape
    c0, r0 = max(xs.min() - CROP_MARGIN, 0), max(ys.min() - CROP_MARGIN, 0)
    c1, r1 = min(xs.max() + CROP_MARGIN, w - 1), min(ys.max() + CROP_MARGIN, h - 1)
    return int(c0), int(r0), int(c1 - c0 + 1), int(r1 - r0 + 1)


def supercover_free(free, a, b):
    """Whether every cell the segment between cell centres a and b touches is free
    (a, b as (col, row) in `free`'s frame)."""
    h, w = free.shape
    nx_, ny_ = abs(b[0] - a[0]), abs(b[1] - a[1])
    sx = (b[0] > a[0]) - (b[0] < a[0])
    sy = (b[1] > a[1]) - (b[1] < a[1])
    x, y = a

    def ok(x, y):
        return 0 <= x < w and 0 <= y < h and free[y, x]

    if not ok(x, y):
        return False
    ix = iy = 0
    while ix < nx_ or iy < ny_:
        dec = (1 + 2 * ix) * ny_ - (1 + 2 * iy) * nx_
        if dec == 0:
            if not ok(x + sx, y) or not ok(x, y + sy):
                return False
            x += sx
            y += sy
            ix += 1
            iy += 1
        elif dec < 0:
            x += sx
            ix += 1
        else:
            y += sy
            iy += 1
        if not ok(x, y):
            return False
    return True


def voronoi_graph(cells, res):
    """Returns (networkx graph with node attrs pos/cell/clearance, crop)."""
    crop = crop_of(cells)
    if crop is None:
        return nx.Graph(), None
    c0, r0, w, h = crop
    sub = cells[r0:r0 + h, c0:c0 + w]
    free = sub == FREE
    d2 = ndi.distance_transform_edt(free) ** 2
    d2 = np.rint(d2).astype(np.int64)
    skel = thin(free & (d2 > INFLATE_PX * INFLATE_PX))
    ys, xs = np.nonzero(skel)  # row-major order
    vid = -np.ones((h, w), dtype=np.int64)
    vid[ys, xs] = np.arange(len(xs))
    nv = len(xs)

    def on(c, r):
        if 0 <= c < w and 0 <= r < h and vid[r, c] >= 0:
            return int(vid[r, c])
        return None

    nbr = [[] for _ in range(nv)]
    for v in range(nv):
        c, r = int(xs[v]), int(ys[v])
        for dc, dr in N8:
            u = on(c + dc, r + dr)
            if u is None:
                continue
            if dc != 0 and dr != 0 and (on(c + dc, r) is not None or on(c, r + dr) is not None):
                continue
            nbr[v].append(u)
    key = [len(n) != 2 for n in nbr]
    parent = list(range(nv))

    def find(x):
        while parent[x] != x:
            parent[x] = parent[parent[x]]
            x = parent[x]
        return x

    for v in range(nv):
        if key[v]:
            for u in nbr[v]:
                if key[u]:
                    a, b = find(v), find(u)
                    if a != b:
                        parent[max(a, b)] = min(a, b)
    visited = [False] * nv

    def walk(start, first):
        pixels = [start, first]
        prev, cur = start, first
        while not key[cur]:
            visited[cur] = True
            x, y = nbr[cur][0], nbr[cur][1]
            nxt = x if x != prev else y
            pixels.append(nxt)
            prev, cur = cur, nxt
        return pixels

    chains = []
    for v in range(nv):
        if not key[v]:
            continue
        for u in nbr[v]:
            if key[u] or visited[u]:
                continue
            p = walk(v, u)
            chains.append([v, p[-1], p])
    for v in range(nv):
        if key[v] or visited[v]:
            continue
        key[v] = True
        p = walk(v, nbr[v][0])
        chains.append([v, v, p])
    for ch in chains:
        ch[0], ch[1] = find(ch[0]), find(ch[1])

    cluster_of = {}
    members = []
    for v in range(nv):
        if not key[v]:
            continue
        root = find(v)
        if root not in cluster_of:
            cluster_of[root] = len(members)
            members.append([])
        members[cluster_of[root]].append(v)
    reps = []
    for m in members:
        mx = sum(float(xs[v]) for v in m) / len(m)
        my = sum(float(ys[v]) for v in m) / len(m)
        best = (math.inf, m[0])
        for v in m:
            d = (float(xs[v]) - mx) ** 2 + (float(ys[v]) - my) ** 2
            if d < best[0]:
                best = (d, v)
        reps.append(best[1])

    def step(a, b):
        return math.hypot(float(xs[a]) - float(xs[b]), float(ys[a]) - float(ys[b]))

    cdeg = [0] * len(members)
    for a, b, _ in chains:
        cdeg[cluster_of[a]] += 1
        cdeg[cluster_of[b]] += 1
    spur_px = SPUR_MIN_M / res
    kept = []
    for a, b, p in chains:
        da, db = cdeg[cluster_of[a]], cdeg[cluster_of[b]]
        spur = (da == 1 and db >= 3) or (db == 1 and da >= 3)
        if spur and sum(step(p[i], p[i + 1]) for i in range(len(p) - 1)) < spur_px:
            continue
        kept.append((a, b, p))

    free_full = cells == FREE
    cells_of = [(c0 + int(xs[v]), r0 + int(ys[v])) for v in reps]
    crop_ix = [(int(ys[v]), int(xs[v])) for v in reps]
    edges = []
    edge_set = set()
    spacing_px = NODE_SPACING_M / res
    for a, b, p in kept:
        ca, cb = cluster_of[a], cluster_of[b]
        m = len(p) - 1
        if ca == cb and m < 3:
            continue
        pts = list(p)
        pts[0], pts[m] = reps[ca], reps[cb]
        cum = [0.0] * (m + 1)
        for j in range(1, m + 1):
            cum[j] = cum[j - 1] + step(pts[j - 1], pts[j])
        total = cum[m]
        k = max(3 if ca == cb else 1, int(math.floor(total / spacing_px + 0.5)))
        idx = [0]
        for i in range(1, k):
            t = total * i / k
            j = int(np.searchsorted(cum, t, side="left"))
            if 1 <= j < m and j > idx[-1]:
                idx.append(j)
        idx.append(m)

        def grid(j):
            return (c0 + int(xs[pts[j]]), r0 + int(ys[pts[j]]))

        def refine(a_, b_, out):
            if supercover_free(free_full, grid(a_), grid(b_)) or b_ - a_ < 2:
                out.append(b_)
                return
            mid = (a_ + b_) // 2
            refine(a_, mid, out)
            refine(mid, b_, out)

        refined = [idx[0]]
        for i in range(len(idx) - 1):
            refine(idx[i], idx[i + 1], refined)
        prev = ca
        for t in range(1, len(refined)):
            j = refined[t]
            if t == len(refined) - 1:
                node = cb
            else:
                cells_of.append(grid(j))
                crop_ix.append((int(ys[pts[j]]), int(xs[pts[j]])))
                node = len(cells_of) - 1
            if node != prev:
                e = (min(prev, node), max(prev, node))
                if e not in edge_set:
                    edge_set.add(e)
                    edges.append(e)
            prev = node

    g = nx.Graph()
    ox, oy = ORIGIN
    for i, (c, r) in enumerate(cells_of):
        g.add_node(i, cell=(c, r), pos=(ox + (c + 0.5) * res, oy + (r + 0.5) * res),
                   clearance=math.sqrt(d2[crop_ix[i]]) * res)
    for a, b in edges:
        pa, pb = g.nodes[a]["pos"], g.nodes[b]["pos"]
        g.add_edge(a, b, length=math.hypot(pa[0] - pb[0], pa[1] - pb[1]))
    if g.number_of_nodes() == 0:
        return g, crop
    comps = sorted(nx.connected_components(g), key=lambda s: (-len(s), min(s)))
    g = nx.convert_node_labels_to_integers(g.subgraph(sorted(comps[0])).copy(), ordering="sorted")
    return g, crop


# ----------------------------------------------------------------------------- rooms
def rooms_of_components(g, nodes, edges):
    sub = nx.Graph()
    sub.add_nodes_from(nodes)
    sub.add_edges_from(edges)
    room_of = {}
    comps = sorted(nx.connected_components(sub), key=min)
    rooms = 0
    for comp in comps:
        length = sum(g.edges[e]["length"] for e in sub.subgraph(comp).edges)
        if len(comp) < MIN_ROOM_NODES or length < MIN_ROOM_EDGE_M:
            continue
        for v in comp:
            room_of[v] = rooms
        rooms += 1
    return room_of, rooms


def door_integral(p, q, length, doors, sigma):
    steps = max(1, math.ceil(length / DOOR_SAMPLE_M))
    ds = length / steps
    mid = ((p[0] + q[0]) / 2, (p[1] + q[1]) / 2)
    reach = 0.5 * length + 4 * sigma
    near = [d for d in doors if math.hypot(d[0] - mid[0], d[1] - mid[1]) <= reach]
    if not near:
        return 0.0
    t = (np.arange(steps) + 0.5) / steps
    xs = p[0] + t * (q[0] - p[0])
    ys = p[1] + t * (q[1] - p[1])
    d = np.asarray(near)
    sq = (xs[None, :] - d[:, :1]) ** 2 + (ys[None, :] - d[:, 1:]) ** 2
    return float(np.exp(-sq / (2 * sigma * sigma)).sum() * ds)


def by_doors(g, doors):
    thr = DOOR_CUT_FRACTION * DOOR_SIGMA_M * math.sqrt(2 * math.pi)
    keep = [(a, b) for a, b, l in g.edges(data="length")
            if door_integral(g.nodes[a]["pos"], g.nodes[b]["pos"], l, doors, DOOR_SIGMA_M) < thr]
    return rooms_of_components(g, list(g.nodes), keep)


def by_constriction(g):
    steps = int((CONSTRICTION_MAX_M - CONSTRICTION_MIN_M) / CONSTRICTION_STEP_M + 0.5)
    best = None
    for k in range(steps + 1):
        delta = CONSTRICTION_MIN_M + k * CONSTRICTION_STEP_M
        nodes = [v for v in g.nodes if g.nodes[v]["clearance"] > delta]
        ns = set(nodes)
        edges = [(a, b) for a, b in g.edges if a in ns and b in ns]
        seg = rooms_of_components(g, nodes, edges)
        if best is None or seg[1] > best[1]:
            best = seg
    room_of, rooms = best
    # Multi-source Dijkstra, ties by (distance, room, node) like the Rust heap.
    dist = {v: math.inf for v in g.nodes}
    heap = []
    for v, r in room_of.items():
        dist[v] = 0.0
        heapq.heappush(heap, (0.0, r, v))
    done = set()
    out = {}
    while heap:
        d, r, v = heapq.heappop(heap)
        if v in done:
            continue
        done.add(v)
        out[v] = r
        for u in g.neighbors(v):
            nd = d + g.edges[v, u]["length"]
            if nd < dist[u]:
                dist[u] = nd
                heapq.heappush(heap, (nd, r, u))
    return out, rooms


# ----------------------------------------------------------------------------- frontiers
def frontiers(cells, robot_cell):
    eight = np.ones((3, 3), dtype=bool)
    free = cells == FREE
    labels, _ = ndi.label(free, structure=eight)
    c, r = robot_cell
    best = None
    for dy in range(-10, 11):
        for dx in range(-10, 11):
            y, x = r + dy, c + dx
            if 0 <= y < cells.shape[0] and 0 <= x < cells.shape[1] and free[y, x]:
                d = dx * dx + dy * dy
                if best is None or d < best[0]:
                    best = (d, labels[y, x])
    if best is None:
        return []
    comp = labels == best[1]
    unexplored = cells == UNEXPLORED
    four = ndi.generate_binary_structure(2, 1)
    near_unexplored = ndi.binary_dilation(unexplored, structure=four)
    near_occupied = ndi.binary_dilation(cells == OCCUPIED, structure=eight)
    fr = comp & near_unexplored & ~near_occupied
    cl, n = ndi.label(fr, structure=eight)
    out = []
    for k in range(1, n + 1):
        ys, xs = np.nonzero(cl == k) if n < 64 else np.nonzero(cl == k)
        if len(xs) < MIN_FRONTIER_CELLS:
            continue
        pts = np.stack([xs, ys], 1).astype(float)
        stride = max(1, -(-len(pts) // MEDOID_CANDIDATES))
        cand = pts[::stride]
        sums = np.sqrt(((cand[:, None, :] - pts[None, :, :]) ** 2).sum(-1)).sum(1)
        m = cand[int(np.argmin(sums))]
        out.append((int(m[0]), int(m[1]), len(xs)))
    return out


# ----------------------------------------------------------------------------- main
ORIGIN = (0.0, 0.0)


def run_snapshot(d):
    global ORIGIN
    meta = json.loads((d / "meta.json").read_text())
    ORIGIN = tuple(meta["origin"])
    res = meta["resolution"]
    before = np.load(d / "before.npy")
    after = np.load(d / "after.npy")
    points = np.load(d / "points.npy")
    classes = np.load(d / "classes.npy")
    doors = [tuple(p) for p in meta["doors"]]
    robot = meta["robot"]
    robot_cell = (int(math.floor((robot[0] - ORIGIN[0]) / res)),
                  int(math.floor((robot[1] - ORIGIN[1]) / res)))

    t0 = time.perf_counter()
    bev_update(before, points, classes, meta["camera"], ORIGIN, res,
               meta["obstacle_min_z"], meta["obstacle_max_z"])
    t1 = time.perf_counter()
    # The graph stages run on the map cmar produced, so the results are comparable.
    g, _ = voronoi_graph(after, res)
    t2 = time.perf_counter()
    fr = frontiers(after, robot_cell)
    t3 = time.perf_counter()
    door_rooms, n_door = by_doors(g, doors)
    con_rooms, n_con = by_constriction(g)
    t4 = time.perf_counter()
    return {
        "name": d.name,
        "bev_ms": (t1 - t0) * 1e3,
        "graph_ms": (t2 - t1) * 1e3,
        "frontier_ms": (t3 - t2) * 1e3,
        "rooms_ms": (t4 - t3) * 1e3,
        "total_ms": (t4 - t0) * 1e3,
        "nodes": g.number_of_nodes(),
        "edges": g.number_of_edges(),
        "door_rooms": n_door,
        "constriction_rooms": n_con,
        "frontiers": len(fr),
    }


def main():
    root = Path(sys.argv[1])
    for d in sorted(p for p in root.iterdir() if p.is_dir()):
        print(json.dumps(run_snapshot(d)), flush=True)


if __name__ == "__main__":
    main()
