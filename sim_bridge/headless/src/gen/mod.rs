//! The procedural house generator: `generate(seed)` draws a floor plan (`layout`),
//! furnishes it (`furnish`), makes sure every room is connected and every piece of
//! furniture can be reached by the base (`NavGrid`, every door open), and fills the
//! receptacles with movables from the world placement model (`placement`). Same seed,
//! same house.

mod catalogue;
pub mod furnish;
pub mod layout;

use cmar_node::params::FetchParams;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::episode::NavGrid;
use crate::placement::{PlacementError, PlacementModel};
use crate::scene::{ObjectKind, Scene, SpecError};

/// Plans drawn before the generator gives up on a seed.
const PLAN_ATTEMPTS: usize = 200;
/// Rounds of removing unreachable furniture before a plan is given up.
const REPAIR_ROUNDS: usize = 40;
/// Movables per square metre of receptacle surface, at most (before the cap per slot).
pub const MOVABLE_DENSITY: f64 = 3.0;

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum GenError {
    #[error("seed {0}: no valid house after {PLAN_ATTEMPTS} plans")]
    NoHouse(u64),
    #[error(transparent)]
    Placement(#[from] PlacementError),
    #[error("seed {seed}: generated an invalid scene: {inner}")]
    Invalid { seed: u64, inner: SpecError },
}

/// What is wrong with a furnished plan, for the base.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Unreachable {
    Room(usize),
    Object(usize),
}

/// Rooms without a reachable cell and furniture without a reachable spot within reach,
/// from a free cell of room 0, with every door open.
pub fn unreachable(scene: &Scene, fetch: &FetchParams) -> Vec<Unreachable> {
    let grid = NavGrid::new(scene, fetch.radius);
    let mut out = Vec::new();
    let start = scene.rooms.first().and_then(|r| {
        let (lo, hi) = crate::geom2::polygon_bounds(&r.polygon);
        let c = [0.5 * (lo[0] + hi[0]), 0.5 * (lo[1] + hi[1])];
        // The room centre may be under a table: try a few spots across the room.
        (0..=8)
            .flat_map(|i| (0..=8).map(move |j| (i, j)))
            .map(|(i, j)| {
                [
                    lo[0] + (hi[0] - lo[0]) * i as f64 / 8.0,
                    lo[1] + (hi[1] - lo[1]) * j as f64 / 8.0,
                ]
            })
            .chain(std::iter::once(c))
            .find(|p| grid.is_free_at(*p))
    });
    let Some(marks) = start.and_then(|p| grid.flood_from(p)) else {
        return (0..scene.rooms.len()).map(Unreachable::Room).collect();
    };
    for (i, r) in scene.rooms.iter().enumerate() {
        if !grid.marked_inside(&marks, &r.polygon) {
            out.push(Unreachable::Room(i));
        }
    }
    let dist = fetch.radius + fetch.reach;
    for (i, o) in scene.objects.iter().enumerate() {
        if o.kind == ObjectKind::Movable || o.parent.is_some() {
            continue;
        }
        if !grid.marked_within(&marks, &o.footprint(), dist) {
            out.push(Unreachable::Object(i));
        }
    }
    out
}

/// Removes object `i` and everything standing on or in it.
fn remove_with_children(scene: &mut Scene, i: usize) {
    let id = scene.objects[i].id.clone();
    scene.objects.remove(i);
    scene
        .objects
        .retain(|o| o.parent.as_deref() != Some(id.as_str()));
}

/// Removes furniture until every room and piece is reachable; `false` if it cannot.
fn repair(scene: &mut Scene, fetch: &FetchParams) -> bool {
    for _ in 0..REPAIR_ROUNDS {
        let problems = unreachable(scene, fetch);
        let Some(first) = problems.first() else {
            return true;
        };
        match first {
            Unreachable::Object(i) => remove_with_children(scene, *i),
            Unreachable::Room(r) => {
                // A blocked room: drop the last floor piece placed in it (the ones placed
                // late had the least room to choose from).
                let poly = scene.rooms[*r].polygon.clone();
                let last = scene.objects.iter().rposition(|o| {
                    o.parent.is_none()
                        && o.bottom() < crate::world::FOOTPRINT_MAX_BOTTOM
                        && crate::geom2::point_in_polygon([o.position[0], o.position[1]], &poly)
                });
                match last {
                    Some(i) => remove_with_children(scene, i),
                    None => return false,
                }
            }
        }
    }
    false
}

/// A furnished, connected house for `seed`, with its movables drawn from `model`.
pub fn generate(seed: u64, model: &PlacementModel, fetch: &FetchParams) -> Result<Scene, GenError> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let n_rooms = rng.gen_range(4..=10);
    for _ in 0..PLAN_ATTEMPTS {
        let Some(plan) = layout::plan(n_rooms, &mut rng) else {
            tracing::debug!(seed, "no floor plan");
            continue;
        };
        let objects = furnish::furnish(&plan, &mut rng);
        tracing::debug!(
            seed,
            rooms = plan.rooms.len(),
            objects = objects.len(),
            "furnished"
        );
        let mut scene = Scene {
            name: format!("procedural_{seed}"),
            rooms: plan.scene_rooms(),
            walls: plan.walls.clone(),
            doors: plan.doors.clone(),
            objects,
        };
        if !repair(&mut scene, fetch) {
            tracing::debug!(seed, problems = ?unreachable(&scene, fetch), "unrepairable");
            continue;
        }
        // A house needs its articulated containers: re-draw a plan that lost them all.
        if !scene.objects.iter().any(|o| o.is_articulated()) {
            tracing::debug!(
                seed,
                objects = scene.objects.len(),
                "no articulated container left"
            );
            continue;
        }
        model.populate(&mut scene, &mut rng, MOVABLE_DENSITY);
        scene
            .validate()
            .map_err(|inner| GenError::Invalid { seed, inner })?;
        return Ok(scene);
    }
    Err(GenError::NoHouse(seed))
}
