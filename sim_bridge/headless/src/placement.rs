//! The world placement model: where small objects are in a house, taken from ProcTHOR's
//! tables (`receptacles.json`: receptacle type → object type frequencies;
//! `placement-annotations.json`: object type → room types it appears in, pickupable;
//! `object-sizes.json`: median asset box per type), and the seeded sampler that puts
//! movables inside or on receptacles with it. This is the *world's* knowledge of where
//! things are; the reasoner's commonsense table is a different source and is never read
//! here (the independence test in `tests/independence_tests.rs` guards that).
//!
//! P(object o at receptacle r in room R) ∝ p_r(o) · w_R(o), with p_r from
//! `receptacles.json` and w_R = 0 / ½ / 1 for ProcTHOR's room annotation 0 / 1 / 2.

use std::collections::BTreeMap;

use rand::Rng;
use serde::Deserialize;

use crate::scene::{Object, ObjectKind, Placement, Scene};

/// ProcTHOR `receptacles.json` (Apache-2.0), copied into `data/procthor/`.
pub const RECEPTACLES_JSON: &str = include_str!("../../../data/procthor/receptacles.json");
/// ProcTHOR `placement-annotations.json` (Apache-2.0), copied into `data/procthor/`.
pub const ANNOTATIONS_JSON: &str =
    include_str!("../../../data/procthor/placement-annotations.json");
/// Median asset box per object type, derived from ProcTHOR's asset database (Z-up).
pub const SIZES_JSON: &str = include_str!("../../../data/procthor/object-sizes.json");

/// Clearance kept between an object and the walls of the container it is in (metres).
const INSIDE_MARGIN: f64 = 0.03;
/// Attempts at a free spot on a surface before an object gives up on it.
const SPOT_ATTEMPTS: usize = 12;

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PlacementError {
    #[error("{table}: {reason}")]
    Table { table: &'static str, reason: String },
}

#[derive(Deserialize)]
struct Frequency {
    p: f64,
}

/// Which cmar categories are which ProcTHOR receptacle types. ProcTHOR has no cabinet,
/// wardrobe or nightstand receptacle; each maps to the type whose contents it holds.
const RECEPTACLE_TYPES: &[(&str, &str)] = &[
    ("fridge", "Fridge"),
    ("kitchen_cabinet", "CounterTop"),
    ("wall_cabinet", "CounterTop"),
    ("counter_top", "CounterTop"),
    ("counter", "CounterTop"),
    ("dresser", "Dresser"),
    ("wardrobe", "Dresser"),
    ("sideboard", "DiningTable"),
    ("nightstand", "SideTable"),
    ("side_table", "SideTable"),
    ("console_table", "SideTable"),
    ("desk", "Desk"),
    ("filing_cabinet", "Desk"),
    ("tv_stand", "TVStand"),
    // The bathroom's small items: ProcTHOR keeps them on the toilet tank.
    ("bathroom_cabinet", "Toilet"),
    ("toilet", "Toilet"),
    ("sink", "Sink"),
    ("shelving_unit", "ShelvingUnit"),
    ("bookshelf", "ShelvingUnit"),
    ("shelf", "ShelvingUnit"),
    ("dining_table", "DiningTable"),
    ("coffee_table", "CoffeeTable"),
    ("sofa", "Sofa"),
    ("bed", "Bed"),
    ("arm_chair", "ArmChair"),
    ("armchair", "ArmChair"),
];

/// Containers whose top is no place for things (too high, or a fridge's roof).
const INSIDE_ONLY: &[&str] = &["fridge", "wardrobe", "wall_cabinet", "bathroom_cabinet"];
/// Share of an open-and-close container's objects that go inside rather than on top.
const INSIDE_SHARE: f64 = 0.65;

/// ProcTHOR's CamelCase object type as a cmar category: `CellPhone` → `cell_phone`.
pub fn category_of(object_type: &str) -> String {
    let chars: Vec<char> = object_type.chars().collect();
    let mut out = String::new();
    for (i, &c) in chars.iter().enumerate() {
        if c.is_uppercase() && i > 0 {
            let prev = chars[i - 1];
            let next_lower = chars.get(i + 1).is_some_and(|n| n.is_lowercase());
            if prev.is_lowercase() || prev.is_ascii_digit() || (prev.is_uppercase() && next_lower) {
                out.push('_');
            }
        }
        out.extend(c.to_lowercase());
    }
    out
}

/// Every cmar furniture category that is a receptacle, with its ProcTHOR type.
pub fn receptacle_categories() -> &'static [(&'static str, &'static str)] {
    RECEPTACLE_TYPES
}

/// The ProcTHOR receptacle type of a cmar furniture category.
pub fn receptacle_type(category: &str) -> Option<&'static str> {
    RECEPTACLE_TYPES
        .iter()
        .find(|(c, _)| *c == category)
        .map(|(_, t)| *t)
}

/// ProcTHOR annotation keys of a room type: the room types it knows are kitchens, living
/// rooms, bedrooms and bathrooms; the others borrow from the nearest ones.
fn room_keys(room_type: &str) -> &'static [&'static str] {
    match room_type {
        "kitchen" => &["inKitchens"],
        "living_room" | "living" => &["inLivingRooms"],
        "bedroom" => &["inBedrooms"],
        "bathroom" => &["inBathrooms"],
        "dining_room" | "dining" => &["inKitchens", "inLivingRooms"],
        "office" => &["inLivingRooms", "inBedrooms"],
        "hallway" | "corridor" => &["inLivingRooms"],
        _ => &["inKitchens", "inLivingRooms", "inBedrooms", "inBathrooms"],
    }
}

/// A place an object can go: receptacle `object` (scene index), with `relation`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub struct Slot {
    pub object: usize,
    pub relation: Placement,
}

#[derive(Debug, Clone)]
pub struct PlacementModel {
    receptacles: BTreeMap<String, BTreeMap<String, f64>>,
    /// Annotation key → object type → room weight.
    rooms: BTreeMap<String, BTreeMap<String, f64>>,
    /// Object types that can be picked up, sorted.
    pickupable: Vec<String>,
    sizes: BTreeMap<String, [f64; 3]>,
    by_category: BTreeMap<String, String>,
}

impl PlacementModel {
    /// The model from the ProcTHOR tables shipped in `data/procthor/`.
    pub fn procthor() -> Result<Self, PlacementError> {
        let receptacles: BTreeMap<String, BTreeMap<String, Frequency>> =
            serde_json::from_str(RECEPTACLES_JSON).map_err(|e| PlacementError::Table {
                table: "receptacles.json",
                reason: e.to_string(),
            })?;
        let annotations: BTreeMap<String, BTreeMap<String, serde_json::Value>> =
            serde_json::from_str(ANNOTATIONS_JSON).map_err(|e| PlacementError::Table {
                table: "placement-annotations.json",
                reason: e.to_string(),
            })?;
        let sizes: BTreeMap<String, [f64; 3]> =
            serde_json::from_str(SIZES_JSON).map_err(|e| PlacementError::Table {
                table: "object-sizes.json",
                reason: e.to_string(),
            })?;
        let pick = annotations
            .get("isPickupable")
            .ok_or_else(|| PlacementError::Table {
                table: "placement-annotations.json",
                reason: "no `isPickupable` table".into(),
            })?;
        let pickupable: Vec<String> = pick
            .iter()
            .filter(|(t, v)| v.as_bool() == Some(true) && sizes.contains_key(*t))
            .map(|(t, _)| t.clone())
            .collect();
        let mut rooms = BTreeMap::new();
        for key in ["inKitchens", "inLivingRooms", "inBedrooms", "inBathrooms"] {
            let table = annotations.get(key).ok_or_else(|| PlacementError::Table {
                table: "placement-annotations.json",
                reason: format!("no `{key}` table"),
            })?;
            let weights = table
                .iter()
                .map(|(t, v)| (t.clone(), v.as_f64().unwrap_or(0.0).clamp(0.0, 2.0) / 2.0))
                .collect();
            rooms.insert(key.to_string(), weights);
        }
        let receptacles = receptacles
            .into_iter()
            .map(|(r, objs)| (r, objs.into_iter().map(|(o, f)| (o, f.p)).collect()))
            .collect();
        let by_category = sizes.keys().map(|t| (category_of(t), t.clone())).collect();
        Ok(Self {
            receptacles,
            rooms,
            pickupable,
            sizes,
            by_category,
        })
    }

    /// Object types that can be picked up (the movables), sorted.
    pub fn movable_types(&self) -> &[String] {
        &self.pickupable
    }

    /// The ProcTHOR object type of a cmar category, if it has one.
    pub fn object_type(&self, category: &str) -> Option<&str> {
        self.by_category.get(category).map(String::as_str)
    }

    /// Median box of an object type (x, y, z; metres).
    pub fn size(&self, object_type: &str) -> Option<[f64; 3]> {
        self.sizes.get(object_type).copied()
    }

    /// The unnormalised weight of `object_type` at a receptacle type in a room type.
    pub fn weight(&self, object_type: &str, receptacle: &str, room_type: &str) -> f64 {
        let p = self
            .receptacles
            .get(receptacle)
            .and_then(|t| t.get(object_type))
            .copied()
            .unwrap_or(0.0);
        if p <= 0.0 {
            return 0.0;
        }
        let w = room_keys(room_type)
            .iter()
            .filter_map(|k| self.rooms.get(*k).and_then(|t| t.get(object_type)))
            .fold(0.0f64, |a, b| a.max(*b));
        p * w
    }

    /// Every place in `scene` an object could go, in scene order.
    pub fn slots(&self, scene: &Scene) -> Vec<Slot> {
        let mut out = Vec::new();
        for (i, o) in scene.objects.iter().enumerate() {
            if o.kind == ObjectKind::Movable || receptacle_type(&o.category).is_none() {
                continue;
            }
            if o.is_articulated() {
                out.push(Slot {
                    object: i,
                    relation: Placement::Inside,
                });
            }
            if !INSIDE_ONLY.contains(&o.category.as_str()) {
                out.push(Slot {
                    object: i,
                    relation: Placement::OnTop,
                });
            }
        }
        out
    }

    /// Weight of `object_type` at `slot`: the model's weight, 0 if it cannot fit there.
    pub fn slot_weight(&self, scene: &Scene, slot: Slot, object_type: &str) -> f64 {
        let host = &scene.objects[slot.object];
        let Some(rtype) = receptacle_type(&host.category) else {
            return 0.0;
        };
        let Some(size) = self.size(object_type) else {
            return 0.0;
        };
        if !fits(host, size, slot.relation) {
            return 0.0;
        }
        let room = scene
            .room_at([host.position[0], host.position[1]])
            .map(|r| scene.rooms[r].room_type.as_str())
            .unwrap_or("");
        let share = match (host.is_articulated(), slot.relation) {
            (true, Placement::Inside) if INSIDE_ONLY.contains(&host.category.as_str()) => 1.0,
            (true, Placement::Inside) => INSIDE_SHARE,
            (true, Placement::OnTop) => 1.0 - INSIDE_SHARE,
            (false, _) => 1.0,
        };
        share * self.weight(object_type, rtype, room)
    }

    /// Removes every movable and draws a new set: each slot receives a seeded number of
    /// objects by its surface, each of a type drawn from the model at that slot.
    pub fn populate(&self, scene: &mut Scene, rng: &mut impl Rng, density: f64) {
        scene.objects.retain(|o| o.kind != ObjectKind::Movable);
        let mut counter = 0usize;
        for slot in self.slots(scene) {
            let host = &scene.objects[slot.object];
            let area = host.size[0] * host.size[1];
            let max = (area * density).round().clamp(1.0, 4.0) as usize;
            let n = rng.gen_range(0..=max);
            for _ in 0..n {
                let weights: Vec<f64> = self
                    .pickupable
                    .iter()
                    .map(|t| self.slot_weight(scene, slot, t))
                    .collect();
                let Some(k) = draw(&weights, rng) else { break };
                let object_type = self.pickupable[k].clone();
                let id = format!("{}_{counter}", category_of(&object_type));
                if let Some(o) = self.place(scene, slot, &object_type, &id, rng) {
                    scene.objects.push(o);
                    counter += 1;
                }
            }
        }
    }

    /// A new object of `object_type` at `slot`, at a free spot; `None` if there is none.
    pub fn place(
        &self,
        scene: &Scene,
        slot: Slot,
        object_type: &str,
        id: &str,
        rng: &mut impl Rng,
    ) -> Option<Object> {
        let size = self.size(object_type)?;
        place_box(scene, slot, size, &category_of(object_type), id, rng)
    }
    /// Moves object `i` to a new slot drawn from the model over every compatible slot in
    /// the house except its current one, with no preference for its old room. Returns
    /// the new slot, or `None` (and leaves the scene alone) if nothing else is compatible.
    pub fn relocate(&self, scene: &mut Scene, i: usize, rng: &mut impl Rng) -> Option<Slot> {
        let o = &scene.objects[i];
        let object_type = self.object_type(&o.category)?.to_string();
        let current = scene.parent_of(i).zip(o.relation).map(|(p, r)| Slot {
            object: p,
            relation: r,
        });
        let slots: Vec<Slot> = self
            .slots(scene)
            .into_iter()
            .filter(|s| Some(*s) != current)
            .collect();
        let mut weights: Vec<f64> = slots
            .iter()
            .map(|s| self.slot_weight(scene, *s, &object_type))
            .collect();
        // The object's own box must not block its new spot.
        let mut without = scene.clone();
        let id = without.objects.remove(i).id;
        while let Some(k) = draw(&weights, rng) {
            let slot = slots[k];
            let shifted = Slot {
                object: if slot.object > i {
                    slot.object - 1
                } else {
                    slot.object
                },
                relation: slot.relation,
            };
            let o = &scene.objects[i];
            if let Some(moved) = place_box(&without, shifted, o.size, &o.category, &id, rng) {
                scene.objects[i] = moved;
                return Some(slot);
            }
            weights[k] = 0.0;
        }
        None
    }
}

/// A movable box of `size` at a free spot of `slot`; `None` if none is found.
pub fn place_box(
    scene: &Scene,
    slot: Slot,
    size: [f64; 3],
    category: &str,
    id: &str,
    rng: &mut impl Rng,
) -> Option<Object> {
    let host = &scene.objects[slot.object];
    // Aligned with the host or a quarter turn off it (which swaps the extents in the
    // host's frame).
    let turned = rng.gen_bool(0.5);
    let yaw = host.yaw
        + if turned {
            std::f64::consts::FRAC_PI_2
        } else {
            0.0
        };
    let local = if turned {
        [size[1], size[0], size[2]]
    } else {
        size
    };
    if !fits(host, local, slot.relation) {
        return None;
    }
    let fp = host.footprint();
    let siblings: Vec<&Object> = scene
        .objects
        .iter()
        .filter(|o| {
            o.parent.as_deref() == Some(host.id.as_str()) && o.relation == Some(slot.relation)
        })
        .collect();
    let margin = match slot.relation {
        Placement::Inside => INSIDE_MARGIN,
        Placement::OnTop => 0.0,
    };
    for _ in 0..SPOT_ATTEMPTS {
        let ax = (0.5 * host.size[0] - 0.5 * local[0] - margin).max(0.0);
        let ay = (0.5 * host.size[1] - 0.5 * local[1] - margin).max(0.0);
        let lx = if ax > 0.0 {
            rng.gen_range(-ax..=ax)
        } else {
            0.0
        };
        let ly = if ay > 0.0 {
            rng.gen_range(-ay..=ay)
        } else {
            0.0
        };
        let xy = fp.to_world([lx, ly]);
        let z = match slot.relation {
            Placement::OnTop => host.top() + 0.5 * size[2],
            Placement::Inside => {
                let lo = host.bottom() + INSIDE_MARGIN + 0.5 * size[2];
                let hi = host.top() - INSIDE_MARGIN - 0.5 * size[2];
                if hi > lo {
                    rng.gen_range(lo..=hi)
                } else {
                    lo
                }
            }
        };
        let clash = siblings.iter().any(|s| {
            let gap = [s.position[0] - xy[0], s.position[1] - xy[1]];
            let r = 0.5 * (s.size[0].max(s.size[1]) + local[0].max(local[1]));
            let overlap_z = (s.position[2] - z).abs() < 0.5 * (s.size[2] + size[2]);
            overlap_z && gap[0].hypot(gap[1]) < 0.8 * r
        });
        if clash {
            continue;
        }
        return Some(Object {
            id: id.to_string(),
            category: category.to_string(),
            position: [xy[0], xy[1], z],
            yaw: crate::geom2::wrap_angle(yaw),
            size,
            kind: ObjectKind::Movable,
            articulation: Default::default(),
            open: false,
            parent: Some(host.id.clone()),
            relation: Some(slot.relation),
        });
    }
    None
}

/// Whether a box of `size` (in the host's frame) fits at a slot of `host`.
fn fits(host: &Object, size: [f64; 3], relation: Placement) -> bool {
    match relation {
        Placement::OnTop => size[0] <= host.size[0] && size[1] <= host.size[1],
        Placement::Inside => {
            let m = 2.0 * INSIDE_MARGIN;
            size[0] + m <= host.size[0]
                && size[1] + m <= host.size[1]
                && size[2] + m <= host.size[2]
        }
    }
}

/// Index drawn with probability proportional to `weights`; `None` if all are zero.
pub fn draw(weights: &[f64], rng: &mut impl Rng) -> Option<usize> {
    let total: f64 = weights.iter().filter(|w| **w > 0.0).sum();
    if total <= 0.0 {
        return None;
    }
    let mut u = rng.gen_range(0.0..total);
    for (k, w) in weights.iter().enumerate() {
        if *w <= 0.0 {
            continue;
        }
        if u < *w {
            return Some(k);
        }
        u -= w;
    }
    weights.iter().rposition(|w| *w > 0.0)
}
