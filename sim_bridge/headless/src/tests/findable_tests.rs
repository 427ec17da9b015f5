use cmar_msgs::Pose2;
use cmar_node::Params;

use super::box_room;
use crate::episode::Episode;
use crate::findable::check;
use crate::scene::Scene;

fn episode(scene: Scene, start: Pose2, target: &str) -> Episode {
    Episode::new(scene, start, target, 0)
}

#[test]
fn a_visit_sees_inside_an_opened_container_on_a_reached_one_and_by_the_camera() {
    let p = Params::default();
    let start = Pose2::new(0.8, 2.0, 0.0);
    let cabinet = box_room(
        r#"[{"id": "cab", "category": "cabinet", "position": [4.0, 2.0, 0.4], "yaw": 3.14159265,
             "size": [0.5, 0.8, 0.8], "kind": "container", "articulation": "revolute"},
            {"id": "pot", "category": "pot", "position": [4.0, 2.0, 0.2], "size": [0.2, 0.3, 0.2],
             "kind": "movable", "parent": "cab", "relation": "inside"}]"#,
    );
    let found = check(&episode(cabinet, start, "pot"), &p).expect("the pot is findable");
    assert_eq!(found.instance, "pot");
    assert_eq!(found.how, "inside cab once opened");

    let table = box_room(
        r#"[{"id": "table", "category": "table", "position": [4.0, 2.0, 0.35],
             "size": [0.8, 0.8, 0.7], "kind": "container"},
            {"id": "cup", "category": "cup", "position": [4.0, 2.0, 0.75], "size": [0.1, 0.1, 0.1],
             "kind": "movable", "parent": "table", "relation": "on_top"}]"#,
    );
    let found = check(&episode(table, start, "cup"), &p).expect("the cup is findable");
    assert_eq!(found.how, "on table once reached");

    let ball = box_room(
        r#"[{"id": "ball", "category": "basket_ball", "position": [4.5, 1.0, 0.12],
             "size": [0.24, 0.24, 0.24], "kind": "movable"}]"#,
    );
    let found = check(&episode(ball, start, "basket_ball"), &p).expect("the ball is findable");
    assert!(found.how.starts_with("by the camera"), "{}", found.how);
}

#[test]
fn a_target_behind_a_wall_without_a_door_is_unfindable_and_the_error_says_why() {
    let text = r#"{
        "name": "split",
        "rooms": [{"id": "a", "type": "living_room", "polygon": [[0,0],[3,0],[3,4],[0,4]]},
                  {"id": "b", "type": "kitchen", "polygon": [[3,0],[6,0],[6,4],[3,4]]}],
        "walls": [
            {"from": [0,0], "to": [6,0], "thickness": 0.1, "height": 2.5},
            {"from": [6,0], "to": [6,4], "thickness": 0.1, "height": 2.5},
            {"from": [6,4], "to": [0,4], "thickness": 0.1, "height": 2.5},
            {"from": [0,4], "to": [0,0], "thickness": 0.1, "height": 2.5},
            {"from": [3,0], "to": [3,4], "thickness": 0.1, "height": 2.5}
        ],
        "objects": [
            {"id": "table", "category": "table", "position": [5.0, 2.0, 0.35],
             "size": [0.8, 0.8, 0.7], "kind": "container"},
            {"id": "cup", "category": "cup", "position": [5.0, 2.0, 0.75], "size": [0.1, 0.1, 0.1],
             "kind": "movable", "parent": "table", "relation": "on_top"}
        ]
    }"#;
    let scene = Scene::from_json_str(text).expect("the split room is valid");
    let err = check(
        &episode(scene, Pose2::new(1.0, 2.0, 0.0), "cup"),
        &Params::default(),
    )
    .expect_err("the cup is behind a wall");
    let msg = err.to_string();
    assert!(msg.contains("target \"cup\" is unfindable"), "{msg}");
    assert!(
        msg.contains("cup: no free spot within 1.10 m of table is reachable from the start"),
        "{msg}"
    );
    let none = check(
        &episode(box_room("[]"), Pose2::new(1.0, 2.0, 0.0), "cup"),
        &Params::default(),
    )
    .expect_err("no cup at all");
    assert!(none
        .to_string()
        .contains("no instance of it is in the scene"));
}
