//! The inflation layer: for every cell, how many occupied cells lie within the robot's
//! radius plus the safety margin. Kept up to date on each occupancy flip (a disk of
//! increments), so planning never rebuilds an inflated grid: a cell is forbidden exactly
//! when its count is non-zero.

use std::ops::RangeInclusive;

use crate::grid::{CellXY, GridGeometry};

#[derive(Debug, Clone)]
pub struct Inflation {
    geom: GridGeometry,
    /// Half-width of the disk at each row offset `dy = -r..=r`.
    spans: Vec<(i32, i32)>,
    counts: Vec<u16>,
}

impl Inflation {
    /// A disk of `radius_m` (cell centres within that distance of the occupied centre).
    pub fn new(geom: GridGeometry, radius_m: f64) -> Self {
        // The epsilon keeps 0.35 / 0.05 at 7 cells, not 6.999... floored to 6.
        let r = (radius_m / geom.resolution + 1e-9).max(0.0);
        let ri = r.floor() as i32;
        let spans = (-ri..=ri)
            .map(|dy| {
                let half = (r * r - (dy * dy) as f64).max(0.0).sqrt().floor() as i32;
                (dy, half)
            })
            .collect();
        Self {
            geom,
            spans,
            counts: vec![0; geom.len()],
        }
    }

    #[inline]
    pub fn blocked(&self, index: usize) -> bool {
        self.counts[index] > 0
    }

    pub fn add(&mut self, cell: CellXY) {
        self.apply(cell, |c| *c = c.saturating_add(1));
    }

    pub fn remove(&mut self, cell: CellXY) {
        self.apply(cell, |c| *c = c.saturating_sub(1));
    }

    fn apply(&mut self, cell: CellXY, f: impl Fn(&mut u16)) {
        for row in disc_rows(&self.geom, &self.spans, cell) {
            for c in &mut self.counts[row] {
                f(c);
            }
        }
    }

    /// The cells an obstacle at `cell` inflates, as index ranges row by row (clipped to
    /// the grid).
    pub fn disc(&self, cell: CellXY) -> impl Iterator<Item = RangeInclusive<usize>> + '_ {
        disc_rows(&self.geom, &self.spans, cell)
    }
}

fn disc_rows<'a>(
    geom: &GridGeometry,
    spans: &'a [(i32, i32)],
    (cx, cy): CellXY,
) -> impl Iterator<Item = RangeInclusive<usize>> + 'a {
    let (w, h) = (geom.width as i32, geom.height as i32);
    spans.iter().filter_map(move |&(dy, half)| {
        let y = cy + dy;
        let (x0, x1) = ((cx - half).max(0), (cx + half).min(w - 1));
        if y < 0 || y >= h || x0 > x1 {
            return None;
        }
        let row = y as usize * w as usize;
        Some(row + x0 as usize..=row + x1 as usize)
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_disk_is_added_and_removed_exactly() {
        let g = GridGeometry::centred([0.0, 0.0], 0.05, 2.0);
        let mut inf = Inflation::new(g, 0.35);
        let c = g.cell_of([0.0, 0.0]);
        inf.add(c);
        inf.add(c);
        assert!(inf.blocked(g.index((c.0 + 7, c.1))));
        assert!(!inf.blocked(g.index((c.0 + 8, c.1))));
        assert!(!inf.blocked(g.index((c.0 + 5, c.1 + 5))));
        inf.remove(c);
        assert!(inf.blocked(g.index(c)));
        inf.remove(c);
        assert!(!inf.blocked(g.index(c)));
        // Near a border the disk is clipped, not a panic.
        inf.add((0, 0));
        assert!(inf.blocked(0));
    }
}
