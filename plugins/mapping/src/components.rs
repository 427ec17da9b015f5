//! Connected components of the traversable grid (8-connected, as A* moves), so that a
//! path query knows before searching whether a goal can be reached at all: A* between
//! cells of one component always succeeds and never floods the map in vain.
//!
//! Only the explored bounding box grown by the inflation radius is labelled: outside it
//! every cell is unexplored and uninflated, so the outside is one traversable component
//! (while the box spans neither the full width nor the full height of the grid).

use crate::astar::{traversal, Traversal};
use crate::bev::Bev;

/// The component of everything outside the labelled region.
const OUTSIDE: u32 = 1;

#[derive(Debug, Clone, Default)]
pub struct Components {
    /// Component of each cell inside `region`, 0 for forbidden cells, on the grid padded
    /// by one cell on every side (see [`Components::padded`]).
    labels: Vec<u32>,
    /// 1 for a traversable cell of `region` the flood has not labelled yet, 0 for every
    /// other cell (padded like `labels`): all 0 between updates. The flood reads one byte
    /// per neighbour and needs no bounds tests: the padding and everything outside the
    /// region stay 0.
    open: Vec<u8>,
    /// Width of the padded grid.
    pw: usize,
    /// Labelled region: min col, min row, max col, max row.
    region: [i32; 4],
    /// Whether the cells outside `region` exist and form the `OUTSIDE` component.
    outside: bool,
    /// Map revision the labels were computed for.
    revision: Option<u64>,
    stack: Vec<u32>,
}

impl Components {
    #[inline]
    fn padded(&self, (c, r): (i32, i32)) -> usize {
        (r as usize + 1) * self.pw + c as usize + 1
    }

    /// The component of cell `i` (0: forbidden), after [`Components::update`].
    #[inline]
    pub fn of(&self, bev: &Bev, i: usize) -> u32 {
        self.at(bev.geometry().cell_at(i))
    }

    /// The component of the cell at column `c`, row `r` of the grid (0: forbidden).
    #[inline]
    pub fn at(&self, (c, r): (i32, i32)) -> u32 {
        let [c0, r0, c1, r1] = self.region;
        if c >= c0 && c <= c1 && r >= r0 && r <= r1 {
            self.labels[self.padded((c, r))]
        } else if self.outside {
            OUTSIDE
        } else {
            0
        }
    }

    /// Relabels if the map changed since the last call.
    pub fn update(&mut self, bev: &Bev) {
        if self.revision == Some(bev.revision()) {
            return;
        }
        self.revision = Some(bev.revision());
        let geom = *bev.geometry();
        let (w, h) = (geom.width as i32, geom.height as i32);
        self.pw = w as usize + 2;
        let padded_len = self.pw * (h as usize + 2);
        if self.labels.len() != padded_len {
            self.labels = vec![0; padded_len];
            self.open = vec![0; padded_len];
        }
        let margin = (bev.config().inflation_radius / geom.resolution).ceil() as i32 + 2;
        let mut region = match bev.bounds() {
            Some([c0, r0, c1, r1]) => [
                (c0 - margin).max(0),
                (r0 - margin).max(0),
                (c1 + margin).min(w - 1),
                (r1 + margin).min(h - 1),
            ],
            None => [0, 0, -1, -1],
        };
        let spans_width = region[0] == 0 && region[2] == w - 1;
        let spans_height = region[1] == 0 && region[3] == h - 1;
        if spans_width || spans_height {
            // The outside could fall apart in two: label everything.
            region = [0, 0, w - 1, h - 1];
        }
        self.region = region;
        self.outside = region != [0, 0, w - 1, h - 1];
        let [c0, r0, c1, r1] = region;
        if c0 > c1 || r0 > r1 {
            return;
        }
        let rw = (c1 - c0 + 1) as usize;
        for r in r0..=r1 {
            let (row, p) = (geom.index((c0, r)), self.padded((c0, r)));
            self.labels[p..p + rw].fill(0);
            for (k, open) in self.open[p..p + rw].iter_mut().enumerate() {
                *open = (traversal(bev, row + k) != Traversal::Forbidden) as u8;
            }
        }

        // The region's rim touches the outside on every side that is not the grid's edge.
        if self.outside {
            let mut rim: Vec<(i32, i32)> = Vec::new();
            if c0 > 0 {
                rim.extend((r0..=r1).map(|r| (c0, r)));
            }
            if c1 < w - 1 {
                rim.extend((r0..=r1).map(|r| (c1, r)));
            }
            if r0 > 0 {
                rim.extend((c0..=c1).map(|c| (c, r0)));
            }
            if r1 < h - 1 {
                rim.extend((c0..=c1).map(|c| (c, r1)));
            }
            for xy in rim {
                let p = self.padded(xy);
                self.label(p, OUTSIDE);
            }
            self.flood(OUTSIDE);
        }
        let mut next = OUTSIDE;
        for r in r0..=r1 {
            let p0 = self.padded((c0, r));
            for p in p0..p0 + rw {
                if self.open[p] == 0 {
                    continue;
                }
                next += 1;
                self.label(p, next);
                self.flood(next);
            }
        }
    }

    /// Labels padded cell `p` if it is open, and queues it.
    #[inline]
    fn label(&mut self, p: usize, label: u32) {
        if self.open[p] != 0 {
            self.open[p] = 0;
            self.labels[p] = label;
            self.stack.push(p as u32);
        }
    }

    fn flood(&mut self, label: u32) {
        let pw = self.pw as isize;
        let around = [1, -1, pw, -pw, pw + 1, pw - 1, 1 - pw, -1 - pw];
        while let Some(p) = self.stack.pop() {
            for o in around {
                self.label((p as isize + o) as usize, label);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mapper::{MapConfig, GRID_EXTENT_M};
    use cmar_msgs::Cell;
    use cmar_node::Params;

    #[test]
    fn an_enclosed_pocket_is_its_own_component_and_the_far_unknown_is_outside() {
        let cfg = MapConfig::from_params(&Params::default()).bev;
        let mut bev = Bev::new(cfg, [0.0, 0.0]);
        let g = *bev.geometry();
        let at = |x: f64, y: f64| g.cell_of([x, y]);
        // A 4 m square room walled in: 80 cells a side, walls 1 cell thick.
        let (lo, hi) = (at(-2.0, -2.0), at(2.0, 2.0));
        for r in lo.1..=hi.1 {
            for c in lo.0..=hi.0 {
                let wall = c == lo.0 || c == hi.0 || r == lo.1 || r == hi.1;
                bev.set((c, r), if wall { Cell::Occupied } else { Cell::Free });
            }
        }
        let mut comps = Components::default();
        comps.update(&bev);
        let inside = comps.of(&bev, g.index(at(0.0, 0.0)));
        let near_outside = comps.of(&bev, g.index(at(3.0, 0.0)));
        let far = comps.of(&bev, g.index(at(GRID_EXTENT_M / 2.0 - 1.0, 0.0)));
        assert!(inside > OUTSIDE);
        assert_eq!((near_outside, far), (OUTSIDE, OUTSIDE));
        assert_eq!(comps.of(&bev, g.index(at(2.0, 0.0))), 0);
    }

    /// Two cells are in one component exactly when a breadth-first walk over the
    /// traversable cells of the labelled region joins them (or both lie outside it or
    /// reach its open rim), on maps that grow frame by frame, up to the grid's edge.
    #[test]
    fn components_are_the_traversable_regions_connected_pieces() {
        let mut cfg = MapConfig::from_params(&Params::default()).bev;
        cfg.extent_m = 6.0;
        cfg.inflation_radius = 0.0;
        let mut bev = Bev::new(cfg, [0.0, 0.0]);
        let g = *bev.geometry();
        let mut comps = Components::default();
        for frame in 0..6u64 {
            // Little rooms, 14 cells apart, some walls with a doorway, mapped from the
            // centre outwards until the map covers the whole grid.
            let reach = 10 + frame as i32 * 12;
            let (cx, cy) = (g.width as i32 / 2, g.height as i32 / 2);
            for r in (cy - reach).max(0)..(cy + reach).min(g.height as i32) {
                for c in (cx - reach).max(0)..(cx + reach).min(g.width as i32) {
                    let wall_x =
                        c % 14 == 0 && !(r % 14 > 5 && r % 14 < 11 && (c + r / 14) % 3 == 0);
                    let wall_y =
                        r % 14 == 0 && !(c % 14 > 5 && c % 14 < 11 && (r + c / 14) % 2 == 0);
                    // A diagonal line of cells across every room: it parts 4-connected
                    // moves, not 8-connected ones.
                    let diagonal = c % 14 == r % 14;
                    let cell = if wall_x || wall_y || diagonal {
                        Cell::Occupied
                    } else {
                        Cell::Free
                    };
                    bev.set((c, r), cell);
                }
            }
            comps.update(&bev);
            // Reference: flood every cell's component by plain neighbour tests.
            let [c0, r0, c1, r1] = comps.region;
            let inside = |(c, r): (i32, i32)| c >= c0 && c <= c1 && r >= r0 && r <= r1;
            let open = |xy: (i32, i32)| {
                g.index_checked(xy)
                    .is_some_and(|i| traversal(&bev, i) != Traversal::Forbidden)
            };
            let mut piece = vec![usize::MAX; g.len()];
            let mut pieces = 0;
            for start in 0..g.len() {
                let xy = g.cell_at(start);
                if piece[start] != usize::MAX || !inside(xy) || !open(xy) {
                    continue;
                }
                piece[start] = pieces;
                let mut stack = vec![xy];
                while let Some((c, r)) = stack.pop() {
                    for dy in -1..=1 {
                        for dx in -1..=1 {
                            let n = (c + dx, r + dy);
                            if inside(n) && open(n) && piece[g.index(n)] == usize::MAX {
                                piece[g.index(n)] = pieces;
                                stack.push(n);
                            }
                        }
                    }
                }
                pieces += 1;
            }
            let mut pairs = std::collections::BTreeMap::new();
            for (i, &piece) in piece.iter().enumerate() {
                let ours = comps.of(&bev, i);
                if !inside(g.cell_at(i)) {
                    assert_eq!(ours, if comps.outside { OUTSIDE } else { 0 });
                    continue;
                }
                assert_eq!(ours == 0, piece == usize::MAX, "frame {frame} cell {i}");
                if ours != 0 {
                    // One label per reference piece and one piece per label, except that
                    // pieces reaching the open rim share `OUTSIDE`.
                    let prev = pairs.insert(piece, ours);
                    assert!(prev.is_none_or(|p| p == ours), "frame {frame} cell {i}");
                }
            }
            let mut labels: Vec<u32> = pairs.values().copied().filter(|&l| l != OUTSIDE).collect();
            let n = labels.len();
            labels.sort_unstable();
            labels.dedup();
            assert_eq!(labels.len(), n, "frame {frame}: two pieces share a label");
            if frame == 5 {
                // The whole grid is mapped: the closed rooms are pieces of their own.
                assert!(!comps.outside && pieces > 3, "{pieces} pieces");
            }
        }
    }
}
