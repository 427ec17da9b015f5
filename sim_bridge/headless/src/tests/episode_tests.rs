use cmar_msgs::Pose2;
use cmar_node::Params;

use super::box_room;
use crate::episode::{shortest_path, Episode, EpisodeError, Task};
use crate::world::World;

fn fixture() -> crate::Scene {
    match crate::fixture_house() {
        Ok(s) => s,
        Err(e) => panic!("{e}"),
    }
}

#[test]
fn ios_is_deterministic_and_starts_outside_target_rooms() {
    let p = Params::default();
    let scene = fixture();
    let a = Episode::ios(scene.clone(), "mug", 7, &p.fetch).expect("an episode");
    let b = Episode::ios(scene.clone(), "mug", 7, &p.fetch).expect("an episode");
    assert_eq!(a, b);
    assert_eq!(a.task, Task::Ios);
    let mut starts = Vec::new();
    for seed in 0..8 {
        let ep = Episode::ios(scene.clone(), "book", seed, &p.fetch).expect("an episode");
        let room = scene.room_at(ep.start.xy()).expect("start in a room");
        let target_rooms: Vec<usize> = scene
            .objects
            .iter()
            .filter(|o| o.category == "book")
            .filter_map(|o| scene.room_at([o.position[0], o.position[1]]))
            .collect();
        assert!(
            !target_rooms.contains(&room),
            "seed {seed} starts in a target room"
        );
        let world = World::new(scene.clone(), ep.start, &p.fetch, &p.sim);
        assert!(
            !world.collides_at(ep.start.xy()),
            "seed {seed} starts in collision"
        );
        starts.push(ep.start);
    }
    starts.dedup();
    assert!(
        starts.len() > 1,
        "different seeds should give different starts"
    );
    assert!(matches!(
        Episode::ios(scene, "unicorn", 0, &p.fetch),
        Err(EpisodeError::UnknownTarget(_))
    ));
}

#[test]
fn shortest_path_is_finite_and_at_least_the_straight_line() {
    let p = Params::default();
    let scene = fixture();
    // From the living room to the toothbrush in the bathroom cabinet (through two doors).
    let start = Pose2::new(9.0, 2.5, 0.0);
    let l = shortest_path(&scene, start, "toothbrush", &p.fetch).expect("reachable");
    let cab = &scene.objects[scene.object_index("bathroom_cabinet").expect("cabinet")];
    let straight = cab.footprint().distance(start.xy()) - p.fetch.radius - p.fetch.reach;
    assert!(
        l.is_finite() && l >= straight,
        "path {l} vs straight {straight}"
    );
    // The route has to go round through the hallway, well beyond the straight line.
    assert!(l > straight + 1.0, "path {l} vs straight {straight}");
    // Starting within reach of the target's container costs nothing.
    let near = Pose2::new(6.5, 9.0, 0.0);
    assert_eq!(
        shortest_path(&scene, near, "toothbrush", &p.fetch),
        Some(0.0)
    );
}

#[test]
fn an_unreachable_target_has_no_path() {
    let p = Params::default();
    // A mug outside the walls of a closed box room.
    let scene = box_room(
        r#"[{"id": "m", "category": "mug", "position": [8.0, 2.0, 0.05],
        "size": [0.1, 0.1, 0.1], "kind": "movable"}]"#,
    );
    assert_eq!(
        shortest_path(&scene, Pose2::new(3.0, 2.0, 0.0), "mug", &p.fetch),
        None
    );
    assert!(matches!(
        Episode::ios(scene, "mug", 1, &p.fetch),
        Err(EpisodeError::NoStart(_))
    ));
}

#[test]
fn episode_files_round_trip_and_locate_faults() {
    let p = Params::default();
    let ep = Episode::ios(fixture(), "apple", 3, &p.fetch).expect("an episode");
    let text = ep.to_json();
    assert!(text.contains("\"task\": \"ios\""));
    assert_eq!(Episode::from_json_str(&text), Ok(ep.clone()));
    let mut v: serde_json::Value = serde_json::from_str(&text).expect("json");
    v["scene"]["objects"][3]["size"] = serde_json::json!([0.1, 0.0, 0.1]);
    let e = Episode::from_json_str(&v.to_string()).expect_err("bad size");
    assert_eq!(e.path(), Some("scene.objects[3].size"), "{e}");
    let mut v: serde_json::Value = serde_json::from_str(&text).expect("json");
    v["target"] = serde_json::json!("unicorn");
    let e = Episode::from_json_str(&v.to_string()).expect_err("bad target");
    assert_eq!(e.path(), Some("target"), "{e}");
}
