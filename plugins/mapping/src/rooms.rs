//! Room segmentation of the Voronoi graph: MoMa-LLM's door-based cut and, as the
//! "MoMa-LLM w/ Hydra" baseline, Hydra's constriction-based cut. Both return one room id
//! (or none) per node; rooms are numbered by their lowest node id.

use std::cmp::Ordering;
use std::collections::BinaryHeap;

use crate::voronoi::VoronoiGraph;

/// Bandwidth of the door kernel density (MoMa-LLM: about 0.15 m).
pub const DOOR_SIGMA_M: f64 = 0.15;
/// An edge is cut when its line integral of the door density reaches this share of the
/// integral along a line straight through a door (σ√(2π)): an edge ending at the door
/// centre gets half, one passing 0.25 m beside it about a quarter.
pub const DOOR_CUT_FRACTION: f64 = 0.25;
/// Step of the numerical line integral.
pub const DOOR_SAMPLE_M: f64 = 0.02;
/// Components smaller than this are not rooms (MoMa-LLM drops isolated nodes and tiny
/// components): fewer nodes, or less edge length in metres.
pub const MIN_ROOM_NODES: usize = 3;
pub const MIN_ROOM_EDGE_M: f64 = 1.0;
/// Clearance thresholds the constriction baseline tries (metres): from a narrow doorway
/// for the 0.6 m wide Fetch up to the half-width of a large room.
pub const CONSTRICTION_MIN_M: f64 = 0.2;
pub const CONSTRICTION_MAX_M: f64 = 1.5;
pub const CONSTRICTION_STEP_M: f64 = 0.05;

/// Which segmentation the map publishes (config `map.segmentation`).
pub use cmar_node::params::RoomSegmentation;

/// One segmentation: the room of each node.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Segmentation {
    pub room_of: Vec<Option<u32>>,
    pub rooms: usize,
}

fn find(parent: &mut [usize], mut x: usize) -> usize {
    while parent[x] != x {
        parent[x] = parent[parent[x]];
        x = parent[x];
    }
    x
}

/// Components of the graph restricted to `keep_node` nodes and `keep_edge` edges; the
/// ones large enough become rooms, numbered by their lowest node.
fn rooms_of_components(
    g: &VoronoiGraph,
    keep_node: impl Fn(usize) -> bool,
    keep_edge: impl Fn(usize) -> bool,
) -> Segmentation {
    let n = g.nodes.len();
    let mut parent: Vec<usize> = (0..n).collect();
    for (k, &(a, b, _)) in g.edges.iter().enumerate() {
        let (a, b) = (a as usize, b as usize);
        if keep_edge(k) && keep_node(a) && keep_node(b) {
            let (x, y) = (find(&mut parent, a), find(&mut parent, b));
            if x != y {
                parent[x.max(y)] = x.min(y);
            }
        }
    }
    let mut nodes = vec![0usize; n];
    let mut length = vec![0.0f64; n];
    for i in 0..n {
        if keep_node(i) {
            let r = find(&mut parent, i);
            nodes[r] += 1;
        }
    }
    for (k, &(a, b, l)) in g.edges.iter().enumerate() {
        let (a, b) = (a as usize, b as usize);
        if keep_edge(k) && keep_node(a) && keep_node(b) {
            let r = find(&mut parent, a);
            length[r] += l;
        }
    }
    let mut id = vec![u32::MAX; n];
    let mut seg = Segmentation {
        room_of: vec![None; n],
        rooms: 0,
    };
    for i in 0..n {
        if !keep_node(i) {
            continue;
        }
        let r = find(&mut parent, i);
        if nodes[r] < MIN_ROOM_NODES || length[r] < MIN_ROOM_EDGE_M {
            continue;
        }
        if id[r] == u32::MAX {
            id[r] = seg.rooms as u32;
            seg.rooms += 1;
        }
        seg.room_of[i] = Some(id[r]);
    }
    seg
}

/// MoMa-LLM's door-based segmentation: edges whose door density integral is high are
/// cut; what stays connected is a room.
pub fn by_doors(g: &VoronoiGraph, doors: &[[f64; 2]]) -> Segmentation {
    let sigma = DOOR_SIGMA_M;
    let threshold = DOOR_CUT_FRACTION * sigma * (2.0 * std::f64::consts::PI).sqrt();
    let cut: Vec<bool> = g
        .edges
        .iter()
        .map(|&(a, b, len)| {
            let (p, q) = (g.nodes[a as usize].position, g.nodes[b as usize].position);
            door_integral(p, q, len, doors, sigma) >= threshold
        })
        .collect();
    rooms_of_components(g, |_| true, |k| !cut[k])
}

/// ∫ Σ_doors exp(−d²/2σ²) ds along the segment p → q (midpoint rule); doors farther than
/// 4σ beyond the segment's half-length from its midpoint are skipped (< 4e-4 each).
pub fn door_integral(p: [f64; 2], q: [f64; 2], len: f64, doors: &[[f64; 2]], sigma: f64) -> f64 {
    let steps = ((len / DOOR_SAMPLE_M).ceil() as usize).max(1);
    let ds = len / steps as f64;
    let mid = [0.5 * (p[0] + q[0]), 0.5 * (p[1] + q[1])];
    let reach = 0.5 * len + 4.0 * sigma;
    let inv = 1.0 / (2.0 * sigma * sigma);
    let mut sum = 0.0;
    for d in doors {
        let (dx, dy) = (d[0] - mid[0], d[1] - mid[1]);
        // A cheap rejection of the far doors first (most of them; `hypot` is slow); the
        // exact test below decides the rest.
        if dx * dx + dy * dy > 1.001 * reach * reach || dx.hypot(dy) > reach {
            continue;
        }
        for k in 0..steps {
            let t = (k as f64 + 0.5) / steps as f64;
            let x = p[0] + t * (q[0] - p[0]) - d[0];
            let y = p[1] + t * (q[1] - p[1]) - d[1];
            sum += (-(x * x + y * y) * inv).exp() * ds;
        }
    }
    sum
}

/// Hydra's constriction-based segmentation: for each clearance threshold δ the nodes
/// with clearance > δ fall into components; the δ giving the most rooms wins (ties: the
/// smallest), and every other node joins the room nearest along the graph.
pub fn by_constriction(g: &VoronoiGraph) -> Segmentation {
    let steps = ((CONSTRICTION_MAX_M - CONSTRICTION_MIN_M) / CONSTRICTION_STEP_M + 0.5) as usize;
    let mut best: Option<Segmentation> = None;
    for k in 0..=steps {
        let delta = CONSTRICTION_MIN_M + k as f64 * CONSTRICTION_STEP_M;
        let seg = rooms_of_components(g, |i| g.nodes[i].clearance > delta, |_| true);
        if best.as_ref().is_none_or(|b| seg.rooms > b.rooms) {
            best = Some(seg);
        }
    }
    let Some(mut seg) = best else {
        return Segmentation::default();
    };
    grow(g, &mut seg.room_of);
    seg
}

#[derive(PartialEq)]
struct Item(f64, u32, u32);
impl Eq for Item {}
impl PartialOrd for Item {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}
impl Ord for Item {
    /// Min-heap on (distance, room, node).
    fn cmp(&self, other: &Self) -> Ordering {
        other
            .0
            .total_cmp(&self.0)
            .then(other.1.cmp(&self.1))
            .then(other.2.cmp(&self.2))
    }
}

/// Multi-source Dijkstra from the seeded nodes: each unseeded node takes the room of the
/// nearest seed along the graph (ties: lower room id).
pub fn grow(g: &VoronoiGraph, room_of: &mut [Option<u32>]) {
    let adj = g.adjacency();
    let mut dist = vec![f64::INFINITY; g.nodes.len()];
    let mut heap = BinaryHeap::new();
    for (i, r) in room_of.iter().enumerate() {
        if let Some(r) = r {
            dist[i] = 0.0;
            heap.push(Item(0.0, *r, i as u32));
        }
    }
    let mut done = vec![false; g.nodes.len()];
    while let Some(Item(d, r, i)) = heap.pop() {
        let i = i as usize;
        if done[i] {
            continue;
        }
        done[i] = true;
        room_of[i] = Some(r);
        for &(j, l) in &adj[i] {
            let nd = d + l;
            if nd < dist[j as usize] {
                dist[j as usize] = nd;
                heap.push(Item(nd, r, j));
            }
        }
    }
}

/// Graph distances from `source` (Dijkstra over edge lengths).
pub fn distances(adj: &[Vec<(u32, f64)>], source: u32) -> Vec<f64> {
    let mut dist = vec![f64::INFINITY; adj.len()];
    let mut heap = BinaryHeap::new();
    dist[source as usize] = 0.0;
    heap.push(Item(0.0, 0, source));
    while let Some(Item(d, _, i)) = heap.pop() {
        if d > dist[i as usize] {
            continue;
        }
        for &(j, l) in &adj[i as usize] {
            let nd = d + l;
            if nd < dist[j as usize] {
                dist[j as usize] = nd;
                heap.push(Item(nd, 0, j));
            }
        }
    }
    dist
}
