//! In-crate tests of the bridge, one file per concern, on small hand-made scenes and on
//! the fixture house.

mod camera_tests;
mod episode_tests;
mod findable_tests;
mod gen_tests;
mod independence_tests;
mod node_tests;
mod procthor_tests;
mod render_tests;
mod scene_tests;
mod suite_tests;
mod world_tests;

use crate::scene::Scene;

/// A 6 m × 4 m single room with four walls and the given objects (JSON array text).
pub fn box_room(objects: &str) -> Scene {
    let text = format!(
        r#"{{
        "name": "box",
        "rooms": [{{"id": "r", "type": "living_room", "polygon": [[0,0],[6,0],[6,4],[0,4]]}}],
        "walls": [
            {{"from": [0,0], "to": [6,0], "thickness": 0.1, "height": 2.5}},
            {{"from": [6,0], "to": [6,4], "thickness": 0.1, "height": 2.5}},
            {{"from": [6,4], "to": [0,4], "thickness": 0.1, "height": 2.5}},
            {{"from": [0,4], "to": [0,0], "thickness": 0.1, "height": 2.5}}
        ],
        "objects": {objects}
    }}"#
    );
    match Scene::from_json_str(&text) {
        Ok(s) => s,
        Err(e) => panic!("test scene is invalid: {e}"),
    }
}
