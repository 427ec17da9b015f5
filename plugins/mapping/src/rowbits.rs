//! The map's cell states over a crop as row bitsets (free, unexplored, occupied: 64 cells
//! a word), the free runs of each row, and the 8-connected free component of one cell
//! as a set of runs. The frontier extraction works on these. Why: a cell-by-cell flood of
//! the free space read every free cell and its eight neighbours (3.7 ms of the benchmark
//! map's rebuild); here whole words of 64 cells are tested at once and the component is
//! walked a run at a time (0.75 ms). The packing of cell flags into words is here too,
//! for the graph's bitsets as well.

use cmar_msgs::Cell;

use crate::bev::Bev;
use crate::voronoi::Crop;

/// One maximal run of free cells: crop row `row`, columns `a..=b`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Run {
    pub row: u32,
    pub a: u32,
    pub b: u32,
}

/// Reusable row bitsets and runs of one crop.
#[derive(Debug, Clone, Default)]
pub struct RowBits {
    crop: Option<Crop>,
    /// Words per row.
    words: usize,
    free: Vec<u64>,
    unexplored: Vec<u64>,
    occupied: Vec<u64>,
    runs: Vec<Run>,
    /// Runs of row `r` are `runs[row_start[r]..row_start[r + 1]]`, by column.
    row_start: Vec<u32>,
    in_component: Vec<bool>,
    stack: Vec<u32>,
}

const LOW_BITS: u64 = 0x0101_0101_0101_0101;

/// Bit 0 of each of the eight bytes of `x` (little-endian), byte k to bit k: one
/// multiplication gathers them into the top byte.
#[inline]
fn gather_low_bits(x: u64) -> u8 {
    ((x & LOW_BITS).wrapping_mul(0x0102_0408_1020_4080) >> 56) as u8
}

/// Up to 64 flags as the low bits of a word, flag k in bit k.
pub(crate) fn pack64(flags: &[bool]) -> u64 {
    flags.chunks(8).enumerate().fold(0, |acc, (k, eight)| {
        // A whole eight as one array (the common case), so it loads as one word.
        let bytes = match <&[bool; 8]>::try_from(eight) {
            Ok(eight) => eight.map(u8::from),
            Err(_) => {
                let mut bytes = [0u8; 8];
                for (b, &f) in bytes.iter_mut().zip(eight) {
                    *b = u8::from(f);
                }
                bytes
            }
        };
        acc | u64::from(gather_low_bits(u64::from_le_bytes(bytes))) << (8 * k)
    })
}

impl RowBits {
    /// The bitsets and free runs of `crop` in `bev`.
    pub fn build(&mut self, bev: &Bev, crop: Crop) {
        let (w, h) = (crop.w, crop.h);
        let words = w.div_ceil(64);
        self.crop = Some(crop);
        self.words = words;
        for v in [&mut self.free, &mut self.unexplored, &mut self.occupied] {
            v.clear();
            v.resize(words * h, 0);
        }
        for r in 0..h {
            let row = crop.row(bev, r);
            for (k, chunk) in row.chunks(64).enumerate() {
                let (free, occupied) = pack_states(chunk);
                let cells = u64::MAX >> (64 - chunk.len());
                let at = r * words + k;
                self.free[at] = free;
                self.occupied[at] = occupied;
                self.unexplored[at] = !(free | occupied) & cells;
            }
        }
        self.runs.clear();
        self.row_start.clear();
        for r in 0..h {
            self.row_start.push(self.runs.len() as u32);
            let row = &self.free[r * words..(r + 1) * words];
            let mut c = 0;
            while let Some(a) = next_with(row, c, false) {
                let end = next_with(row, a, true).unwrap_or(words * 64).min(w);
                self.runs.push(Run {
                    row: r as u32,
                    a: a as u32,
                    b: (end - 1) as u32,
                });
                c = end;
            }
        }
        self.row_start.push(self.runs.len() as u32);
    }

    pub fn runs(&self) -> &[Run] {
        &self.runs
    }

    fn row_runs(&self, r: usize) -> &[Run] {
        &self.runs[self.row_start[r] as usize..self.row_start[r + 1] as usize]
    }

    /// Marks the runs of the 8-connected free component holding crop cell `(c, r)`;
    /// false (nothing marked) if that cell is not free.
    pub fn mark_component(&mut self, (c, r): (usize, usize)) -> bool {
        self.in_component.clear();
        self.in_component.resize(self.runs.len(), false);
        let Some(crop) = self.crop else { return false };
        if r >= crop.h {
            return false;
        }
        let base = self.row_start[r] as usize;
        let row = self.row_runs(r);
        let k = row.partition_point(|run| (run.b as usize) < c);
        if row.get(k).is_none_or(|run| run.a as usize > c) {
            return false;
        }
        self.in_component[base + k] = true;
        self.stack.clear();
        self.stack.push((base + k) as u32);
        while let Some(i) = self.stack.pop() {
            let run = self.runs[i as usize];
            // Runs of the rows above and below that overlap a..=b grown by one column.
            let (lo, hi) = (run.a.saturating_sub(1), run.b + 1);
            for other in [run.row.wrapping_sub(1), run.row + 1] {
                if other as usize >= crop.h {
                    continue;
                }
                let (base, end) = (
                    self.row_start[other as usize] as usize,
                    self.row_start[other as usize + 1] as usize,
                );
                let row = &self.runs[base..end];
                let first = row.partition_point(|o| o.b < lo);
                for (k, o) in row.iter().enumerate().skip(first) {
                    if o.a > hi {
                        break;
                    }
                    if !self.in_component[base + k] {
                        self.in_component[base + k] = true;
                        self.stack.push((base + k) as u32);
                    }
                }
            }
        }
        true
    }

    /// Whether run `i` is in the component [`Self::mark_component`] marked.
    pub fn in_component(&self, i: usize) -> bool {
        self.in_component[i]
    }

    /// Writes to `out` (one word per 64 cells) the frontier cells of crop row `r`: free,
    /// with an unexplored 4-neighbour and no occupied 8-neighbour. Cells beyond the crop
    /// count as neither, which is right for a crop grown by a margin of unexplored cells
    /// (and for the grid's rim, where there are no cells).
    pub fn frontier_row(&self, r: usize, out: &mut Vec<u64>) {
        let (words, h) = (self.words, self.crop.map_or(0, |c| c.h));
        let (u_up, u, u_down) = around(&self.unexplored, r, h, words);
        let (o_up, o, o_down) = around(&self.occupied, r, h, words);
        let free = &self.free[r * words..(r + 1) * words];
        let occupied = |k: usize| word(o_up, k) | word(o, k) | word(o_down, k);
        out.clear();
        for (k, &f) in free.iter().enumerate() {
            let unexplored4 =
                west(|j| word(u, j), k) | east(|j| word(u, j), k) | word(u_up, k) | word(u_down, k);
            let occupied8 = occupied(k) | west(occupied, k) | east(occupied, k);
            out.push(f & unexplored4 & !occupied8);
        }
    }
}

/// Rows `r − 1`, `r` and `r + 1` of bitsets `v` (`h` rows of `words`); empty beyond them.
fn around(v: &[u64], r: usize, h: usize, words: usize) -> (&[u64], &[u64], &[u64]) {
    let at = |rr: Option<usize>| match rr {
        Some(rr) if rr < h => &v[rr * words..(rr + 1) * words],
        _ => &[][..],
    };
    (at(r.checked_sub(1)), at(Some(r)), at(Some(r + 1)))
}

/// Word `k` of a row, 0 beyond it (a missing row is empty).
fn word(row: &[u64], k: usize) -> u64 {
    row.get(k).copied().unwrap_or(0)
}

/// Word `k` of the row shifted one cell east: each cell gets its western neighbour's bit
/// (column c − 1 is the next lower bit).
fn west(row: impl Fn(usize) -> u64, k: usize) -> u64 {
    row(k) << 1 | k.checked_sub(1).map_or(0, |j| row(j) >> 63)
}

/// Word `k` of the row shifted one cell west: each cell gets its eastern neighbour's bit.
fn east(row: impl Fn(usize) -> u64, k: usize) -> u64 {
    row(k) >> 1 | row(k + 1) << 63
}

/// Free and occupied flags of up to 64 cells as the low bits of two words: eight cells at
/// a time, whose state bytes (0, 1 or 2) hold free in bit 0 and occupied in bit 1.
fn pack_states(cells: &[Cell]) -> (u64, u64) {
    let (mut free, mut occupied) = (0u64, 0u64);
    for (k, eight) in cells.chunks(8).enumerate() {
        let mut bytes = [0u8; 8];
        for (b, &c) in bytes.iter_mut().zip(eight) {
            *b = c as u8;
        }
        let x = u64::from_le_bytes(bytes);
        free |= u64::from(gather_low_bits(x)) << (8 * k);
        occupied |= u64::from(gather_low_bits(x >> 1)) << (8 * k);
    }
    (free, occupied)
}

/// The first bit at or after `from` that is set (`inverted`: clear), if any in `row`.
fn next_with(row: &[u64], from: usize, inverted: bool) -> Option<usize> {
    let mut k = from / 64;
    if k >= row.len() {
        return None;
    }
    let flip = if inverted { u64::MAX } else { 0 };
    let mut word = (row[k] ^ flip) & (u64::MAX << (from % 64));
    loop {
        if word != 0 {
            return Some(k * 64 + word.trailing_zeros() as usize);
        }
        k += 1;
        if k == row.len() {
            return None;
        }
        word = row[k] ^ flip;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn states_pack_to_their_bits() {
        let cells: Vec<Cell> = (0..70)
            .map(|i| match i % 3 {
                0 => Cell::Unexplored,
                1 => Cell::Free,
                _ => Cell::Occupied,
            })
            .collect();
        let (free, occupied) = pack_states(&cells[..64]);
        for (k, c) in cells[..64].iter().enumerate() {
            assert_eq!(free >> k & 1 == 1, *c == Cell::Free, "cell {k}");
            assert_eq!(occupied >> k & 1 == 1, *c == Cell::Occupied, "cell {k}");
        }
        let (free, occupied) = pack_states(&cells[64..]);
        assert_eq!(free, 0b0_1001);
        assert_eq!(occupied, 0b1_0010);
    }

    #[test]
    fn flags_pack_to_their_bits() {
        for len in [0usize, 5, 8, 13, 64] {
            let flags: Vec<bool> = (0..len).map(|k| k % 3 == 0 || k % 7 == 1).collect();
            let want = flags
                .iter()
                .enumerate()
                .fold(0u64, |acc, (k, &f)| acc | (u64::from(f) << k));
            assert_eq!(pack64(&flags), want, "{len} flags");
        }
    }

    #[test]
    fn the_next_set_or_clear_bit_crosses_words() {
        let row = [0u64, 1 << 5, u64::MAX];
        assert_eq!(next_with(&row, 0, false), Some(69));
        assert_eq!(next_with(&row, 70, false), Some(128));
        assert_eq!(next_with(&row, 69, true), Some(70));
        assert_eq!(next_with(&row, 128, true), None);
        assert_eq!(next_with(&row, 500, false), None);
    }
}
