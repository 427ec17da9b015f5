//! Room footprints, which decide whether a frontier leads out of its room: the unexplored
//! regions of the crop (4-connected), each with whether it reaches the crop's rim and the
//! rooms of the explored cells around it. A region that reaches the rim, or touches cells
//! of more than one room, lies outside any one room's hole-filled footprint.
//!
//! Built in two halves so that the first can run while the graph is rebuilt: the regions
//! need only the map ([`Regions::flood`]); their rooms need the graph's rooms
//! ([`Footprints::build`]). Both walk a copy of the crop padded by one cell, so that
//! neighbours are fixed offsets and the rim needs no bounds tests.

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
        let rooms = if seg.rooms < u16::MAX as usize {
            border_rooms::<u16>(&mut code, pw, seeds, &regions.border)
        } else {
            border_rooms::<u32>(&mut code, pw, seeds, &regions.border)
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

/// A cell's room in the flood: as narrow as the room count allows, since the flood's
/// time is memory traffic (a 16-bit label made it about a seventh faster).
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
fn border_rooms<L: Label>(
    code: &mut [u8],
    pw: usize,
    seeds: impl Iterator<Item = (usize, u32)>,
    borders: &[Vec<u32>],
) -> Vec<Vec<u32>> {
    let mut room = vec![L::NONE; code.len()];
    // A Vec read from `head` is the FIFO.
    let mut queue: Vec<u32> = Vec::with_capacity(code.len() / 2);
    for (i, rm) in seeds {
        if code[i] & SEEN == 0 {
            code[i] |= SEEN;
            room[i] = L::of(rm);
            queue.push(i as u32);
        }
    }
    // (dc, dr) = (1, 0), (-1, 0), (0, 1), (0, -1), (1, 1), (-1, 1), (1, -1), (-1, -1).
    let p = pw as isize;
    let around = [1, -1, p, -p, p + 1, p - 1, 1 - p, -1 - p];
    let mut head = 0;
    while head < queue.len() {
        let i = queue[head] as usize;
        head += 1;
        for o in around {
            let j = (i as isize + o) as usize;
            let c = code[j];
            if c != FREE && c != OCCUPIED {
                continue;
            }
            code[j] = c | SEEN;
            room[j] = room[i];
            // Occupied cells are labelled but do not pass the label on: a wall belongs to
            // the room that reached it first, not to both sides.
            if c == FREE {
                queue.push(j as u32);
            }
        }
    }
    borders
        .iter()
        .map(|border| {
            let mut r: Vec<u32> = border.iter().map(|&j| room[j as usize].room()).collect();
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
    /// row, an unexplored hole: both label widths give the same rooms.
    #[test]
    fn both_label_widths_flood_alike() {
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
        let narrow = border_rooms::<u16>(&mut code.clone(), pw, seeds.into_iter(), &borders);
        let wide = border_rooms::<u32>(&mut code, pw, seeds.into_iter(), &borders);
        assert_eq!(narrow, wide);
        // The wall is two steps from the right seed, three from the left one.
        assert_eq!(narrow, vec![vec![0, 7], vec![7]]);
    }
}
