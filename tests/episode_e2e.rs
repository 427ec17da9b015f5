//! Whole-robot episodes through the real binary: the same seeded episode gives identical
//! metrics under lockstep and over zenoh; a target inside a closed drawer is found only
//! by opening it; an unreachable target ends cleanly as a failure; an open-vocabulary
//! instruction is grounded and met.

mod common;

use std::process::Command;

use common::*;
use serde_json::Value;

fn episode(args: &[&str]) -> Value {
    let out = Command::new(env!("CARGO_BIN_EXE_cmar"))
        .current_dir(repo())
        .arg("episode")
        .args(args)
        .arg("--json")
        .output()
        .expect("cmar runs");
    assert!(
        out.status.success(),
        "cmar episode {args:?} failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout)
        .unwrap_or_else(|e| panic!("not JSON ({e}): {}", String::from_utf8_lossy(&out.stdout)))
}

/// Scene ids of what the episode opened.
fn opened(r: &Value) -> Vec<&str> {
    r["opened"]
        .as_array()
        .map(|a| a.iter().filter_map(|v| v.as_str()).collect())
        .unwrap_or_default()
}

const METRICS: [&str; 7] = ["success", "spl", "oi", "dt", "steps", "ticks", "opened"];

#[test]
fn zenoh_and_lockstep_give_identical_metrics() {
    let _guard = serial();
    let base = ["--target", "fork", "--seed", "2", "--planner", "cmar"];
    let lock = episode(&[&base[..], &["--executor", "lockstep"]].concat());
    let zen = episode(&[&base[..], &["--executor", "zenoh"]].concat());
    for m in METRICS {
        assert_eq!(
            lock[m], zen[m],
            "{m} differs: lockstep {lock} vs zenoh {zen}"
        );
    }
    assert_eq!(lock["success"], true, "{lock}");
    println!(
        "lockstep {:.2} s, zenoh {:.2} s",
        lock["wall_s"], zen["wall_s"]
    );
}

#[test]
fn a_target_in_a_closed_drawer_is_found_only_by_opening_it() {
    // The sock lies inside the bedroom dresser (prismatic drawers, closed).
    let r = episode(&["--target", "sock", "--seed", "1", "--planner", "greedy"]);
    assert_eq!(r["success"], true, "{r}");
    assert!(r["oi"].as_u64().unwrap() >= 1, "{r}");
    let opened = opened(&r);
    assert!(
        opened.contains(&"dresser"),
        "found without opening the dresser: {r}"
    );
}

#[test]
fn an_unreachable_target_ends_as_a_failure_within_the_step_limit() {
    // Seal the bathroom: without its door the wall has no opening, so the toothbrush
    // in the bathroom cabinet is unreachable.
    let text = std::fs::read_to_string(repo().join("config/scenes/fixture_house.json")).unwrap();
    let mut scene: Value = serde_json::from_str(&text).unwrap();
    scene["doors"]
        .as_array_mut()
        .unwrap()
        .retain(|door| door["id"] != "door_bathroom");
    let episode_json = serde_json::json!({
        "scene": scene,
        "start": {"x": 4.8, "y": 3.76, "yaw": 0.0},
        "target": "toothbrush",
        "seed": 0,
        "task": "ios",
    });
    let dir = std::env::temp_dir().join(format!("cmar-unreachable-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("episode.json");
    std::fs::write(&file, episode_json.to_string()).unwrap();
    let r = episode(&["--episode", file.to_str().unwrap()]);
    assert_eq!(r["success"], false, "{r}");
    assert!(r["failure"].is_string(), "{r}");
    assert!(r["steps"].as_u64().unwrap() <= 50, "{r}");
    assert_eq!(r["spl"], 0.0);
}

#[test]
fn cmar_finds_a_fork_in_a_closed_kitchen_drawer_with_fewer_interactions_than_greedy() {
    // The fork lies in kitchen_drawer_2 of the open-plan kitchen / dining / living zone.
    // CMAR inspects the kitchen's storage area (the drawers, cabinets and fridge) and opens
    // the right drawer early; Greedy opens whatever is nearest.
    let base = ["--target", "fork", "--seed", "2"];
    let cmar = episode(&[&base[..], &["--planner", "cmar"]].concat());
    let greedy = episode(&[&base[..], &["--planner", "greedy"]].concat());
    println!("cmar {cmar}\ngreedy {greedy}");
    assert_eq!(cmar["success"], true, "{cmar}");
    let opened: Vec<&str> = cmar["opened"]
        .as_array()
        .expect("opened is a list")
        .iter()
        .filter_map(Value::as_str)
        .collect();
    assert!(opened.contains(&"kitchen_drawer_2"), "{cmar}");
    let oi = |v: &Value| v["oi"].as_u64().expect("oi is a count");
    assert!(oi(&cmar) < oi(&greedy), "cmar {cmar} vs greedy {greedy}");
}

#[test]
fn an_instruction_is_met_by_any_object_that_satisfies_it() {
    // Food in the fixture: the cereal inside the closed kitchen cabinet, the apple on the
    // counter (which MiniLM reads as the brand, so the robot does not accept it).
    let ask = "I am hungry, find me some food";
    for planner in ["cmar", "greedy"] {
        let r = episode(&["--instruction", ask, "--seed", "2", "--planner", planner]);
        assert_eq!(r["success"], true, "{planner}: {r}");
        let opened = opened(&r);
        assert!(opened.contains(&"kitchen_cabinet"), "{planner}: {r}");
    }
    // Not in config/instructions.toml and no --accept: refused, naming the fix.
    let out = Command::new(env!("CARGO_BIN_EXE_cmar"))
        .current_dir(repo())
        .args(["episode", "--instruction", "bring me a pen", "--json"])
        .output()
        .expect("cmar runs");
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("--accept"), "{err}");
}
