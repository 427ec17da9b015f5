//! Findability: whether an episode's target can be seen at all, by a scripted visit under
//! the simulator's own rules. For each instance of an accepted category, the visit
//! stands the robot on a free spot within reach of what the instance is reached at (its
//! container, or itself), reachable from the start on the ground-truth grid, facing it;
//! opens the container if it is closed; and then asks the rules an episode is scored by:
//! the close inspection (a reached container shows what is on it, an open one what is
//! inside) and the head camera (the seen-pixels rule), with the head swept from looking
//! up to looking down and the torso down and up. An episode no visit can see through is
//! unfindable: a generator bug, reported with each instance's reason.

use cmar_msgs::{JointState, Pose2, TORSO_MAX};
use cmar_node::Params;

use crate::camera::{seen_instances, Camera, Geometry};
use crate::episode::{Episode, NavGrid};
use crate::geom2::Rect2;
use crate::node::REACH_FACING_DEG;
use crate::scene::{ObjectKind, Placement};
use crate::structure::Entity;
use crate::world::World;

/// At most this many stand spots are tried per instance, spread over the candidates.
const SPOTS: usize = 12;
/// The head tilts of the scripted look (radians, positive down): from up to down.
const LOOK_TILTS: [f64; 6] = [-0.76, -0.4, 0.0, 0.35, 0.8, 1.2];

/// How an instance was seen.
#[derive(Debug, Clone, PartialEq)]
pub struct Found {
    /// The instance's scene id.
    pub instance: String,
    /// Which rule saw it, from where.
    pub how: String,
}

/// No scripted visit sees any accepted instance.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("target \"{target}\" is unfindable: {}", reasons.join("; "))]
pub struct Unfindable {
    pub target: String,
    /// Per instance: why no visit saw it.
    pub reasons: Vec<String>,
}

/// Runs the scripted visit for every accepted instance; the first one seen is returned.
pub fn check(ep: &Episode, params: &Params) -> Result<Found, Unfindable> {
    let scene = &ep.scene;
    let accepted = ep.accepted();
    let fail = |reasons: Vec<String>| Unfindable {
        target: ep.target.clone(),
        reasons,
    };
    let instances: Vec<usize> = (0..scene.objects.len())
        .filter(|&i| accepted.contains(&scene.objects[i].category))
        .collect();
    if instances.is_empty() {
        return Err(fail(vec!["no instance of it is in the scene".into()]));
    }
    // The planner's clearance, not the bare footprint: a gap the base fits through only
    // without the map's inflation is one the robot's own planner never takes.
    let grid = NavGrid::new(scene, params.fetch.radius + params.map.inflation);
    let Some(from_start) = grid.flood_from(ep.start.xy()) else {
        return Err(fail(vec![format!(
            "the start ({:.2}, {:.2}) has no free cell near it",
            ep.start.x, ep.start.y
        )]));
    };
    let mut reasons = Vec::new();
    for i in instances {
        let id = scene.objects[i].id.clone();
        match visit(ep, i, &grid, &from_start, params) {
            Ok(how) => return Ok(Found { instance: id, how }),
            Err(why) => reasons.push(format!("{id}: {why}")),
        }
    }
    Err(fail(reasons))
}

/// Free cells reachable from the start within reach of `rect`, closest first, thinned
/// to at most `SPOTS` spread over the list.
fn stand_spots(grid: &NavGrid, from_start: &[bool], rect: &Rect2, reach: f64) -> Vec<[f64; 2]> {
    let (w, h) = grid.dims();
    let mut spots: Vec<(f64, [f64; 2])> = (0..h)
        .flat_map(|y| (0..w).map(move |x| (x, y)))
        .filter(|&(x, y)| from_start[y * w + x])
        .map(|c| grid.centre(c))
        .map(|p| (rect.distance(p), p))
        .filter(|(d, _)| *d <= reach)
        .collect();
    spots.sort_by(|a, b| a.0.total_cmp(&b.0));
    let stride = spots.len().div_ceil(SPOTS).max(1);
    spots.into_iter().step_by(stride).map(|(_, p)| p).collect()
}

/// One instance's visit: `Ok` with how it was seen, or why it was not.
fn visit(
    ep: &Episode,
    i: usize,
    grid: &NavGrid,
    from_start: &[bool],
    params: &Params,
) -> Result<String, String> {
    let scene = &ep.scene;
    let o = &scene.objects[i];
    let parent = o.relation.and_then(|_| scene.parent_of(i));
    let anchor = parent.unwrap_or(i);
    let anchor_id = &scene.objects[anchor].id;
    let rect = scene.objects[anchor].footprint();
    let reach = params.fetch.radius + params.fetch.reach;
    let spots = stand_spots(grid, from_start, &rect, reach);
    if spots.is_empty() {
        return Err(format!(
            "no free spot within {reach:.2} m of {anchor_id} is reachable from the start"
        ));
    }
    let camera = Camera::new(&params.camera);
    let c = &params.camera;
    let mut last = String::new();
    for p in spots {
        let q = rect.closest_point(p);
        let pose = Pose2::new(p[0], p[1], (q[1] - p[1]).atan2(q[0] - p[0]));
        let mut world = World::new(scene.clone(), pose, &params.fetch, &params.sim);
        if world.collides_at(p) {
            last = format!("every spot tried near {anchor_id} collides in the simulator");
            continue;
        }
        // The close inspection: what a reached container shows.
        if let Some(k) = parent {
            let container = &scene.objects[k];
            let reached = container.kind != ObjectKind::Movable
                && world.has_reached(k, REACH_FACING_DEG.to_radians());
            if container.is_articulated() && !world.is_object_open(k) {
                let instance = world.ids().id(Entity::Object(k));
                if let Err(e) = world.open(instance) {
                    last = format!("{} does not open: {e}", container.id);
                    continue;
                }
            }
            match (reached, o.relation) {
                (true, Some(Placement::OnTop)) => {
                    return Ok(format!("on {} once reached", container.id))
                }
                (true, Some(Placement::Inside)) => {
                    return Ok(format!("inside {} once opened", container.id))
                }
                _ => {}
            }
        }
        // The camera, the head swept and the torso down and up.
        let geometry = Geometry::build(&world);
        let target = world.ids().id(Entity::Object(i));
        for torso in [0.0, TORSO_MAX] {
            for tilt in LOOK_TILTS {
                let joints = JointState {
                    stamp: 0.0,
                    pan: 0.0,
                    tilt,
                    torso,
                };
                let frame = camera.render_with(&geometry, pose, &joints, 0, 0.0);
                if seen_instances(&frame, c.seen_min_pixels, c.seen_max_depth).contains(&target) {
                    return Ok(format!(
                        "by the camera from ({:.2}, {:.2}), tilt {:.0}°, torso {torso:.2} m",
                        p[0],
                        p[1],
                        tilt.to_degrees()
                    ));
                }
            }
        }
        last = format!(
            "no frame from the spots near {anchor_id} shows it (head swept, torso down and up)"
        );
    }
    Err(last)
}
