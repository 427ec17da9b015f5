//! Path queries: which cells to plan between, then `astar`. Owns the snapping of start
//! and goal out of the inflation and the choice of the cell from which an object is
//! reached; the connected components it checks reachability with are rebuilt lazily,
//! only when a query arrives after the map changed.

use cmar_msgs::PathReply;

use crate::astar::{
    metres_to_cost, prune, search, search_with, traversal, AstarScratch, Traversal,
};
use crate::bev::Bev;
use crate::components::Components;
use crate::grid::{supercover, CellXY};

/// How far a start or goal inside the inflation is moved to the nearest traversable
/// cell: a little more than the inflation radius, so a robot pressed against a wall
/// still gets out, but a goal inside a large obstacle is refused rather than moved.
pub const SNAP_RADIUS_M: f64 = 1.0;
/// How far beyond `reach` of an object's footprint a fallback approach cell is searched.
pub const OBJECT_SEARCH_M: f64 = 3.0;
/// Approach cells up to this much farther from the footprint than the nearest one are as
/// good: a box rasterised to 5 cm cells makes a few centimetres meaningless, and among
/// them the cheapest to reach is taken rather than one round the far side.
pub const APPROACH_SLACK_M: f64 = 0.15;
/// A base stops within its arrival tolerance of a path's end (actuation's
/// `reach_tolerance`, 0.1 m), short of it along the path: approach cells this far inside
/// `reach` are taken when the nearest allows, so that stopping point is still in reach.
pub const ARRIVAL_MARGIN_M: f64 = 0.1;

/// Distance from a point to an axis-aligned rectangle (0 inside).
fn rect_distance(p: [f64; 2], min: [f64; 2], max: [f64; 2]) -> f64 {
    let dx = (min[0] - p[0]).max(p[0] - max[0]).max(0.0);
    let dy = (min[1] - p[1]).max(p[1] - max[1]).max(0.0);
    // Not `hypot`: this runs for every cell near a goal object and every cell A* pushes
    // towards one, and metre-scale values need none of its overflow care.
    (dx * dx + dy * dy).sqrt()
}

/// The point of an axis-aligned rectangle nearest to `p`.
fn rect_nearest(p: [f64; 2], min: [f64; 2], max: [f64; 2]) -> [f64; 2] {
    [p[0].clamp(min[0], max[0]), p[1].clamp(min[1], max[1])]
}

/// Whether an arm at cell `i` reaches the footprint without going through a wall: no
/// wall cell on the segment to the footprint's nearest point (its own cell excepted, a
/// box pushed against a wall may share it).
fn reaches_past_walls(bev: &Bev, i: usize, min: [f64; 2], max: [f64; 2]) -> bool {
    let geom = bev.geometry();
    let here = geom.cell_at(i);
    let there = geom.cell_of(rect_nearest(geom.centre_of(here), min, max));
    supercover(here, there, |xy| {
        xy == there || geom.index_checked(xy).is_none_or(|j| !bev.is_wall(j))
    })
}

/// Where a path should end.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Goal {
    Point([f64; 2]),
    /// The reachable cell nearest to this footprint, within `reach` of it when possible.
    Footprint {
        min: [f64; 2],
        max: [f64; 2],
        reach: f64,
    },
}

/// At most this many replies are kept per map state.
const MEMO_LEN: usize = 64;

#[derive(Debug, Clone)]
pub struct Planner {
    components: Components,
    astar: AstarScratch,
    /// Cell offsets within `SNAP_RADIUS_M`, nearest first (ties by row then column).
    snap: Vec<CellXY>,
    /// Replies on the map state `memo_revision` ([`Bev::path_revision`]), by question
    /// ([`Planner::question`]): a reply depends only on the map, the start and the goal,
    /// and planners ask the same one again within a map state (ranking candidates, then
    /// driving to the chosen one).
    memo: Vec<([u64; 8], PathReply)>,
    memo_revision: Option<(u64, u64)>,
}

impl Planner {
    pub fn new(resolution: f64) -> Self {
        let r = (SNAP_RADIUS_M / resolution).ceil() as i32;
        let mut snap: Vec<CellXY> = (-r..=r)
            .flat_map(|dy| (-r..=r).map(move |dx| (dx, dy)))
            .filter(|(dx, dy)| dx * dx + dy * dy <= r * r)
            .collect();
        snap.sort_by_key(|&(dx, dy)| (dx * dx + dy * dy, dy, dx));
        Self {
            components: Components::default(),
            astar: AstarScratch::default(),
            snap,
            memo: Vec::new(),
            memo_revision: None,
        }
    }

    /// A query as exact bits: start, then the goal's kind and numbers.
    fn question(from: [f64; 2], goal: &Goal) -> [u64; 8] {
        let [x, y] = from.map(f64::to_bits);
        match *goal {
            Goal::Point([gx, gy]) => [x, y, 0, gx.to_bits(), gy.to_bits(), 0, 0, 0],
            Goal::Footprint { min, max, reach } => [
                x,
                y,
                1,
                min[0].to_bits(),
                min[1].to_bits(),
                max[0].to_bits(),
                max[1].to_bits(),
                reach.to_bits(),
            ],
        }
    }

    /// The nearest traversable cell to `p` (in component `want`, when given), and whether
    /// it had to be moved there.
    fn snap(&self, bev: &Bev, p: [f64; 2], want: Option<u32>) -> Option<(usize, bool)> {
        let geom = bev.geometry();
        let (c, r) = geom.cell_of(p);
        self.snap.iter().find_map(|&(dx, dy)| {
            let xy = (c + dx, r + dy);
            let i = geom.index_checked(xy)?;
            let l = self.components.at(xy);
            (l != 0 && want.is_none_or(|w| w == l)).then_some((i, (dx, dy) != (0, 0)))
        })
    }

    /// The best approach tier of a footprint among cells of component `want`: within
    /// reach (and not through a wall) first, then free before unexplored; and the
    /// nearest distance in that tier.
    fn nearest_tier(
        &self,
        bev: &Bev,
        min: [f64; 2],
        max: [f64; 2],
        reach: f64,
        want: u32,
    ) -> Option<(bool, Traversal, f64)> {
        let geom = bev.geometry();
        let margin = reach + OBJECT_SEARCH_M;
        let lo = geom.cell_of([min[0] - margin, min[1] - margin]);
        let hi = geom.cell_of([max[0] + margin, max[1] + margin]);
        let (c0, r0) = (lo.0.max(0), lo.1.max(0));
        let (c1, r1) = (
            hi.0.min(geom.width as i32 - 1),
            hi.1.min(geom.height as i32 - 1),
        );
        let mut best: Option<(bool, Traversal, f64)> = None;
        for r in r0..=r1 {
            for c in c0..=c1 {
                if self.components.at((c, r)) != want {
                    continue;
                }
                let i = geom.index((c, r));
                let d = rect_distance(geom.centre_of((c, r)), min, max);
                let beyond = d > reach || !reaches_past_walls(bev, i, min, max);
                let key = (beyond, traversal(bev, i), d);
                let better = best.is_none_or(|b| {
                    (key.0, key.1)
                        .cmp(&(b.0, b.1))
                        .then(key.2.total_cmp(&b.2))
                        .is_lt()
                });
                if better {
                    best = Some(key);
                }
            }
        }
        best
    }

    /// Plans from `from` to `goal` on the current map. No path is `length: None`.
    pub fn plan(&mut self, bev: &Bev, from: [f64; 2], goal: &Goal) -> PathReply {
        if self.memo_revision != Some(bev.path_revision()) {
            self.memo_revision = Some(bev.path_revision());
            self.memo.clear();
        }
        let question = Self::question(from, goal);
        if let Some((_, reply)) = self.memo.iter().find(|(q, _)| *q == question) {
            return reply.clone();
        }
        let reply = self.solve(bev, from, goal);
        if self.memo.len() == MEMO_LEN {
            self.memo.remove(0);
        }
        self.memo.push((question, reply.clone()));
        reply
    }

    fn solve(&mut self, bev: &Bev, from: [f64; 2], goal: &Goal) -> PathReply {
        let none = PathReply::none();
        self.components.update(bev);
        let Some((start, start_moved)) = self.snap(bev, from, None) else {
            return none;
        };
        let want = self.components.of(bev, start);
        let (target, end) = match *goal {
            Goal::Point(g) => match self.snap(bev, g, Some(want)) {
                Some((t, moved)) => (t, (!moved).then_some(g)),
                None => return none,
            },
            Goal::Footprint { min, max, reach } => {
                return self.plan_to_footprint(bev, from, (start, start_moved), min, max, reach)
            }
        };
        // Same component: A* cannot fail, and never floods the map looking.
        let Some(cells) = search(bev, start, target, &mut self.astar) else {
            return none;
        };
        Self::reply(bev, from, start_moved, &cells, end, true)
    }

    /// The cheapest path to any cell of the best approach tier within `APPROACH_SLACK_M`
    /// of the nearest one (one multi-goal A*, its heuristic the distance still to go).
    fn plan_to_footprint(
        &mut self,
        bev: &Bev,
        from: [f64; 2],
        (start, start_moved): (usize, bool),
        min: [f64; 2],
        max: [f64; 2],
        reach: f64,
    ) -> PathReply {
        let want = self.components.of(bev, start);
        let Some((beyond, class, nearest)) = self.nearest_tier(bev, min, max, reach, want) else {
            return PathReply::none();
        };
        let mut within = nearest + APPROACH_SLACK_M;
        if !beyond {
            within = within.min((reach - ARRIVAL_MARGIN_M).max(nearest));
        }
        let geom = *bev.geometry();
        let dist = |xy: CellXY| rect_distance(geom.centre_of(xy), min, max);
        let components = &self.components;
        let cells = search_with(
            bev,
            start,
            |_, xy| metres_to_cost(dist(xy) - within, geom.resolution),
            |i| {
                let xy = geom.cell_at(i);
                traversal(bev, i) == class
                    && dist(xy) <= within
                    && components.at(xy) == want
                    && (beyond || reaches_past_walls(bev, i, min, max))
            },
            &mut self.astar,
        );
        match cells {
            Some(cells) => Self::reply(bev, from, start_moved, &cells, None, !beyond),
            None => PathReply::none(),
        }
    }

    /// Waypoints from `from` along the pruned cells; the last is `end` when given (an
    /// exact goal point), else the last cell's centre. `reaches`: see `PathReply`.
    fn reply(
        bev: &Bev,
        from: [f64; 2],
        start_moved: bool,
        cells: &[usize],
        end: Option<[f64; 2]>,
        reaches: bool,
    ) -> PathReply {
        let (Some(&start), Some(&target)) = (cells.first(), cells.last()) else {
            return PathReply::none();
        };
        let kept = prune(bev, cells);
        let geom = bev.geometry();
        let centre = |i: usize| geom.centre_of(geom.cell_at(i));
        let mut waypoints = vec![from];
        if start_moved {
            waypoints.push(centre(start));
        }
        waypoints.extend(kept.iter().skip(1).map(|&i| centre(i)));
        let end = end.unwrap_or_else(|| centre(target));
        if kept.len() > 1 {
            if let Some(last) = waypoints.last_mut() {
                *last = end;
            }
        } else if waypoints.last() != Some(&end) {
            waypoints.push(end);
        }
        let length = waypoints
            .windows(2)
            .map(|w| (w[1][0] - w[0][0]).hypot(w[1][1] - w[0][1]))
            .sum();
        PathReply {
            length: Some(length),
            waypoints,
            reaches,
        }
    }
}
