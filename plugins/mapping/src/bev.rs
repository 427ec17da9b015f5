//! The bird's-eye-view occupancy grid: unexplored / free / occupied cells, a wall layer,
//! the inflation layer, each cell's traversal for path search (kept with the other two),
//! and the incremental update from one depth frame. It owns the map state and never
//! plans or extracts frontiers itself.
//!
//! Update rule for one frame (MoMa-LLM writes floor first, then obstacles):
//! * a point labelled wall, or with z in `[obstacle_min_z, obstacle_max_z]`, is a *hit*:
//!   its cell becomes occupied (walls also go to the wall layer);
//! * a floor point, or any point below `obstacle_min_z`, marks its cell free;
//! * the cells along each pixel ray's ground projection, camera to hit, are *passed*:
//!   unexplored or free ones become free; an occupied one is cleared only when at least
//!   `CLEAR_MIN_PASSES` rays went through the heights at which its obstacle was seen.
//!   That is how an opened door panel stops blocking the doorway without a ray that flies
//!   over a table erasing the table;
//! * a hit in this frame beats every pass in this frame.

use cmar_msgs::{BevMap, CameraFrame, Cell, Pose2};
use cmar_perception::{CameraModel, SurfaceClass};

use crate::astar::Traversal;
use crate::grid::{bresenham, bresenham_indexed, CellXY, GridGeometry};
use crate::inflation::Inflation;

/// Rays through an occupied cell's obstacle heights, in one frame, that clear it: one
/// ray can graze a cell's corner through Bresenham rounding; several cannot.
pub const CLEAR_MIN_PASSES: u8 = 3;

/// What the map needs to know of the robot and the camera.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BevConfig {
    pub resolution: f64,
    pub extent_m: f64,
    pub obstacle_min_z: f64,
    pub obstacle_max_z: f64,
    /// Depth beyond this is not trusted: carved up to it, never marked.
    pub max_depth: f64,
    /// Robot radius plus the planning margin.
    pub inflation_radius: f64,
}

/// Counts of one frame update, for logs and benchmarks.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct FrameStats {
    pub points: u32,
    pub rays: u32,
    pub changed: u32,
}

const HIT: u8 = 1;
const FLOOR: u8 = 2;
const PASS: u8 = 4;
const WALL_HIT: u8 = 8;
const CARVED: u8 = 16;

/// Per-cell evidence of the frame being integrated; all zero between frames.
#[derive(Debug, Clone, Copy, Default)]
struct Evidence {
    flags: u8,
    passes: u8,
    z_lo: u8,
    z_hi: u8,
}

#[derive(Debug, Clone)]
pub struct Bev {
    cfg: BevConfig,
    geom: GridGeometry,
    cells: Vec<Cell>,
    walls: Vec<bool>,
    /// Heights (cm, clamped to 0..=255) at which an occupied cell's obstacle was seen.
    spans: Vec<[u8; 2]>,
    inflation: Inflation,
    evidence: Vec<Evidence>,
    touched: Vec<u32>,
    explored: usize,
    /// Explored bounding box: min col, min row, max col, max row.
    bounds: Option<[i32; 4]>,
    /// How A* may cross each cell, kept with `cells` and the inflation: the search reads
    /// one byte per neighbour instead of a cell and an inflation count.
    passage: Vec<Traversal>,
    /// Bumped on every cell change: caches derived from the map compare it.
    revision: u64,
    /// Bumped when a cell joins the wall layer without a cell change (an occupied cell
    /// seen to be wall): path replies depend on the wall layer, the graph does not.
    wall_revision: u64,
}

/// How a path may cross a cell in state `cell`, inflated or not.
#[inline]
fn passage(cell: Cell, inflated: bool) -> Traversal {
    match cell {
        Cell::Occupied => Traversal::Forbidden,
        _ if inflated => Traversal::Forbidden,
        Cell::Free => Traversal::Free,
        Cell::Unexplored => Traversal::Unexplored,
    }
}

/// Quantises a height to centimetres for the span layer. (A float-to-int cast rather than
/// `round`, which compiles to a libm call on baseline x86-64 and showed in profiles.)
#[inline]
fn cm(z: f64) -> u8 {
    (z * 100.0 + 0.5).clamp(0.0, 255.0) as u8
}

impl Bev {
    pub fn new(cfg: BevConfig, centre: [f64; 2]) -> Self {
        Self::with_geometry(
            cfg,
            GridGeometry::centred(centre, cfg.resolution, cfg.extent_m),
        )
    }

    /// An unexplored grid over `geom` (a map restored where it was).
    pub fn with_geometry(cfg: BevConfig, geom: GridGeometry) -> Self {
        let n = geom.len();
        Self {
            cfg,
            geom,
            cells: vec![Cell::Unexplored; n],
            walls: vec![false; n],
            spans: vec![[0, 0]; n],
            inflation: Inflation::new(geom, cfg.inflation_radius),
            passage: vec![Traversal::Unexplored; n],
            evidence: vec![Evidence::default(); n],
            touched: Vec::new(),
            explored: 0,
            bounds: None,
            revision: 0,
            wall_revision: 0,
        }
    }

    pub fn geometry(&self) -> &GridGeometry {
        &self.geom
    }

    pub fn config(&self) -> &BevConfig {
        &self.cfg
    }

    pub fn revision(&self) -> u64 {
        self.revision
    }

    /// The map revision and the wall layer's: what a path reply depends on.
    pub fn path_revision(&self) -> (u64, u64) {
        (self.revision, self.wall_revision)
    }

    #[inline]
    pub fn cell(&self, index: usize) -> Cell {
        self.cells[index]
    }

    /// How a path may cross cell `index`: forbidden when occupied or inflated.
    #[inline]
    pub fn traversal(&self, index: usize) -> Traversal {
        self.passage[index]
    }

    /// All cells, row-major.
    pub fn cells(&self) -> &[Cell] {
        &self.cells
    }

    /// The cell at `xy`, `None` outside the grid.
    pub fn get(&self, xy: CellXY) -> Option<Cell> {
        self.geom.index_checked(xy).map(|i| self.cells[i])
    }

    /// The cell under a world point, `None` outside the grid.
    pub fn at(&self, p: [f64; 2]) -> Option<Cell> {
        self.get(self.geom.cell_of(p))
    }

    #[inline]
    pub fn is_wall(&self, index: usize) -> bool {
        self.walls[index]
    }

    /// Heights (cm) at which an occupied cell's obstacle was seen.
    pub fn span(&self, index: usize) -> [u8; 2] {
        self.spans[index]
    }

    pub(crate) fn set_span(&mut self, index: usize, span: [u8; 2]) {
        self.spans[index] = span;
    }

    /// Within the inflated radius of an occupied cell: the planner may not enter.
    #[inline]
    pub fn inflated(&self, index: usize) -> bool {
        self.inflation.blocked(index)
    }

    pub fn explored_cells(&self) -> usize {
        self.explored
    }

    /// Explored bounding box as (min col, min row, max col, max row).
    pub fn bounds(&self) -> Option<[i32; 4]> {
        self.bounds
    }

    /// Explored cells over the cells of their bounding box.
    pub fn explored_fraction(&self) -> f64 {
        match self.bounds {
            Some([c0, r0, c1, r1]) => {
                let area = (c1 - c0 + 1) as f64 * (r1 - r0 + 1) as f64;
                self.explored as f64 / area
            }
            None => 0.0,
        }
    }

    /// Sets one cell, keeping the inflation, exploration and revision bookkeeping.
    /// Returns whether it changed.
    pub fn set(&mut self, xy: CellXY, cell: Cell) -> bool {
        match self.geom.index_checked(xy) {
            Some(i) => {
                if cell == Cell::Occupied && self.cells[i] != Cell::Occupied {
                    self.spans[i] = [cm(self.cfg.obstacle_min_z), cm(self.cfg.obstacle_max_z)];
                }
                self.write(i, cell)
            }
            None => false,
        }
    }

    /// Marks one cell as wall (occupied, and in the wall layer), as a floor plan would.
    /// Returns whether it changed.
    pub fn set_wall(&mut self, xy: CellXY) -> bool {
        let changed = self.set(xy, Cell::Occupied);
        match self.geom.index_checked(xy) {
            Some(i) => {
                let was = std::mem::replace(&mut self.walls[i], true);
                self.wall_revision += !was as u64;
                changed || !was
            }
            None => false,
        }
    }

    /// Frees the occupied cells, walls excepted, that the rectangle `min`..`max` touches:
    /// what stood there is gone (a door panel that was opened), and the
    /// next frames mark again whatever part of it still stands. Returns the cells that
    /// changed.
    pub fn clear_obstacles_in(&mut self, min: [f64; 2], max: [f64; 2]) -> u32 {
        let lo = self.geom.cell_of(min);
        let hi = self.geom.cell_of(max);
        let mut changed = 0;
        for r in lo.1..=hi.1 {
            for c in lo.0..=hi.0 {
                let Some(i) = self.geom.index_checked((c, r)) else {
                    continue;
                };
                if self.cells[i] == Cell::Occupied && !self.walls[i] {
                    changed += self.write(i, Cell::Free) as u32;
                }
            }
        }
        changed
    }

    fn write(&mut self, i: usize, new: Cell) -> bool {
        let old = self.cells[i];
        if old == new {
            return false;
        }
        let xy = self.geom.cell_at(i);
        if old == Cell::Unexplored {
            self.explored += 1;
            self.bounds = Some(match self.bounds {
                None => [xy.0, xy.1, xy.0, xy.1],
                Some([c0, r0, c1, r1]) => [c0.min(xy.0), r0.min(xy.1), c1.max(xy.0), r1.max(xy.1)],
            });
        } else if new == Cell::Unexplored {
            // Only tests un-explore cells; the bounding box may then stay too large.
            self.explored -= 1;
        }
        if old == Cell::Occupied {
            self.inflation.remove(xy);
        }
        if new == Cell::Occupied {
            self.inflation.add(xy);
        } else {
            self.walls[i] = false;
        }
        self.cells[i] = new;
        if (old == Cell::Occupied) != (new == Cell::Occupied) {
            // The inflation changed over the disc, which holds the cell itself too.
            for row in self.inflation.disc(xy) {
                for j in row {
                    self.passage[j] = passage(self.cells[j], self.inflation.blocked(j));
                }
            }
        } else {
            self.passage[i] = passage(new, self.inflation.blocked(i));
        }
        self.revision += 1;
        true
    }

    /// The robot stands here, so nothing else does: its footprint is free.
    pub fn clear_footprint(&mut self, pose: Pose2, radius: f64) -> u32 {
        let res = self.geom.resolution;
        let r = (radius / res).ceil() as i32;
        let centre = self.geom.cell_of(pose.xy());
        let mut changed = 0;
        for dy in -r..=r {
            for dx in -r..=r {
                let xy = (centre.0 + dx, centre.1 + dy);
                let Some(i) = self.geom.index_checked(xy) else {
                    continue;
                };
                let p = self.geom.centre_of(xy);
                if pose.distance_to(p) <= radius {
                    changed += self.write(i, Cell::Free) as u32;
                }
            }
        }
        changed
    }

    #[inline]
    fn note(&mut self, i: usize) -> &mut Evidence {
        if self.evidence[i].flags == 0 {
            self.touched.push(i as u32);
        }
        &mut self.evidence[i]
    }

    /// Integrates one frame. The caller has checked its shape; `cam` is its camera.
    pub fn integrate(&mut self, frame: &CameraFrame, cam: &CameraModel) -> FrameStats {
        let mut stats = FrameStats::default();
        // Labels sorted by id so each pixel's class is a binary search, not a hash.
        let mut classes: Vec<(u32, SurfaceClass)> = frame
            .labels
            .iter()
            .map(|l| (l.instance, SurfaceClass::of(&l.category)))
            .collect();
        classes.sort_by_key(|c| c.0);
        classes.dedup_by_key(|c| c.0);
        let class_of = |id: u32| {
            classes
                .binary_search_by_key(&id, |c| c.0)
                .map_or(SurfaceClass::Object, |k| classes[k].1)
        };

        let cam_p = cam.position();
        let cam_cell = self.geom.cell_of([cam_p[0], cam_p[1]]);
        let (min_z, max_z) = (self.cfg.obstacle_min_z, self.cfg.obstacle_max_z);
        let wall_span = [cm(min_z), cm(max_z)];
        // A camera off the grid (the robot left the mapped square) only marks hits: its
        // rays would start outside and are not worth walking.
        let carve = self.geom.contains(cam_cell);
        let width = frame.intrinsics.width as usize;
        let mut last = (u32::MAX, SurfaceClass::Object);

        for (i, (depth, id)) in frame
            .depth
            .iter()
            // A real camera has no segmentation (empty): every pixel is then classed
            // by its height alone, as an unlabelled object.
            .zip(frame.segmentation.iter().chain(std::iter::repeat(0)))
            .enumerate()
        {
            let d = depth as f64;
            if !(d.is_finite() && d > 0.0) {
                continue;
            }
            if id != last.0 {
                last = (id, class_of(id));
            }
            let clipped = d > self.cfg.max_depth;
            let (u, v) = ((i % width) as u32, (i / width) as u32);
            let p = cam.point(u, v, d.min(self.cfg.max_depth));
            stats.points += 1;
            let target = self.geom.cell_of([p[0], p[1]]);
            let hit = !clipped
                && match last.1 {
                    SurfaceClass::Wall => true,
                    SurfaceClass::Floor => false,
                    SurfaceClass::Object => p[2] >= min_z && p[2] <= max_z,
                };
            let floor = !clipped && !hit && (last.1 == SurfaceClass::Floor || p[2] < min_z);

            let target_index = self.geom.index_checked(target);
            if let Some(t) = target_index {
                let e = self.note(t);
                if hit {
                    let z = if last.1 == SurfaceClass::Wall {
                        wall_span
                    } else {
                        [cm(p[2]), cm(p[2])]
                    };
                    if e.flags & HIT == 0 {
                        (e.z_lo, e.z_hi) = (z[0], z[1]);
                    } else {
                        (e.z_lo, e.z_hi) = (e.z_lo.min(z[0]), e.z_hi.max(z[1]));
                    }
                    e.flags |= HIT;
                    if last.1 == SurfaceClass::Wall {
                        e.flags |= WALL_HIT;
                    }
                } else if floor {
                    e.flags |= FLOOR;
                }
                // One carve per target cell and frame: rays to the same cell from the
                // same camera cross the same cells, and this keeps a frame in the
                // low milliseconds.
                if e.flags & CARVED != 0 {
                    continue;
                }
                e.flags |= CARVED;
            }
            if !carve {
                continue;
            }
            stats.rays += 1;
            self.carve(cam_cell, cam_p[2], target, p[2], !hit);
        }
        stats.changed = self.commit();
        stats
    }

    /// Passes the ray's ground projection from the camera cell to `target` (the target
    /// itself too when `include_target`), with the ray's height over each cell.
    fn carve(
        &mut self,
        from: CellXY,
        z_from: f64,
        target: CellXY,
        z_to: f64,
        include_target: bool,
    ) {
        let geom = self.geom;
        let mut pass = |i: usize, k: u32, n: u32| {
            if k == n && !include_target {
                return;
            }
            // The ray's height over this cell matters only against an obstacle's span.
            let contradicts = self.cells[i] == Cell::Occupied && {
                let (kf, nf) = (k as f64, n.max(1) as f64);
                let za = z_from + (z_to - z_from) * ((kf - 0.5).max(0.0) / nf);
                let zb = z_from + (z_to - z_from) * ((kf + 0.5).min(nf) / nf);
                let span = self.spans[i];
                cm(za.min(zb)) <= span[1] && cm(za.max(zb)) >= span[0]
            };
            let e = self.note(i);
            e.flags |= PASS;
            if contradicts {
                e.passes = e.passes.saturating_add(1);
            }
        };
        if geom.contains(from) && geom.contains(target) {
            bresenham_indexed(from, target, geom.width as usize, pass);
        } else {
            bresenham(from, target, |xy, k, n| {
                if let Some(i) = geom.index_checked(xy) {
                    pass(i, k, n);
                }
                true
            });
        }
    }

    /// Turns the frame's evidence into cell states and resets it.
    fn commit(&mut self) -> u32 {
        let mut changed = 0;
        let touched = std::mem::take(&mut self.touched);
        for &t in &touched {
            let i = t as usize;
            let e = std::mem::take(&mut self.evidence[i]);
            let old = self.cells[i];
            let cleared = old == Cell::Occupied && e.passes >= CLEAR_MIN_PASSES;
            let new = if e.flags & HIT != 0 {
                self.spans[i] = if old == Cell::Occupied && !cleared {
                    let s = self.spans[i];
                    [s[0].min(e.z_lo), s[1].max(e.z_hi)]
                } else {
                    [e.z_lo, e.z_hi]
                };
                Cell::Occupied
            } else if old == Cell::Occupied {
                if cleared {
                    Cell::Free
                } else {
                    Cell::Occupied
                }
            } else if e.flags & (FLOOR | PASS) != 0 {
                Cell::Free
            } else {
                old
            };
            changed += self.write(i, new) as u32;
            if e.flags & WALL_HIT != 0 && new == Cell::Occupied && !self.walls[i] {
                self.walls[i] = true;
                self.wall_revision += 1;
            }
        }
        // Hand the buffer back so the next frame does not allocate.
        self.touched = touched;
        self.touched.clear();
        changed
    }

    /// The map as a message, cropped to the explored bounding box (an empty map before
    /// anything is explored): consumers get the same cells at a fraction of the bytes.
    pub fn to_msg(&self, stamp: f64) -> BevMap {
        let Some([c0, r0, c1, r1]) = self.bounds else {
            return BevMap {
                stamp,
                resolution: self.geom.resolution,
                origin: self.geom.origin,
                width: 0,
                height: 0,
                cells: Vec::new(),
            };
        };
        let (w, h) = ((c1 - c0 + 1) as usize, (r1 - r0 + 1) as usize);
        let mut cells = Vec::with_capacity(w * h);
        for r in r0..=r1 {
            let row = self.geom.index((c0, r));
            cells.extend(self.cells[row..row + w].iter().map(|c| *c as u8));
        }
        let corner = self.geom.centre_of((c0, r0));
        let half = 0.5 * self.geom.resolution;
        BevMap {
            stamp,
            resolution: self.geom.resolution,
            origin: [corner[0] - half, corner[1] - half],
            width: w as u32,
            height: h as u32,
            cells,
        }
    }
}
