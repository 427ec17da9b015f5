//! Grid A* over the BEV map (8-connected, octile heuristic) and line-of-sight pruning of
//! its result. The search is the `pathfinding` crate's `astar` step for step — same heap
//! order, same tie-breaking, so the same paths — on flat per-cell arrays reused between
//! searches instead of a hash map per search, which made path queries most of an
//! episode's cost. Costs follow MoMa-LLM: a free cell
//! costs 1 per cell of step length, an unexplored cell 501, an inflated obstacle is
//! forbidden. This module searches between given cells; choosing them is `planner`'s job.

use std::cmp::Ordering;
use std::collections::BinaryHeap;

use crate::bev::Bev;
use crate::grid::{bresenham, supercover, CellXY};

/// How a cell may be crossed, cheapest first.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Traversal {
    Free,
    Unexplored,
    Forbidden,
}

/// MoMa-LLM's cost of a free cell, per cell of step length.
pub const FREE_COST: u64 = 1;
/// MoMa-LLM's cost of an unexplored cell: allowed, but only when nothing known is near.
pub const UNEXPLORED_COST: u64 = 501;
/// Step lengths in thousandths of a cell: integer costs keep the search exact and
/// deterministic; 1414 ≥ 1000·√2 keeps the octile heuristic consistent.
const STRAIGHT: u64 = 1000;
const DIAGONAL: u64 = 1414;
const NEIGHBOURS: [(i32, i32, u64); 8] = [
    (1, 0, STRAIGHT),
    (-1, 0, STRAIGHT),
    (0, 1, STRAIGHT),
    (0, -1, STRAIGHT),
    (1, 1, DIAGONAL),
    (-1, 1, DIAGONAL),
    (1, -1, DIAGONAL),
    (-1, -1, DIAGONAL),
];

#[inline]
pub fn traversal(bev: &Bev, index: usize) -> Traversal {
    bev.traversal(index)
}

#[inline]
fn cost_of(t: Traversal) -> Option<u64> {
    match t {
        Traversal::Free => Some(FREE_COST),
        Traversal::Unexplored => Some(UNEXPLORED_COST),
        Traversal::Forbidden => None,
    }
}

/// Reusable buffers of the search. The search is bound by memory traffic on these, so
/// they are as small as they can be: a byte per cell says whether this pass reached it,
/// and only for cells it did is the other array read, a `u64` per cell holding the cost
/// so far and the step that reached the cell (its index in `NEIGHBOURS`, 3 bits; costs
/// stay far below 2^61).
#[derive(Debug, Clone, Default)]
pub struct AstarScratch {
    stamp: Vec<u8>,
    pass: u8,
    reached: Vec<u64>,
    heap: BinaryHeap<Open>,
}

impl AstarScratch {
    fn reset(&mut self, n: usize) {
        if self.stamp.len() != n {
            self.stamp = vec![0; n];
            self.reached = vec![0; n];
            self.pass = 0;
        }
        self.pass = self.pass.wrapping_add(1);
        if self.pass == 0 {
            // Wrapped after 255 searches: clear the stamps rather than misread old ones.
            self.stamp.fill(0);
            self.pass = 1;
        }
        self.heap.clear();
    }

    fn cost(&self, i: usize) -> u64 {
        self.reached[i] >> 3
    }
}

/// An open-list entry, ordered as `pathfinding`'s `SmallestCostHolder`: least estimate
/// first, then the larger cost so far; the cell does not take part. It keeps the
/// heuristic's share of the estimate instead of the cost (cost = estimate − heuristic),
/// so that it fits in 16 bytes rather than 24: the heap moves entries on every push and
/// pop. For equal estimates the larger cost is the smaller heuristic, so the order is
/// the same. A heuristic is about a thousand per cell of distance: `u32` holds it for any
/// grid that fits in memory, and a larger one is capped.
#[derive(Debug, Clone, Copy)]
struct Open {
    estimate: u64,
    heuristic: u32,
    cell: u32,
}

impl Open {
    fn cost(&self) -> u64 {
        self.estimate - self.heuristic as u64
    }
}

impl PartialEq for Open {
    fn eq(&self, other: &Self) -> bool {
        self.estimate == other.estimate && self.heuristic == other.heuristic
    }
}

impl Eq for Open {}

impl PartialOrd for Open {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}

impl Ord for Open {
    fn cmp(&self, other: &Self) -> Ordering {
        other
            .estimate
            .cmp(&self.estimate)
            .then(other.heuristic.cmp(&self.heuristic))
    }
}

/// The cheapest 8-connected cell path from `start` to `goal` (indices, both included),
/// `None` when the goal cannot be reached. Entering a cell costs its cost times the step.
pub fn search(bev: &Bev, start: usize, goal: usize, s: &mut AstarScratch) -> Option<Vec<usize>> {
    let (gc, gr) = bev.geometry().cell_at(goal);
    search_with(
        bev,
        start,
        |_, (c, r)| {
            let (dx, dy) = (
                (c - gc).unsigned_abs() as u64,
                (r - gr).unsigned_abs() as u64,
            );
            FREE_COST * (STRAIGHT * dx.max(dy) + (DIAGONAL - STRAIGHT) * dx.min(dy))
        },
        |i| i == goal,
        s,
    )
}

/// A* to the first cell that satisfies `success`, guided by `heuristic` (of a cell's
/// index and column and row, in cost units: it must not exceed the true remaining cost,
/// see [`metres_to_cost`]).
pub fn search_with(
    bev: &Bev,
    start: usize,
    mut heuristic: impl FnMut(usize, CellXY) -> u64,
    mut success: impl FnMut(usize) -> bool,
    s: &mut AstarScratch,
) -> Option<Vec<usize>> {
    let geom = *bev.geometry();
    s.reset(geom.len());
    let pass = s.pass;
    s.stamp[start] = pass;
    s.reached[start] = 0;
    s.heap.push(Open {
        estimate: 0,
        heuristic: 0,
        cell: start as u32,
    });
    while let Some(open) = s.heap.pop() {
        let (cost, i) = (open.cost(), open.cell as usize);
        if success(i) {
            // Back along the steps that reached each cell.
            let mut path = vec![i];
            let mut at = i;
            while at != start {
                let (dx, dy, _) = NEIGHBOURS[(s.reached[at] & 7) as usize];
                let (c, r) = geom.cell_at(at);
                at = geom.index((c - dx, r - dy));
                path.push(at);
            }
            path.reverse();
            return Some(path);
        }
        // A cell is pushed again when a cheaper way to it is found: skip the stale ones.
        if cost > s.cost(i) {
            continue;
        }
        let (c, r) = geom.cell_at(i);
        for (k, (dx, dy, step)) in NEIGHBOURS.into_iter().enumerate() {
            let xy = (c + dx, r + dy);
            let Some(j) = geom.index_checked(xy) else {
                continue;
            };
            let Some(unit) = cost_of(traversal(bev, j)) else {
                continue;
            };
            let new_cost = cost + unit * step;
            if s.stamp[j] == pass && s.cost(j) <= new_cost {
                continue;
            }
            s.stamp[j] = pass;
            s.reached[j] = new_cost << 3 | k as u64;
            // Capped, so that it fits (see `Open`): a lower one is still a lower bound.
            let h = heuristic(j, xy).min(u32::MAX as u64);
            s.heap.push(Open {
                estimate: new_cost + h,
                heuristic: h as u32,
                cell: j as u32,
            });
        }
    }
    None
}

/// A lower bound, in search cost units, of travelling `metres` (free cells, straight).
pub fn metres_to_cost(metres: f64, resolution: f64) -> u64 {
    (metres.max(0.0) / resolution * (FREE_COST * STRAIGHT) as f64).floor() as u64
}

/// Whether the straight line between two cells touches no forbidden cell (supercover:
/// no corner of an obstacle's inflation is clipped) and crosses at most `unexplored`
/// unexplored cells (counted along its Bresenham line, the cells it really runs through).
pub fn line_of_sight(bev: &Bev, a: usize, b: usize, unexplored: usize) -> bool {
    let geom = bev.geometry();
    let (ca, cb) = (geom.cell_at(a), geom.cell_at(b));
    let clear = supercover(ca, cb, |xy| {
        geom.index_checked(xy)
            .is_some_and(|i| traversal(bev, i) != Traversal::Forbidden)
    });
    let mut count = 0;
    clear
        && bresenham(ca, cb, |xy, _, _| {
            let unknown = geom
                .index_checked(xy)
                .is_some_and(|i| traversal(bev, i) == Traversal::Unexplored);
            count += unknown as usize;
            count <= unexplored
        })
}

/// Drops the cells of `path` that a straight line can skip: from each kept cell, the
/// furthest later cell in sight is kept next. A shortcut may cross no more unexplored
/// cells than the stretch it replaces, so pruning never trades a detour through known
/// free space for a line through the unknown.
pub fn prune(bev: &Bev, path: &[usize]) -> Vec<usize> {
    let Some(&first) = path.first() else {
        return Vec::new();
    };
    // unknown[k] = unexplored cells among path[..k].
    let mut unknown = Vec::with_capacity(path.len() + 1);
    unknown.push(0usize);
    for &i in path {
        let last = unknown[unknown.len() - 1];
        unknown.push(last + (traversal(bev, i) == Traversal::Unexplored) as usize);
    }
    let mut out = vec![first];
    let mut anchor = 0;
    while anchor + 1 < path.len() {
        let mut best = anchor + 1;
        for k in anchor + 2..path.len() {
            let budget = unknown[k + 1] - unknown[anchor];
            if line_of_sight(bev, path[anchor], path[k], budget) {
                best = k;
            } else {
                break;
            }
        }
        out.push(path[best]);
        anchor = best;
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::bev::BevConfig;
    use cmar_msgs::Cell;

    /// The `pathfinding` crate's search, as this module used it before: the reference.
    fn reference(bev: &Bev, start: usize, goal: usize) -> Option<Vec<usize>> {
        let geom = *bev.geometry();
        let (gc, gr) = geom.cell_at(goal);
        let successors = |&i: &usize| {
            let (c, r) = geom.cell_at(i);
            NEIGHBOURS
                .iter()
                .filter_map(|&(dx, dy, step)| {
                    let j = geom.index_checked((c + dx, r + dy))?;
                    cost_of(traversal(bev, j)).map(|cost| (j, cost * step))
                })
                .collect::<Vec<_>>()
        };
        let heuristic = |&i: &usize| {
            let (c, r) = geom.cell_at(i);
            let (dx, dy) = (
                (c - gc).unsigned_abs() as u64,
                (r - gr).unsigned_abs() as u64,
            );
            FREE_COST * (STRAIGHT * dx.max(dy) + (DIAGONAL - STRAIGHT) * dx.min(dy))
        };
        pathfinding::directed::astar::astar(&start, successors, heuristic, |&i| i == goal)
            .map(|(p, _)| p)
    }

    #[test]
    fn same_paths_as_the_pathfinding_crate() {
        let cfg = BevConfig {
            resolution: 0.1,
            extent_m: 4.0,
            obstacle_min_z: 0.1,
            obstacle_max_z: 1.5,
            max_depth: 5.0,
            inflation_radius: 0.0,
        };
        let mut bev = Bev::new(cfg, [0.0, 0.0]);
        let geom = *bev.geometry();
        // A deterministic scatter of free, unexplored and occupied cells: many equal-cost
        // routes, so tie-breaking shows.
        for i in 0..geom.len() {
            let cell = match (i * 7919 + 17) % 11 {
                0..=1 => Cell::Occupied,
                2..=4 => Cell::Unexplored,
                _ => Cell::Free,
            };
            bev.set(geom.cell_at(i), cell);
        }
        let mut s = AstarScratch::default();
        let mut found = 0;
        for k in 0..60 {
            let (a, b) = ((k * 131 + 7) % geom.len(), (k * 977 + 301) % geom.len());
            let (ours, theirs) = (search(&bev, a, b, &mut s), reference(&bev, a, b));
            found += ours.is_some() as usize;
            assert_eq!(ours, theirs, "search {a} -> {b}");
        }
        assert!(found > 20, "most pairs connect: {found}");
    }
}
