//! Frontier extraction, as MoMa-LLM: free cells in the robot's 8-connected free component
//! that have an unexplored 4-neighbour and no occupied 8-neighbour, clustered
//! 8-connected; small clusters are dropped and each cluster is centred on its medoid.
//! Reads the map, never writes it.

use cmar_msgs::{Cell, Frontier, FrontierKind};

use crate::bev::Bev;
use crate::grid::CellXY;

/// Clusters below this many cells (0.3 m at 5 cm) are dropped: a sliver that thin is a
/// rounding artefact at an obstacle's edge, not an opening worth a decision.
pub const MIN_FRONTIER_CELLS: usize = 6;
/// Medoid candidates per cluster: above this, every k-th cell is tried, which keeps the
/// cost linear in the cluster size while staying within a few cells of the true medoid.
const MEDOID_CANDIDATES: usize = 256;
/// How far from the robot's cell a free seed is looked for (cells), when the robot stands
/// on a cell that is not free (its footprint is cleared on odometry, so this is rare).
const SEED_SEARCH: i32 = 10;

const N4: [(i32, i32); 4] = [(1, 0), (-1, 0), (0, 1), (0, -1)];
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
    /// Per grid cell: `VISITED` by this pass's flood fill, `FRONTIER`, `CLUSTERED`. One
    /// byte per cell in one array, cleared each pass: the flood's time is memory traffic,
    /// and a separate 32-bit visit stamp per cell was four times these bytes again.
    state: Vec<u8>,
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
const VISITED: u8 = 1;
const FRONTIER: u8 = 2;
const CLUSTERED: u8 = 4;

/// A free cell with an unexplored 4-neighbour and no occupied 8-neighbour: cell `i`, at
/// column `c` and row `r` (given: the flood knows them, and a division per cell showed).
fn is_frontier(cells: &[Cell], gw: usize, gh: usize, i: usize, (c, r): (usize, usize)) -> bool {
    if c == 0 || r == 0 || c + 1 == gw || r + 1 == gh {
        // On the rim of the grid: bounds-checked neighbours.
        let at = |(dx, dy): (i32, i32)| {
            let (x, y) = (c as i64 + dx as i64, r as i64 + dy as i64);
            (x >= 0 && y >= 0 && x < gw as i64 && y < gh as i64)
                .then(|| cells[y as usize * gw + x as usize])
        };
        return N4.iter().any(|&d| at(d) == Some(Cell::Unexplored))
            && N8.iter().all(|&d| at(d) != Some(Cell::Occupied));
    }
    // Most free cells have no unexplored 4-neighbour: test that first.
    let unexplored = |j: usize| cells[j] == Cell::Unexplored;
    if !(unexplored(i - 1) || unexplored(i + 1) || unexplored(i - gw) || unexplored(i + gw)) {
        return false;
    }
    [
        i - gw - 1,
        i - gw,
        i - gw + 1,
        i - 1,
        i + 1,
        i + gw - 1,
        i + gw,
        i + gw + 1,
    ]
    .iter()
    .all(|&j| cells[j] != Cell::Occupied)
}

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
    let Some(start) = seed(bev, robot) else {
        return Vec::new();
    };
    let at = |xy: CellXY| geom.index_checked(xy);

    // Flood the free component a row span at a time (a stack of span seeds; cells are
    // read in memory order, which is what makes this fast), noting frontier cells.
    let cells = bev.cells();
    let (gw, gh) = (geom.width as usize, geom.height as usize);
    let free = |i: usize| cells[i] == Cell::Free;
    let visited = |state: &[u8], i: usize| state[i] & VISITED != 0;
    s.queue.push(start as u32);
    while let Some(seed) = s.queue.pop() {
        let seed = seed as usize;
        if visited(&s.state, seed) {
            continue;
        }
        let row = seed - seed % gw;
        let (mut a, mut b) = (seed, seed);
        while a > row && free(a - 1) && !visited(&s.state, a - 1) {
            a -= 1;
        }
        while b + 1 < row + gw && free(b + 1) && !visited(&s.state, b + 1) {
            b += 1;
        }
        let r = row / gw;
        for i in a..=b {
            s.state[i] |= VISITED;
            if is_frontier(cells, gw, gh, i, (i - row, r)) {
                s.state[i] |= FRONTIER;
                s.cells.push(i as u32);
            }
        }
        // Free runs of the rows above and below that touch the span, 8-connected.
        let (lo, hi) = (a.max(row + 1) - 1 - row, (b + 1).min(row + gw - 1) - row);
        for other in [r.wrapping_sub(1), r + 1] {
            if other >= gh {
                continue;
            }
            let base = other * gw;
            let mut in_run = false;
            for x in lo..=hi {
                let j = base + x;
                let open = free(j) && !visited(&s.state, j);
                if open && !in_run {
                    s.queue.push(j as u32);
                }
                in_run = open;
            }
        }
    }

    // Cluster 8-connected, seeds in row-major order so ids do not depend on the flood.
    s.cells.sort_unstable();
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
