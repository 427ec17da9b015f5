//! The Functional 3D Scene Graph (paper §III-A), built from what the robot has observed:
//! objects classified into containers C and movables M by the Reasoner, support pairs I
//! from 3-D boxes (parry3d), rooms from mapping's door-based segmentation labelled by the
//! Reasoner, and per room the functional areas the Reasoner proposes, optimised by Eq. 2.
//! Layers: room → area → container → movable. Reasoner answers are cached by their
//! question, so rebuilding the graph every step costs a question only when its input
//! changed.

use std::collections::BTreeMap;
use std::sync::Arc;

use cmar_commonsense::{ContainerInfo, ObjectRole, Reasoner};
use cmar_msgs::{Aabb3, MapTopology, ObservedObject};
use parry3d::bounding_volume::Aabb;
use parry3d::math::Point;

use crate::area_opt::{self, AreaSet};
use crate::planner::PlanError;

/// Room types a room label is chosen from (question (e)).
pub const ROOM_LABELS: &[&str] = &[
    "kitchen",
    "living_room",
    "dining_room",
    "bedroom",
    "bathroom",
    "office",
    "hallway",
];

/// A movable counts as carried by a container when this share of its footprint lies over
/// the container's and it is inside the container's box or on top of it (within this
/// height, metres).
const SUPPORT_OVERLAP: f64 = 0.5;
const ON_TOP_TOLERANCE: f64 = 0.15;

/// Structure, not furniture: never a container or a movable.
pub fn is_structure(category: &str) -> bool {
    matches!(
        category.to_ascii_lowercase().as_str(),
        "door" | "wall" | "floor" | "window" | "doorway" | "doorframe"
    )
}

#[derive(Debug, Clone, PartialEq)]
pub struct GraphArea {
    /// Position in `SceneGraph::areas`.
    pub id: usize,
    pub room: Option<u32>,
    /// Function label (`None`: merged single-container areas, Eq. 2).
    pub function: Option<String>,
    pub reason: String,
    pub containers: Vec<u32>,
    /// Movables not carried by any container, joined to the nearest container's area.
    pub others: Vec<u32>,
    /// Open layouts: the room type of this area's part of its door-room (paper §IV,
    /// Table II: a door-room with more than `open_layout_containers` containers is
    /// subdivided by labelling its areas as rooms). `None` when the room was not split.
    pub sub_room: Option<String>,
}

#[derive(Debug, Clone, PartialEq)]
pub struct GraphRoom {
    /// Mapping's room id (`None`: objects whose room is not known yet).
    pub id: Option<u32>,
    pub label: String,
    pub areas: Vec<usize>,
}

#[derive(Debug, Clone, Default, PartialEq)]
pub struct SceneGraph {
    pub rooms: Vec<GraphRoom>,
    pub areas: Vec<GraphArea>,
    /// Container → the movables it carries.
    pub carried: BTreeMap<u32, Vec<u32>>,
    /// Movable → its supporting container.
    pub support: BTreeMap<u32, u32>,
    /// Container → area id.
    pub area_of: BTreeMap<u32, usize>,
    /// Object → mapping room.
    pub room_of: BTreeMap<u32, u32>,
}

impl SceneGraph {
    pub fn containers(&self) -> impl Iterator<Item = u32> + '_ {
        self.area_of.keys().copied()
    }

    pub fn room_label(&self, room: Option<u32>) -> Option<&str> {
        self.rooms
            .iter()
            .find(|r| r.id == room)
            .map(|r| r.label.as_str())
    }

    /// The room label an area is in: its open-layout part's, else its door-room's.
    pub fn area_room_label(&self, area: usize) -> Option<&str> {
        let a = self.areas.get(area)?;
        a.sub_room.as_deref().or_else(|| self.room_label(a.room))
    }
}

fn to_parry(b: &Aabb3) -> Aabb {
    let p = |v: [f64; 3]| Point::new(v[0] as f32, v[1] as f32, v[2] as f32);
    Aabb::new(p(b.min), p(b.max))
}

/// Whether `container` supports `movable`: enough footprint overlap, and the movable
/// inside the container's box or resting on its top.
pub fn supports(container: &Aabb3, movable: &Aabb3) -> bool {
    if container.is_empty() || movable.is_empty() {
        return false;
    }
    let mut grown = *container;
    grown.max[2] += ON_TOP_TOLERANCE;
    let (c, m) = (to_parry(&grown), to_parry(movable));
    let Some(i) = c.intersection(&m) else {
        return false;
    };
    let area = |b: &Aabb| {
        f64::from((b.maxs.x - b.mins.x).max(0.0)) * f64::from((b.maxs.y - b.mins.y).max(0.0))
    };
    let own = area(&m);
    // The movable's bottom must lie within the (grown) container's height range.
    let bottom = movable.min[2];
    own > 0.0
        && area(&i) >= SUPPORT_OVERLAP * own
        && bottom >= container.min[2] - 0.05
        && bottom <= grown.max[2]
}

pub fn centre_xy(b: &Aabb3) -> [f64; 2] {
    [0.5 * (b.min[0] + b.max[0]), 0.5 * (b.min[1] + b.max[1])]
}

fn dist(a: [f64; 2], b: [f64; 2]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt()
}

/// Builds scene graphs with the Reasoner, caching its answers per question.
pub struct GraphBuilder {
    reasoner: Arc<dyn Reasoner>,
    /// Eq. 2 on (CMAR) or off (the "w/o area optimisation" ablation).
    pub optimise: bool,
    pub sigma: f64,
    roles: BTreeMap<String, ObjectRole>,
    labels: BTreeMap<Vec<String>, String>,
    partitions: BTreeMap<String, Vec<AreaSet>>,
    /// Functional areas (off: one area per room, the room-level graph of MoMa-LLM).
    with_areas: bool,
    /// Door-rooms with more containers than this are subdivided (0: never).
    open_layout_containers: usize,
    /// Reasoner questions asked (cache misses).
    pub calls: u32,
}

impl GraphBuilder {
    pub fn new(reasoner: Arc<dyn Reasoner>, optimise: bool, sigma: f64) -> Self {
        Self {
            reasoner,
            optimise,
            sigma,
            roles: BTreeMap::new(),
            labels: BTreeMap::new(),
            partitions: BTreeMap::new(),
            with_areas: true,
            open_layout_containers: 0,
            calls: 0,
        }
    }

    /// Subdivides door-rooms with more than `n` containers into labelled parts.
    pub fn open_layouts(self, n: usize) -> Self {
        Self {
            open_layout_containers: n,
            ..self
        }
    }

    /// A room-level graph: every room's containers in one area, no Reasoner partition.
    pub fn rooms_only(self) -> Self {
        Self {
            with_areas: false,
            ..self
        }
    }

    pub fn reasoner(&self) -> &Arc<dyn Reasoner> {
        &self.reasoner
    }

    fn err(e: impl std::fmt::Display) -> PlanError {
        PlanError::Failed(format!("reasoner: {e}"))
    }

    /// (a) with a cache: the role of every category.
    pub fn roles(
        &mut self,
        categories: &[String],
    ) -> Result<BTreeMap<String, ObjectRole>, PlanError> {
        let missing: Vec<String> = categories
            .iter()
            .filter(|c| !self.roles.contains_key(*c))
            .cloned()
            .collect();
        if !missing.is_empty() {
            self.calls += 1;
            for c in self.reasoner.classify(&missing).map_err(Self::err)? {
                self.roles.insert(c.name, c.role);
            }
            // A name the backend skipped is a movable: never visited as a container.
            for m in missing {
                self.roles.entry(m).or_insert(ObjectRole::Movable);
            }
        }
        Ok(categories
            .iter()
            .map(|c| (c.clone(), self.roles[c]))
            .collect())
    }

    fn room_label(&mut self, mut objects: Vec<String>) -> Result<String, PlanError> {
        objects.sort();
        objects.dedup();
        if let Some(l) = self.labels.get(&objects) {
            return Ok(l.clone());
        }
        let label = if objects.is_empty() {
            "room".to_string()
        } else {
            self.calls += 1;
            let labels: Vec<String> = ROOM_LABELS.iter().map(|s| s.to_string()).collect();
            self.reasoner
                .label_room(&objects, &labels)
                .map_err(Self::err)?
                .label
        };
        self.labels.insert(objects, label.clone());
        Ok(label)
    }

    /// (b) + Eq. 2 for one room's containers (`infos` sorted by id).
    fn partition(
        &mut self,
        room: &str,
        infos: &[ContainerInfo],
    ) -> Result<Vec<AreaSet>, PlanError> {
        if !self.with_areas {
            return Ok(vec![AreaSet {
                index: 0,
                function: None,
                members: (0..infos.len()).collect(),
            }]);
        }
        let key = format!(
            "{room}|{}|{}",
            self.optimise,
            serde_json::to_string(infos).unwrap_or_default()
        );
        if let Some(p) = self.partitions.get(&key) {
            return Ok(p.clone());
        }
        self.calls += 1;
        let proposals = self
            .reasoner
            .partition_areas(room, infos)
            .map_err(Self::err)?;
        let index_of: BTreeMap<&str, usize> = infos
            .iter()
            .enumerate()
            .map(|(i, c)| (c.id.as_str(), i))
            .collect();
        let mut placed = vec![false; infos.len()];
        let mut sets = Vec::new();
        for p in &proposals {
            let members: Vec<usize> = p
                .containers
                .iter()
                .filter_map(|id| index_of.get(id.as_str()).copied())
                .filter(|&i| !std::mem::replace(&mut placed[i], true))
                .collect();
            if !members.is_empty() {
                sets.push(AreaSet {
                    index: sets.len(),
                    function: Some(p.function.label().to_string()),
                    members,
                });
            }
        }
        // Containers the answer left out: single-container areas of their own.
        for (i, done) in placed.iter().enumerate() {
            if !done {
                sets.push(AreaSet {
                    index: sets.len(),
                    function: None,
                    members: vec![i],
                });
            }
        }
        let positions: Vec<[f64; 2]> = infos.iter().map(|c| c.position).collect();
        let out = if self.optimise {
            area_opt::optimise(&positions, &sets, self.sigma)
        } else {
            sets
        };
        self.partitions.insert(key, out.clone());
        Ok(out)
    }

    /// The scene graph of `objects` over `topology`.
    pub fn build(
        &mut self,
        objects: &BTreeMap<u32, ObservedObject>,
        topology: &MapTopology,
    ) -> Result<SceneGraph, PlanError> {
        let mut categories: Vec<String> = objects
            .values()
            .filter(|o| !is_structure(&o.category) && !o.bbox.is_empty())
            .map(|o| o.category.clone())
            .collect();
        categories.sort();
        categories.dedup();
        let roles = self.roles(&categories)?;
        let role = |o: &ObservedObject| {
            if is_structure(&o.category) || o.bbox.is_empty() {
                None
            } else {
                roles.get(&o.category).copied()
            }
        };
        let containers: Vec<&ObservedObject> = objects
            .values()
            .filter(|o| role(o) == Some(ObjectRole::Container))
            .collect();
        let movables: Vec<&ObservedObject> = objects
            .values()
            .filter(|o| role(o) == Some(ObjectRole::Movable))
            .collect();

        let mut g = SceneGraph::default();
        // Support pairs I: the best-overlapping container of each movable.
        for m in &movables {
            let best = containers
                .iter()
                .filter(|c| supports(&c.bbox, &m.bbox))
                .min_by(|a, b| {
                    dist(centre_xy(&a.bbox), centre_xy(&m.bbox))
                        .total_cmp(&dist(centre_xy(&b.bbox), centre_xy(&m.bbox)))
                        .then(a.instance.cmp(&b.instance))
                });
            if let Some(c) = best {
                g.support.insert(m.instance, c.instance);
                g.carried.entry(c.instance).or_default().push(m.instance);
            }
        }
        // Rooms from mapping: each object's graph node's room.
        let node_room: BTreeMap<u32, u32> = topology
            .nodes
            .iter()
            .filter_map(|n| n.room.map(|r| (n.id, r)))
            .collect();
        for &(instance, node) in &topology.object_nodes {
            if let Some(&r) = node_room.get(&node) {
                g.room_of.insert(instance, r);
            }
        }
        let mut by_room: BTreeMap<Option<u32>, Vec<&ObservedObject>> = BTreeMap::new();
        for c in &containers {
            by_room
                .entry(g.room_of.get(&c.instance).copied())
                .or_default()
                .push(c);
        }
        for (room, members) in by_room {
            let in_room: Vec<String> = objects
                .values()
                .filter(|o| room.is_some() && g.room_of.get(&o.instance).copied() == room)
                .filter(|o| role(o).is_some())
                .map(|o| o.category.clone())
                .collect();
            let label = if room.is_some() {
                self.room_label(in_room)?
            } else {
                "unknown room".to_string()
            };
            let infos: Vec<ContainerInfo> = members
                .iter()
                .map(|c| ContainerInfo {
                    id: c.instance.to_string(),
                    name: c.category.clone(),
                    position: centre_xy(&c.bbox),
                    carried: g
                        .carried
                        .get(&c.instance)
                        .map(|ms| ms.iter().map(|m| objects[m].category.clone()).collect())
                        .unwrap_or_default(),
                })
                .collect();
            let sets = self.partition(&label, &infos)?;
            let mut area_ids = Vec::new();
            for set in sets {
                let id = g.areas.len();
                let containers: Vec<u32> =
                    set.members.iter().map(|&i| members[i].instance).collect();
                for &c in &containers {
                    g.area_of.insert(c, id);
                }
                g.areas.push(GraphArea {
                    id,
                    room,
                    reason: match &set.function {
                        Some(f) => format!("containers serving {f} in the {label}"),
                        None => format!("nearby single containers of the {label}"),
                    },
                    function: set.function,
                    containers,
                    others: Vec::new(),
                    sub_room: None,
                });
                area_ids.push(id);
            }
            let open_layout = self.open_layout_containers > 0
                && room.is_some()
                && self.with_areas
                && members.len() > self.open_layout_containers;
            if open_layout {
                // Question (e) over each area's containers and what they carry: the
                // area layer's grouping, asked as "which room is this part?".
                for &id in &area_ids {
                    let mut names = Vec::new();
                    for c in &g.areas[id].containers {
                        names.push(objects[c].category.clone());
                        for m in g.carried.get(c).into_iter().flatten() {
                            names.push(objects[m].category.clone());
                        }
                    }
                    g.areas[id].sub_room = Some(self.room_label(names)?);
                }
            }
            g.rooms.push(GraphRoom {
                id: room,
                label,
                areas: area_ids,
            });
        }
        // Movables on no container join the area of their nearest container (the set S).
        for m in &movables {
            if g.support.contains_key(&m.instance) {
                continue;
            }
            let nearest = containers.iter().min_by(|a, b| {
                dist(centre_xy(&a.bbox), centre_xy(&m.bbox))
                    .total_cmp(&dist(centre_xy(&b.bbox), centre_xy(&m.bbox)))
                    .then(a.instance.cmp(&b.instance))
            });
            if let Some(c) = nearest {
                let a = g.area_of[&c.instance];
                g.areas[a].others.push(m.instance);
            }
        }
        Ok(g)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn b(min: [f64; 3], max: [f64; 3]) -> Aabb3 {
        Aabb3 { min, max }
    }

    #[test]
    fn support_is_inside_or_on_top_with_footprint_overlap() {
        let cabinet = b([0.0, 0.0, 0.0], [1.0, 0.6, 0.9]);
        // Inside, on a shelf.
        assert!(supports(&cabinet, &b([0.2, 0.1, 0.3], [0.4, 0.3, 0.5])));
        // On top.
        assert!(supports(&cabinet, &b([0.2, 0.1, 0.9], [0.4, 0.3, 1.1])));
        // Floating well above it.
        assert!(!supports(&cabinet, &b([0.2, 0.1, 1.3], [0.4, 0.3, 1.5])));
        // Beside it on the floor.
        assert!(!supports(&cabinet, &b([1.1, 0.1, 0.0], [1.3, 0.3, 0.2])));
        // Mostly hanging off the edge.
        assert!(!supports(&cabinet, &b([0.9, 0.1, 0.9], [1.5, 0.3, 1.0])));
    }

    #[test]
    fn only_door_rooms_with_more_containers_than_the_limit_are_subdivided() {
        use crate::cmar::tests::StubReasoner;
        use cmar_msgs::{GraphNode, MapTopology};
        // Room 0 holds `n` cabinets; every cabinet's node is in room 0.
        let build = |n: u32| {
            let objects: BTreeMap<u32, ObservedObject> = (1..=n)
                .map(|i| {
                    let x = i as f64;
                    let o = ObservedObject {
                        instance: i,
                        category: "cabinet".into(),
                        bbox: b([x, 0.0, 0.0], [x + 0.5, 0.5, 0.9]),
                        openable: true,
                        open: false,
                        pixels: 0,
                        seen: true,
                    };
                    (i, o)
                })
                .collect();
            let topology = MapTopology {
                nodes: vec![GraphNode {
                    id: 0,
                    position: [0.0, 0.0],
                    room: Some(0),
                }],
                object_nodes: (1..=n).map(|i| (i, 0)).collect(),
                ..MapTopology::default()
            };
            let stub = StubReasoner {
                containers: vec!["cabinet"],
                p: Vec::new(),
            };
            GraphBuilder::new(Arc::new(stub), true, 5.0)
                .open_layouts(5)
                .build(&objects, &topology)
                .unwrap()
        };
        let five = build(5);
        assert!(five.areas.iter().all(|a| a.sub_room.is_none()));
        assert_eq!(five.area_room_label(0), Some("kitchen"));
        let six = build(6);
        assert!(!six.areas.is_empty());
        // The stub labels every question (e) with the first label, "kitchen".
        assert!(six
            .areas
            .iter()
            .all(|a| a.sub_room.as_deref() == Some("kitchen")));
    }
}
