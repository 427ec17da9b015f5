//! The prior of an NTS / TR episode: the robot's memory of the house *before* the change,
//! as a file block (`Prior`) and as the ordinary sensor messages that deliver it. The
//! bridge rebuilds the world as it was (the changed objects back where they were, a new
//! object absent), renders camera frames of it from the tour poses (all containers
//! closed, so only the non-interactive parts show), and shows the contents of the
//! containers the robot already knows (level 1 / 2 / 3: none / half / all) as container
//! views. Nothing else reaches the robot; the prior is never ground truth.

use std::collections::BTreeSet;

use cmar_msgs::{CameraFrame, ContainerView, Pose2, ViewedObject};
use cmar_node::params::{CameraParams, FetchParams, SimParams};
use serde::{Deserialize, Serialize};

use crate::camera::{seen_instances, Camera, Geometry};
use crate::episode::NavGrid;
use crate::geom2::point_in_polygon;
use crate::scene::{Placement, Scene, SpecError};
use crate::structure::Entity;
use crate::world::World;

/// Yaws per tour viewpoint: a full turn at the camera's field of view.
pub const TOUR_YAWS: usize = 8;
/// Rooms at least this large (m²) get a second tour viewpoint.
const LARGE_ROOM: f64 = 18.0;

/// Where an object was before the change.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Placed {
    pub position: [f64; 3],
    pub yaw: f64,
    pub parent: Option<String>,
    pub relation: Option<Placement>,
}

/// One changed object: its placement before the change, `None` if it was not there.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Before {
    pub id: String,
    pub placed: Option<Placed>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Prior {
    /// Objects the change touched, as they were.
    pub before: Vec<Before>,
    /// Robot poses of the earlier visit; a camera frame is rendered from each.
    pub tour: Vec<Pose2>,
    /// Containers whose contents the robot remembers (scene ids).
    pub known_containers: Vec<String>,
}

impl Prior {
    /// The scene before the change and the indices of objects absent then. Faults name
    /// their path under `prior`.
    pub fn scene_before(&self, scene: &Scene) -> Result<(Scene, Vec<usize>), SpecError> {
        let mut before = scene.clone();
        let mut absent = Vec::new();
        for (k, b) in self.before.iter().enumerate() {
            let path = format!("prior.before[{k}]");
            let i = scene.object_index(&b.id).ok_or_else(|| {
                SpecError::invalid(format!("{path}.id"), format!("no object \"{}\"", b.id))
            })?;
            match &b.placed {
                None => absent.push(i),
                Some(p) => {
                    let o = &mut before.objects[i];
                    o.position = p.position;
                    o.yaw = p.yaw;
                    o.parent = p.parent.clone();
                    o.relation = p.relation;
                }
            }
        }
        // Absent objects stay in the list (instance ids must not shift) but hold nothing.
        before.validate().map_err(|e| e.under("prior.before"))?;
        for (k, id) in self.known_containers.iter().enumerate() {
            let ok = scene
                .object_index(id)
                .is_some_and(|i| scene.objects[i].is_articulated());
            if !ok {
                return Err(SpecError::invalid(
                    format!("prior.known_containers[{k}]"),
                    format!("\"{id}\" is not an articulated container"),
                ));
            }
        }
        for (k, p) in self.tour.iter().enumerate() {
            if !(p.x.is_finite() && p.y.is_finite() && p.yaw.is_finite()) {
                return Err(SpecError::invalid(
                    format!("prior.tour[{k}]"),
                    "must be finite",
                ));
            }
        }
        Ok((before, absent))
    }

    /// The world before the change.
    pub fn world_before(
        &self,
        scene: &Scene,
        fetch: &FetchParams,
        sim: &SimParams,
    ) -> Result<World, SpecError> {
        let (before, absent) = self.scene_before(scene)?;
        let start = self.tour.first().copied().unwrap_or_default();
        let mut world = World::new(before, start, fetch, sim);
        for i in absent {
            world.set_absent(i, true);
        }
        Ok(world)
    }
}

/// The prior as messages: the tour's frames (numbered from `seq0`) and the views of
/// the known containers, all stamped `stamp`.
pub fn deliver(
    world: &World,
    prior: &Prior,
    camera: &Camera,
    seq0: u64,
    stamp: f64,
) -> (Vec<CameraFrame>, Vec<ContainerView>) {
    let geometry = Geometry::build(world);
    let frames = prior
        .tour
        .iter()
        .enumerate()
        .map(|(k, p)| camera.render(&geometry, *p, seq0 + k as u64, stamp))
        .collect();
    let views = prior
        .known_containers
        .iter()
        .filter_map(|id| world.scene().object_index(id))
        .map(|i| contents_view(world, i, stamp))
        .collect();
    (frames, views)
}

/// Everything in and on container `i`, as a view of it opened.
pub fn contents_view(world: &World, i: usize, stamp: f64) -> ContainerView {
    let mut objects = Vec::new();
    for rel in [Placement::OnTop, Placement::Inside] {
        for c in world.children(i, rel) {
            if world.is_absent(c) {
                continue;
            }
            let o = &world.scene().objects[c];
            objects.push(ViewedObject {
                instance: world.ids().id(Entity::Object(c)),
                category: o.category.clone(),
                bbox: o.aabb(),
                relation: rel.to_msg(),
            });
        }
    }
    ContainerView {
        stamp,
        container: world.ids().id(Entity::Object(i)),
        opened: true,
        objects,
    }
}

/// Objects the prior shows the robot: seen in a tour frame by the seen rule, or in or
/// on a known container.
pub fn known_objects(
    world: &World,
    prior: &Prior,
    camera: &Camera,
    c: &CameraParams,
) -> BTreeSet<usize> {
    let (frames, views) = deliver(world, prior, camera, 0, 0.0);
    let mut known = BTreeSet::new();
    for f in &frames {
        for id in seen_instances(f, c.seen_min_pixels, c.seen_max_depth) {
            if let Some(Entity::Object(i)) = world.ids().entity(id) {
                known.insert(i);
            }
        }
    }
    for v in &views {
        for o in &v.objects {
            if let Some(Entity::Object(i)) = world.ids().entity(o.instance) {
                known.insert(i);
            }
        }
    }
    known
}

/// Tour poses: in every room, the free spot nearest its centre (and a second one in a
/// large room), each turned through `TOUR_YAWS` headings.
pub fn tour_poses(scene: &Scene, fetch: &FetchParams) -> Vec<Pose2> {
    let grid = NavGrid::new(scene, fetch.radius);
    let mut out = Vec::new();
    for r in &scene.rooms {
        let (lo, hi) = crate::geom2::polygon_bounds(&r.polygon);
        let size = [hi[0] - lo[0], hi[1] - lo[1]];
        let area = crate::geom2::polygon_area(&r.polygon).abs();
        let axis = if size[0] >= size[1] { 0 } else { 1 };
        let centres: Vec<[f64; 2]> = if area >= LARGE_ROOM {
            [0.3, 0.7]
                .iter()
                .map(|t| {
                    let mut c = [0.5 * (lo[0] + hi[0]), 0.5 * (lo[1] + hi[1])];
                    c[axis] = lo[axis] + t * size[axis];
                    c
                })
                .collect()
        } else {
            vec![[0.5 * (lo[0] + hi[0]), 0.5 * (lo[1] + hi[1])]]
        };
        for c in centres {
            if let Some(p) = nearest_free_in(&grid, c, &r.polygon, lo, hi) {
                for k in 0..TOUR_YAWS {
                    let yaw =
                        -std::f64::consts::PI + std::f64::consts::TAU * k as f64 / TOUR_YAWS as f64;
                    out.push(Pose2::new(p[0], p[1], yaw));
                }
            }
        }
    }
    out
}

fn nearest_free_in(
    grid: &NavGrid,
    c: [f64; 2],
    poly: &[[f64; 2]],
    lo: [f64; 2],
    hi: [f64; 2],
) -> Option<[f64; 2]> {
    let step = 0.1;
    let nx = ((hi[0] - lo[0]) / step).ceil() as usize;
    let ny = ((hi[1] - lo[1]) / step).ceil() as usize;
    let mut best: Option<(f64, [f64; 2])> = None;
    for i in 0..=nx {
        for j in 0..=ny {
            let p = [lo[0] + i as f64 * step, lo[1] + j as f64 * step];
            if !point_in_polygon(p, poly) || !grid.is_free_at(p) {
                continue;
            }
            let d = (p[0] - c[0]).hypot(p[1] - c[1]);
            if best.is_none_or(|(bd, _)| d < bd) {
                best = Some((d, p));
            }
        }
    }
    best.map(|(_, p)| p)
}
