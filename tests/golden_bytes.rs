//! Golden bytes shared with Python: every message the pybullet bridge publishes or
//! reads, and the codec's sample of every schema (`sample_*`), encoded by the Rust codec
//! (bincode and JSON) and compared with the files under `tests/golden/`. The bridge's
//! tests (`sim_bridge/pybullet/tests/test_golden.py`) build their values by hand, and the
//! `cmar` package's (`python/tests/test_wire.py`) decode and re-encode every file, so the
//! sides agree byte for byte. `CMAR_BLESS=1 cargo test --test golden_bytes` rewrites the files.

use std::path::PathBuf;
use std::sync::Arc;

use cmar_msgs::codec::{decode, encode, Format};
use cmar_msgs::*;

fn stamped(tick: u64, seq: u64, source: &str, msg: Msg) -> Stamped {
    Stamped {
        tick,
        seq,
        source: source.into(),
        msg,
    }
}

/// The golden messages. `sim_bridge/pybullet/tests/test_golden.py` mirrors this list.
fn golden() -> Vec<(&'static str, Stamped)> {
    let intrinsics = Intrinsics::from_hfov(4, 3, 58f64.to_radians());
    let frame = CameraFrame {
        seq: 5,
        stamp: 1.5,
        intrinsics,
        camera_pose: Pose3 {
            translation: [1.0, -2.0, 1.06],
            rotation: [0.5, -0.5, 0.5, -0.5],
        },
        rgb: (0..36u8).map(|i| i.wrapping_mul(7)).collect(),
        depth: (0..12).map(|i| i as f32 * 0.25).collect(),
        segmentation: (0..12).map(|i| (i % 4) as u32).collect(),
        labels: vec![
            InstanceLabel {
                instance: 1,
                category: "fridge".into(),
                openable: true,
                open: false,
            },
            InstanceLabel {
                instance: 3,
                category: "mug".into(),
                openable: false,
                open: false,
            },
        ],
    };
    let detections = Detections {
        seq: 5,
        stamp: 1.5,
        width: 4,
        height: 3,
        detector: "ground-truth".into(),
        mask: (0..12).map(|i| [0, 1, 0, 3][i % 4]).collect(),
        detections: vec![
            Detection {
                id: 1,
                instance: Some(1),
                category: "fridge".into(),
                score: 1.0,
                bbox: [1, 0, 2, 3],
                openable: true,
                open: false,
            },
            Detection {
                id: 3,
                instance: None,
                category: "mug".into(),
                score: 0.75,
                bbox: [3, 0, 4, 3],
                openable: false,
                open: false,
            },
        ],
    };
    vec![
        (
            "camera_frame",
            stamped(15, 5, "sim", Msg::CameraFrame(Arc::new(frame))),
        ),
        (
            "detections",
            stamped(15, 5, "sim", Msg::Detections(Arc::new(detections))),
        ),
        (
            "odometry",
            stamped(
                7,
                7,
                "sim",
                Msg::Odometry(Odometry {
                    stamp: 0.7,
                    pose: Pose2::new(1.25, -2.5, 0.5),
                    linear: 0.35,
                    angular: -0.08,
                }),
            ),
        ),
        (
            "container_view",
            stamped(
                9,
                0,
                "sim",
                Msg::ContainerView(ContainerView {
                    stamp: 0.9,
                    container: 2,
                    opened: true,
                    objects: vec![ViewedObject {
                        instance: 10,
                        category: "spoon".into(),
                        bbox: Aabb3 {
                            min: [0.26, 1.28, 0.69],
                            max: [0.44, 1.32, 0.71],
                        },
                        relation: Relation::Inside,
                    }],
                }),
            ),
        ),
        (
            "task_request",
            stamped(
                0,
                0,
                "sim",
                Msg::TaskRequest(TaskRequest {
                    task: TaskKind::Ios,
                    target: TargetSpec::Category("toothbrush".into()),
                    step_limit: 50,
                }),
            ),
        ),
        (
            "tick_done",
            stamped(
                12,
                12,
                "sim",
                Msg::TickDone(TickDone {
                    node: "sim".into(),
                    counts: vec![
                        ("cmar/fetch/sensors/head_camera/frame".into(), 1),
                        ("cmar/fetch/sensors/odom".into(), 1),
                    ],
                }),
            ),
        ),
        (
            "head_command",
            stamped(
                12,
                2,
                "actuation",
                Msg::HeadCommand(HeadCommand {
                    pan: 0.25,
                    tilt: -0.35,
                    torso: 0.125,
                }),
            ),
        ),
        (
            "joint_state",
            stamped(
                12,
                9,
                "sim",
                Msg::JointState(JointState {
                    stamp: 1.2,
                    pan: 0.25,
                    tilt: 0.5,
                    torso: 0.0625,
                }),
            ),
        ),
        (
            "cmd_vel",
            stamped(
                11,
                4,
                "actuation",
                Msg::CmdVel(CmdVel {
                    linear: 0.5,
                    angular: -1.25,
                }),
            ),
        ),
        (
            "articulate",
            stamped(
                20,
                1,
                "actuation",
                Msg::Articulate(Articulate {
                    instance: 40,
                    action: ArticulateAction::Open,
                }),
            ),
        ),
        (
            "task_status_done",
            stamped(
                30,
                2,
                "reasoning",
                Msg::TaskStatus(TaskStatus {
                    state: TaskState::Done { instance: Some(40) },
                    steps: 11,
                    reasoner_calls: 0,
                    tokens: 0,
                    fallbacks: 0,
                }),
            ),
        ),
        (
            "task_status_failed",
            stamped(
                31,
                3,
                "reasoning",
                Msg::TaskStatus(TaskStatus {
                    state: TaskState::Failed("step limit".into()),
                    steps: 50,
                    reasoner_calls: 2,
                    tokens: 1234,
                    fallbacks: 1,
                }),
            ),
        ),
        (
            "sim_control_reset",
            stamped(
                0,
                0,
                "supervisor",
                Msg::SimControl(SimControl::Reset {
                    episode_json: "{\"seed\": 2}".into(),
                }),
            ),
        ),
        (
            "sim_reply_error",
            stamped(
                3,
                0,
                "sim",
                Msg::SimReply(SimReply::Error(
                    "start: the robot's footprint collides".into(),
                )),
            ),
        ),
        (
            "ground_truth",
            stamped(
                698,
                0,
                "sim",
                Msg::GroundTruth(GroundTruth {
                    tick: 698,
                    robot: Pose2::new(6.4, 9.0, 1.5),
                    distance_travelled: 21.94,
                    object_interactions: 4,
                    seen: vec!["bathroom_cabinet".into(), "toothbrush".into()],
                    target_seen: true,
                    shortest_path: Some(10.66),
                    collisions: 0,
                    opened: vec!["door_bathroom".into()],
                    finished: true,
                }),
            ),
        ),
    ]
}

/// The golden messages, and the codec's sample of every schema (`sample_<schema>`), so
/// that the Python package's registry-driven codec is held to every schema.
fn golden_and_samples() -> Vec<(String, Stamped)> {
    let mut all: Vec<(String, Stamped)> = golden()
        .into_iter()
        .map(|(n, s)| (n.to_string(), s))
        .collect();
    for schema in Schema::ALL {
        let name = schema.name().trim_start_matches("cmar.");
        let mut snake = String::from("sample");
        for c in name.chars() {
            if c.is_uppercase() {
                snake.push('_');
            }
            snake.push(c.to_ascii_lowercase());
        }
        all.push((snake, cmar_msgs::samples::stamped(schema)));
    }
    all
}

fn dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/golden")
}

#[test]
fn rust_encodings_match_the_golden_files_and_decode_back() {
    let bless = std::env::var_os("CMAR_BLESS").is_some();
    let mut mismatches = Vec::new();
    for (name, msg) in golden_and_samples() {
        for (format, ext) in [(Format::Bincode, "bin"), (Format::Json, "json")] {
            let (enc, bytes) = encode(&msg, format).expect("golden messages encode");
            let back = decode(&enc.to_string(), &bytes, Some(msg.msg.schema()))
                .expect("an encoded golden message decodes");
            assert_eq!(back, msg, "{name}.{ext} does not round-trip");
            let path = dir().join(format!("{name}.{ext}"));
            if bless {
                std::fs::create_dir_all(dir()).expect("tests/golden is writable");
                std::fs::write(&path, &bytes).expect("a golden file is writable");
                continue;
            }
            match std::fs::read(&path) {
                Ok(golden) if golden == bytes => {
                    // The committed file decodes to the same value too.
                    let from_file = decode(&enc.to_string(), &golden, Some(msg.msg.schema()))
                        .expect("the golden file decodes");
                    assert_eq!(from_file, msg);
                }
                Ok(_) => mismatches.push(format!("{name}.{ext} differs")),
                Err(e) => mismatches.push(format!(
                    "{}: {e} (run with CMAR_BLESS=1 to write it)",
                    path.display()
                )),
            }
        }
    }
    assert!(mismatches.is_empty(), "golden files: {mismatches:?}");
}

fn named(name: &str) -> Stamped {
    golden()
        .into_iter()
        .find(|(n, _)| *n == name)
        .map(|(_, s)| s)
        .expect("a golden message of that name")
}

#[test]
fn the_bincode_layout_is_the_documented_one() {
    // The envelope the Python side writes by hand: tick, seq, source length, source.
    let (_, bytes) = encode(&named("odometry"), Format::Bincode).expect("odometry encodes");
    assert_eq!(&bytes[0..8], &7u64.to_le_bytes());
    assert_eq!(&bytes[8..16], &7u64.to_le_bytes());
    assert_eq!(&bytes[16..24], &3u64.to_le_bytes());
    assert_eq!(&bytes[24..27], b"sim");
    // An enum is a u32 variant index: Articulate{instance u32, action Open = 0}.
    let (_, bytes) = encode(&named("articulate"), Format::Bincode).expect("articulate encodes");
    let body = &bytes[8 + 8 + 8 + "actuation".len()..];
    assert_eq!(body, [40u32.to_le_bytes(), 0u32.to_le_bytes()].concat());
}
