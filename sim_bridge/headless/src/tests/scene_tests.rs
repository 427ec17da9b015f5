use crate::scene::{Scene, SpecError};

fn base() -> serde_json::Value {
    serde_json::json!({
        "name": "t",
        "rooms": [
            {"id": "a", "type": "kitchen", "polygon": [[0,0],[4,0],[4,4],[0,4]]},
            {"id": "b", "type": "bedroom", "polygon": [[4,0],[8,0],[8,4],[4,4]]}
        ],
        "walls": [{"from": [4,0], "to": [4,4], "thickness": 0.1, "height": 2.5}],
        "doors": [{"id": "d", "segment": [[4,1],[4,2]], "rooms": ["a","b"], "openable": true, "open": false}],
        "objects": [
            {"id": "cab", "category": "cabinet", "position": [1,1,0.4], "size": [0.5,0.8,0.8],
             "kind": "container", "articulation": "revolute"},
            {"id": "table", "category": "table", "position": [2,3,0.375], "size": [1,0.8,0.75],
             "kind": "fixture"},
            {"id": "mug", "category": "mug", "position": [1,1,0.3], "size": [0.1,0.1,0.1],
             "kind": "movable", "parent": "cab", "relation": "inside"},
            {"id": "apple", "category": "apple", "position": [2,3,0.79], "size": [0.08,0.08,0.08],
             "kind": "movable", "parent": "table", "relation": "on_top"}
        ]
    })
}

fn error_of(v: serde_json::Value) -> SpecError {
    match Scene::from_json_str(&v.to_string()) {
        Ok(_) => panic!("scene should have been refused"),
        Err(e) => e,
    }
}

fn assert_path(e: &SpecError, path: &str, reason_part: &str) {
    assert_eq!(e.path(), Some(path), "{e}");
    let text = e.to_string();
    assert!(text.starts_with(&format!("{path}: ")), "{text}");
    assert!(text.contains(reason_part), "{text}");
}

#[test]
fn base_scene_is_valid_and_round_trips() {
    let scene = match Scene::from_json_str(&base().to_string()) {
        Ok(s) => s,
        Err(e) => panic!("{e}"),
    };
    let again = Scene::from_json_str(&scene.to_json()).expect("own output parses");
    assert_eq!(scene, again);
}

#[test]
fn bad_size_names_its_path() {
    let mut v = base();
    v["objects"][1]["size"] = serde_json::json!([1.0, -0.8, 0.75]);
    assert_path(
        &error_of(v),
        "objects[1].size",
        "must be 3 positive numbers",
    );
    // A wrong-length array is a type error, still located by path.
    let mut v = base();
    v["objects"][1]["size"] = serde_json::json!([1.0, 0.8]);
    assert_eq!(error_of(v).path(), Some("objects[1].size"));
}

#[test]
fn unknown_parent_and_room_name_their_paths() {
    let mut v = base();
    v["objects"][2]["parent"] = serde_json::json!("x");
    assert_path(&error_of(v), "objects[2].parent", "no object with id \"x\"");
    let mut v = base();
    v["doors"][0]["rooms"][1] = serde_json::json!("y");
    assert_path(&error_of(v), "doors[0].rooms[1]", "unknown room \"y\"");
}

#[test]
fn duplicates_small_polygons_and_bad_kinds_are_refused() {
    let mut v = base();
    v["objects"][3]["id"] = serde_json::json!("cab");
    assert_path(&error_of(v), "objects[3].id", "duplicate id \"cab\"");
    let mut v = base();
    v["objects"][0]["id"] = serde_json::json!("d");
    assert_path(
        &error_of(v),
        "objects[0].id",
        "duplicate id \"d\" (also doors[0])",
    );
    let mut v = base();
    v["rooms"][1]["polygon"] = serde_json::json!([[4, 0], [8, 0]]);
    assert_path(&error_of(v), "rooms[1].polygon", "at least 3 points");
    let mut v = base();
    v["objects"][0]["kind"] = serde_json::json!("cupboard");
    assert_eq!(error_of(v).path(), Some("objects[0].kind"));
}

#[test]
fn inside_needs_an_articulated_container() {
    let mut v = base();
    v["objects"][0]["articulation"] = serde_json::json!("none");
    assert_path(
        &error_of(v),
        "objects[2].relation",
        "not an articulated container",
    );
    let mut v = base();
    v["objects"][2]["parent"] = serde_json::json!("table");
    v["objects"][2]["position"] = serde_json::json!([2, 3, 0.3]);
    assert_path(
        &error_of(v),
        "objects[2].relation",
        "not an articulated container",
    );
    let mut v = base();
    v["objects"][3]["position"] = serde_json::json!([2, 3, 1.5]);
    assert_path(&error_of(v), "objects[3].position", "does not rest on top");
}

#[test]
fn doors_must_lie_on_walls_and_closed_doors_must_open() {
    let mut v = base();
    v["doors"][0]["segment"] = serde_json::json!([[2, 1], [2, 2]]);
    assert_path(&error_of(v), "doors[0].segment", "lies on no wall");
    let mut v = base();
    v["doors"][0]["openable"] = serde_json::json!(false);
    assert_path(&error_of(v), "doors[0].open", "not openable must be open");
    let mut v = base();
    v["objects"][1]["open"] = serde_json::json!(true);
    assert_path(&error_of(v), "objects[1].open", "articulated");
}

#[test]
fn fixture_house_loads_and_validates() {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../config/scenes/fixture_house.json");
    let scene = match Scene::load(&path) {
        Ok(s) => s,
        Err(e) => panic!("{e}"),
    };
    assert!(scene.rooms.len() >= 3);
    let containers = scene
        .objects
        .iter()
        .filter(|o| o.kind == crate::ObjectKind::Container && o.is_articulated())
        .count();
    let movables = scene
        .objects
        .iter()
        .filter(|o| o.kind == crate::ObjectKind::Movable)
        .count();
    assert!(containers >= 10, "{containers} containers");
    assert!(movables >= 15, "{movables} movables");
    assert!(scene.doors.iter().any(|d| d.openable && !d.open));
    let (lo, hi) = scene.bounds();
    assert!(hi[0] - lo[0] <= 12.5 && hi[1] - lo[1] <= 10.5);
    // Every door opening lets the 0.30 m robot through.
    for d in &scene.doors {
        let [a, b] = d.segment;
        assert!((a[0] - b[0]).hypot(a[1] - b[1]) >= 0.9, "{}", d.id);
    }
    assert_eq!(crate::fixture_house().as_ref(), Ok(&scene));
    let missing = Scene::load(std::path::Path::new("/nonexistent/scene.json"));
    assert!(matches!(missing, Err(SpecError::Io { .. })));
}
