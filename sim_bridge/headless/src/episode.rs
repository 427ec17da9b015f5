//! Episodes (a scene, a start pose, a target category, a seed, a task kind) as JSON
//! files, the seeded IOS episode generator, and the ground-truth shortest path for SPL:
//! grid A* on the footprint-inflated map with every door open, to a cell within reach of
//! the nearest reachable target (of its container, for an object inside or on one).

use std::path::Path;

use cmar_msgs::{Pose2, TargetSpec, TaskKind, TaskRequest};
use cmar_node::params::FetchParams;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::geom2::{point_in_polygon, Rect2};
use crate::prior::Prior;
use crate::scene::{parse_json, Scene, SpecError};
use crate::structure::Structure;
use crate::world::static_obstacles;

/// Cell size of the ground-truth planning grid (metres). It is the benchmark's
/// definition of l in SPL, deliberately independent of the robot's own map resolution.
pub const GT_CELL: f64 = 0.05;
/// Start poses tried before `Episode::ios` gives up.
const START_ATTEMPTS: usize = 2000;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Task {
    /// Interactive object search in an unexplored house.
    Ios,
    /// Search after non-target objects moved (partially known house).
    Nts,
    /// Search after the target itself was relocated.
    Tr,
}

impl Task {
    pub fn to_msg(self) -> TaskKind {
        match self {
            Task::Ios => TaskKind::Ios,
            Task::Nts => TaskKind::Nts,
            Task::Tr => TaskKind::Tr,
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Episode {
    pub scene: Scene,
    pub start: Pose2,
    /// Target category.
    pub target: String,
    pub seed: u64,
    pub task: Task,
    /// NTS / TR: how much of the containers' contents the prior holds (1 none, 2 half, 3 all).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub level: Option<u8>,
    /// NTS / TR: the robot's memory before the change, delivered at tick 0 as sensor data.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub prior: Option<Prior>,
    /// What changed (for reports; the robot never sees it).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub change: Option<Change>,
    /// Ground-truth shortest path at generation time (metres), for reports.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub shortest_path: Option<f64>,
    /// An open-vocabulary instruction ("I am thirsty, find me a drink") the robot is
    /// given instead of the category; success is then seeing any accepted category.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub instruction: Option<String>,
    /// Ground truth of the instruction: the categories besides `target` that satisfy it
    /// (a human judgement, like the paper's; the robot never sees it).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub accept: Vec<String>,
}

/// The change an NTS / TR episode makes to the house its prior shows.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Change {
    /// The target instance that appeared (NTS) or moved (TR).
    pub object: String,
    /// Its receptacle and room before (TR) — `None` for an object that appeared.
    pub from_parent: Option<String>,
    pub from_room: Option<String>,
    pub to_parent: Option<String>,
    pub to_room: Option<String>,
}

impl Change {
    /// A relocation that stayed in its room.
    pub fn same_room(&self) -> bool {
        self.from_room.is_some() && self.from_room == self.to_room
    }
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum EpisodeError {
    #[error(transparent)]
    Spec(#[from] SpecError),
    #[error("target: no object of category \"{0}\" in the scene")]
    UnknownTarget(String),
    #[error("no collision-free start from which a \"{0}\" is reachable in a room without one")]
    NoStart(String),
}

impl Episode {
    /// Parses and validates an episode; faults name their JSON path (`scene.objects[3].size`).
    pub fn from_json_str(text: &str) -> Result<Self, SpecError> {
        let ep: Episode = parse_json(text)?;
        ep.scene.validate().map_err(|e| e.under("scene"))?;
        let s = ep.start;
        if !(s.x.is_finite() && s.y.is_finite() && s.yaw.is_finite()) {
            return Err(SpecError::invalid("start", "must be finite"));
        }
        if !ep.scene.has_category(&ep.target) {
            return Err(SpecError::invalid(
                "target",
                format!("no object of category \"{}\" in the scene", ep.target),
            ));
        }
        for (i, a) in ep.accept.iter().enumerate() {
            if !ep.scene.has_category(a) {
                return Err(SpecError::invalid(
                    format!("accept[{i}]"),
                    format!("no object of category \"{a}\" in the scene"),
                ));
            }
        }
        if !ep.accept.is_empty() && ep.instruction.is_none() {
            return Err(SpecError::invalid(
                "accept",
                "only an instruction episode accepts other categories",
            ));
        }
        if ep.instruction.as_ref().is_some_and(|i| i.trim().is_empty()) {
            return Err(SpecError::invalid("instruction", "must not be blank"));
        }
        if let Some(level) = ep.level {
            if !(1..=3).contains(&level) {
                return Err(SpecError::invalid("level", "must be 1, 2 or 3"));
            }
        }
        if let Some(prior) = &ep.prior {
            prior.scene_before(&ep.scene)?;
        }
        Ok(ep)
    }

    pub fn load(path: &Path) -> Result<Self, SpecError> {
        let file = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|e| SpecError::Io {
            file: file.clone(),
            reason: e.to_string(),
        })?;
        Self::from_json_str(&text).map_err(|e| SpecError::InFile {
            file,
            inner: Box::new(e),
        })
    }

    pub fn to_json(&self) -> String {
        // Plain data with string keys: serialising it cannot fail.
        serde_json::to_string_pretty(self).unwrap_or_default()
    }

    /// The task request the bridge announces at tick 0.
    pub fn task_request(&self, step_limit: u32) -> TaskRequest {
        TaskRequest {
            task: self.task.to_msg(),
            target: match &self.instruction {
                Some(text) => TargetSpec::Instruction(text.clone()),
                None => TargetSpec::Category(self.target.clone()),
            },
            step_limit,
        }
    }

    /// An IOS episode as given: no prior, no change, no instruction, no path yet.
    pub fn new(scene: Scene, start: Pose2, target: &str, seed: u64) -> Self {
        Self {
            scene,
            start,
            target: target.to_string(),
            seed,
            task: Task::Ios,
            level: None,
            prior: None,
            change: None,
            shortest_path: None,
            instruction: None,
            accept: Vec::new(),
        }
    }

    /// An IOS episode: a start drawn from `seed` at a random collision-free location,
    /// with a random yaw, in a room that holds no instance of `target`, from which a
    /// target is reachable.
    pub fn ios(
        scene: Scene,
        target: &str,
        seed: u64,
        fetch: &FetchParams,
    ) -> Result<Self, EpisodeError> {
        let targets: Vec<usize> = (0..scene.objects.len())
            .filter(|&i| scene.objects[i].category == target)
            .collect();
        if targets.is_empty() {
            return Err(EpisodeError::UnknownTarget(target.to_string()));
        }
        let target_rooms: Vec<usize> = targets
            .iter()
            .filter_map(|&i| {
                let p = scene.objects[i].position;
                scene.room_at([p[0], p[1]])
            })
            .collect();
        let rooms: Vec<usize> = (0..scene.rooms.len())
            .filter(|r| !target_rooms.contains(r))
            .collect();
        if rooms.is_empty() {
            return Err(EpisodeError::NoStart(target.to_string()));
        }
        let grid = NavGrid::new(&scene, fetch.radius);
        let panels = Structure::new(&scene).panels;
        let blocked_by_closed_door = |p: [f64; 2]| {
            panels
                .iter()
                .zip(&scene.doors)
                .any(|(s, d)| !d.open && s.footprint.distance(p) < fetch.radius)
        };
        // One flood fill from the goals answers "is a target reachable from here?" for
        // every candidate start at once.
        let goals = goal_rects(&scene, target);
        let reach = fetch.radius + fetch.reach;
        let reaching = grid.reaching(|c| {
            let p = grid.centre(c);
            goals.iter().any(|g| g.distance(p) <= reach)
        });
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        for _ in 0..START_ATTEMPTS {
            let r = rooms[rng.gen_range(0..rooms.len())];
            let poly = &scene.rooms[r].polygon;
            let (lo, hi) = crate::geom2::polygon_bounds(poly);
            let p = [rng.gen_range(lo[0]..hi[0]), rng.gen_range(lo[1]..hi[1])];
            let yaw = rng.gen_range(-std::f64::consts::PI..std::f64::consts::PI);
            // The start must also be free of the doors as they are (closed ones block).
            if !point_in_polygon(p, poly)
                || scene.room_at(p) != Some(r)
                || !grid.is_free_at(p)
                || blocked_by_closed_door(p)
            {
                continue;
            }
            let start = Pose2::new(p[0], p[1], yaw);
            let reachable = grid
                .free_cell_near(p)
                .is_some_and(|c| reaching[c.1 * grid.width + c.0]);
            if reachable {
                return Ok(Self::new(scene, start, target, seed));
            }
        }
        Err(EpisodeError::NoStart(target.to_string()))
    }

    /// The ground-truth shortest path of this episode (metres), `None` if unreachable.
    pub fn shortest_path(&self, fetch: &FetchParams) -> Option<f64> {
        shortest_path_any(&self.scene, self.start, &self.accepted(), fetch)
    }

    /// The categories whose sighting ends the episode successfully: the target, and for
    /// an instruction the other accepted ones.
    pub fn accepted(&self) -> Vec<String> {
        let mut all = vec![self.target.clone()];
        all.extend(self.accept.iter().filter(|a| **a != self.target).cloned());
        all
    }

    /// Turns this episode into an instruction episode accepting `categories` (the first
    /// one in the scene becomes the target); fails when none is in the scene.
    pub fn with_instruction(
        mut self,
        text: &str,
        categories: &[String],
    ) -> Result<Self, SpecError> {
        let present: Vec<String> = categories
            .iter()
            .filter(|c| self.scene.has_category(c))
            .cloned()
            .collect();
        let Some((first, rest)) = present.split_first() else {
            return Err(SpecError::invalid(
                "accept",
                format!("none of {categories:?} is in the scene"),
            ));
        };
        self.target = first.clone();
        self.accept = rest.to_vec();
        self.instruction = Some(text.to_string());
        Ok(self)
    }
}

/// The footprint-inflated traversability grid with every door open.
#[derive(Debug, Clone)]
pub struct NavGrid {
    origin: [f64; 2],
    width: usize,
    height: usize,
    free: Vec<bool>,
    radius: f64,
}

/// A grid cell: `(column, row)`.
pub type CellIx = (usize, usize);

impl NavGrid {
    pub fn new(scene: &Scene, radius: f64) -> Self {
        let structure = Structure::new(scene);
        let (lo, hi) = scene.bounds();
        let origin = [lo[0] - GT_CELL, lo[1] - GT_CELL];
        let width = ((hi[0] - origin[0]) / GT_CELL).ceil() as usize + 2;
        let height = ((hi[1] - origin[1]) / GT_CELL).ceil() as usize + 2;
        let mut grid = Self {
            origin,
            width,
            height,
            free: vec![true; width * height],
            radius,
        };
        for rect in static_obstacles(scene, &structure) {
            let (a, b) = rect.bounds();
            let (x0, y0) = grid.clamped_cell([a[0] - radius, a[1] - radius]);
            let (x1, y1) = grid.clamped_cell([b[0] + radius, b[1] + radius]);
            for y in y0..=y1 {
                for x in x0..=x1 {
                    if rect.distance(grid.centre((x, y))) < radius {
                        grid.free[y * width + x] = false;
                    }
                }
            }
        }
        grid
    }

    fn clamped_cell(&self, p: [f64; 2]) -> CellIx {
        let x = ((p[0] - self.origin[0]) / GT_CELL).floor();
        let y = ((p[1] - self.origin[1]) / GT_CELL).floor();
        (
            (x.max(0.0) as usize).min(self.width - 1),
            (y.max(0.0) as usize).min(self.height - 1),
        )
    }

    pub fn cell(&self, p: [f64; 2]) -> Option<CellIx> {
        let x = ((p[0] - self.origin[0]) / GT_CELL).floor();
        let y = ((p[1] - self.origin[1]) / GT_CELL).floor();
        let inside =
            x >= 0.0 && y >= 0.0 && (x as usize) < self.width && (y as usize) < self.height;
        inside.then_some((x as usize, y as usize))
    }

    pub fn centre(&self, c: CellIx) -> [f64; 2] {
        [
            self.origin[0] + (c.0 as f64 + 0.5) * GT_CELL,
            self.origin[1] + (c.1 as f64 + 0.5) * GT_CELL,
        ]
    }

    pub fn is_free(&self, c: CellIx) -> bool {
        self.free[c.1 * self.width + c.0]
    }

    pub fn is_free_at(&self, p: [f64; 2]) -> bool {
        self.cell(p).is_some_and(|c| self.is_free(c))
    }

    /// Free 8-connected neighbours of `c` with their step costs. No corner cutting: a
    /// diagonal step needs both side cells free. The relation is symmetric.
    fn neighbours(&self, c: CellIx) -> Vec<(CellIx, u64)> {
        let (w, h) = (self.width as i64, self.height as i64);
        let mut out = Vec::with_capacity(8);
        for (dx, dy) in [
            (1i64, 0i64),
            (-1, 0),
            (0, 1),
            (0, -1),
            (1, 1),
            (1, -1),
            (-1, 1),
            (-1, -1),
        ] {
            let (x, y) = (c.0 as i64 + dx, c.1 as i64 + dy);
            if x < 0 || y < 0 || x >= w || y >= h {
                continue;
            }
            let n = (x as usize, y as usize);
            if !self.is_free(n) {
                continue;
            }
            let diagonal = dx != 0 && dy != 0;
            if diagonal && !(self.is_free((x as usize, c.1)) && self.is_free((c.0, y as usize))) {
                continue;
            }
            out.push((n, if diagonal { DIAGONAL } else { STRAIGHT }));
        }
        out
    }

    /// Grid size in cells: `(width, height)`.
    pub fn dims(&self) -> (usize, usize) {
        (self.width, self.height)
    }

    /// Free cells connected to the free cell nearest `p` (row-major marks), `None` if
    /// there is no free cell near `p`.
    pub fn flood_from(&self, p: [f64; 2]) -> Option<Vec<bool>> {
        let start = self.free_cell_near(p)?;
        Some(self.reaching(|c| c == start))
    }

    /// Whether a marked cell lies within `dist` of `rect` (a reachable spot to stand at).
    pub fn marked_within(&self, marks: &[bool], rect: &Rect2, dist: f64) -> bool {
        let (a, b) = rect.bounds();
        let (x0, y0) = self.clamped_cell([a[0] - dist, a[1] - dist]);
        let (x1, y1) = self.clamped_cell([b[0] + dist, b[1] + dist]);
        (y0..=y1).any(|y| {
            (x0..=x1)
                .any(|x| marks[y * self.width + x] && rect.distance(self.centre((x, y))) <= dist)
        })
    }

    /// Whether a marked cell's centre lies inside `polygon`.
    pub fn marked_inside(&self, marks: &[bool], polygon: &[[f64; 2]]) -> bool {
        let (lo, hi) = crate::geom2::polygon_bounds(polygon);
        let (x0, y0) = self.clamped_cell(lo);
        let (x1, y1) = self.clamped_cell(hi);
        (y0..=y1).any(|y| {
            (x0..=x1).any(|x| {
                marks[y * self.width + x] && point_in_polygon(self.centre((x, y)), polygon)
            })
        })
    }

    /// Cells from which some cell satisfying `goal` can be reached (flood fill).
    pub(crate) fn reaching(&self, goal: impl Fn(CellIx) -> bool) -> Vec<bool> {
        let mut mark = vec![false; self.free.len()];
        let mut queue = std::collections::VecDeque::new();
        for y in 0..self.height {
            for x in 0..self.width {
                if self.is_free((x, y)) && goal((x, y)) {
                    mark[y * self.width + x] = true;
                    queue.push_back((x, y));
                }
            }
        }
        while let Some(c) = queue.pop_front() {
            for (n, _) in self.neighbours(c) {
                let k = n.1 * self.width + n.0;
                if !mark[k] {
                    mark[k] = true;
                    queue.push_back(n);
                }
            }
        }
        mark
    }

    /// A free cell at or near `p` (the start may fall just off a free cell's centre).
    pub fn free_cell_near(&self, p: [f64; 2]) -> Option<CellIx> {
        let c = self.cell(p)?;
        if self.is_free(c) {
            return Some(c);
        }
        let mut best: Option<(f64, CellIx)> = None;
        for dy in -2i64..=2 {
            for dx in -2i64..=2 {
                let (x, y) = (c.0 as i64 + dx, c.1 as i64 + dy);
                if x < 0 || y < 0 || x as usize >= self.width || y as usize >= self.height {
                    continue;
                }
                let n = (x as usize, y as usize);
                let q = self.centre(n);
                let d = (q[0] - p[0]).hypot(q[1] - p[1]);
                if self.is_free(n) && best.is_none_or(|(bd, _)| d < bd) {
                    best = Some((d, n));
                }
            }
        }
        best.map(|(_, n)| n)
    }
}

/// Footprints a target instance is reached at: its container's, when it has one.
fn goal_rects(scene: &Scene, target: &str) -> Vec<Rect2> {
    goal_rects_any(scene, &[target.to_string()])
}

fn goal_rects_any(scene: &Scene, targets: &[String]) -> Vec<Rect2> {
    (0..scene.objects.len())
        .filter(|&i| targets.contains(&scene.objects[i].category))
        .map(|i| {
            let anchor = if scene.objects[i].relation.is_some() {
                scene.parent_of(i).unwrap_or(i)
            } else {
                i
            };
            scene.objects[anchor].footprint()
        })
        .collect()
}

/// Ground-truth shortest path (metres) from `start` to within reach of the nearest
/// reachable instance of `target`; `None` if there is none.
pub fn shortest_path(
    scene: &Scene,
    start: Pose2,
    target: &str,
    fetch: &FetchParams,
) -> Option<f64> {
    shortest_path_any(scene, start, &[target.to_string()], fetch)
}

/// As `shortest_path`, to the nearest instance of any of `targets`.
pub fn shortest_path_any(
    scene: &Scene,
    start: Pose2,
    targets: &[String],
    fetch: &FetchParams,
) -> Option<f64> {
    let grid = NavGrid::new(scene, fetch.radius);
    shortest_path_on(&grid, scene, start, targets, fetch)
}

/// Path cost units per cell step: integer costs keep A* exact and deterministic.
const STRAIGHT: u64 = 1000;
const DIAGONAL: u64 = 1414;

fn shortest_path_on(
    grid: &NavGrid,
    scene: &Scene,
    start: Pose2,
    targets: &[String],
    fetch: &FetchParams,
) -> Option<f64> {
    let goals = goal_rects_any(scene, targets);
    if goals.is_empty() {
        return None;
    }
    let start_cell = grid.free_cell_near(start.xy())?;
    let reach = grid.radius + fetch.reach;
    let gap = |c: &CellIx| {
        let p = grid.centre(*c);
        goals
            .iter()
            .map(|g| g.distance(p) - reach)
            .fold(f64::INFINITY, f64::min)
    };
    let successors = |c: &CellIx| grid.neighbours(*c);
    // Admissible: any path is at least as long as the straight gap to the goal region.
    let heuristic = |c: &CellIx| {
        let g = (gap(c) - GT_CELL).max(0.0);
        (0.999 * g / GT_CELL * STRAIGHT as f64) as u64
    };
    let success = |c: &CellIx| gap(c) <= 0.0;
    let (_, cost) =
        pathfinding::directed::astar::astar(&start_cell, successors, heuristic, success)?;
    Some(cost as f64 / STRAIGHT as f64 * GT_CELL)
}
