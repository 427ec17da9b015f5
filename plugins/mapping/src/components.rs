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
    /// Component of each cell inside `region`, 0 for forbidden cells.
    labels: Vec<u32>,
    /// Labelled region: min col, min row, max col, max row.
    region: [i32; 4],
    /// Whether the cells outside `region` exist and form the `OUTSIDE` component.
    outside: bool,
    /// Map revision the labels were computed for.
    revision: Option<u64>,
    stack: Vec<u32>,
}

impl Components {
    /// The component of cell `i` (0: forbidden), after [`Components::update`].
    #[inline]
    pub fn of(&self, bev: &Bev, i: usize) -> u32 {
        let (c, r) = bev.geometry().cell_at(i);
        let [c0, r0, c1, r1] = self.region;
        if c >= c0 && c <= c1 && r >= r0 && r <= r1 {
            self.labels[i]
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
        if self.labels.len() != geom.len() {
            self.labels = vec![0; geom.len()];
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
        for r in r0..=r1 {
            let row = geom.index((c0, r));
            self.labels[row..=row + (c1 - c0) as usize].fill(0);
        }
        let inside = |(c, r): (i32, i32)| c >= c0 && c <= c1 && r >= r0 && r <= r1;
        let traversable = |i: usize| traversal(bev, i) != Traversal::Forbidden;

        // The region's rim touches the outside on every side that is not the grid's edge.
        if self.outside {
            for r in r0..=r1 {
                for c in c0..=c1 {
                    let rim = (c == c0 && c > 0)
                        || (c == c1 && c < w - 1)
                        || (r == r0 && r > 0)
                        || (r == r1 && r < h - 1);
                    let i = geom.index((c, r));
                    if rim && self.labels[i] == 0 && traversable(i) {
                        self.labels[i] = OUTSIDE;
                        self.stack.push(i as u32);
                    }
                }
            }
            self.flood(bev, OUTSIDE, &inside);
        }
        let mut next = OUTSIDE;
        for r in r0..=r1 {
            for c in c0..=c1 {
                let i = geom.index((c, r));
                if self.labels[i] != 0 || !traversable(i) {
                    continue;
                }
                next += 1;
                self.labels[i] = next;
                self.stack.push(i as u32);
                self.flood(bev, next, &inside);
            }
        }
    }

    fn flood(&mut self, bev: &Bev, label: u32, inside: &impl Fn((i32, i32)) -> bool) {
        let geom = *bev.geometry();
        while let Some(i) = self.stack.pop() {
            let (c, r) = geom.cell_at(i as usize);
            for (dx, dy) in [
                (1, 0),
                (-1, 0),
                (0, 1),
                (0, -1),
                (1, 1),
                (-1, 1),
                (1, -1),
                (-1, -1),
            ] {
                let xy = (c + dx, r + dy);
                if !inside(xy) {
                    continue;
                }
                let j = geom.index(xy);
                if self.labels[j] == 0 && traversal(bev, j) != Traversal::Forbidden {
                    self.labels[j] = label;
                    self.stack.push(j as u32);
                }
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
}
