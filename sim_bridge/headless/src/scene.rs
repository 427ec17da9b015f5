//! The scene spec (JSON, Z-up, metres): rooms, walls, doors and objects, its reader and
//! writer, and the semantic validation that refuses a bad file with the JSON path of the
//! fault. A scene is static description only; what is open *now* lives in `world`.
//!
//! Local axis convention: an object's box is centred on `position`, rotated by `yaw`
//! about +z; an articulated container's front (the face that opens) is its local +x.

use std::collections::BTreeMap;
use std::path::Path;

use cmar_msgs::Aabb3;
use serde::{Deserialize, Serialize};

use crate::geom2::{point_in_polygon, polygon_area, segment_distance, Rect2};

/// A spec file that does not parse or does not make sense. Display is `path: reason`.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SpecError {
    /// The JSON path of the fault (`objects[12].size`) and what is wrong with it.
    #[error("{path}: {reason}")]
    Invalid { path: String, reason: String },
    #[error("{file}: {reason}")]
    Io { file: String, reason: String },
    #[error("{file}: {inner}")]
    InFile { file: String, inner: Box<SpecError> },
}

impl SpecError {
    pub fn invalid(path: impl Into<String>, reason: impl Into<String>) -> Self {
        SpecError::Invalid {
            path: path.into(),
            reason: reason.into(),
        }
    }

    /// The JSON path of the fault, when the fault is in the content.
    pub fn path(&self) -> Option<&str> {
        match self {
            SpecError::Invalid { path, .. } => Some(path),
            SpecError::Io { .. } => None,
            SpecError::InFile { inner, .. } => inner.path(),
        }
    }

    /// The same error one level down in a larger document (`scene.` + path).
    pub fn under(self, prefix: &str) -> Self {
        match self {
            SpecError::Invalid { path, reason } => SpecError::Invalid {
                path: format!("{prefix}.{path}"),
                reason,
            },
            other => other,
        }
    }
}

/// Parses JSON into `T`, reporting a type error with the JSON path where it happened.
pub(crate) fn parse_json<T: serde::de::DeserializeOwned>(text: &str) -> Result<T, SpecError> {
    let mut de = serde_json::Deserializer::from_str(text);
    let value = serde_path_to_error::deserialize(&mut de).map_err(|e| {
        let path = e.path().to_string();
        SpecError::invalid(path, e.into_inner().to_string())
    })?;
    de.end()
        .map_err(|e| SpecError::invalid(".", e.to_string()))?;
    Ok(value)
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Room {
    pub id: String,
    #[serde(rename = "type")]
    pub room_type: String,
    pub polygon: Vec<[f64; 2]>,
}

/// An explicit wall segment; open layouts simply have none between their rooms.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Wall {
    pub from: [f64; 2],
    pub to: [f64; 2],
    pub thickness: f64,
    pub height: f64,
}

/// A door lies on a wall: the sim cuts its opening out of that wall.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Door {
    pub id: String,
    pub segment: [[f64; 2]; 2],
    pub rooms: [String; 2],
    pub openable: bool,
    pub open: bool,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ObjectKind {
    /// Furniture that holds things (drawers, fridges, cabinets, ...).
    Container,
    /// A small object that can be anywhere: what the robot searches for.
    Movable,
    /// Static furniture and receptacles (tables, counters, beds, ...).
    Fixture,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Articulation {
    Revolute,
    Prismatic,
    #[default]
    None,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Placement {
    Inside,
    OnTop,
}

impl Placement {
    pub fn to_msg(self) -> cmar_msgs::Relation {
        match self {
            Placement::Inside => cmar_msgs::Relation::Inside,
            Placement::OnTop => cmar_msgs::Relation::OnTop,
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Object {
    pub id: String,
    pub category: String,
    /// Centre of the object's box.
    pub position: [f64; 3],
    #[serde(default)]
    pub yaw: f64,
    pub size: [f64; 3],
    pub kind: ObjectKind,
    #[serde(default)]
    pub articulation: Articulation,
    #[serde(default)]
    pub open: bool,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub parent: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub relation: Option<Placement>,
}

impl Object {
    pub fn is_articulated(&self) -> bool {
        self.articulation != Articulation::None
    }

    /// The box's footprint on the floor.
    pub fn footprint(&self) -> Rect2 {
        Rect2::new(
            [self.position[0], self.position[1]],
            [0.5 * self.size[0], 0.5 * self.size[1]],
            self.yaw,
        )
    }

    pub fn bottom(&self) -> f64 {
        self.position[2] - 0.5 * self.size[2]
    }

    pub fn top(&self) -> f64 {
        self.position[2] + 0.5 * self.size[2]
    }

    /// World axis-aligned box around the (possibly rotated) object box.
    pub fn aabb(&self) -> Aabb3 {
        let (lo, hi) = self.footprint().bounds();
        Aabb3 {
            min: [lo[0], lo[1], self.bottom()],
            max: [hi[0], hi[1], self.top()],
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scene {
    pub name: String,
    pub rooms: Vec<Room>,
    #[serde(default)]
    pub walls: Vec<Wall>,
    #[serde(default)]
    pub doors: Vec<Door>,
    #[serde(default)]
    pub objects: Vec<Object>,
}

/// How far a door's segment may lie from its wall's centre line (metres).
const DOOR_ON_WALL_TOLERANCE: f64 = 0.05;
/// Tolerance of the placement checks of `inside` / `on_top` children (metres).
const PLACEMENT_TOLERANCE: f64 = 0.05;

impl Scene {
    /// Parses and validates a scene.
    pub fn from_json_str(text: &str) -> Result<Self, SpecError> {
        let scene: Scene = parse_json(text)?;
        scene.validate()?;
        Ok(scene)
    }

    pub fn load(path: &Path) -> Result<Self, SpecError> {
        let file = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|e| SpecError::Io {
            file: file.clone(),
            reason: e.to_string(),
        })?;
        Self::from_json_str(&text).map_err(|e| SpecError::InFile {
            file,
            inner: Box::new(e),
        })
    }

    /// Pretty JSON that `from_json_str` reads back to an equal scene.
    pub fn to_json(&self) -> String {
        // Plain data with string keys: serialising it cannot fail.
        serde_json::to_string_pretty(self).unwrap_or_default()
    }

    pub fn object_index(&self, id: &str) -> Option<usize> {
        self.objects.iter().position(|o| o.id == id)
    }

    /// Index of the room whose polygon contains `p` (the first, if polygons overlap).
    /// Whether some object of the scene is of `category`.
    pub fn has_category(&self, category: &str) -> bool {
        self.objects.iter().any(|o| o.category == category)
    }

    pub fn room_at(&self, p: [f64; 2]) -> Option<usize> {
        self.rooms
            .iter()
            .position(|r| point_in_polygon(p, &r.polygon))
    }

    /// Axis-aligned bounds of rooms and walls: `(min, max)`.
    pub fn bounds(&self) -> ([f64; 2], [f64; 2]) {
        let mut lo = [f64::MAX; 2];
        let mut hi = [f64::MIN; 2];
        let mut grow = |p: [f64; 2], pad: f64| {
            for i in 0..2 {
                lo[i] = lo[i].min(p[i] - pad);
                hi[i] = hi[i].max(p[i] + pad);
            }
        };
        for r in &self.rooms {
            for p in &r.polygon {
                grow(*p, 0.0);
            }
        }
        for w in &self.walls {
            grow(w.from, 0.5 * w.thickness);
            grow(w.to, 0.5 * w.thickness);
        }
        (lo, hi)
    }

    /// The wall a door lies on, if any.
    pub fn host_wall(&self, door: &Door) -> Option<usize> {
        self.walls.iter().position(|w| {
            let tol = 0.5 * w.thickness + DOOR_ON_WALL_TOLERANCE;
            door.segment
                .iter()
                .all(|p| segment_distance(*p, w.from, w.to) <= tol)
        })
    }

    /// The object an object stands on or in, following `parent`.
    pub fn parent_of(&self, i: usize) -> Option<usize> {
        self.objects[i]
            .parent
            .as_deref()
            .and_then(|p| self.object_index(p))
    }

    /// Semantic checks serde cannot express; the error names the JSON path of the fault.
    pub fn validate(&self) -> Result<(), SpecError> {
        if self.name.trim().is_empty() {
            return Err(bad("name", "must not be empty"));
        }
        if self.rooms.is_empty() {
            return Err(bad("rooms", "must hold at least one room"));
        }
        let mut room_ids: BTreeMap<&str, usize> = BTreeMap::new();
        for (i, r) in self.rooms.iter().enumerate() {
            let path = format!("rooms[{i}]");
            if r.id.trim().is_empty() {
                return Err(bad(format!("{path}.id"), "must not be empty"));
            }
            if let Some(j) = room_ids.insert(&r.id, i) {
                return Err(bad(
                    format!("{path}.id"),
                    format!("duplicate id \"{}\" (also rooms[{j}])", r.id),
                ));
            }
            if r.room_type.trim().is_empty() {
                return Err(bad(format!("{path}.type"), "must not be empty"));
            }
            if r.polygon.len() < 3 {
                return Err(bad(
                    format!("{path}.polygon"),
                    format!("must have at least 3 points, got {}", r.polygon.len()),
                ));
            }
            if let Some(k) = r.polygon.iter().position(|p| !finite(p)) {
                return Err(bad(format!("{path}.polygon[{k}]"), "must be finite"));
            }
            if polygon_area(&r.polygon).abs() < 1e-6 {
                return Err(bad(format!("{path}.polygon"), "has no area"));
            }
        }
        for (i, w) in self.walls.iter().enumerate() {
            let path = format!("walls[{i}]");
            if !finite(&w.from) {
                return Err(bad(format!("{path}.from"), "must be finite"));
            }
            if !finite(&w.to) {
                return Err(bad(format!("{path}.to"), "must be finite"));
            }
            if dist2(w.from, w.to) < 1e-6 {
                return Err(bad(format!("{path}.to"), "must differ from `from`"));
            }
            if !positive(w.thickness) {
                return Err(bad(
                    format!("{path}.thickness"),
                    "must be a positive number",
                ));
            }
            if !positive(w.height) {
                return Err(bad(format!("{path}.height"), "must be a positive number"));
            }
        }
        // Doors and objects share one id space: both are instances the robot can open.
        let mut ids: BTreeMap<&str, String> = BTreeMap::new();
        for (i, d) in self.doors.iter().enumerate() {
            let path = format!("doors[{i}]");
            check_id(&mut ids, &d.id, &path)?;
            if d.segment.iter().any(|p| !finite(p)) {
                return Err(bad(format!("{path}.segment"), "must be finite"));
            }
            if dist2(d.segment[0], d.segment[1]) < 1e-6 {
                return Err(bad(format!("{path}.segment"), "has no length"));
            }
            for (k, room) in d.rooms.iter().enumerate() {
                if !room_ids.contains_key(room.as_str()) {
                    return Err(bad(
                        format!("{path}.rooms[{k}]"),
                        format!("unknown room \"{room}\""),
                    ));
                }
            }
            if d.rooms[0] == d.rooms[1] {
                return Err(bad(
                    format!("{path}.rooms"),
                    "must name two different rooms",
                ));
            }
            if !d.openable && !d.open {
                return Err(bad(
                    format!("{path}.open"),
                    "a door that is not openable must be open (else it is a wall)",
                ));
            }
            if self.host_wall(d).is_none() {
                return Err(bad(format!("{path}.segment"), "lies on no wall"));
            }
        }
        for (i, o) in self.objects.iter().enumerate() {
            self.validate_object(i, o, &mut ids)?;
        }
        for i in 0..self.objects.len() {
            // Each step goes to a parent; more steps than objects means a cycle.
            let mut at = i;
            for _ in 0..=self.objects.len() {
                match self.parent_of(at) {
                    Some(p) => at = p,
                    None => break,
                }
                if at == i {
                    return Err(bad(format!("objects[{i}].parent"), "parents form a cycle"));
                }
            }
        }
        Ok(())
    }

    fn validate_object<'a>(
        &'a self,
        i: usize,
        o: &'a Object,
        ids: &mut BTreeMap<&'a str, String>,
    ) -> Result<(), SpecError> {
        let path = format!("objects[{i}]");
        check_id(ids, &o.id, &path)?;
        if o.category.trim().is_empty() {
            return Err(bad(format!("{path}.category"), "must not be empty"));
        }
        if !o.position.iter().all(|v| v.is_finite()) {
            return Err(bad(format!("{path}.position"), "must be 3 finite numbers"));
        }
        if !o.yaw.is_finite() {
            return Err(bad(format!("{path}.yaw"), "must be finite"));
        }
        if !o.size.iter().all(|v| positive(*v)) {
            return Err(bad(format!("{path}.size"), "must be 3 positive numbers"));
        }
        if o.is_articulated() && o.kind != ObjectKind::Container {
            return Err(bad(
                format!("{path}.articulation"),
                "only containers are articulated",
            ));
        }
        if o.open && !o.is_articulated() {
            return Err(bad(
                format!("{path}.open"),
                "only an articulated container can be open",
            ));
        }
        match (&o.parent, o.relation) {
            (None, None) => Ok(()),
            (Some(_), None) => Err(bad(
                format!("{path}.relation"),
                "an object with a parent needs a relation (inside or on_top)",
            )),
            (None, Some(_)) => Err(bad(
                format!("{path}.parent"),
                "an object with a relation needs a parent",
            )),
            (Some(pid), Some(rel)) => {
                let Some(pi) = self.object_index(pid) else {
                    return Err(bad(
                        format!("{path}.parent"),
                        format!("no object with id \"{pid}\""),
                    ));
                };
                if pi == i {
                    return Err(bad(
                        format!("{path}.parent"),
                        "an object cannot hold itself",
                    ));
                }
                let parent = &self.objects[pi];
                if parent.kind == ObjectKind::Movable {
                    return Err(bad(
                        format!("{path}.parent"),
                        format!("\"{pid}\" is a movable and cannot hold objects"),
                    ));
                }
                check_placement(o, parent, rel, &path)
            }
        }
    }
}

/// `inside` needs an articulated container, and a child must sit where its relation says.
fn check_placement(
    o: &Object,
    parent: &Object,
    rel: Placement,
    path: &str,
) -> Result<(), SpecError> {
    let tol = PLACEMENT_TOLERANCE;
    let local = parent.footprint().to_local([o.position[0], o.position[1]]);
    let in_footprint = local[0].abs() <= 0.5 * parent.size[0] + tol
        && local[1].abs() <= 0.5 * parent.size[1] + tol;
    match rel {
        Placement::Inside => {
            if parent.kind != ObjectKind::Container || !parent.is_articulated() {
                return Err(bad(
                    format!("{path}.relation"),
                    format!(
                        "inside \"{}\", which is not an articulated container",
                        parent.id
                    ),
                ));
            }
            let z_ok =
                o.position[2] >= parent.bottom() - tol && o.position[2] <= parent.top() + tol;
            if !(in_footprint && z_ok) {
                return Err(bad(
                    format!("{path}.position"),
                    format!("is not inside the box of \"{}\"", parent.id),
                ));
            }
        }
        Placement::OnTop => {
            if !in_footprint || (o.bottom() - parent.top()).abs() > tol {
                return Err(bad(
                    format!("{path}.position"),
                    format!(
                        "does not rest on top of \"{}\" (its bottom must be at z = {:.3})",
                        parent.id,
                        parent.top()
                    ),
                ));
            }
        }
    }
    Ok(())
}

fn check_id<'a>(
    ids: &mut BTreeMap<&'a str, String>,
    id: &'a str,
    path: &str,
) -> Result<(), SpecError> {
    if id.trim().is_empty() {
        return Err(SpecError::invalid(
            format!("{path}.id"),
            "must not be empty",
        ));
    }
    if let Some(first) = ids.insert(id, path.to_string()) {
        return Err(SpecError::invalid(
            format!("{path}.id"),
            format!("duplicate id \"{id}\" (also {first})"),
        ));
    }
    Ok(())
}

fn bad(path: impl Into<String>, reason: impl Into<String>) -> SpecError {
    SpecError::invalid(path, reason)
}

fn finite(p: &[f64; 2]) -> bool {
    p[0].is_finite() && p[1].is_finite()
}

fn positive(v: f64) -> bool {
    v.is_finite() && v > 0.0
}

fn dist2(a: [f64; 2], b: [f64; 2]) -> f64 {
    (a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)
}
