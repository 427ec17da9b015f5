//! Frontier extraction, as MoMa-LLM: free cells in the robot's 8-connected free component
//! that have an unexplored 4-neighbour and no occupied 8-neighbour, clustered
//! 8-connected; small clusters are dropped and each cluster is centred on its medoid.
//! Reads the map, never writes it.

use cmar_msgs::{Cell, Frontier, FrontierKind};

use crate::bev::Bev;
use crate::grid::CellXY;
use crate::rowbits::RowBits;
use crate::voronoi::Crop;

/// Clusters below this many cells (0.3 m at 5 cm) are dropped: a sliver that thin is a
/// rounding artefact at an obstacle's edge, not an opening worth a decision.
pub const MIN_FRONTIER_CELLS: usize = 6;
/// Medoid candidates per cluster: above this, every k-th cell is tried, which keeps the
/// cost linear in the cluster size while staying within a few cells of the true medoid.
const MEDOID_CANDIDATES: usize = 256;
/// How far from the robot's cell a free seed is looked for (cells), when the robot stands
/// on a cell that is not free (its footprint is cleared on odometry, so this is rare).
const SEED_SEARCH: i32 = 10;

const N8: [(i32, i32); 8] = [
    (1, 0),
    (-1, 0),
    (0, 1),
    (0, -1),
    (1, 1),
    (-1, 1),
    (1, -1),
    (-1, -1),
];

/// Reusable buffers: a frontier pass allocates nothing once warm.
#[derive(Debug, Clone, Default)]
pub struct FrontierScratch {
    /// Per grid cell: `FRONTIER`, `CLUSTERED`.
    state: Vec<u8>,
    /// The map's states as row bitsets, its free runs and the robot's component.
    rows: RowBits,
    /// One row's frontier cells, a bit per cell.
    row_frontier: Vec<u64>,
    queue: Vec<u32>,
    cells: Vec<u32>,
    cluster: Vec<u32>,
}

impl FrontierScratch {
    fn reset(&mut self, n: usize) {
        self.state.clear();
        self.state.resize(n, 0);
        self.queue.clear();
        self.cells.clear();
    }
}

/// `FrontierScratch::state` bits.
const FRONTIER: u8 = 1;
const CLUSTERED: u8 = 2;

fn seed(bev: &Bev, robot: [f64; 2]) -> Option<usize> {
    let geom = bev.geometry();
    let (c, r) = geom.cell_of(robot);
    let mut best: Option<(i32, usize)> = None;
    for dy in -SEED_SEARCH..=SEED_SEARCH {
        for dx in -SEED_SEARCH..=SEED_SEARCH {
            let Some(i) = geom.index_checked((c + dx, r + dy)) else {
                continue;
            };
            let d = dx * dx + dy * dy;
            if bev.cell(i) == Cell::Free && best.is_none_or(|b| d < b.0) {
                best = Some((d, i));
            }
        }
    }
    best.map(|b| b.1)
}

/// The frontiers reachable from `robot`, numbered in row-major order of their first cell,
/// all `Within` and in no room (use [`extract_with`] to label them).
pub fn extract(bev: &Bev, robot: [f64; 2], s: &mut FrontierScratch) -> Vec<Frontier> {
    extract_with(bev, robot, s, |_, _| (FrontierKind::Within, None))
}

/// As [`extract`], with each cluster's kind and room from `label(cells, medoid)` (cells:
/// grid indices, sorted).
pub fn extract_with(
    bev: &Bev,
    robot: [f64; 2],
    s: &mut FrontierScratch,
    label: impl FnMut(&[u32], usize) -> (FrontierKind, Option<u32>),
) -> Vec<Frontier> {
    let found = clusters(bev, robot, s);
    label_clusters(bev, &found, label)
}

/// One frontier before labelling: its cells (grid indices, sorted) and their medoid.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Cluster {
    pub cells: Vec<u32>,
    pub medoid: usize,
}

/// The frontiers of [`clusters`], numbered in their order, labelled by `label`.
pub fn label_clusters(
    bev: &Bev,
    clusters: &[Cluster],
    mut label: impl FnMut(&[u32], usize) -> (FrontierKind, Option<u32>),
) -> Vec<Frontier> {
    let geom = bev.geometry();
    clusters
        .iter()
        .enumerate()
        .map(|(id, c)| {
            let (kind, room) = label(&c.cells, c.medoid);
            Frontier {
                id: id as u32,
                centre: geom.centre_of(geom.cell_at(c.medoid)),
                cells: c.cells.len() as u32,
                kind,
                room,
            }
        })
        .collect()
}

/// The frontier clusters reachable from `robot`, in row-major order of their first cell:
/// everything [`extract_with`] does but the labels, which need the topology.
pub fn clusters(bev: &Bev, robot: [f64; 2], s: &mut FrontierScratch) -> Vec<Cluster> {
    let geom = *bev.geometry();
    s.reset(geom.len());
    if !frontier_cells(bev, robot, s) {
        return Vec::new();
    }
    let at = |xy: CellXY| geom.index_checked(xy);

    // Cluster 8-connected, seeds in row-major order so ids do not depend on the flood.
    let mut found = Vec::new();
    for k in 0..s.cells.len() {
        let seed = s.cells[k] as usize;
        if s.state[seed] & CLUSTERED != 0 {
            continue;
        }
        s.state[seed] |= CLUSTERED;
        s.cluster.clear();
        s.queue.push(seed as u32);
        while let Some(i) = s.queue.pop() {
            s.cluster.push(i);
            let xy = geom.cell_at(i as usize);
            for (dx, dy) in N8 {
                if let Some(j) = at((xy.0 + dx, xy.1 + dy)) {
                    if s.state[j] & (FRONTIER | CLUSTERED) == FRONTIER {
                        s.state[j] |= CLUSTERED;
                        s.queue.push(j as u32);
                    }
                }
            }
        }
        if s.cluster.len() < MIN_FRONTIER_CELLS {
            continue;
        }
        s.cluster.sort_unstable();
        let medoid = medoid(&geom, &s.cluster);
        found.push(Cluster {
            cells: s.cluster.clone(),
            medoid,
        });
    }
    found
}

/// Fills `s.cells` (grid indices, row-major) with the frontier cells of the robot's
/// 8-connected free component and marks them `FRONTIER`; false if there is no free cell
/// near the robot. The component is walked a free run at a time and each of its rows
/// tested 64 cells a word (see `rowbits`): a cell-by-cell flood of the free space took
/// most of a map rebuild's time on the benchmark map.
fn frontier_cells(bev: &Bev, robot: [f64; 2], s: &mut FrontierScratch) -> bool {
    let (Some(start), Some(crop)) = (seed(bev, robot), Crop::of(bev)) else {
        return false;
    };
    let geom = *bev.geometry();
    s.rows.build(bev, crop);
    let (c, r) = geom.cell_at(start);
    if !s
        .rows
        .mark_component(((c - crop.c0) as usize, (r - crop.r0) as usize))
    {
        return false;
    }
    let mut row_done = None;
    for (i, run) in s.rows.runs().iter().enumerate() {
        if !s.rows.in_component(i) {
            continue;
        }
        let row = run.row as usize;
        if row_done != Some(row) {
            s.rows.frontier_row(row, &mut s.row_frontier);
            row_done = Some(row);
        }
        let (a, b) = (run.a as usize, run.b as usize);
        for k in a / 64..=b / 64 {
            // Bits a..=b of the row that fall in word k.
            let lo = if k == a / 64 { a % 64 } else { 0 };
            let hi = if k == b / 64 { b % 64 } else { 63 };
            let mask = (u64::MAX << lo) & (u64::MAX >> (63 - hi));
            let mut bits = s.row_frontier[k] & mask;
            while bits != 0 {
                let col = k * 64 + bits.trailing_zeros() as usize;
                bits &= bits - 1;
                let i = geom.index((crop.c0 + col as i32, crop.r0 + row as i32));
                s.state[i] |= FRONTIER;
                s.cells.push(i as u32);
            }
        }
    }
    true
}

/// The cluster cell with the least summed distance to the others (ties: lowest index).
fn medoid(geom: &crate::grid::GridGeometry, cluster: &[u32]) -> usize {
    let xy: Vec<(f64, f64)> = cluster
        .iter()
        .map(|&i| {
            let (c, r) = geom.cell_at(i as usize);
            (c as f64, r as f64)
        })
        .collect();
    let stride = cluster.len().div_ceil(MEDOID_CANDIDATES).max(1);
    let mut best = (f64::INFINITY, cluster[0] as usize);
    for k in (0..cluster.len()).step_by(stride) {
        let (x, y) = xy[k];
        let sum: f64 = xy.iter().map(|&(a, b)| (a - x).hypot(b - y)).sum();
        if sum < best.0 {
            best = (sum, cluster[k] as usize);
        }
    }
    best.1
}

#[cfg(test)]
mod tests {
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    use super::*;
    use crate::bev::BevConfig;

    const N4: [(i32, i32); 4] = [(1, 0), (-1, 0), (0, 1), (0, -1)];

    /// The definition, cell by cell: a free cell with an unexplored 4-neighbour and no
    /// occupied 8-neighbour (cells beyond the grid are neither).
    fn is_frontier(bev: &Bev, (c, r): CellXY) -> bool {
        let geom = bev.geometry();
        let at = |(dc, dr): (i32, i32)| geom.index_checked((c + dc, r + dr)).map(|j| bev.cell(j));
        at((0, 0)) == Some(Cell::Free)
            && N4.iter().any(|&d| at(d) == Some(Cell::Unexplored))
            && N8.iter().all(|&d| at(d) != Some(Cell::Occupied))
    }

    /// The frontier cells of the free component of `start`, by a plain 8-connected flood.
    fn by_flood(bev: &Bev, start: usize) -> Vec<u32> {
        let geom = bev.geometry();
        let mut seen = vec![false; geom.len()];
        let (mut stack, mut out) = (vec![start], Vec::new());
        seen[start] = true;
        while let Some(i) = stack.pop() {
            let xy = geom.cell_at(i);
            if is_frontier(bev, xy) {
                out.push(i as u32);
            }
            for (dc, dr) in N8 {
                if let Some(j) = geom.index_checked((xy.0 + dc, xy.1 + dr)) {
                    if !seen[j] && bev.cell(j) == Cell::Free {
                        seen[j] = true;
                        stack.push(j);
                    }
                }
            }
        }
        out.sort_unstable();
        out
    }

    /// Random maps of rectangles of every state on a small grid (so that they reach its
    /// rim, and the explored box spans several 64-cell words): the row-bitset frontier
    /// cells are the flood's, from every start.
    #[test]
    fn the_run_walk_finds_the_floods_frontier_cells() {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        for round in 0..60 {
            let cfg = BevConfig {
                resolution: 0.05,
                extent_m: rng.gen_range(2.0..9.0),
                obstacle_min_z: 0.1,
                obstacle_max_z: 1.5,
                max_depth: 5.0,
                inflation_radius: 0.3,
            };
            let mut bev = Bev::new(cfg, [0.0, 0.0]);
            let g = *bev.geometry();
            let (w, h) = (g.width as i32, g.height as i32);
            for _ in 0..rng.gen_range(5..60) {
                let cell = match rng.gen_range(0..10) {
                    0..=5 => Cell::Free,
                    6..=8 => Cell::Occupied,
                    _ => Cell::Unexplored,
                };
                let (c0, r0) = (rng.gen_range(0..w), rng.gen_range(0..h));
                let (c1, r1) = (c0 + rng.gen_range(0..w / 2), r0 + rng.gen_range(0..h / 2));
                for r in r0..=r1.min(h - 1) {
                    for c in c0..=c1.min(w - 1) {
                        bev.set((c, r), cell);
                    }
                }
            }
            let mut s = FrontierScratch::default();
            for _ in 0..5 {
                let p = [rng.gen_range(-1.0..1.0), rng.gen_range(-1.0..1.0)];
                s.reset(g.len());
                let found = frontier_cells(&bev, p, &mut s);
                let want = seed(&bev, p).map(|start| by_flood(&bev, start));
                assert_eq!(found, want.is_some(), "round {round} from {p:?}");
                assert_eq!(
                    s.cells,
                    want.unwrap_or_default(),
                    "round {round} from {p:?}"
                );
            }
        }
    }
}
