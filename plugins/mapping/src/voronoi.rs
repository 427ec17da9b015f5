//! The sparse Voronoi graph of the explored free space (MoMa-LLM's navigation graph).
//!
//! 1. Obstacles are every cell that is not known free: occupied cells and the unexplored
//!    space, so the graph stays on explored ground. The free space is cropped to the
//!    explored bounding box plus a margin.
//! 2. Free cells within `INFLATE_PX` of an obstacle are dropped (MoMa-LLM's 1.1 px
//!    inflation of its distance transform), so no two skeleton pixels on either side of a
//!    one-cell wall are 8-neighbours. Within 1.1 px lie only the 4-neighbours, so this is
//!    a local test; the exact distance is computed only where it is read, at the nodes
//!    (their clearance).
//! 3. The rest is thinned to its skeleton (`thinning`, Guo–Hall): a discrete generalised
//!    Voronoi diagram, every pixel equidistant-ish from two obstacle sides.
//! 4. Skeleton pixels form a graph (4-neighbour links, diagonal links only where no
//!    4-path exists); pixels of degree ≠ 2 are junctions and ends, adjacent ones merged.
//! 5. Sparsification: every degree-2 chain between two junctions becomes an edge
//!    resampled with an intermediate node every `NODE_SPACING_M`; short dead-end spurs
//!    (thinning noise) are dropped; a straight edge that would touch a non-free cell is
//!    split at its chain's midpoint until none does.
//! 6. Only the largest connected component is kept (MoMa-LLM).
//!
//! `bench/voronoi_ref.py` implements the same steps with scipy / scikit-image / networkx.

use std::collections::BTreeSet;

use cmar_msgs::Cell;

use crate::bev::Bev;
use crate::grid::{supercover, CellXY, GridGeometry, N8_CCW};
use crate::rowbits::pack64;
use crate::thinning::{thin_tracked, ThinScratch};

use crate::clearance::Blocked;
pub use crate::clearance::{set_clearances, Clearances};

/// Free cells within this distance (cells) of an obstacle are not skeleton candidates.
pub const INFLATE_PX: f64 = 1.1;
// The skeleton mask tests the 4-neighbours only, which is exact for this range.
const _: () = assert!(INFLATE_PX >= 1.0 && INFLATE_PX < std::f64::consts::SQRT_2);
/// MoMa-LLM's sparsification: an intermediate node every 0.6 m along a chain.
pub const NODE_SPACING_M: f64 = 0.6;
/// Dead-end chains shorter than this (from a junction of degree ≥ 3) are thinning noise.
pub const SPUR_MIN_M: f64 = 0.3;
/// Cells around the explored box in the crop: unexplored, so the free space is closed.
pub const CROP_MARGIN: i32 = 2;

#[derive(Debug, Clone, PartialEq)]
pub struct GraphVertex {
    pub position: [f64; 2],
    /// Grid cell of the node.
    pub cell: CellXY,
    /// Distance to the nearest non-free cell (metres): the Hydra baseline cuts by it.
    pub clearance: f64,
}

#[derive(Debug, Clone, Default, PartialEq)]
pub struct VoronoiGraph {
    pub nodes: Vec<GraphVertex>,
    /// (a, b, length in metres), a < b, sorted.
    pub edges: Vec<(u32, u32, f64)>,
}

impl VoronoiGraph {
    /// Neighbours of every node with the edge lengths, in edge order.
    pub fn adjacency(&self) -> Vec<Vec<(u32, f64)>> {
        let mut adj = vec![Vec::new(); self.nodes.len()];
        for &(a, b, l) in &self.edges {
            adj[a as usize].push((b, l));
            adj[b as usize].push((a, l));
        }
        adj
    }

    /// The node nearest to `p` (ties: lowest id).
    pub fn nearest(&self, p: [f64; 2]) -> Option<u32> {
        let mut best: Option<(f64, u32)> = None;
        for (i, n) in self.nodes.iter().enumerate() {
            let d = (n.position[0] - p[0]).powi(2) + (n.position[1] - p[1]).powi(2);
            if best.is_none_or(|b| d < b.0) {
                best = Some((d, i as u32));
            }
        }
        best.map(|b| b.1)
    }
}

/// The cropped region the graph is built over.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Crop {
    pub c0: i32,
    pub r0: i32,
    pub w: usize,
    pub h: usize,
}

impl Crop {
    /// Explored box grown by `CROP_MARGIN`, clipped to the grid; `None` before anything
    /// is explored.
    pub fn of(bev: &Bev) -> Option<Self> {
        let g = bev.geometry();
        let [c0, r0, c1, r1] = bev.bounds()?;
        let (c0, r0) = ((c0 - CROP_MARGIN).max(0), (r0 - CROP_MARGIN).max(0));
        let c1 = (c1 + CROP_MARGIN).min(g.width as i32 - 1);
        let r1 = (r1 + CROP_MARGIN).min(g.height as i32 - 1);
        Some(Self {
            c0,
            r0,
            w: (c1 - c0 + 1) as usize,
            h: (r1 - r0 + 1) as usize,
        })
    }

    /// Row `r` of the crop's cells in `bev`.
    pub fn row<'a>(&self, bev: &'a Bev, r: usize) -> &'a [Cell] {
        let start = bev.geometry().index((self.c0, self.r0 + r as i32));
        &bev.cells()[start..start + self.w]
    }

    #[inline]
    pub fn grid_cell(&self, i: usize) -> CellXY {
        (self.c0 + (i % self.w) as i32, self.r0 + (i / self.w) as i32)
    }
}

/// Reusable buffers: a rebuild allocates little once warm.
#[derive(Debug, Clone, Default)]
pub struct GraphScratch {
    free: Vec<bool>,
    skel: Vec<bool>,
    thin: ThinScratch,
    vid: Vec<u32>,
    /// The crop's non-free cells by rows, for the nodes' clearance.
    blocked: Blocked,
}

struct Chain {
    a: usize,
    b: usize,
    /// Skeleton vertices from a key pixel of `a` to one of `b`.
    pixels: Vec<u32>,
}

fn find(parent: &mut [usize], mut x: usize) -> usize {
    while parent[x] != x {
        parent[x] = parent[parent[x]];
        x = parent[x];
    }
    x
}

/// Builds the sparse graph of `bev`'s explored free space.
pub fn build(bev: &Bev, s: &mut GraphScratch) -> VoronoiGraph {
    let (mut graph, clearances) = build_deferred(bev, s);
    clearances.fill(&mut graph);
    graph
}

/// As [`build`], with every node's clearance NaN until [`Clearances`] are filled in.
pub fn build_deferred<'a>(bev: &Bev, s: &'a mut GraphScratch) -> (VoronoiGraph, Clearances<'a>) {
    let Some(crop) = Crop::of(bev) else {
        let none = Clearances {
            blocked: &s.blocked,
            w: 0,
            h: 0,
            resolution: bev.geometry().resolution,
            cells: Vec::new(),
        };
        return (VoronoiGraph::default(), none);
    };
    let geom = *bev.geometry();
    let (w, h) = (crop.w, crop.h);
    let n = w * h;
    s.free.clear();
    for r in 0..h {
        s.free
            .extend(crop.row(bev, r).iter().map(|&c| c == Cell::Free));
    }
    s.skel.clear();
    s.skel.resize(n, false);
    for r in 0..h {
        skeleton_row(&s.free, w, h, r, &mut s.skel[r * w..(r + 1) * w]);
    }
    thin_tracked(&mut s.skel, w, h, (crop.c0, crop.r0), &mut s.thin);

    // Skeleton pixels as vertices, numbered in row-major order.
    // Read only where the skeleton is (`on` tests the mask first), so ids left from an
    // earlier rebuild are never seen and the array is not cleared per crop cell.
    if s.vid.len() < n {
        s.vid.resize(n, u32::MAX);
    }
    let mut pix: Vec<u32> = Vec::new();
    // The skeleton is a few pixels in a hundred, scattered: each block of 64 that holds
    // any becomes a bit mask whose set bits are visited, rather than a branch per pixel.
    for (b, block) in s.skel.chunks(64).enumerate() {
        // Most blocks hold none: an or over the block (vectorised) says so first.
        if !block.iter().fold(false, |any, &p| any | p) {
            continue;
        }
        let mut bits = pack64(block);
        while bits != 0 {
            let i = b * 64 + bits.trailing_zeros() as usize;
            bits &= bits - 1;
            s.vid[i] = pix.len() as u32;
            pix.push(i as u32);
        }
    }
    let on = |c: i32, r: i32| -> Option<u32> {
        if c < 0 || r < 0 || c >= w as i32 || r >= h as i32 {
            return None;
        }
        // The mask first: a byte per cell stays in cache where the ids' four do not.
        let i = r as usize * w + c as usize;
        s.skel[i].then(|| s.vid[i])
    };
    let nv = pix.len();
    let mut nbr: Vec<[u32; 8]> = vec![[u32::MAX; 8]; nv];
    let mut deg: Vec<u8> = vec![0; nv];
    for (v, &p) in pix.iter().enumerate() {
        let (c, r) = ((p as usize % w) as i32, (p as usize / w) as i32);
        for (dc, dr) in N8_CCW {
            let Some(u) = on(c + dc, r + dr) else {
                continue;
            };
            if dc != 0 && dr != 0 && (on(c + dc, r).is_some() || on(c, r + dr).is_some()) {
                continue;
            }
            nbr[v][deg[v] as usize] = u;
            deg[v] += 1;
        }
    }

    // Junctions and ends; adjacent ones are one cluster.
    let mut key: Vec<bool> = deg.iter().map(|&d| d != 2).collect();
    let mut parent: Vec<usize> = (0..nv).collect();
    for v in 0..nv {
        if !key[v] {
            continue;
        }
        for &u in &nbr[v][..deg[v] as usize] {
            let u = u as usize;
            if key[u] {
                let (a, b) = (find(&mut parent, v), find(&mut parent, u));
                if a != b {
                    parent[a.max(b)] = a.min(b);
                }
            }
        }
    }

    let mut chains: Vec<Chain> = Vec::new();
    let mut visited = vec![false; nv];
    let walk = |start: usize,
                first: usize,
                key: &[bool],
                visited: &mut [bool],
                nbr: &[[u32; 8]]|
     -> Vec<u32> {
        let mut pixels = vec![start as u32, first as u32];
        let (mut prev, mut cur) = (start, first);
        while !key[cur] {
            visited[cur] = true;
            let [x, y, ..] = nbr[cur];
            let next = if x as usize != prev { x } else { y } as usize;
            pixels.push(next as u32);
            prev = cur;
            cur = next;
        }
        pixels
    };
    for v in 0..nv {
        if !key[v] {
            continue;
        }
        for &u in &nbr[v][..deg[v] as usize] {
            let u = u as usize;
            if key[u] || visited[u] {
                continue;
            }
            let pixels = walk(v, u, &key, &mut visited, &nbr);
            let end = *pixels.last().unwrap_or(&(v as u32)) as usize;
            chains.push(Chain {
                a: v,
                b: end,
                pixels,
            });
        }
    }
    // Closed loops with no junction: their first pixel becomes one.
    for v in 0..nv {
        if key[v] || visited[v] {
            continue;
        }
        key[v] = true;
        let u = nbr[v][0] as usize;
        let pixels = walk(v, u, &key, &mut visited, &nbr);
        chains.push(Chain { a: v, b: v, pixels });
    }
    // Chain ends as cluster roots.
    for ch in &mut chains {
        ch.a = find(&mut parent, ch.a);
        ch.b = find(&mut parent, ch.b);
    }

    // Cluster ids in order of their smallest pixel.
    let mut cluster_of = vec![usize::MAX; nv];
    let mut members: Vec<Vec<usize>> = Vec::new();
    #[allow(clippy::needless_range_loop)] // `v` is a pixel id, used beyond indexing `key`
    for v in 0..nv {
        if !key[v] {
            continue;
        }
        let root = find(&mut parent, v);
        if cluster_of[root] == usize::MAX {
            cluster_of[root] = members.len();
            members.push(Vec::new());
        }
        members[cluster_of[root]].push(v);
    }
    let px_xy = |v: usize| -> (f64, f64) {
        let p = pix[v] as usize;
        ((p % w) as f64, (p / w) as f64)
    };
    let reps: Vec<usize> = members
        .iter()
        .map(|m| {
            let k = m.len() as f64;
            let (sx, sy) = m.iter().fold((0.0, 0.0), |acc, &v| {
                let (x, y) = px_xy(v);
                (acc.0 + x, acc.1 + y)
            });
            let (mx, my) = (sx / k, sy / k);
            let mut best = (f64::INFINITY, m[0]);
            for &v in m {
                let (x, y) = px_xy(v);
                let d = (x - mx).powi(2) + (y - my).powi(2);
                if d < best.0 {
                    best = (d, v);
                }
            }
            best.1
        })
        .collect();

    // Drop dead-end spurs hanging off a junction.
    let res = geom.resolution;
    let mut cdeg = vec![0usize; members.len()];
    for ch in &chains {
        cdeg[cluster_of[ch.a]] += 1;
        cdeg[cluster_of[ch.b]] += 1;
    }
    let spur_px = SPUR_MIN_M / res;
    let arc = |pixels: &[u32]| -> f64 {
        pixels
            .windows(2)
            .map(|p| {
                let (a, b) = (px_xy(p[0] as usize), px_xy(p[1] as usize));
                pixel_step(a, b)
            })
            .sum()
    };
    chains.retain(|ch| {
        let (da, db) = (cdeg[cluster_of[ch.a]], cdeg[cluster_of[ch.b]]);
        let spur = (da == 1 && db >= 3) || (db == 1 && da >= 3);
        !(spur && arc(&ch.pixels) < spur_px)
    });

    // Nodes: clusters first, then the resampled chain nodes.
    let to_grid = |v: usize| crop.grid_cell(pix[v] as usize);
    let mut cells: Vec<CellXY> = reps.iter().map(|&v| to_grid(v)).collect();
    let mut crop_index: Vec<usize> = reps.iter().map(|&v| pix[v] as usize).collect();
    let mut edges: BTreeSet<(u32, u32)> = BTreeSet::new();
    let mut edge_list: Vec<(u32, u32)> = Vec::new();
    let spacing_px = NODE_SPACING_M / res;
    for ch in &chains {
        let (ca, cb) = (cluster_of[ch.a], cluster_of[ch.b]);
        let m = ch.pixels.len() - 1;
        if ca == cb && m < 3 {
            continue;
        }
        let mut pts: Vec<usize> = ch.pixels.iter().map(|&v| v as usize).collect();
        pts[0] = reps[ca];
        pts[m] = reps[cb];
        let mut cum = vec![0.0f64; m + 1];
        for j in 1..=m {
            let (a, b) = (px_xy(pts[j - 1]), px_xy(pts[j]));
            cum[j] = cum[j - 1] + pixel_step(a, b);
        }
        let total = cum[m];
        let min_k = if ca == cb { 3 } else { 1 };
        let k = ((total / spacing_px + 0.5).floor() as usize).max(min_k);
        let mut idx = vec![0usize];
        for i in 1..k {
            let t = total * i as f64 / k as f64;
            let j = cum.partition_point(|&c| c < t);
            if j >= 1 && j < m && j > *idx.last().unwrap_or(&0) {
                idx.push(j);
            }
        }
        idx.push(m);
        // Split straight edges that would touch a non-free cell.
        let mut refined = vec![idx[0]];
        for win in idx.windows(2) {
            refine(bev, &geom, &pts, &to_grid, win[0], win[1], &mut refined);
        }
        let mut prev = ca as u32;
        for (t, &j) in refined.iter().enumerate().skip(1) {
            let node = if t == refined.len() - 1 {
                cb as u32
            } else {
                cells.push(to_grid(pts[j]));
                crop_index.push(pix[pts[j]] as usize);
                (cells.len() - 1) as u32
            };
            if node != prev {
                let e = (prev.min(node), prev.max(node));
                if edges.insert(e) {
                    edge_list.push(e);
                }
            }
            prev = node;
        }
    }

    // Largest connected component (ties: the one holding the lowest node id).
    let nn = cells.len();
    let mut comp: Vec<usize> = (0..nn).collect();
    for &(a, b) in &edge_list {
        let (x, y) = (find(&mut comp, a as usize), find(&mut comp, b as usize));
        if x != y {
            comp[x.max(y)] = x.min(y);
        }
    }
    let mut size = vec![0usize; nn];
    for i in 0..nn {
        let r = find(&mut comp, i);
        size[r] += 1;
    }
    let best = (0..nn).max_by(|&a, &b| size[a].cmp(&size[b]).then(b.cmp(&a)));
    let mut graph = VoronoiGraph::default();
    let mut node_cells = Vec::new();
    if let Some(best) = best {
        s.blocked.build(&s.free, w);
        let mut new_id = vec![u32::MAX; nn];
        for i in 0..nn {
            if find(&mut comp, i) == best {
                new_id[i] = graph.nodes.len() as u32;
                graph.nodes.push(GraphVertex {
                    position: geom.centre_of(cells[i]),
                    cell: cells[i],
                    clearance: f64::NAN,
                });
                node_cells.push(crop_index[i]);
            }
        }
        for &(a, b) in &edge_list {
            let (x, y) = (new_id[a as usize], new_id[b as usize]);
            if x != u32::MAX && y != u32::MAX {
                let (p, q) = (&graph.nodes[x as usize], &graph.nodes[y as usize]);
                let l = (p.position[0] - q.position[0]).hypot(p.position[1] - q.position[1]);
                graph.edges.push((x.min(y), x.max(y), l));
            }
        }
        graph.edges.sort_by_key(|a| (a.0, a.1));
    }
    let clearances = Clearances {
        blocked: &s.blocked,
        w,
        h,
        resolution: res,
        cells: node_cells,
    };
    (graph, clearances)
}

/// Row `r` of the skeleton candidates: free cells whose 4-neighbours are free too (step 2
/// of the module doc; beyond the crop counts as free, the crop's margin is unexplored).
/// Written as whole-row ands so that it vectorises: it runs over every crop cell.
fn skeleton_row(free: &[bool], w: usize, h: usize, r: usize, out: &mut [bool]) {
    let row = &free[r * w..(r + 1) * w];
    let up = if r > 0 {
        &free[(r - 1) * w..r * w]
    } else {
        row
    };
    let down = if r + 1 < h {
        &free[(r + 1) * w..(r + 2) * w]
    } else {
        row
    };
    for ((o, &here), (&u, &d)) in out.iter_mut().zip(row).zip(up.iter().zip(down)) {
        *o = here & u & d;
    }
    if w < 2 {
        return;
    }
    // Left and right neighbours; the crop's first and last columns have only one.
    out[0] &= row[1];
    out[w - 1] &= row[w - 2];
    for ((o, &left), &right) in out[1..w - 1].iter_mut().zip(&row[..w - 2]).zip(&row[2..]) {
        *o &= left & right;
    }
}

/// Distance between two pixels, most often 8-neighbours: those from a table (1 or √2,
/// which is what `hypot` gives for them, bit for bit), others by `hypot`, which is slow.
fn pixel_step(a: (f64, f64), b: (f64, f64)) -> f64 {
    let (dx, dy) = ((a.0 - b.0).abs(), (a.1 - b.1).abs());
    match (dx, dy) {
        (0.0, 0.0) => 0.0,
        (1.0, 0.0) | (0.0, 1.0) => 1.0,
        (1.0, 1.0) => std::f64::consts::SQRT_2,
        _ => dx.hypot(dy),
    }
}

/// Pushes the chain indices after `a` up to `b` (included), splitting at midpoints while
/// the straight segment touches a cell that is not free.
fn refine(
    bev: &Bev,
    geom: &GridGeometry,
    pts: &[usize],
    to_grid: &impl Fn(usize) -> CellXY,
    a: usize,
    b: usize,
    out: &mut Vec<usize>,
) {
    let clear = supercover(to_grid(pts[a]), to_grid(pts[b]), |xy| {
        geom.index_checked(xy)
            .is_some_and(|i| bev.cell(i) == Cell::Free)
    });
    if clear || b - a < 2 {
        out.push(b);
        return;
    }
    let mid = (a + b) / 2;
    refine(bev, geom, pts, to_grid, a, mid, out);
    refine(bev, geom, pts, to_grid, mid, b, out);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pixel_steps_are_hypot_bit_for_bit() {
        for dx in -3i32..=3 {
            for dy in -3i32..=3 {
                let (a, b) = ((5.0, 7.0), (5.0 + dx as f64, 7.0 + dy as f64));
                let want = (dx as f64).hypot(dy as f64);
                assert_eq!(pixel_step(a, b).to_bits(), want.to_bits(), "({dx}, {dy})");
            }
        }
    }
}
