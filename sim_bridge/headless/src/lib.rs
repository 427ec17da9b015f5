//! Headless simulator bridge: scene spec, kinematic Fetch, ray-cast head camera, metrics.
//!
//! Everything here is pure, deterministic and seeded: a `SimNode` runs under the
//! lockstep executor (benchmarks, tests) and the zenoh executor alike.

pub mod camera;
pub mod episode;
pub mod episode_picture;
pub mod findable;
pub mod font;
pub mod gen;
pub mod geom2;
pub mod head;
pub mod node;
pub mod placement;
pub mod prior;
pub mod procthor;
pub mod raycast;
pub mod render;
pub mod scene;
pub mod show;
pub mod structure;
pub mod suites;
pub mod world;

pub use camera::{seen_instances, Camera, Geometry};
pub use episode::{shortest_path, shortest_path_any, Change, Episode, EpisodeError, NavGrid, Task};
pub use head::Head;
pub use node::{SimError, SimNode, NODE_NAME};
pub use render::render_topdown;
pub use scene::{Articulation, Door, Object, ObjectKind, Placement, Room, Scene, SpecError, Wall};
pub use structure::{Entity, InstanceIds, Structure};
pub use world::{ArticulateError, StepResult, World};

/// The hand-written fixture house (`config/scenes/fixture_house.json`), embedded so that
/// tests of every crate can use it without knowing the workspace layout.
pub const FIXTURE_HOUSE_JSON: &str = include_str!("../../../config/scenes/fixture_house.json");

/// The fixture house, parsed and validated.
pub fn fixture_house() -> Result<Scene, SpecError> {
    Scene::from_json_str(FIXTURE_HOUSE_JSON)
}

#[cfg(test)]
mod tests;
