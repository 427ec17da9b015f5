//! The ProcTHOR importer: one house of a `houses.jsonl.gz` file plus ProcTHOR's asset
//! database → a cmar scene. AI2-THOR is Y-up and left-handed; cmar is Z-up: a point
//! (x, y, z) becomes (x, z, y), a rotation θ about +y becomes yaw −θ, an asset box
//! (x, y, z) becomes (x, z, y). Rooms come from floor polygons, walls from the (per-room,
//! so deduplicated) wall polygons, doors from their wall and hole polygon, furniture
//! boxes from the asset database, and `children` become `inside` / `on_top`.
//!
//! Which receptacles open is decided here (`ARTICULATED`): ProcTHOR itself only opens
//! fridges, microwaves, safes, boxes...; dressers, desks, side tables, TV stands and
//! kitchen counters have drawers or doors in real homes, so they become articulated
//! containers, and every second object ProcTHOR put on top of one goes inside it.
//! A malformed house is refused with its index and the JSON path of the fault.

use std::collections::BTreeMap;
use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};

use serde::Deserialize;

use crate::geom2::{point_in_polygon, segment_distance, wrap_angle, Rect2};
use crate::scene::{Articulation, Door, Object, ObjectKind, Placement, Room, Scene, Wall};

/// Receptacle types that become articulated containers, and how they open.
pub const ARTICULATED: &[(&str, Articulation)] = &[
    ("Fridge", Articulation::Revolute),
    ("CounterTop", Articulation::Revolute),
    ("Dresser", Articulation::Prismatic),
    ("Desk", Articulation::Prismatic),
    ("SideTable", Articulation::Prismatic),
    ("TVStand", Articulation::Prismatic),
    ("Microwave", Articulation::Revolute),
    ("Safe", Articulation::Revolute),
    ("LaundryHamper", Articulation::Revolute),
    ("WashingMachine", Articulation::Revolute),
    ("ClothesDryer", Articulation::Revolute),
];

/// Object types that are part of the building (wall decor, fittings), not furniture.
pub const SKIPPED: &[&str] = &[
    "Painting",
    "Window",
    "LightSwitch",
    "Doorframe",
    "Doorway",
    "Blinds",
    "ShowerCurtain",
    "ShowerHead",
    "Faucet",
    "TowelHolder",
    "HandTowelHolder",
    "ToiletPaperHanger",
];

/// Walls have no thickness in ProcTHOR; cmar's are solid slabs.
const WALL_THICKNESS: f64 = 0.1;
/// Clearance of an object moved inside a container from its walls (metres).
const INSIDE_MARGIN: f64 = 0.03;

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ImportError {
    #[error("{path}: {reason}")]
    Io { path: String, reason: String },
    #[error("asset database {path} not found: run `bash scripts/setup.sh` (or set CMAR_CACHE)")]
    MissingAssetDb { path: String },
    #[error("asset database {path}: {reason}")]
    AssetDb { path: String, reason: String },
    /// A fault in house `index` (0-based line of the file) at JSON path `path`.
    #[error("house {index}: {path}: {reason}")]
    House {
        index: usize,
        path: String,
        reason: String,
    },
    #[error("house {index}: the file has only {count} houses")]
    NoSuchHouse { index: usize, count: usize },
}

#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
pub struct V3 {
    pub x: f64,
    pub y: f64,
    pub z: f64,
}

#[derive(Debug, Clone, PartialEq, Deserialize)]
struct HRoom {
    id: String,
    #[serde(rename = "roomType")]
    room_type: String,
    #[serde(rename = "floorPolygon")]
    floor_polygon: Vec<V3>,
}

#[derive(Debug, Clone, PartialEq, Deserialize)]
struct HWall {
    id: String,
    polygon: Vec<V3>,
}

#[derive(Debug, Clone, PartialEq, Deserialize)]
struct HDoor {
    id: String,
    room0: String,
    room1: String,
    wall0: String,
    #[serde(rename = "holePolygon")]
    hole_polygon: Vec<V3>,
    /// Absent on door frames (an opening without a panel): not openable.
    #[serde(default)]
    openable: bool,
    #[serde(default)]
    openness: f64,
}

#[derive(Debug, Clone, PartialEq, Deserialize)]
struct HObject {
    id: String,
    #[serde(rename = "assetId")]
    asset_id: String,
    position: V3,
    rotation: V3,
    #[serde(default)]
    children: Vec<HObject>,
}

#[derive(Debug, Clone, PartialEq, Deserialize)]
struct House {
    rooms: Vec<HRoom>,
    #[serde(default)]
    doors: Vec<HDoor>,
    walls: Vec<HWall>,
    #[serde(default)]
    objects: Vec<HObject>,
}

/// One asset of the database: its type and box (ProcTHOR axes).
#[derive(Debug, Clone, PartialEq, Deserialize)]
pub struct Asset {
    #[serde(rename = "objectType")]
    pub object_type: String,
    #[serde(rename = "boundingBox")]
    pub bounding_box: V3,
    #[serde(rename = "primaryProperty", default)]
    pub primary_property: Option<String>,
}

/// ProcTHOR's asset database, by asset id.
#[derive(Debug, Clone, Default)]
pub struct AssetDb {
    assets: BTreeMap<String, Asset>,
}

#[derive(Deserialize)]
struct RawAsset {
    #[serde(rename = "assetId")]
    asset_id: String,
    #[serde(flatten)]
    asset: Asset,
}

impl AssetDb {
    /// Where setup puts the database: `$CMAR_CACHE/procthor/`, else `<repo>/.cache/procthor/`.
    pub fn default_path() -> PathBuf {
        let cache = std::env::var_os("CMAR_CACHE")
            .map(PathBuf::from)
            .unwrap_or_else(|| Path::new(env!("CARGO_MANIFEST_DIR")).join("../../.cache"));
        cache.join("procthor").join("asset-database.json")
    }

    pub fn load(path: &Path) -> Result<Self, ImportError> {
        let shown = path.display().to_string();
        if !path.exists() {
            return Err(ImportError::MissingAssetDb { path: shown });
        }
        let text = std::fs::read_to_string(path).map_err(|e| ImportError::Io {
            path: shown.clone(),
            reason: e.to_string(),
        })?;
        Self::from_json_str(&text).map_err(|reason| ImportError::AssetDb {
            path: shown,
            reason,
        })
    }

    /// The database's JSON: object type → list of assets.
    pub fn from_json_str(text: &str) -> Result<Self, String> {
        let mut de = serde_json::Deserializer::from_str(text);
        let raw: BTreeMap<String, Vec<RawAsset>> = serde_path_to_error::deserialize(&mut de)
            .map_err(|e| format!("{}: {}", e.path(), e.inner()))?;
        let assets = raw
            .into_values()
            .flatten()
            .map(|r| (r.asset_id, r.asset))
            .collect();
        Ok(Self { assets })
    }

    pub fn get(&self, asset_id: &str) -> Option<&Asset> {
        self.assets.get(asset_id)
    }

    pub fn len(&self) -> usize {
        self.assets.len()
    }

    pub fn is_empty(&self) -> bool {
        self.assets.is_empty()
    }
}

/// The lines (houses) of a `.jsonl.gz` (or plain `.jsonl`) file.
pub fn read_houses(path: &Path) -> Result<Vec<String>, ImportError> {
    let io = |e: std::io::Error| ImportError::Io {
        path: path.display().to_string(),
        reason: e.to_string(),
    };
    let file = std::fs::File::open(path).map_err(io)?;
    let reader: Box<dyn BufRead> = if path.extension().is_some_and(|e| e == "gz") {
        Box::new(BufReader::new(flate2::read::GzDecoder::new(file)))
    } else {
        Box::new(BufReader::new(file))
    };
    let mut out = Vec::new();
    for line in reader.lines() {
        let line = line.map_err(io)?;
        if !line.trim().is_empty() {
            out.push(line);
        }
    }
    Ok(out)
}

/// Imports house `index` of `houses` (the lines of a houses file).
pub fn import_index(houses: &[String], index: usize, db: &AssetDb) -> Result<Scene, ImportError> {
    let text = houses.get(index).ok_or(ImportError::NoSuchHouse {
        index,
        count: houses.len(),
    })?;
    import_house(text, index, db)
}

/// ProcTHOR room type → cmar room type: `LivingRoom` → `living_room`.
fn room_type(t: &str) -> String {
    crate::placement::category_of(t)
}

fn xy(v: &V3) -> [f64; 2] {
    [v.x, v.z]
}

/// Imports one house's JSON; `index` names it in errors.
pub fn import_house(text: &str, index: usize, db: &AssetDb) -> Result<Scene, ImportError> {
    let fault = |path: String, reason: String| ImportError::House {
        index,
        path,
        reason,
    };
    let mut de = serde_json::Deserializer::from_str(text);
    let house: House = serde_path_to_error::deserialize(&mut de)
        .map_err(|e| fault(e.path().to_string(), e.inner().to_string()))?;
    let rooms: Vec<Room> = house
        .rooms
        .iter()
        .map(|r| Room {
            id: r.id.clone(),
            room_type: room_type(&r.room_type),
            polygon: r.floor_polygon.iter().map(xy).collect(),
        })
        .collect();
    // Walls: one segment per wall polygon's floor edge, deduplicated (each room lists its
    // own face of a shared wall).
    let mut walls: Vec<Wall> = Vec::new();
    let mut wall_segments: BTreeMap<&str, ([f64; 2], [f64; 2])> = BTreeMap::new();
    for (k, w) in house.walls.iter().enumerate() {
        let path = format!("walls[{k}].polygon");
        let min_y = w.polygon.iter().map(|p| p.y).fold(f64::INFINITY, f64::min);
        let max_y = w
            .polygon
            .iter()
            .map(|p| p.y)
            .fold(f64::NEG_INFINITY, f64::max);
        let floor: Vec<[f64; 2]> = w
            .polygon
            .iter()
            .filter(|p| (p.y - min_y).abs() < 1e-6)
            .map(xy)
            .collect();
        // NaN heights fail too.
        if floor.len() < 2 || max_y.partial_cmp(&min_y) != Some(std::cmp::Ordering::Greater) {
            return Err(fault(path, "needs two floor points and a height".into()));
        }
        let (a, b) = (floor[0], floor[1]);
        if (a[0] - b[0]).hypot(a[1] - b[1]) < 1e-6 {
            return Err(fault(path, "has no length".into()));
        }
        wall_segments.insert(w.id.as_str(), (a, b));
        let same = |x: &Wall| {
            let close = |p: [f64; 2], q: [f64; 2]| (p[0] - q[0]).hypot(p[1] - q[1]) < 1e-3;
            (close(x.from, a) && close(x.to, b)) || (close(x.from, b) && close(x.to, a))
        };
        if !walls.iter().any(same) {
            walls.push(Wall {
                from: a,
                to: b,
                thickness: WALL_THICKNESS,
                height: max_y - min_y,
            });
        }
    }
    let room_ids: Vec<&str> = house.rooms.iter().map(|r| r.id.as_str()).collect();
    let mut doors = Vec::new();
    for (k, d) in house.doors.iter().enumerate() {
        // A door to the outside, or within one room, joins nothing cmar can use.
        if d.room0 == d.room1
            || !room_ids.contains(&d.room0.as_str())
            || !room_ids.contains(&d.room1.as_str())
        {
            continue;
        }
        let &(a, b) = wall_segments.get(d.wall0.as_str()).ok_or_else(|| {
            fault(
                format!("doors[{k}].wall0"),
                format!("no wall \"{}\"", d.wall0),
            )
        })?;
        if d.hole_polygon.len() < 2 {
            return Err(fault(
                format!("doors[{k}].holePolygon"),
                "needs two corners".into(),
            ));
        }
        let len = (b[0] - a[0]).hypot(b[1] - a[1]);
        let dir = [(b[0] - a[0]) / len, (b[1] - a[1]) / len];
        let s0 = d.hole_polygon[0].x.clamp(0.0, len);
        let s1 = d.hole_polygon[1].x.clamp(0.0, len);
        if (s1 - s0).abs() < 1e-3 {
            return Err(fault(
                format!("doors[{k}].holePolygon"),
                "has no width".into(),
            ));
        }
        let at = |s: f64| [a[0] + s * dir[0], a[1] + s * dir[1]];
        doors.push(Door {
            id: d.id.clone(),
            segment: [at(s0.min(s1)), at(s0.max(s1))],
            rooms: [d.room0.clone(), d.room1.clone()],
            openable: d.openable,
            open: !d.openable || d.openness > 0.0,
        });
    }
    let mut objects = Vec::new();
    let model = crate::placement::PlacementModel::procthor()
        .map_err(|e| fault("objects".into(), e.to_string()))?;
    let mut ids: BTreeMap<String, usize> = doors.iter().map(|d| (d.id.clone(), 0)).collect();
    for (k, o) in house.objects.iter().enumerate() {
        convert(
            o,
            &format!("objects[{k}]"),
            None,
            db,
            &model,
            &mut objects,
            &mut ids,
        )
        .map_err(|(path, reason)| fault(path, reason))?;
    }
    let mut scene = Scene {
        name: format!("procthor_dev_{index}"),
        rooms,
        walls,
        doors,
        objects,
    };
    face_containers(&mut scene);
    settle_children(&mut scene);
    scene.validate().map_err(|e| {
        fault(
            format!("(imported scene) {}", e.path().unwrap_or("")),
            e.to_string(),
        )
    })?;
    Ok(scene)
}

/// Converts `o` and its children, depth first; children of a movable go to the nearest
/// ancestor that can hold things.
fn convert(
    o: &HObject,
    path: &str,
    holder: Option<usize>,
    db: &AssetDb,
    model: &crate::placement::PlacementModel,
    out: &mut Vec<Object>,
    ids: &mut BTreeMap<String, usize>,
) -> Result<(), (String, String)> {
    let asset = db.get(&o.asset_id).ok_or_else(|| {
        (
            format!("{path}.assetId"),
            format!("unknown asset \"{}\"", o.asset_id),
        )
    })?;
    let p = o.position;
    if ![p.x, p.y, p.z, o.rotation.y].iter().all(|v| v.is_finite()) {
        return Err((format!("{path}.position"), "must be finite".into()));
    }
    let bb = asset.bounding_box;
    if !(bb.x > 0.0 && bb.y > 0.0 && bb.z > 0.0) {
        return Err((
            format!("{path}.assetId"),
            format!("asset \"{}\" has an empty box", o.asset_id),
        ));
    }
    let t = asset.object_type.as_str();
    let mut me = holder;
    if !SKIPPED.contains(&t) {
        let articulation = ARTICULATED
            .iter()
            .find(|(a, _)| *a == t)
            .map(|(_, a)| *a)
            .unwrap_or_default();
        let kind = if articulation != Articulation::None {
            ObjectKind::Container
        } else if model.movable_types().iter().any(|m| m == t) {
            ObjectKind::Movable
        } else {
            ObjectKind::Fixture
        };
        // ProcTHOR ids are unique per house, but nothing enforces it: keep ours unique.
        let n = ids.entry(o.id.clone()).or_insert(0);
        let id = if *n == 0 {
            o.id.clone()
        } else {
            format!("{}#{n}", o.id)
        };
        *n += 1;
        let parent = holder.map(|h| out[h].id.clone());
        out.push(Object {
            id,
            category: crate::placement::category_of(t),
            position: [p.x, p.z, p.y],
            yaw: wrap_angle(-o.rotation.y.to_radians()),
            size: [bb.x, bb.z, bb.y],
            kind,
            articulation,
            open: false,
            relation: parent.as_ref().map(|_| Placement::OnTop),
            parent,
        });
        if kind != ObjectKind::Movable {
            me = Some(out.len() - 1);
        }
    }
    for (k, c) in o.children.iter().enumerate() {
        convert(c, &format!("{path}.children[{k}]"), me, db, model, out, ids)?;
    }
    Ok(())
}

/// Turns every articulated container so that its front (local +x) faces the open room:
/// of its four sides, the one whose outside is farthest from any wall.
fn face_containers(scene: &mut Scene) {
    let walls: Vec<([f64; 2], [f64; 2])> = scene.walls.iter().map(|w| (w.from, w.to)).collect();
    for o in scene.objects.iter_mut().filter(|o| o.is_articulated()) {
        let fp = o.footprint();
        let probe = |l: [f64; 2]| {
            let q = fp.to_world(l);
            let inside = scene.rooms.iter().any(|r| point_in_polygon(q, &r.polygon));
            let d = walls
                .iter()
                .map(|(a, b)| segment_distance(q, *a, *b))
                .fold(f64::INFINITY, f64::min);
            if inside {
                d
            } else {
                -1.0
            }
        };
        let gap = 0.4;
        let sides = [
            (probe([fp.half[0] + gap, 0.0]), 0.0),
            (probe([0.0, fp.half[1] + gap]), std::f64::consts::FRAC_PI_2),
            (probe([-fp.half[0] - gap, 0.0]), std::f64::consts::PI),
            (
                probe([0.0, -fp.half[1] - gap]),
                -std::f64::consts::FRAC_PI_2,
            ),
        ];
        let best = sides
            .iter()
            .enumerate()
            .max_by(|a, b| a.1 .0.total_cmp(&b.1 .0).then(b.0.cmp(&a.0)))
            .map(|(_, s)| s.1)
            .unwrap_or(0.0);
        if best != 0.0 {
            o.yaw = wrap_angle(o.yaw + best);
            if (best.abs() - std::f64::consts::FRAC_PI_2).abs() < 1e-9 {
                o.size.swap(0, 1);
            }
        }
    }
}

/// Puts children where their relation says: on top → resting on the parent's top within
/// its footprint; every second object on an articulated container goes inside it.
fn settle_children(scene: &mut Scene) {
    let mut on_container: BTreeMap<usize, usize> = BTreeMap::new();
    for i in 0..scene.objects.len() {
        let Some(p) = scene.parent_of(i) else {
            continue;
        };
        let parent = scene.objects[p].clone();
        let o = &mut scene.objects[i];
        let fp: Rect2 = parent.footprint();
        let l = fp.to_local([o.position[0], o.position[1]]);
        let half = [
            0.5 * o.size[0].min(o.size[1]),
            0.5 * o.size[0].min(o.size[1]),
        ];
        let clamp = |v: f64, h: f64, lim: f64| {
            let m = (lim - h).max(0.0);
            v.clamp(-m, m)
        };
        let inside_already = parent.is_articulated() && o.position[2] < parent.top() - 0.02;
        let k = on_container.entry(p).or_insert(0);
        let into = parent.is_articulated()
            && o.kind == ObjectKind::Movable
            && (inside_already || {
                *k += 1;
                (*k).is_multiple_of(2)
            });
        if into {
            let m = INSIDE_MARGIN;
            let lxy = [
                clamp(l[0], half[0] + m, fp.half[0]),
                clamp(l[1], half[1] + m, fp.half[1]),
            ];
            let w = fp.to_world(lxy);
            let h = 0.5 * o.size[2];
            let lo = parent.bottom() + m + h;
            let hi = parent.top() - m - h;
            let z = if inside_already { o.position[2] } else { lo };
            o.position = [
                w[0],
                w[1],
                if hi > lo {
                    z.clamp(lo, hi)
                } else {
                    parent.position[2]
                },
            ];
            o.relation = Some(Placement::Inside);
        } else {
            let lxy = [
                clamp(l[0], half[0], fp.half[0]),
                clamp(l[1], half[1], fp.half[1]),
            ];
            let w = fp.to_world(lxy);
            o.position = [w[0], w[1], parent.top() + 0.5 * o.size[2]];
            o.relation = Some(Placement::OnTop);
        }
    }
}
