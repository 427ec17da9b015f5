//! Grid geometry: world metres to cell coordinates and back, and 2-D Bresenham lines.
//! Every layer of the map shares one `GridGeometry`, so indices mean the same everywhere.

/// A cell as (column, row); column grows with world x, row with world y.
pub type CellXY = (i32, i32);

/// Neighbour offsets (dc, dr) counter-clockwise from east: E, NE, N, NW, W, SW, S, SE
/// (rows grow with y, so "N" is row − 1). Bit k of a thinning neighbourhood code is the
/// neighbour at `N8_CCW[k]` (scikit-image's correlation mask), and the skeleton walk
/// visits neighbours in this fixed order, the one the Python reference uses.
pub const N8_CCW: [CellXY; 8] = [
    (1, 0),
    (1, -1),
    (0, -1),
    (-1, -1),
    (-1, 0),
    (-1, 1),
    (0, 1),
    (1, 1),
];

/// Cells per side at most: a mistyped resolution (1 mm instead of 5 cm) must give a
/// smaller map, not a multi-gigabyte allocation. 4096 is 40 m at 1 cm.
pub const MAX_CELLS_PER_SIDE: u32 = 4096;

/// A fixed, world-aligned grid: row-major, row 0 at `origin[1]`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GridGeometry {
    pub origin: [f64; 2],
    pub resolution: f64,
    pub width: u32,
    pub height: u32,
}

impl GridGeometry {
    /// A square grid of `extent_m` metres centred on `centre`, its origin snapped to a
    /// multiple of the resolution so that cell borders sit on world round numbers.
    pub fn centred(centre: [f64; 2], resolution: f64, extent_m: f64) -> Self {
        let cells = ((extent_m / resolution).ceil() as u32).clamp(1, MAX_CELLS_PER_SIDE);
        let half = (cells / 2) as f64;
        let snap = |c: f64| ((c / resolution).floor() - half) * resolution;
        Self {
            origin: [snap(centre[0]), snap(centre[1])],
            resolution,
            width: cells,
            height: cells,
        }
    }

    pub fn len(&self) -> usize {
        self.width as usize * self.height as usize
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The cell holding world point `p`, whether or not it lies in the grid. Saturates
    /// far outside, so a wild point cannot overflow later arithmetic.
    #[inline]
    pub fn cell_of(&self, p: [f64; 2]) -> CellXY {
        // A cast and a correction rather than `floor`, a libm call on baseline x86-64:
        // this runs for every pixel of every frame.
        let f = |v: f64, o: f64| {
            let c = ((v - o) / self.resolution).clamp(-1.0e6, 1.0e6);
            let i = c as i32;
            if (i as f64) > c {
                i - 1
            } else {
                i
            }
        };
        (f(p[0], self.origin[0]), f(p[1], self.origin[1]))
    }

    #[inline]
    pub fn contains(&self, (c, r): CellXY) -> bool {
        c >= 0 && r >= 0 && (c as u32) < self.width && (r as u32) < self.height
    }

    /// Row-major index of an in-grid cell.
    #[inline]
    pub fn index(&self, (c, r): CellXY) -> usize {
        r as usize * self.width as usize + c as usize
    }

    #[inline]
    pub fn index_checked(&self, cell: CellXY) -> Option<usize> {
        self.contains(cell).then(|| self.index(cell))
    }

    #[inline]
    pub fn cell_at(&self, index: usize) -> CellXY {
        let w = self.width as usize;
        ((index % w) as i32, (index / w) as i32)
    }

    /// World coordinates of a cell's centre.
    #[inline]
    pub fn centre_of(&self, (c, r): CellXY) -> [f64; 2] {
        [
            self.origin[0] + (c as f64 + 0.5) * self.resolution,
            self.origin[1] + (r as f64 + 0.5) * self.resolution,
        ]
    }
}

/// Visits the cells of the 2-D Bresenham line from `a` to `b`, both included, calling
/// `visit(cell, k, n)` with the step index `k` of `n = max(|dx|, |dy|)` steps; stops early
/// when `visit` returns false. Returns whether the whole line was visited.
#[inline]
pub fn bresenham(a: CellXY, b: CellXY, mut visit: impl FnMut(CellXY, u32, u32) -> bool) -> bool {
    let (dx, dy) = ((b.0 - a.0).abs(), -(b.1 - a.1).abs());
    let (sx, sy) = (
        if a.0 < b.0 { 1 } else { -1 },
        if a.1 < b.1 { 1 } else { -1 },
    );
    let n = dx.max(-dy) as u32;
    let (mut x, mut y) = a;
    let mut err = dx + dy;
    for k in 0..=n {
        if !visit((x, y), k, n) {
            return false;
        }
        let e2 = 2 * err;
        if e2 >= dy {
            err += dy;
            x += sx;
        }
        if e2 <= dx {
            err += dx;
            y += sy;
        }
    }
    true
}

/// [`bresenham`] for a line whose ends both lie in a grid `width` cells wide, visiting
/// row-major cell indices, kept by adding the step instead of computing them per cell
/// (the line stays in its ends' bounding box, so every cell is in the grid). The BEV
/// carves every frame's rays with this.
pub fn bresenham_indexed(
    a: CellXY,
    b: CellXY,
    width: usize,
    mut visit: impl FnMut(usize, u32, u32),
) {
    let (dx, dy) = ((b.0 - a.0).abs(), -(b.1 - a.1).abs());
    let (sx, sy) = (
        if a.0 < b.0 { 1 } else { -1 },
        if a.1 < b.1 { 1 } else { -1 },
    );
    let (step_x, step_y) = (sx as isize, sy as isize * width as isize);
    let n = dx.max(-dy) as u32;
    let mut i = a.1 as usize * width + a.0 as usize;
    let mut err = dx + dy;
    for k in 0..=n {
        visit(i, k, n);
        let e2 = 2 * err;
        if e2 >= dy {
            err += dy;
            i = i.wrapping_add_signed(step_x);
        }
        if e2 <= dx {
            err += dx;
            i = i.wrapping_add_signed(step_y);
        }
    }
}

/// Visits every cell that the segment between the centres of `a` and `b` touches (the
/// supercover: both side cells where it passes exactly through a corner), `a` first;
/// stops early when `visit` returns false. Returns whether the whole line was visited.
/// Line-of-sight checks need this: a Bresenham line skips cells the segment clips.
pub fn supercover(a: CellXY, b: CellXY, mut visit: impl FnMut(CellXY) -> bool) -> bool {
    let (nx, ny) = ((b.0 - a.0).abs() as i64, (b.1 - a.1).abs() as i64);
    let (sx, sy) = ((b.0 - a.0).signum(), (b.1 - a.1).signum());
    let (mut x, mut y) = a;
    if !visit((x, y)) {
        return false;
    }
    let (mut ix, mut iy) = (0i64, 0i64);
    while ix < nx || iy < ny {
        // Which border does the segment cross next: x at (ix + 0.5) / nx of the way, or
        // y at (iy + 0.5) / ny? Cross-multiplied to stay in integers.
        let decision = (1 + 2 * ix) * ny - (1 + 2 * iy) * nx;
        if decision == 0 {
            if !visit((x + sx, y)) || !visit((x, y + sy)) {
                return false;
            }
            x += sx;
            y += sy;
            ix += 1;
            iy += 1;
        } else if decision < 0 {
            x += sx;
            ix += 1;
        } else {
            y += sy;
            iy += 1;
        }
        if !visit((x, y)) {
            return false;
        }
    }
    true
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Random lines in a 37 × 23 grid, every direction and length (zero included): the
    /// indexed walk visits Bresenham's cells, in its order, with its step numbers.
    #[test]
    fn the_indexed_line_is_bresenhams() {
        let (w, h) = (37i32, 23i32);
        let mut state = 0x2545_f491_4f6c_dd1du64;
        let mut next = move |n: i32| {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state % n as u64) as i32
        };
        for _ in 0..2000 {
            let a = (next(w), next(h));
            let b = (next(w), next(h));
            let mut want = Vec::new();
            bresenham(a, b, |(c, r), k, n| {
                want.push(((r * w + c) as usize, k, n));
                true
            });
            let mut got = Vec::new();
            bresenham_indexed(a, b, w as usize, |i, k, n| got.push((i, k, n)));
            assert_eq!(got, want, "{a:?} to {b:?}");
        }
    }

    #[test]
    fn cells_round_trip_and_borders_are_world_aligned() {
        let g = GridGeometry::centred([1.23, -4.56], 0.05, 40.0);
        assert_eq!((g.width, g.height), (800, 800));
        assert!(((g.origin[0] / 0.05).round() * 0.05 - g.origin[0]).abs() < 1e-9);
        let c = g.cell_of([1.23, -4.56]);
        let p = g.centre_of(c);
        assert!((p[0] - 1.23).abs() <= 0.025 && (p[1] + 4.56).abs() <= 0.025);
        assert_eq!(g.cell_at(g.index(c)), c);
        assert!(!g.contains(g.cell_of([1e300, 0.0])));
    }

    #[test]
    fn bresenham_visits_both_ends_in_order() {
        let mut cells = Vec::new();
        bresenham((0, 0), (4, -2), |c, k, n| {
            cells.push((c, k, n));
            true
        });
        assert_eq!(cells.first(), Some(&((0, 0), 0, 4)));
        assert_eq!(cells.last(), Some(&((4, -2), 4, 4)));
        assert_eq!(cells.len(), 5);
    }

    #[test]
    fn supercover_includes_clipped_cells() {
        let mut cells = Vec::new();
        supercover((0, 0), (2, 1), |c| {
            cells.push(c);
            true
        });
        assert_eq!(cells, vec![(0, 0), (1, 0), (1, 1), (2, 1)]);
        cells.clear();
        supercover((0, 0), (1, 1), |c| {
            cells.push(c);
            true
        });
        assert_eq!(cells, vec![(0, 0), (1, 0), (0, 1), (1, 1)]);
    }
}
