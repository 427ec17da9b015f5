//! Room footprints, which decide whether a frontier leads out of its room: the unexplored
//! regions of the crop (4-connected), each with whether it reaches the crop's rim and the
//! rooms of the explored cells around it. A region that reaches the rim, or touches cells
//! of more than one room, lies outside any one room's hole-filled footprint.
//!
//! Built in two halves so that the first can run while the graph is rebuilt: the regions
//! need only the map ([`Regions::flood`]); their rooms need the graph's rooms
//! ([`Footprints::build`]). Both walk a copy of the crop padded by one cell, so that
//! neighbours are fixed offsets and the rim needs no bounds tests.

use std::sync::{Mutex, PoisonError};

use cmar_msgs::Cell;

use crate::bev::Bev;
use crate::rooms::Segmentation;
use crate::voronoi::{Crop, VoronoiGraph};

const UNLABELLED: u32 = u32::MAX;
/// Padded-copy codes: the three cell states, and "beyond the crop".
const UNEXPLORED: u8 = Cell::Unexplored as u8;
const FREE: u8 = Cell::Free as u8;
const OCCUPIED: u8 = Cell::Occupied as u8;
/// Marks a padded cell the room flood has labelled.
const SEEN: u8 = 0x80;
const OUTSIDE: u8 = 3;

/// The unexplored regions of one map state, before rooms are known.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Regions {
    crop: Option<Crop>,
    /// Width of the padded copy (crop width + 2).
    pw: usize,
    /// The crop's cells, padded by one `OUTSIDE` cell on every side.
    code: Vec<u8>,
    /// Region id of each unexplored padded cell, `UNLABELLED` elsewhere.
    region: Vec<u32>,
    /// Per region: reaches the rim, and the explored padded cells next to it.
    rim: Vec<bool>,
    border: Vec<Vec<u32>>,
}

impl Regions {
    /// Floods the unexplored cells of `crop` in `bev` (none without a crop).
    pub fn flood(bev: &Bev, crop: Option<Crop>) -> Self {
        let Some(crop) = crop else {
            return Self::default();
        };
        let (w, h) = (crop.w, crop.h);
        let pw = w + 2;
        let mut code = vec![OUTSIDE; pw * (h + 2)];
        for r in 0..h {
            for (dst, &c) in code[(r + 1) * pw + 1..].iter_mut().zip(crop.row(bev, r)) {
                *dst = c as u8;
            }
        }
        let mut out = Self {
            crop: Some(crop),
            pw,
            region: vec![UNLABELLED; code.len()],
            code,
            rim: Vec::new(),
            border: Vec::new(),
        };
        let around = [1isize, -1, pw as isize, -(pw as isize)];
        let mut stack: Vec<u32> = Vec::new();
        for s in 0..out.code.len() {
            if out.code[s] != UNEXPLORED || out.region[s] != UNLABELLED {
                continue;
            }
            let id = out.rim.len() as u32;
            let (mut rim, mut border) = (false, Vec::new());
            out.region[s] = id;
            stack.push(s as u32);
            while let Some(i) = stack.pop() {
                for o in around {
                    let j = (i as isize + o) as usize;
                    match out.code[j] {
                        OUTSIDE => rim = true,
                        UNEXPLORED => {
                            if out.region[j] == UNLABELLED {
                                out.region[j] = id;
                                stack.push(j as u32);
                            }
                        }
                        _ => border.push(j as u32),
                    }
                }
            }
            out.rim.push(rim);
            out.border.push(border);
        }
        out
    }
}

/// The regions of one map state, flooded by whichever thread comes to them first: the
/// rebuild offers them to the pool ahead of the frontier clusters ([`Self::prefetch`]), and
/// floods them itself when it needs them and the pool has not begun
/// ([`Self::take`]). Why: the flood needs only the map, so on a free core it comes off the
/// rebuild's critical path; a thread that needs them never waits for a job still queued
/// (so no deadlock when the rebuild runs on a pool thread), only for one already running.
pub struct SharedRegions<'a> {
    bev: &'a Bev,
    slot: Mutex<Slot>,
}

enum Slot {
    Pending,
    Flooded(Regions),
    Taken,
}

impl<'a> SharedRegions<'a> {
    pub fn new(bev: &'a Bev) -> Self {
        Self {
            bev,
            slot: Mutex::new(Slot::Pending),
        }
    }

    /// Floods the regions unless another thread has (the lock is held meanwhile).
    pub fn prefetch(&self) {
        let mut slot = self.slot.lock().unwrap_or_else(PoisonError::into_inner);
        if matches!(*slot, Slot::Pending) {
            *slot = Slot::Flooded(Regions::flood(self.bev, Crop::of(self.bev)));
        }
    }

    /// The regions: the prefetched ones (waiting while they are being flooded), else
    /// flooded here.
    pub fn take(&self) -> Regions {
        let mut slot = self.slot.lock().unwrap_or_else(PoisonError::into_inner);
        match std::mem::replace(&mut *slot, Slot::Taken) {
            Slot::Flooded(regions) => regions,
            Slot::Pending | Slot::Taken => Regions::flood(self.bev, Crop::of(self.bev)),
        }
    }
}

/// The regions with the rooms around them.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Footprints {
    crop: Option<Crop>,
    pw: usize,
    region: Vec<u32>,
    rim: Vec<bool>,
    /// Per region: the rooms of the explored cells around it (`u32::MAX` for cells in no
    /// room), sorted.
    rooms: Vec<Vec<u32>>,
}

impl Footprints {
    /// The regions with the rooms of their borders (`border_rooms`), flooded from the
    /// nodes of `graph` that `seg` puts in a room, in id order.
    pub fn build(regions: Regions, graph: &VoronoiGraph, seg: &Segmentation) -> Self {
        let Some(crop) = regions.crop else {
            return Self::default();
        };
        let pw = regions.pw;
        let seeds = graph
            .nodes
            .iter()
            .zip(&seg.room_of)
            .filter_map(|(node, room)| {
                let (c, r) = (node.cell.0 - crop.c0, node.cell.1 - crop.r0);
                Some(((r as usize + 1) * pw + c as usize + 1, (*room)?))
            });
        // The regions' copy of the map is the flood's to mark.
        let mut code = regions.code;
        let (n, borders) = (code.len(), &regions.border);
        let rooms = if seg.rooms <= PACKED_ROOMS {
            border_rooms(&mut code, pw, seeds, borders, Packed)
        } else if seg.rooms < u16::MAX as usize {
            border_rooms(&mut code, pw, seeds, borders, Separate::<u16>::new(n))
        } else {
            border_rooms(&mut code, pw, seeds, borders, Separate::<u32>::new(n))
        };
        Self {
            crop: Some(crop),
            pw,
            region: regions.region,
            rim: regions.rim,
            rooms,
        }
    }

    /// Whether unexplored grid cell `index` lies outside the footprint of `room`.
    pub fn leads_out(&self, bev: &Bev, index: usize, room: Option<u32>) -> bool {
        let Some(crop) = self.crop else { return true };
        let (c, r) = bev.geometry().cell_at(index);
        let (x, y) = (c - crop.c0, r - crop.r0);
        if x < 0 || y < 0 || x >= crop.w as i32 || y >= crop.h as i32 {
            return true;
        }
        let id = self.region[(y as usize + 1) * self.pw + x as usize + 1];
        if id == UNLABELLED {
            // Explored now, unexplored before: not this frontier's concern.
            return false;
        }
        let k = id as usize;
        self.rim[k] || self.rooms[k].iter().any(|&rm| Some(rm) != room)
    }
}

/// Where the flood keeps each cell's room. The flood's time is memory traffic, so the
/// room goes in the cell's own code byte when the ids fit ([`Packed`]), else in a label
/// array as narrow as the room count allows ([`Separate`]). Packing made the flood about a
/// third faster than a separate 16-bit label (6.3 ms to 3.8 ms on the benchmark's 600 ×
/// 600 map), which had been about a seventh faster than a 32-bit one.
trait RoomStore {
    /// What a cell passes on to the cells it reaches.
    type Label: Copy;
    /// Marks seed `i` `SEEN`, in `room`.
    fn seed(&mut self, code: &mut [u8], i: usize, room: u32);
    fn label(&self, code: &[u8], i: usize) -> Self::Label;
    /// Marks unlabelled cell `j` (code `c`) `SEEN`, with `label`.
    fn give(&mut self, code: &mut [u8], j: usize, c: u8, label: Self::Label);
    /// The room of cell `j`, `UNLABELLED` if the flood never reached it.
    fn room(&self, code: &[u8], j: usize) -> u32;
}

/// Rooms whose ids fit in a padded cell's code beside its state (bits 0–1) and `SEEN`
/// (bit 7): bits 2–6.
const PACKED_ROOMS: usize = 32;
const ROOM_SHIFT: u32 = 2;
const STATE_BITS: u8 = 3;

/// The room in bits 2–6 of the cell's code.
struct Packed;

impl RoomStore for Packed {
    /// `SEEN` and the room bits.
    type Label = u8;
    fn seed(&mut self, code: &mut [u8], i: usize, room: u32) {
        code[i] |= SEEN | ((room as u8) << ROOM_SHIFT);
    }
    #[inline]
    fn label(&self, code: &[u8], i: usize) -> u8 {
        code[i] & !STATE_BITS
    }
    #[inline]
    fn give(&mut self, code: &mut [u8], j: usize, c: u8, label: u8) {
        code[j] = c | label;
    }
    fn room(&self, code: &[u8], j: usize) -> u32 {
        let c = code[j];
        if c & SEEN == 0 {
            UNLABELLED
        } else {
            ((c & !SEEN) >> ROOM_SHIFT) as u32
        }
    }
}

/// The room in a label array beside the codes.
struct Separate<L>(Vec<L>);

impl<L: Label> Separate<L> {
    fn new(cells: usize) -> Self {
        Self(vec![L::NONE; cells])
    }
}

impl<L: Label> RoomStore for Separate<L> {
    type Label = L;
    fn seed(&mut self, code: &mut [u8], i: usize, room: u32) {
        code[i] |= SEEN;
        self.0[i] = L::of(room);
    }
    #[inline]
    fn label(&self, _: &[u8], i: usize) -> L {
        self.0[i]
    }
    #[inline]
    fn give(&mut self, code: &mut [u8], j: usize, c: u8, label: L) {
        code[j] = c | SEEN;
        self.0[j] = label;
    }
    fn room(&self, _: &[u8], j: usize) -> u32 {
        self.0[j].room()
    }
}

/// A cell's room in a [`Separate`] label array.
trait Label: Copy {
    const NONE: Self;
    fn of(room: u32) -> Self;
    fn room(self) -> u32;
}

impl Label for u16 {
    const NONE: Self = u16::MAX;
    fn of(room: u32) -> Self {
        room as u16
    }
    fn room(self) -> u32 {
        if self == Self::NONE {
            UNLABELLED
        } else {
            self as u32
        }
    }
}

impl Label for u32 {
    const NONE: Self = UNLABELLED;
    fn of(room: u32) -> Self {
        room
    }
    fn room(self) -> u32 {
        self
    }
}

/// Gives every explored cell of the padded `code` the room of its nearest seed
/// (breadth-first from the seeds in order, 8-connected through free cells), then each
/// border the rooms of its cells, sorted (`UNLABELLED` for a cell no room reached).
/// `code` gets every labelled cell marked `SEEN`: one byte read per neighbour.
fn border_rooms<S: RoomStore>(
    code: &mut [u8],
    pw: usize,
    seeds: impl Iterator<Item = (usize, u32)>,
    borders: &[Vec<u32>],
    mut store: S,
) -> Vec<Vec<u32>> {
    // The FIFO one breadth at a time: the cells of this breadth in queue order, pushing
    // the next's in order, is the same order as one queue, and two short vectors stay in
    // cache where a queue of every explored cell streamed through memory.
    let mut this: Vec<u32> = Vec::new();
    let mut next: Vec<u32> = Vec::new();
    for (i, rm) in seeds {
        if code[i] & SEEN == 0 {
            store.seed(code, i, rm);
            this.push(i as u32);
        }
    }
    // (dc, dr) = (1, 0), (-1, 0), (0, 1), (0, -1), (1, 1), (-1, 1), (1, -1), (-1, -1).
    let p = pw as isize;
    let around = [1, -1, p, -p, p + 1, p - 1, 1 - p, -1 - p];
    while !this.is_empty() {
        for &i in &this {
            let i = i as usize;
            let label = store.label(code, i);
            for o in around {
                let j = (i as isize + o) as usize;
                let c = code[j];
                if c != FREE && c != OCCUPIED {
                    continue;
                }
                store.give(code, j, c, label);
                // Occupied cells are labelled but do not pass the label on: a wall belongs
                // to the room that reached it first, not to both sides.
                if c == FREE {
                    next.push(j as u32);
                }
            }
        }
        std::mem::swap(&mut this, &mut next);
        next.clear();
    }
    borders
        .iter()
        .map(|border| {
            let mut r: Vec<u32> = border
                .iter()
                .map(|&j| store.room(code, j as usize))
                .collect();
            r.sort_unstable();
            r.dedup();
            r
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Two rooms in a padded 6 × 3 strip (one seed each end), a wall cell in the middle
    /// row, an unexplored hole: every label width gives the same rooms.
    #[test]
    fn every_label_width_floods_alike() {
        let (pw, ph) = (8usize, 5usize);
        let mut code = vec![OUTSIDE; pw * ph];
        for r in 1..4 {
            for c in 1..7 {
                code[r * pw + c] = FREE;
            }
        }
        code[2 * pw + 4] = OCCUPIED;
        code[pw + 3] = UNEXPLORED;
        let seeds = [(2 * pw + 1, 0u32), (2 * pw + 6, 7)];
        let borders = vec![
            vec![(pw + 2) as u32, (pw + 4) as u32],
            vec![(2 * pw + 4) as u32],
        ];
        let n = code.len();
        let narrow = border_rooms(
            &mut code.clone(),
            pw,
            seeds.into_iter(),
            &borders,
            Separate::<u16>::new(n),
        );
        let packed = border_rooms(&mut code.clone(), pw, seeds.into_iter(), &borders, Packed);
        let wide = border_rooms(
            &mut code,
            pw,
            seeds.into_iter(),
            &borders,
            Separate::<u32>::new(n),
        );
        assert_eq!(narrow, wide);
        assert_eq!(packed, wide);
        // The wall is two steps from the right seed, three from the left one.
        assert_eq!(narrow, vec![vec![0, 7], vec![7]]);
    }

    /// Random padded maps (free, occupied and unexplored cells; repeated seeds, seeds
    /// walled in, every room id up to the packed limit, borders anywhere): the packed
    /// flood gives every border the rooms the 16-bit flood does.
    #[test]
    fn the_packed_flood_is_the_16_bit_flood() {
        let mut state = 0x9e37_79b9_7f4a_7c15u64;
        let mut next = move |n: u64| {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            state % n
        };
        for _ in 0..200 {
            let (pw, ph) = (3 + next(40) as usize, 3 + next(40) as usize);
            let mut code = vec![OUTSIDE; pw * ph];
            for r in 1..ph - 1 {
                for c in 1..pw - 1 {
                    code[r * pw + c] = match next(10) {
                        0 | 1 => OCCUPIED,
                        2 => UNEXPLORED,
                        _ => FREE,
                    };
                }
            }
            let inner = |next: &mut dyn FnMut(u64) -> u64| {
                let (r, c) = (1 + next(ph as u64 - 2), 1 + next(pw as u64 - 2));
                r as usize * pw + c as usize
            };
            let seeds: Vec<(usize, u32)> = (0..next(12))
                .map(|_| (inner(&mut next), next(PACKED_ROOMS as u64) as u32))
                .collect();
            let borders: Vec<Vec<u32>> = (0..4)
                .map(|_| (0..next(30)).map(|_| inner(&mut next) as u32).collect())
                .collect();
            let narrow = Separate::<u16>::new(code.len());
            let seeds = seeds.iter().copied();
            let want = border_rooms(&mut code.clone(), pw, seeds.clone(), &borders, narrow);
            let got = border_rooms(&mut code, pw, seeds, &borders, Packed);
            assert_eq!(got, want);
        }
    }
}
