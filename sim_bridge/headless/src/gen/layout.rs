//! Floor plans: a rectangular house cut by binary space partition into rectangular
//! rooms; the largest cell becomes the open-plan zone (kitchen + dining + living, or
//! kitchen + living, with no walls between them, or a walled kitchen with a door), the
//! others bedrooms, bathrooms and an office. Walls on every shared edge outside the open
//! zone and around the house; doors on a seeded spanning tree of the room adjacency, so
//! every room is reachable, plus a few extra doors that close loops.

use rand::seq::SliceRandom;
use rand::Rng;

use crate::scene::{Door, Room, Wall};

pub const WALL_THICKNESS: f64 = 0.1;
pub const WALL_HEIGHT: f64 = 2.6;
pub const DOOR_WIDTH: f64 = 0.9;
/// Shared edge a door needs: the door plus a frame and a little wall on either side.
const DOOR_EDGE_MIN: f64 = DOOR_WIDTH + 0.5;
/// Smallest side of a room (metres).
const MIN_SIDE: f64 = 2.4;
const EPS: f64 = 1e-6;

/// A rectangular room of the plan.
#[derive(Debug, Clone, PartialEq)]
pub struct RoomPlan {
    pub id: String,
    pub room_type: String,
    pub lo: [f64; 2],
    pub hi: [f64; 2],
    /// Part of the open-plan zone.
    pub zone: bool,
}

impl RoomPlan {
    pub fn size(&self) -> [f64; 2] {
        [self.hi[0] - self.lo[0], self.hi[1] - self.lo[1]]
    }
}

#[derive(Debug, Clone, PartialEq)]
pub struct Plan {
    pub rooms: Vec<RoomPlan>,
    pub walls: Vec<Wall>,
    pub doors: Vec<Door>,
    /// Pairs of rooms joined without a wall (the open layout).
    pub open_pairs: Vec<(usize, usize)>,
}

/// A shared edge of two rooms: the line and the overlap along it.
#[derive(Debug, Clone, Copy)]
struct Edge {
    a: usize,
    b: usize,
    from: [f64; 2],
    to: [f64; 2],
}

impl Edge {
    fn len(&self) -> f64 {
        (self.to[0] - self.from[0]).hypot(self.to[1] - self.from[1])
    }
}

fn shared_edge(rooms: &[RoomPlan], a: usize, b: usize) -> Option<Edge> {
    let (ra, rb) = (&rooms[a], &rooms[b]);
    for axis in 0..2 {
        let other = 1 - axis;
        let touching = if (ra.hi[axis] - rb.lo[axis]).abs() < EPS {
            Some(ra.hi[axis])
        } else if (rb.hi[axis] - ra.lo[axis]).abs() < EPS {
            Some(rb.hi[axis])
        } else {
            None
        };
        if let Some(line) = touching {
            let lo = ra.lo[other].max(rb.lo[other]);
            let hi = ra.hi[other].min(rb.hi[other]);
            if hi - lo > EPS {
                let mut from = [0.0; 2];
                let mut to = [0.0; 2];
                from[axis] = line;
                to[axis] = line;
                from[other] = lo;
                to[other] = hi;
                return Some(Edge { a, b, from, to });
            }
        }
    }
    None
}

/// Splits the rectangle `lo..hi` until there are `n` cells, always the largest one along
/// its longer side.
fn partition(
    lo: [f64; 2],
    hi: [f64; 2],
    n: usize,
    rng: &mut impl Rng,
) -> Option<Vec<([f64; 2], [f64; 2])>> {
    let mut cells = vec![(lo, hi)];
    while cells.len() < n {
        let area = |c: &([f64; 2], [f64; 2])| (c.1[0] - c.0[0]) * (c.1[1] - c.0[1]);
        let (k, _) = cells
            .iter()
            .enumerate()
            .max_by(|x, y| area(x.1).total_cmp(&area(y.1)))?;
        let (lo, hi) = cells[k];
        let size = [hi[0] - lo[0], hi[1] - lo[1]];
        let axis = if size[0] >= size[1] { 0 } else { 1 };
        if size[axis] < 2.0 * MIN_SIDE {
            return None;
        }
        let t = rng.gen_range(0.35..0.65);
        let cut = (lo[axis] + t * size[axis]).clamp(lo[axis] + MIN_SIDE, hi[axis] - MIN_SIDE);
        // Round to 5 cm, like a builder's plan.
        let cut = (cut * 20.0).round() / 20.0;
        let mut hi_a = hi;
        hi_a[axis] = cut;
        let mut lo_b = lo;
        lo_b[axis] = cut;
        cells[k] = (lo, hi_a);
        cells.push((lo_b, hi));
    }
    Some(cells)
}

/// Private room types by count, biggest room first.
fn private_types(n: usize, rng: &mut impl Rng) -> Vec<&'static str> {
    let mut types = vec!["bedroom", "bathroom"];
    let mut extra = vec![
        "bedroom", "office", "bedroom", "bathroom", "bedroom", "office",
    ];
    extra.shuffle(rng);
    types.extend(extra);
    types.truncate(n);
    types
}

/// A plan with `n_rooms` rooms (4..=10), or `None` if this draw does not work out (the
/// caller draws again).
pub fn plan(n_rooms: usize, rng: &mut impl Rng) -> Option<Plan> {
    let zone_rooms = if n_rooms >= 5 && rng.gen_bool(0.6) {
        3
    } else {
        2
    };
    let n_private = n_rooms - zone_rooms;
    // The open-plan zone is carved first, along the house's whole longer side, so it is
    // the big room of the house; the private rooms share the rest.
    let zone_area = 16.0 * zone_rooms as f64 + rng.gen_range(-3.0..6.0);
    let area = zone_area + 13.0 * n_private as f64 + rng.gen_range(-4.0..6.0);
    let ratio = rng.gen_range(1.0..1.6);
    let w = ((area * ratio).sqrt() * 20.0).round() / 20.0;
    let d = ((area / ratio).sqrt() * 20.0).round() / 20.0;
    let size = [w, d];
    let long = if w >= d { 0 } else { 1 };
    let short = 1 - long;
    let depth = ((zone_area / size[long]) * 20.0).round() / 20.0;
    if depth < MIN_SIDE || size[short] - depth < MIN_SIDE {
        return None;
    }
    let mut zone_hi = size;
    zone_hi[short] = depth;
    let zone = ([0.0, 0.0], zone_hi);
    let mut rest_lo = [0.0, 0.0];
    rest_lo[short] = depth;
    let cells = partition(rest_lo, size, n_private, rng)?;
    let area_of = |c: &([f64; 2], [f64; 2])| (c.1[0] - c.0[0]) * (c.1[1] - c.0[1]);
    // Private cells, biggest first.
    let mut order: Vec<usize> = (0..cells.len()).collect();
    order.sort_by(|&x, &y| area_of(&cells[y]).total_cmp(&area_of(&cells[x])));
    let zsize = [zone.1[0] - zone.0[0], zone.1[1] - zone.0[1]];
    let zaxis = long;
    if zsize[zaxis] < zone_rooms as f64 * MIN_SIDE + 0.6 {
        return None;
    }
    let mut rooms = Vec::new();
    let zone_types: &[&str] = if zone_rooms == 3 {
        &["kitchen", "dining_room", "living_room"]
    } else {
        &["kitchen", "living_room"]
    };
    let shares: &[f64] = if zone_rooms == 3 {
        &[0.3, 0.3, 0.4]
    } else {
        &[0.42, 0.58]
    };
    let mut at = zone.0[zaxis];
    for (k, t) in zone_types.iter().enumerate() {
        let mut lo = zone.0;
        let mut hi = zone.1;
        lo[zaxis] = at;
        let end = if k + 1 == zone_types.len() {
            zone.1[zaxis]
        } else {
            ((at + shares[k] * zsize[zaxis]) * 20.0).round() / 20.0
        };
        hi[zaxis] = end;
        at = end;
        rooms.push(RoomPlan {
            id: t.to_string(),
            room_type: t.to_string(),
            lo,
            hi,
            zone: true,
        });
    }
    if rooms
        .iter()
        .any(|r| r.size()[0] < MIN_SIDE || r.size()[1] < MIN_SIDE)
    {
        return None;
    }
    // Biggest private cells first; bathrooms take the smallest ones.
    let types = private_types(n_private, rng);
    let n_bath = types.iter().filter(|t| **t == "bathroom").count();
    let mut others = types.iter().filter(|t| **t != "bathroom");
    let mut counts = std::collections::BTreeMap::new();
    for (k, &ci) in order.iter().enumerate() {
        let t = if k + n_bath >= n_private {
            "bathroom"
        } else {
            others.next().copied().unwrap_or("bedroom")
        };
        let c = counts.entry(t).or_insert(0);
        *c += 1;
        rooms.push(RoomPlan {
            id: format!("{t}_{c}"),
            room_type: t.to_string(),
            lo: cells[ci].0,
            hi: cells[ci].1,
            zone: false,
        });
    }
    // A walled kitchen sometimes: the rest of the zone stays open.
    let walled_kitchen = zone_rooms == 3 && rng.gen_bool(0.3);
    let mut edges = Vec::new();
    for a in 0..rooms.len() {
        for b in a + 1..rooms.len() {
            if let Some(e) = shared_edge(&rooms, a, b) {
                edges.push(e);
            }
        }
    }
    let mut open_pairs = Vec::new();
    let mut walls = exterior(w, d);
    let mut wall_edges = Vec::new();
    for e in &edges {
        let open = rooms[e.a].zone && rooms[e.b].zone && !(walled_kitchen && e.a == 0);
        if open {
            open_pairs.push((e.a, e.b));
        } else {
            walls.push(Wall {
                from: e.from,
                to: e.to,
                thickness: WALL_THICKNESS,
                height: WALL_HEIGHT,
            });
            wall_edges.push(*e);
        }
    }
    let doors = doors_for(&rooms, &wall_edges, &open_pairs, rng)?;
    Some(Plan {
        rooms,
        walls,
        doors,
        open_pairs,
    })
}

fn exterior(w: f64, d: f64) -> Vec<Wall> {
    let c = [[0.0, 0.0], [w, 0.0], [w, d], [0.0, d]];
    (0..4)
        .map(|i| Wall {
            from: c[i],
            to: c[(i + 1) % 4],
            thickness: WALL_THICKNESS,
            height: WALL_HEIGHT,
        })
        .collect()
}

/// Doors on a seeded spanning tree over the walled edges (the open pairs are joined
/// already), then a few loop-closing doors.
fn doors_for(
    rooms: &[RoomPlan],
    edges: &[Edge],
    open_pairs: &[(usize, usize)],
    rng: &mut impl Rng,
) -> Option<Vec<Door>> {
    let mut group: Vec<usize> = (0..rooms.len()).collect();
    fn find(g: &mut [usize], i: usize) -> usize {
        let mut r = i;
        while g[r] != r {
            r = g[r];
        }
        g[i] = r;
        r
    }
    for &(a, b) in open_pairs {
        let (ra, rb) = (find(&mut group, a), find(&mut group, b));
        group[ra] = rb;
    }
    let mut candidates: Vec<&Edge> = edges.iter().filter(|e| e.len() >= DOOR_EDGE_MIN).collect();
    candidates.shuffle(rng);
    let mut doors = Vec::new();
    let mut loops = Vec::new();
    for e in candidates {
        let (ra, rb) = (find(&mut group, e.a), find(&mut group, e.b));
        if ra != rb {
            group[ra] = rb;
            doors.push(door_on(rooms, e, doors.len(), rng));
        } else {
            loops.push(e);
        }
    }
    let root = find(&mut group, 0);
    if (0..rooms.len()).any(|i| find(&mut group, i) != root) {
        return None;
    }
    for e in loops {
        // A bathroom keeps one door; other loops close with a small chance.
        let bath = rooms[e.a].room_type == "bathroom" || rooms[e.b].room_type == "bathroom";
        if !bath && rng.gen_bool(0.2) {
            doors.push(door_on(rooms, e, doors.len(), rng));
        }
    }
    Some(doors)
}

fn door_on(rooms: &[RoomPlan], e: &Edge, k: usize, rng: &mut impl Rng) -> Door {
    let len = e.len();
    let margin = 0.25 + 0.5 * DOOR_WIDTH;
    let s = rng.gen_range(margin..=(len - margin).max(margin));
    let dir = [(e.to[0] - e.from[0]) / len, (e.to[1] - e.from[1]) / len];
    let c = [e.from[0] + s * dir[0], e.from[1] + s * dir[1]];
    let h = 0.5 * DOOR_WIDTH;
    // Bathroom and bedroom doors are sometimes shut; the rest stand open.
    let private = [&rooms[e.a], &rooms[e.b]]
        .iter()
        .any(|r| matches!(r.room_type.as_str(), "bathroom" | "bedroom" | "office"));
    let open = !(private && rng.gen_bool(0.35));
    Door {
        id: format!("door_{k}_{}_{}", rooms[e.a].id, rooms[e.b].id),
        segment: [
            [c[0] - h * dir[0], c[1] - h * dir[1]],
            [c[0] + h * dir[0], c[1] + h * dir[1]],
        ],
        rooms: [rooms[e.a].id.clone(), rooms[e.b].id.clone()],
        openable: true,
        open,
    }
}

impl Plan {
    pub fn scene_rooms(&self) -> Vec<Room> {
        self.rooms
            .iter()
            .map(|r| Room {
                id: r.id.clone(),
                room_type: r.room_type.clone(),
                polygon: vec![r.lo, [r.hi[0], r.lo[1]], r.hi, [r.lo[0], r.hi[1]]],
            })
            .collect()
    }
}
