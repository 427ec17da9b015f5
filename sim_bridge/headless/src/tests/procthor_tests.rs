use std::time::Instant;

use serde_json::Value;

use crate::procthor::{import_house, read_houses, AssetDb, ImportError, SKIPPED};
use crate::scene::{ObjectKind, Placement};

const HOUSE: &str = include_str!("../../../../data/procthor/fixture-house.json");
const ASSETS: &str = include_str!("../../../../data/procthor/fixture-assets.json");
/// The fixture is line 44 of `data/procthor/houses-dev.jsonl.gz`.
const INDEX: usize = 44;

fn db() -> AssetDb {
    match AssetDb::from_json_str(ASSETS) {
        Ok(d) => d,
        Err(e) => panic!("{e}"),
    }
}

fn json(text: &str) -> Value {
    match serde_json::from_str(text) {
        Ok(v) => v,
        Err(e) => panic!("{e}"),
    }
}

fn flat<'a>(objs: &'a [Value], out: &mut Vec<&'a Value>) {
    for o in objs {
        out.push(o);
        if let Some(c) = o["children"].as_array() {
            flat(c, out);
        }
    }
}

#[test]
fn the_fixture_house_matches_its_source_json() {
    let db = db();
    let scene = match import_house(HOUSE, INDEX, &db) {
        Ok(s) => s,
        Err(e) => panic!("{e}"),
    };
    let src = json(HOUSE);
    let rooms = src["rooms"].as_array().map(Vec::len).unwrap_or(0);
    assert_eq!(scene.rooms.len(), rooms);
    assert_eq!(scene.rooms.len(), 5);
    // Doors between two different rooms; ProcTHOR's door to the outside is dropped.
    let doors = src["doors"]
        .as_array()
        .map(|d| d.iter().filter(|d| d["room0"] != d["room1"]).count())
        .unwrap_or(0);
    assert_eq!(scene.doors.len(), doors);
    assert_eq!(scene.doors.len(), 4);
    let mut all = Vec::new();
    flat(
        src["objects"].as_array().map(Vec::as_slice).unwrap_or(&[]),
        &mut all,
    );
    let kept = all
        .iter()
        .filter(|o| {
            let t = db
                .get(o["assetId"].as_str().unwrap_or(""))
                .map(|a| a.object_type.as_str());
            !t.is_some_and(|t| SKIPPED.contains(&t))
        })
        .count();
    assert_eq!(scene.objects.len(), kept);
    assert!(
        kept > 20 && kept < all.len(),
        "{kept} of {} objects kept",
        all.len()
    );
    // The fridge: its children in the JSON are its contents in the scene, inside it.
    let fridge_json = all
        .iter()
        .find(|o| {
            db.get(o["assetId"].as_str().unwrap_or(""))
                .is_some_and(|a| a.object_type == "Fridge")
        })
        .copied();
    let Some(fridge_json) = fridge_json else {
        panic!("the fixture has a fridge")
    };
    let fid = fridge_json["id"].as_str().unwrap_or("");
    let fridge = scene.object_index(fid).map(|i| &scene.objects[i]);
    let Some(fridge) = fridge else {
        panic!("fridge {fid} imported")
    };
    assert!(fridge.is_articulated() && fridge.kind == ObjectKind::Container);
    let want: Vec<&str> = fridge_json["children"]
        .as_array()
        .map(|c| c.iter().filter_map(|o| o["id"].as_str()).collect())
        .unwrap_or_default();
    assert!(!want.is_empty());
    let mut got: Vec<&str> = scene
        .objects
        .iter()
        .filter(|o| o.parent.as_deref() == Some(fid))
        .map(|o| o.id.as_str())
        .collect();
    got.sort();
    let mut want_sorted = want.clone();
    want_sorted.sort();
    assert_eq!(got, want_sorted);
    for id in &want {
        let o = &scene.objects[scene.object_index(id).unwrap_or(0)];
        assert_eq!(o.relation, Some(Placement::Inside), "{id} is in the fridge");
    }
    // Y-up to Z-up: the fridge's JSON (x, y, z) centre is the scene's (x, z, y).
    let p = &fridge_json["position"];
    let (x, z) = (
        p["x"].as_f64().unwrap_or(f64::NAN),
        p["z"].as_f64().unwrap_or(f64::NAN),
    );
    assert!((fridge.position[0] - x).abs() < 1e-9 && (fridge.position[1] - z).abs() < 1e-9);
    // Every room type is a cmar room type.
    for r in &scene.rooms {
        assert!(
            ["kitchen", "living_room", "bedroom", "bathroom"].contains(&r.room_type.as_str()),
            "{}",
            r.room_type
        );
    }
}

#[test]
fn a_malformed_house_is_refused_with_its_index_and_json_path() {
    let db = db();
    let mut v = json(HOUSE);
    v["objects"][3]["position"]["x"] = Value::String("left".into());
    let e = import_house(&v.to_string(), 17, &db).err();
    match e {
        Some(ImportError::House { index, path, .. }) => {
            assert_eq!(index, 17);
            assert_eq!(path, "objects[3].position.x");
        }
        other => panic!("expected a house fault, got {other:?}"),
    }
    let mut v = json(HOUSE);
    v["objects"][0]["children"] = serde_json::json!([{
        "id": "x", "assetId": "No_Such_Asset", "position": {"x": 0, "y": 0, "z": 0},
        "rotation": {"x": 0, "y": 0, "z": 0}
    }]);
    let e = import_house(&v.to_string(), 3, &db)
        .err()
        .map(|e| e.to_string());
    assert_eq!(
        e.as_deref(),
        Some("house 3: objects[0].children[0].assetId: unknown asset \"No_Such_Asset\"")
    );
    let mut v = json(HOUSE);
    if let Some(r) = v["rooms"][1].as_object_mut() {
        r.remove("floorPolygon");
    }
    let e = import_house(&v.to_string(), 5, &db)
        .err()
        .map(|e| e.to_string())
        .unwrap_or_default();
    assert!(e.starts_with("house 5: rooms[1]"), "{e}");
    assert!(e.contains("floorPolygon"), "{e}");
}

#[test]
fn a_missing_asset_database_says_how_to_get_it() {
    let e = AssetDb::load(std::path::Path::new("/nonexistent/asset-database.json")).err();
    let msg = e.map(|e| e.to_string()).unwrap_or_default();
    assert!(msg.contains("bash scripts/setup.sh"), "{msg}");
}

/// All 100 dev houses, with the real asset database from setup (skipped, loudly, without it).
#[test]
fn imports_all_100_procthor_dev_houses() {
    let path = AssetDb::default_path();
    let db = match AssetDb::load(&path) {
        Ok(d) => d,
        Err(e) => {
            eprintln!("SKIPPED: {e}");
            return;
        }
    };
    let file = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../data/procthor/houses-dev.jsonl.gz");
    let started = Instant::now();
    let houses = match read_houses(&file) {
        Ok(h) => h,
        Err(e) => panic!("{e}"),
    };
    assert_eq!(houses.len(), 100);
    let mut containers = 0;
    let mut inside = 0;
    for i in 0..houses.len() {
        let s = match crate::procthor::import_index(&houses, i, &db) {
            Ok(s) => s,
            Err(e) => panic!("{e}"),
        };
        assert!((4..=10).contains(&s.rooms.len()), "house {i}");
        containers += s.objects.iter().filter(|o| o.is_articulated()).count();
        inside += s
            .objects
            .iter()
            .filter(|o| o.relation == Some(Placement::Inside))
            .count();
    }
    eprintln!(
        "imported 100 houses in {:.2} s ({containers} articulated containers, {inside} objects inside)",
        started.elapsed().as_secs_f64()
    );
    assert!(
        containers > 300 && inside > 200,
        "{containers} containers, {inside} inside"
    );
}
