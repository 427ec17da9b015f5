//! Grid A* over the BEV map (the `pathfinding` crate's `astar`, 8-connected, octile
//! heuristic) and line-of-sight pruning of its result. Costs follow MoMa-LLM: a free cell
//! costs 1 per cell of step length, an unexplored cell 501, an inflated obstacle is
//! forbidden. This module searches between given cells; choosing them is `planner`'s job.

use cmar_msgs::Cell;
use pathfinding::directed::astar::astar;

use crate::bev::Bev;
use crate::grid::{bresenham, supercover};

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
    if bev.inflated(index) {
        return Traversal::Forbidden;
    }
    match bev.cell(index) {
        Cell::Free => Traversal::Free,
        Cell::Unexplored => Traversal::Unexplored,
        Cell::Occupied => Traversal::Forbidden,
    }
}

#[inline]
fn cost_of(t: Traversal) -> Option<u64> {
    match t {
        Traversal::Free => Some(FREE_COST),
        Traversal::Unexplored => Some(UNEXPLORED_COST),
        Traversal::Forbidden => None,
    }
}

/// The cheapest 8-connected cell path from `start` to `goal` (indices, both included),
/// `None` when the goal cannot be reached. Entering a cell costs its cost times the step.
pub fn search(bev: &Bev, start: usize, goal: usize) -> Option<Vec<usize>> {
    let geom = *bev.geometry();
    let (gc, gr) = geom.cell_at(goal);
    let goal = goal as u32;
    search_with(
        bev,
        start,
        |i| {
            let (c, r) = geom.cell_at(i);
            let (dx, dy) = (
                (c - gc).unsigned_abs() as u64,
                (r - gr).unsigned_abs() as u64,
            );
            FREE_COST * (STRAIGHT * dx.max(dy) + (DIAGONAL - STRAIGHT) * dx.min(dy))
        },
        |i| i as u32 == goal,
    )
}

/// A* to the first cell that satisfies `success`, guided by `heuristic` (in cost units:
/// it must not exceed the true remaining cost, see [`metres_to_cost`]).
pub fn search_with(
    bev: &Bev,
    start: usize,
    mut heuristic: impl FnMut(usize) -> u64,
    mut success: impl FnMut(usize) -> bool,
) -> Option<Vec<usize>> {
    let geom = *bev.geometry();
    let successors = |&i: &u32| {
        let (c, r) = geom.cell_at(i as usize);
        let mut out = [(0u32, 0u64); 8];
        let mut n = 0;
        for (dx, dy, step) in NEIGHBOURS {
            let Some(j) = geom.index_checked((c + dx, r + dy)) else {
                continue;
            };
            if let Some(cost) = cost_of(traversal(bev, j)) {
                out[n] = (j as u32, cost * step);
                n += 1;
            }
        }
        out.into_iter().take(n)
    };
    let (path, _cost) = astar(
        &(start as u32),
        successors,
        |&i| heuristic(i as usize),
        |&i| success(i as usize),
    )?;
    Some(path.into_iter().map(|i| i as usize).collect())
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
