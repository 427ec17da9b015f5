//! Furniture for a floor plan: the pieces of each room's catalogue (`catalogue`) set
//! against walls with their front (local +x) to the room, or free-standing in the middle,
//! clear of door swings and of each other; plus the pieces that come with another (wall
//! cabinets over kitchen units, a mirror cabinet over the bathroom sink, a television on
//! its stand, nightstands beside the bed).

use rand::Rng;

use crate::geom2::Rect2;
use crate::scene::{Articulation, Door, Object, ObjectKind, Placement};

use super::catalogue::{catalogue, Piece, Spot, NIGHTSTAND};
use super::layout::{Plan, RoomPlan, WALL_THICKNESS};

use Articulation::{None as Fixed, Prismatic, Revolute};
use ObjectKind::{Container, Fixture};

/// Clearance in front of a door, into both rooms (metres).
const DOOR_CLEARANCE: f64 = 1.0;
/// Free space kept around a free-standing piece, so the base can pass (metres).
const AISLE: f64 = 0.75;
/// Placement attempts per piece.
const ATTEMPTS: usize = 80;

/// A room side: 0 south, 1 east, 2 north, 3 west.
struct Side {
    /// Start and end of the wall line, inner face, counter-clockwise.
    from: [f64; 2],
    to: [f64; 2],
    /// Inward normal.
    normal: [f64; 2],
}

fn sides(r: &RoomPlan) -> [Side; 4] {
    let t = 0.5 * WALL_THICKNESS;
    let (lo, hi) = ([r.lo[0] + t, r.lo[1] + t], [r.hi[0] - t, r.hi[1] - t]);
    [
        Side {
            from: lo,
            to: [hi[0], lo[1]],
            normal: [0.0, 1.0],
        },
        Side {
            from: [hi[0], lo[1]],
            to: hi,
            normal: [-1.0, 0.0],
        },
        Side {
            from: hi,
            to: [lo[0], hi[1]],
            normal: [0.0, -1.0],
        },
        Side {
            from: [lo[0], hi[1]],
            to: lo,
            normal: [1.0, 0.0],
        },
    ]
}

/// Whether side `s` of room `r` borders an open neighbour (no wall there).
fn side_is_open(plan: &Plan, r: usize, s: usize) -> bool {
    let room = &plan.rooms[r];
    plan.open_pairs.iter().any(|&(a, b)| {
        let other = if a == r {
            b
        } else if b == r {
            a
        } else {
            return false;
        };
        let o = &plan.rooms[other];
        let eq = |x: f64, y: f64| (x - y).abs() < 1e-6;
        match s {
            0 => eq(room.lo[1], o.hi[1]),
            1 => eq(room.hi[0], o.lo[0]),
            2 => eq(room.hi[1], o.lo[1]),
            _ => eq(room.lo[0], o.hi[0]),
        }
    })
}

/// Rectangles no floor piece may cover: the swing and passage of every door.
fn door_zones(doors: &[Door]) -> Vec<Rect2> {
    doors
        .iter()
        .map(|d| {
            let r = Rect2::from_segment(d.segment[0], d.segment[1], 2.0 * DOOR_CLEARANCE);
            Rect2::new(r.centre, [r.half[0] + 0.15, r.half[1]], r.yaw)
        })
        .collect()
}

fn overlaps(a: &Rect2, b: &Rect2) -> bool {
    // Separating-axis test on the two rectangles' axes.
    let axes = [
        a.yaw,
        a.yaw + std::f64::consts::FRAC_PI_2,
        b.yaw,
        b.yaw + std::f64::consts::FRAC_PI_2,
    ];
    axes.iter().all(|&t| {
        let (s, c) = t.sin_cos();
        let proj = |r: &Rect2| {
            let v: Vec<f64> = r.corners().iter().map(|p| p[0] * c + p[1] * s).collect();
            let lo = v.iter().copied().fold(f64::INFINITY, f64::min);
            let hi = v.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            (lo, hi)
        };
        let (a0, a1) = proj(a);
        let (b0, b1) = proj(b);
        a1 > b0 + 1e-9 && b1 > a0 + 1e-9
    })
}

fn grown(r: &Rect2, by: f64) -> Rect2 {
    Rect2::new(r.centre, [r.half[0] + by, r.half[1] + by], r.yaw)
}

/// What a room holds while it is being furnished.
struct RoomState<'a> {
    plan: &'a Plan,
    room: usize,
    floor: Vec<Rect2>,
    keep_out: Vec<Rect2>,
}

impl RoomState<'_> {
    fn inner(&self) -> ([f64; 2], [f64; 2]) {
        let r = &self.plan.rooms[self.room];
        let t = 0.5 * WALL_THICKNESS + 0.01;
        ([r.lo[0] + t, r.lo[1] + t], [r.hi[0] - t, r.hi[1] - t])
    }

    fn free(&self, fp: &Rect2, spot: Spot) -> bool {
        let (lo, hi) = self.inner();
        let (a, b) = fp.bounds();
        if a[0] < lo[0] - 1e-9 || a[1] < lo[1] - 1e-9 || b[0] > hi[0] + 1e-9 || b[1] > hi[1] + 1e-9
        {
            return false;
        }
        let aisle = if spot == Spot::Middle { AISLE } else { 0.02 };
        let me = grown(fp, aisle);
        !self.floor.iter().any(|o| overlaps(&me, o))
            && !self.keep_out.iter().any(|z| overlaps(fp, z))
    }
}

/// Builds the objects of every room of `plan`.
pub fn furnish(plan: &Plan, rng: &mut impl Rng) -> Vec<Object> {
    let zones = door_zones(&plan.doors);
    let mut objects = Vec::new();
    for (ri, room) in plan.rooms.iter().enumerate() {
        let mut st = RoomState {
            plan,
            room: ri,
            floor: Vec::new(),
            // An open side is a passage: keep a strip along it clear.
            keep_out: zones.clone(),
        };
        for (s, side) in sides(room).iter().enumerate() {
            if side_is_open(plan, ri, s) {
                let n = side.normal;
                let a = [side.from[0] - 0.06 * n[0], side.from[1] - 0.06 * n[1]];
                let b = [side.to[0] - 0.06 * n[0], side.to[1] - 0.06 * n[1]];
                st.keep_out.push(Rect2::from_segment(a, b, 1.6));
            }
        }
        let mut count = 0usize;
        for p in catalogue(&room.room_type) {
            let mut n = p.min;
            while n < p.max && rng.gen_bool(p.p) {
                n += 1;
            }
            for _ in 0..n {
                let width = rng.gen_range(p.width.0..=p.width.1);
                let Some((fp, side)) = find_spot(&st, p, width, rng) else {
                    continue;
                };
                let id = format!("{}_{}_{count}", room.id, p.category);
                count += 1;
                let o = object(&id, p.category, p.kind, p.articulation, &fp, 0.0, p.height);
                st.floor.push(fp);
                objects.push(o.clone());
                companions(&mut st, &mut objects, &o, &fp, side, &mut count, rng);
            }
        }
    }
    objects
}

/// The footprint of `p` at a free spot of the room, and the wall side it stands on.
fn find_spot(
    st: &RoomState,
    p: &Piece,
    width: f64,
    rng: &mut impl Rng,
) -> Option<(Rect2, Option<usize>)> {
    let room = &st.plan.rooms[st.room];
    let all = sides(room);
    for _ in 0..ATTEMPTS {
        match p.spot {
            Spot::Wall => {
                let s = rng.gen_range(0..4);
                if side_is_open(st.plan, st.room, s) {
                    continue;
                }
                let side = &all[s];
                let fp = against(side, rng.gen_range(0.0..=1.0), p.depth, width);
                if st.free(&fp, p.spot) {
                    return Some((fp, Some(s)));
                }
            }
            Spot::Middle => {
                let (lo, hi) = st.inner();
                let size = room.size();
                // Along the room's long axis.
                let yaw = if size[0] >= size[1] {
                    std::f64::consts::FRAC_PI_2
                } else {
                    0.0
                };
                let half = if yaw == 0.0 {
                    [0.5 * p.depth, 0.5 * width]
                } else {
                    [0.5 * width, 0.5 * p.depth]
                };
                let m = [half[0] + AISLE, half[1] + AISLE];
                if lo[0] + m[0] >= hi[0] - m[0] || lo[1] + m[1] >= hi[1] - m[1] {
                    return None;
                }
                let c = [
                    rng.gen_range(lo[0] + m[0]..hi[0] - m[0]),
                    rng.gen_range(lo[1] + m[1]..hi[1] - m[1]),
                ];
                let fp = Rect2::new(c, [0.5 * p.depth, 0.5 * width], yaw);
                if st.free(&fp, p.spot) {
                    return Some((fp, None));
                }
            }
        }
    }
    None
}

/// A footprint of `depth` × `width` backed against `side`, at fraction `t` along it.
fn against(side: &Side, t: f64, depth: f64, width: f64) -> Rect2 {
    let len = (side.to[0] - side.from[0]).hypot(side.to[1] - side.from[1]);
    let dir = [
        (side.to[0] - side.from[0]) / len,
        (side.to[1] - side.from[1]) / len,
    ];
    // A few centimetres off the wall and the corners: the room's inner box (`inner`)
    // keeps 1 cm clear of the wall faces.
    const GAP: f64 = 0.02;
    let s = GAP + 0.5 * width + t * (len - width - 2.0 * GAP).max(0.0);
    let n = side.normal;
    let c = [
        side.from[0] + s * dir[0] + (0.5 * depth + GAP) * n[0],
        side.from[1] + s * dir[1] + (0.5 * depth + GAP) * n[1],
    ];
    Rect2::new(c, [0.5 * depth, 0.5 * width], n[1].atan2(n[0]))
}

fn object(
    id: &str,
    category: &str,
    kind: ObjectKind,
    articulation: Articulation,
    fp: &Rect2,
    bottom: f64,
    height: f64,
) -> Object {
    let r = |v: f64| (v * 1000.0).round() / 1000.0;
    Object {
        id: id.to_string(),
        category: category.to_string(),
        position: [r(fp.centre[0]), r(fp.centre[1]), r(bottom + 0.5 * height)],
        yaw: fp.yaw,
        size: [r(2.0 * fp.half[0]), r(2.0 * fp.half[1]), r(height)],
        kind,
        articulation,
        open: false,
        parent: None,
        relation: None,
    }
}

/// Pieces that come with `o`: above it, on it, or beside it.
fn companions(
    st: &mut RoomState,
    objects: &mut Vec<Object>,
    o: &Object,
    fp: &Rect2,
    side: Option<usize>,
    count: &mut usize,
    rng: &mut impl Rng,
) {
    let room_id = st.plan.rooms[st.room].id.clone();
    let next_id = |cat: &str, count: &mut usize| {
        let id = format!("{room_id}_{cat}_{count}");
        *count += 1;
        id
    };
    // Something mounted on the wall above `fp`: `depth` deep, from `bottom`, `height` tall.
    let mounted = |depth: f64, width: f64| {
        let back = fp.to_world([-fp.half[0] + 0.5 * depth, 0.0]);
        Rect2::new(back, [0.5 * depth, 0.5 * width], fp.yaw)
    };
    match o.category.as_str() {
        "kitchen_cabinet" if rng.gen_bool(0.6) => {
            let wfp = mounted(0.35, 2.0 * fp.half[1]);
            let id = next_id("wall_cabinet", count);
            objects.push(object(
                &id,
                "wall_cabinet",
                Container,
                Revolute,
                &wfp,
                1.45,
                0.7,
            ));
        }
        "sink" if st.plan.rooms[st.room].room_type == "bathroom" => {
            let wfp = mounted(0.2, 2.0 * fp.half[1]);
            let id = next_id("bathroom_cabinet", count);
            objects.push(object(
                &id,
                "bathroom_cabinet",
                Container,
                Revolute,
                &wfp,
                1.2,
                0.7,
            ));
        }
        "tv_stand" => {
            let tfp = mounted(0.1, 1.6 * fp.half[1]);
            let id = next_id("television", count);
            let mut tv = object(&id, "television", Fixture, Fixed, &tfp, o.top(), 0.6);
            tv.parent = Some(o.id.clone());
            tv.relation = Some(Placement::OnTop);
            objects.push(tv);
        }
        "bed" => {
            let Some(_) = side else { return };
            let mut n = NIGHTSTAND.min;
            while n < NIGHTSTAND.max && rng.gen_bool(NIGHTSTAND.p) {
                n += 1;
            }
            let w = rng.gen_range(NIGHTSTAND.width.0..=NIGHTSTAND.width.1);
            for k in 0..n {
                let sign = if k == 0 { 1.0 } else { -1.0 };
                // Beside the bed's head, against the same wall.
                let along = sign * (fp.half[1] + 0.05 + 0.5 * w);
                let c = fp.to_world([-fp.half[0] + 0.5 * NIGHTSTAND.depth, along]);
                let nfp = Rect2::new(c, [0.5 * NIGHTSTAND.depth, 0.5 * w], fp.yaw);
                if st.free(&nfp, Spot::Wall) {
                    let id = next_id("nightstand", count);
                    objects.push(object(
                        &id,
                        "nightstand",
                        Container,
                        Prismatic,
                        &nfp,
                        0.0,
                        NIGHTSTAND.height,
                    ));
                    st.floor.push(nfp);
                }
            }
        }
        _ => {}
    }
}
