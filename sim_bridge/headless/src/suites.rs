//! The episode suites (REFERENCE §1, paper §IV): IOS, NTS and TR episodes drawn from a
//! house and a seed. Every episode re-samples all movables from the world placement
//! model, so object distributions differ per episode. IOS starts in an unexplored house;
//! NTS (a new object appears) and TR (a known object moves to another compatible
//! receptacle) start with a prior (`prior`): the house as it was, at level 1 / 2 / 3.
//! A target is rejected if an instance is in the start room, none is reachable, or one
//! is visible from the start during a 360° turn (rendered with the episode's camera).

use std::collections::BTreeSet;

use cmar_node::Params;
use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::camera::{seen_instances, Camera, Geometry};
use crate::episode::{Change, Episode, Task};
use crate::findable;
use crate::gen::MOVABLE_DENSITY;
use crate::placement::PlacementModel;
use crate::prior::{known_objects, tour_poses, Before, Placed, Prior};
use crate::scene::{ObjectKind, Scene, SpecError};
use crate::structure::Entity;
use crate::world::World;

/// Target draws (category or object, then start) before a seed is given up.
const TARGET_ATTEMPTS: usize = 40;

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SuiteError {
    #[error("level must be 1, 2 or 3, got {0}")]
    Level(u8),
    #[error("{scene}: no valid {task:?} episode for seed {seed}")]
    NoEpisode {
        scene: String,
        task: Task,
        seed: u64,
    },
    #[error(transparent)]
    Spec(#[from] SpecError),
}

/// Whether an instance of `category` is seen (by the bridge's rule) from `start` while
/// the robot turns once on the spot, one frame per `render_every_deg` as the bridge does.
pub fn visible_after_turn(
    scene: &Scene,
    start: cmar_msgs::Pose2,
    category: &str,
    params: &Params,
) -> bool {
    let world = World::new(scene.clone(), start, &params.fetch, &params.sim);
    let geometry = Geometry::build(&world);
    let camera = Camera::new(&params.camera);
    let c = &params.camera;
    let steps = (360.0 / c.render_every_deg.max(1.0)).ceil() as usize;
    (0..steps).any(|k| {
        let yaw = start.yaw + (k as f64 * c.render_every_deg).to_radians();
        let pose = cmar_msgs::Pose2::new(start.x, start.y, crate::geom2::wrap_angle(yaw));
        let frame = camera.render(&geometry, pose, 0, 0.0);
        seen_instances(&frame, c.seen_min_pixels, c.seen_max_depth)
            .into_iter()
            .any(|id| match world.ids().entity(id) {
                Some(Entity::Object(i)) => scene.objects[i].category == category,
                _ => false,
            })
    })
}

/// Sorted categories of the movables in `scene`.
fn movable_categories(scene: &Scene) -> Vec<String> {
    let set: BTreeSet<String> = scene
        .objects
        .iter()
        .filter(|o| o.kind == ObjectKind::Movable)
        .map(|o| o.category.clone())
        .collect();
    set.into_iter().collect()
}

fn room_of(scene: &Scene, i: usize) -> Option<String> {
    let p = scene.objects[i].position;
    scene
        .room_at([p[0], p[1]])
        .map(|r| scene.rooms[r].id.clone())
}

/// A start for `target` in `scene` from which it is reachable, not in a target room and
/// not visible after a turn; the episode (without prior) or `None`.
fn start_for(
    scene: &Scene,
    target: &str,
    rng: &mut ChaCha8Rng,
    params: &Params,
) -> Option<Episode> {
    for _ in 0..4 {
        let ep = Episode::ios(scene.clone(), target, rng.gen(), &params.fetch).ok()?;
        // A start within reach of a target (through a wall) is no search at all.
        let far = ep.shortest_path(&params.fetch).is_some_and(|l| l > 0.0);
        // The planning grid is coarser than the sim's footprint test: check both.
        let free = !World::new(ep.scene.clone(), ep.start, &params.fetch, &params.sim)
            .collides_at(ep.start.xy());
        // Findable by the scripted visit, with the planner's clearance: the episode rule
        // "the target is reachable", stated for this robot.
        if far
            && free
            && !visible_after_turn(&ep.scene, ep.start, target, params)
            && findable::check(&ep, params).is_ok()
        {
            return Some(ep);
        }
    }
    None
}

/// Containers known at `level`: none, a seeded half, all (articulated, sorted by id).
fn known_containers(scene: &Scene, level: u8, rng: &mut ChaCha8Rng) -> Vec<String> {
    let mut all: Vec<String> = scene
        .objects
        .iter()
        .filter(|o| o.is_articulated())
        .map(|o| o.id.clone())
        .collect();
    all.sort();
    match level {
        1 => Vec::new(),
        2 => {
            all.shuffle(rng);
            all.truncate(all.len().div_ceil(2));
            all.sort();
            all
        }
        _ => all,
    }
}

/// One episode of `task` (level 1..=3 for NTS / TR) in `house`, drawn from `seed`.
pub fn episode(
    house: &Scene,
    task: Task,
    level: u8,
    seed: u64,
    model: &PlacementModel,
    params: &Params,
) -> Result<Episode, SuiteError> {
    if task != Task::Ios && !(1..=3).contains(&level) {
        return Err(SuiteError::Level(level));
    }
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut scene = house.clone();
    model.populate(&mut scene, &mut rng, MOVABLE_DENSITY);
    let none = || SuiteError::NoEpisode {
        scene: house.name.clone(),
        task,
        seed,
    };
    let mut ep = match task {
        Task::Ios => ios(&scene, &mut rng, params),
        Task::Nts => nts(&scene, level, &mut rng, params),
        Task::Tr => tr(&scene, level, &mut rng, model, params),
    }
    .ok_or_else(none)?;
    ep.seed = seed;
    ep.task = task;
    ep.level = (task != Task::Ios).then_some(level);
    ep.shortest_path = ep.shortest_path(&params.fetch);
    if ep.shortest_path.is_none() {
        return Err(none());
    }
    // What the file will hold must read back: catch a bad draw here, not at run time.
    Episode::from_json_str(&ep.to_json())?;
    Ok(ep)
}

fn ios(scene: &Scene, rng: &mut ChaCha8Rng, params: &Params) -> Option<Episode> {
    let mut cats = movable_categories(scene);
    cats.shuffle(rng);
    cats.iter()
        .take(TARGET_ATTEMPTS)
        .find_map(|c| start_for(scene, c, rng, params))
}

/// NTS: a category none of whose instances the prior holds (they all appeared since).
fn nts(scene: &Scene, level: u8, rng: &mut ChaCha8Rng, params: &Params) -> Option<Episode> {
    let mut cats = movable_categories(scene);
    cats.shuffle(rng);
    let tour = tour_poses(scene, &params.fetch);
    for c in cats.iter().take(TARGET_ATTEMPTS) {
        let Some(mut ep) = start_for(scene, c, rng, params) else {
            continue;
        };
        let new: Vec<usize> = (0..scene.objects.len())
            .filter(|&i| scene.objects[i].category == *c)
            .collect();
        let before = new
            .iter()
            .map(|&i| Before {
                id: scene.objects[i].id.clone(),
                placed: None,
            })
            .collect();
        let first = new[0];
        ep.prior = Some(Prior {
            before,
            tour: tour.clone(),
            known_containers: known_containers(scene, level, rng),
        });
        ep.change = Some(Change {
            object: scene.objects[first].id.clone(),
            from_parent: None,
            from_room: None,
            to_parent: scene.objects[first].parent.clone(),
            to_room: room_of(scene, first),
        });
        return Some(ep);
    }
    None
}

/// TR: an object the prior shows, moved to another receptacle by the world model.
fn tr(
    scene: &Scene,
    level: u8,
    rng: &mut ChaCha8Rng,
    model: &PlacementModel,
    params: &Params,
) -> Option<Episode> {
    let tour = tour_poses(scene, &params.fetch);
    let known_ids = known_containers(scene, level, rng);
    let prior = Prior {
        before: Vec::new(),
        tour,
        known_containers: known_ids,
    };
    let world = prior.world_before(scene, &params.fetch, &params.sim).ok()?;
    let camera = Camera::new(&params.camera);
    let known = known_objects(&world, &prior, &camera, &params.camera);
    let mut candidates: Vec<usize> = known
        .into_iter()
        .filter(|&i| {
            scene.objects[i].kind == ObjectKind::Movable && scene.objects[i].parent.is_some()
        })
        .collect();
    candidates.shuffle(rng);
    for &i in candidates.iter().take(TARGET_ATTEMPTS) {
        let mut after = scene.clone();
        let Some(slot) = model.relocate(&mut after, i, rng) else {
            continue;
        };
        let target = after.objects[i].category.clone();
        let Some(mut ep) = start_for(&after, &target, rng, params) else {
            continue;
        };
        let old = &scene.objects[i];
        let mut p = prior.clone();
        p.before = vec![Before {
            id: old.id.clone(),
            placed: Some(Placed {
                position: old.position,
                yaw: old.yaw,
                parent: old.parent.clone(),
                relation: old.relation,
            }),
        }];
        ep.prior = Some(p);
        ep.change = Some(Change {
            object: old.id.clone(),
            from_parent: old.parent.clone(),
            from_room: room_of(scene, i),
            to_parent: Some(after.objects[slot.object].id.clone()),
            to_room: room_of(&after, i),
        });
        return Some(ep);
    }
    None
}
