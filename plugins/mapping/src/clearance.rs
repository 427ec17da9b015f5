//! The clearance of the Voronoi graph's nodes: each node's distance to the nearest
//! non-free cell of the crop, which the constriction room segmentation reads. It needs
//! only the map and the node cells, so the rebuild computes it in the pool while it goes
//! on with the door rooms and the footprints (`Clearances`).

use crate::rowbits::pack64;
use crate::voronoi::VoronoiGraph;

/// The nodes' clearances, still to be computed: they need only the map and the node
/// cells, and only the constriction segmentation reads them, so the rebuild finds them in
/// the pool while it goes on with the door rooms and the footprints.
pub struct Clearances<'a> {
    pub(crate) blocked: &'a Blocked,
    pub(crate) w: usize,
    pub(crate) h: usize,
    pub(crate) resolution: f64,
    /// Crop index of each node's cell.
    pub(crate) cells: Vec<usize>,
}

impl Clearances<'_> {
    /// Distance to the nearest non-free crop cell of each node (metres; infinite if none).
    pub fn compute(&self) -> Vec<f64> {
        self.cells
            .iter()
            .map(|&i| {
                clearance_sq(self.blocked, self.w, self.h, i)
                    .map_or(f64::INFINITY, |d2| (d2 as f64).sqrt() * self.resolution)
            })
            .collect()
    }

    /// Writes [`Self::compute`]'s values into `graph`, whose nodes these are.
    pub fn fill(&self, graph: &mut VoronoiGraph) {
        set_clearances(graph, self.compute());
    }
}

/// Writes one clearance per node, in node order.
pub fn set_clearances(graph: &mut VoronoiGraph, clearances: Vec<f64>) {
    debug_assert_eq!(graph.nodes.len(), clearances.len());
    for (n, c) in graph.nodes.iter_mut().zip(clearances) {
        n.clearance = c;
    }
}

/// The crop's non-free cells, one bit per cell and whole words per row, for the nodes'
/// clearance: a row's nearest non-free cell to a column is a few word operations away,
/// where a table of every cell's distance along its row took a pass over the crop.
#[derive(Debug, Clone, Default)]
pub(crate) struct Blocked {
    /// Words per row.
    words: usize,
    bits: Vec<u64>,
}

impl Blocked {
    pub(crate) fn build(&mut self, free: &[bool], w: usize) {
        self.words = w.div_ceil(64);
        self.bits.clear();
        for row in free.chunks(w) {
            for chunk in row.chunks(64) {
                // Bits past the row's end are no cells: not blocked.
                let cells = u64::MAX >> (64 - chunk.len());
                self.bits.push(!pack64(chunk) & cells);
            }
        }
    }

    /// Distance (cells) along row `r` from column `c` to the row's nearest non-free cell,
    /// if one lies within `limit`.
    fn gap(&self, r: usize, c: usize, limit: usize) -> Option<usize> {
        let row = &self.bits[r * self.words..(r + 1) * self.words];
        let k0 = c / 64;
        let mut right = None;
        let (mut k, mut word) = (k0, row[k0] & (!0u64 << (c % 64)));
        loop {
            if word != 0 {
                right = Some(k * 64 + word.trailing_zeros() as usize - c);
                break;
            }
            k += 1;
            if k == row.len() || k * 64 - c > limit {
                break;
            }
            word = row[k];
        }
        let mut left = None;
        let (mut k, mut word) = (k0, row[k0] & (!0u64 >> (63 - c % 64)));
        loop {
            if word != 0 {
                left = Some(c - (k * 64 + 63 - word.leading_zeros() as usize));
                break;
            }
            if k == 0 || c + 1 - k * 64 > limit {
                break;
            }
            k -= 1;
            word = row[k];
        }
        let g = match (left, right) {
            (Some(a), Some(b)) => a.min(b),
            (a, b) => a.or(b)?,
        };
        (g <= limit).then_some(g)
    }
}

/// Squared distance (cells) from crop cell `i` to the nearest non-free crop cell (cells
/// beyond the crop do not count, as in scipy's distance transform), `None` if there is
/// none. Exact: rows are read outwards from the cell's own, each only as far along as
/// could still beat the best so far, until a row is itself farther than that.
pub(crate) fn clearance_sq(blocked: &Blocked, w: usize, h: usize, i: usize) -> Option<u64> {
    let (c, r) = (i % w, i / w);
    let mut best: Option<u64> = None;
    for dy in 0..=r.max(h - 1 - r) {
        let dy2 = (dy * dy) as u64;
        // Columns farther than this cannot beat `best` on this row.
        let limit = match best {
            Some(b) if b <= dy2 => break,
            Some(b) => (b - dy2 - 1).isqrt() as usize,
            None => w,
        };
        let rows = [r.checked_sub(dy), (dy > 0 && r + dy < h).then_some(r + dy)];
        for row in rows.into_iter().flatten() {
            if let Some(g) = blocked.gap(row, c, limit) {
                let d2 = dy2 + (g as u64).pow(2);
                if best.is_none_or(|b| d2 < b) {
                    best = Some(d2);
                }
            }
        }
    }
    best
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn clearance_matches_brute_force_on_a_scattered_grid() {
        // Deterministic scatters of non-free cells, dense and sparse (far nearest cells),
        // in crops narrower than a word and wider than two.
        for (w, h, period) in [
            (23usize, 17usize, 37),
            (23, 17, 211),
            (150, 9, 97),
            (150, 9, 1201),
        ] {
            let free: Vec<bool> = (0..w * h).map(|i| (i * 7919 + 13) % period != 0).collect();
            let mut blocked = Blocked::default();
            blocked.build(&free, w);
            for i in 0..w * h {
                let (c, r) = ((i % w) as i64, (i / w) as i64);
                let brute = (0..w * h)
                    .filter(|&j| !free[j])
                    .map(|j| ((j % w) as i64 - c).pow(2) + ((j / w) as i64 - r).pow(2))
                    .min()
                    .map(|d| d as u64);
                assert_eq!(clearance_sq(&blocked, w, h, i), brute, "cell ({c}, {r})");
            }
        }
    }

    #[test]
    fn clearance_of_an_all_free_crop_is_none() {
        let mut blocked = Blocked::default();
        blocked.build(&[true; 6], 3);
        assert_eq!(clearance_sq(&blocked, 3, 2, 4), None);
    }
}
