//! One well-formed message of every schema, with every container non-empty and every
//! option filled, so that every length prefix and tag of the layout appears in its bytes;
//! and, for the schemas that have invariants, messages that break each one. The fuzzer,
//! the codec's tests and the end-to-end garbage test start from these.

use std::sync::Arc;

use crate::geometry::{Aabb3, Pose2, Pose3};
use crate::keys::Schema;
use crate::msg::{Msg, Stamped};
use crate::types::*;

fn frame() -> CameraFrame {
    let (w, h) = (6, 4);
    let n = w * h;
    CameraFrame {
        seq: 12,
        stamp: 1.25,
        intrinsics: Intrinsics::from_hfov(w as u32, h as u32, 1.0),
        camera_pose: Pose3 {
            translation: [1.0, 2.0, 1.1],
            rotation: [0.0, 0.0, 0.0, 1.0],
        },
        rgb: (0..3 * n).map(|i| i as u8).collect(),
        depth: (0..n).map(|i| 0.5 + i as f32 * 0.1).collect(),
        segmentation: (0..n).map(|i| (i % 3) as u32).collect(),
        labels: vec![
            InstanceLabel {
                instance: 1,
                category: "cabinet".into(),
                openable: true,
                open: false,
            },
            InstanceLabel {
                instance: 2,
                category: "mug".into(),
                openable: false,
                open: false,
            },
        ],
    }
}

fn detections() -> Detections {
    let (w, h) = (6u32, 4u32);
    Detections {
        seq: 12,
        stamp: 1.25,
        width: w,
        height: h,
        detector: "ground-truth".into(),
        mask: (0..w * h).map(|i| i % 3).collect(),
        detections: vec![
            Detection {
                id: 1,
                instance: Some(1),
                category: "cabinet".into(),
                score: 1.0,
                bbox: [0, 0, 6, 4],
                openable: true,
                open: false,
            },
            Detection {
                id: 2,
                instance: None,
                category: "mug".into(),
                score: 0.5,
                bbox: [1, 0, 6, 4],
                openable: false,
                open: false,
            },
        ],
    }
}

fn bbox() -> Aabb3 {
    Aabb3 {
        min: [0.0, 0.5, 0.0],
        max: [0.4, 0.9, 0.8],
    }
}

fn bev() -> BevMap {
    BevMap {
        stamp: 2.0,
        resolution: 0.05,
        origin: [-1.0, -2.0],
        width: 4,
        height: 3,
        cells: vec![0, 1, 2, 1, 1, 1, 0, 2, 2, 1, 0, 0],
    }
}

/// A well-formed message of `schema`.
pub fn sample(schema: Schema) -> Msg {
    match schema {
        Schema::CameraFrame => Msg::CameraFrame(Arc::new(frame())),
        Schema::Detections => Msg::Detections(Arc::new(detections())),
        Schema::Odometry => Msg::Odometry(Odometry {
            stamp: 0.7,
            pose: Pose2::new(1.0, -2.0, 0.5),
            linear: 0.25,
            angular: -0.1,
        }),
        Schema::ContainerView => Msg::ContainerView(ContainerView {
            stamp: 3.0,
            container: 7,
            opened: true,
            objects: vec![ViewedObject {
                instance: 9,
                category: "fork".into(),
                bbox: bbox(),
                relation: Relation::Inside,
            }],
        }),
        Schema::ObjectObservations => Msg::ObjectObservations(ObjectObservations {
            stamp: 3.5,
            robot: Pose2::new(0.5, 0.5, 1.0),
            objects: vec![ObservedObject {
                instance: 4,
                category: "sofa".into(),
                bbox: bbox(),
                openable: false,
                open: false,
                pixels: 120,
                seen: true,
            }],
            container_view: Some((7, true)),
        }),
        Schema::BevMap => Msg::BevMap(Arc::new(bev())),
        Schema::MapTopology => Msg::MapTopology(Arc::new(MapTopology {
            stamp: 4.0,
            nodes: vec![
                GraphNode {
                    id: 0,
                    position: [0.0, 0.0],
                    room: Some(1),
                },
                GraphNode {
                    id: 1,
                    position: [1.0, 0.0],
                    room: None,
                },
            ],
            edges: vec![GraphEdge {
                a: 0,
                b: 1,
                length: 1.0,
            }],
            rooms: vec![MapRoom {
                id: 1,
                centre: [0.5, 0.5],
                nodes: vec![0],
            }],
            frontiers: vec![Frontier {
                id: 3,
                centre: [2.0, 1.0],
                cells: 14,
                kind: FrontierKind::LeadingOut,
                room: Some(1),
            }],
            object_nodes: vec![(4, 0)],
            explored_fraction: 0.4,
        })),
        Schema::PathRequest => Msg::PathRequest(PathRequest {
            from: [0.0, 1.0],
            goal: PathGoal::Point([2.0, 3.0]),
        }),
        Schema::PathReply => Msg::PathReply(PathReply {
            length: Some(3.5),
            waypoints: vec![[0.0, 1.0], [2.0, 3.0]],
            reaches: true,
        }),
        Schema::PlanDecision => Msg::PlanDecision(PlanDecision {
            step: 2,
            action: "explore".into(),
            reason: "kitchen first".into(),
        }),
        Schema::SceneGraph => Msg::SceneGraph(Arc::new(SceneGraphMsg {
            step: 3,
            rooms: vec![SceneGraphRoom {
                id: Some(1),
                label: "kitchen".into(),
                areas: vec![0],
            }],
            areas: vec![SceneGraphArea {
                id: 0,
                room: Some(1),
                function: Some("cooking".into()),
                reason: "stove and counter".into(),
                containers: vec![7],
                others: vec![8],
            }],
            support: vec![(9, 7)],
            moved: 1,
            missing: 0,
            new: 2,
        })),
        Schema::ActuationGoal => Msg::ActuationGoal(ActuationGoal {
            id: 5,
            kind: GoalKind::Navigate {
                target: [1.0, 2.0],
                tolerance: 0.2,
            },
        }),
        Schema::CmdVel => Msg::CmdVel(CmdVel {
            linear: 0.4,
            angular: -0.3,
        }),
        Schema::Articulate => Msg::Articulate(Articulate {
            instance: 7,
            action: ArticulateAction::Open,
        }),
        Schema::ActuationStatus => Msg::ActuationStatus(ActuationStatus {
            goal_id: 5,
            state: GoalState::Failed("blocked".into()),
            driven: 1.5,
        }),
        Schema::TaskRequest => Msg::TaskRequest(TaskRequest {
            task: TaskKind::Ios,
            target: TargetSpec::Category("mug".into()),
            step_limit: 30,
        }),
        Schema::TaskStatus => Msg::TaskStatus(TaskStatus {
            state: TaskState::Done { instance: Some(9) },
            steps: 4,
            reasoner_calls: 3,
            tokens: 1200,
            fallbacks: 1,
        }),
        Schema::SimControl => Msg::SimControl(SimControl::Reset {
            episode_json: "{}".into(),
        }),
        Schema::SimReply => Msg::SimReply(SimReply::Error("no such house".into())),
        Schema::GroundTruth => Msg::GroundTruth(GroundTruth {
            tick: 40,
            robot: Pose2::new(1.0, 1.0, 0.0),
            distance_travelled: 5.0,
            object_interactions: 2,
            seen: vec!["mug_1".into()],
            target_seen: true,
            shortest_path: Some(4.0),
            collisions: 0,
            opened: vec!["cabinet_2".into()],
            finished: true,
        }),
        Schema::Blob => Msg::Blob(Blob {
            bytes: vec![1, 2, 3, 4].into(),
        }),
        Schema::HeadCommand => Msg::HeadCommand(HeadCommand {
            pan: 0.3,
            tilt: -0.35,
            torso: 0.2,
        }),
        Schema::JointState => Msg::JointState(JointState {
            stamp: 12.5,
            pan: 0.3,
            tilt: -0.35,
            torso: 0.2,
        }),
        Schema::NodeMemory => Msg::NodeMemory(NodeMemory {
            node: "reasoning".into(),
            version: 1,
            saved_unix_ms: 1_766_000_000_000,
            bytes: vec![9, 8, 7].into(),
        }),
        Schema::Safety => Msg::Safety(Safety {
            stamp: 12.5,
            stopped: true,
            reason: "operator".into(),
        }),
        Schema::TickDone => Msg::TickDone(TickDone {
            node: "sim".into(),
            counts: vec![("cmar/r/sensors/odom".into(), 1)],
        }),
    }
}

/// `sample(schema)` in its envelope.
pub fn stamped(schema: Schema) -> Stamped {
    Stamped {
        tick: 40,
        seq: 2,
        source: "sim".into(),
        msg: sample(schema),
    }
}

/// Messages of `schema` that decode but break one of its invariants, each with a
/// fragment of the reason the codec must give.
pub fn broken(schema: Schema) -> Vec<(Msg, &'static str)> {
    let nan = f64::NAN;
    match schema {
        Schema::CameraFrame => {
            let mut short = frame();
            short.depth.modify(|d| {
                d.pop();
            });
            let mut wide = frame();
            wide.intrinsics.width += 1;
            let mut nan_depth = frame();
            nan_depth.depth.modify(|d| d[3] = f32::NAN);
            let mut nan_pose = frame();
            nan_pose.camera_pose.translation[1] = nan;
            vec![
                (Msg::CameraFrame(Arc::new(short)), "depth has 23 pixels"),
                (Msg::CameraFrame(Arc::new(wide)), "expected"),
                (Msg::CameraFrame(Arc::new(nan_depth)), "depth[3]"),
                (
                    Msg::CameraFrame(Arc::new(nan_pose)),
                    "translation[1] is NaN",
                ),
            ]
        }
        Schema::Detections => {
            let mut short = detections();
            short.mask.modify(|m| {
                m.pop();
            });
            let mut box_out = detections();
            box_out.detections[0].bbox = [0, 0, 7, 4];
            let mut twice = detections();
            twice.detections[1].id = 1;
            let mut score = detections();
            score.detections[1].score = f32::NAN;
            vec![
                (Msg::Detections(Arc::new(short)), "mask has 23 pixels"),
                (Msg::Detections(Arc::new(box_out)), "outside the 6x4 image"),
                (Msg::Detections(Arc::new(twice)), "appears twice"),
                (Msg::Detections(Arc::new(score)), "score is NaN"),
            ]
        }
        Schema::Odometry => vec![(
            Msg::Odometry(Odometry {
                stamp: 0.7,
                pose: Pose2::new(1.0, nan, 0.5),
                linear: 0.0,
                angular: 0.0,
            }),
            "pose[1] is NaN",
        )],
        Schema::BevMap => {
            let mut short = bev();
            short.cells.pop();
            let mut nan_res = bev();
            nan_res.resolution = nan;
            vec![
                (Msg::BevMap(Arc::new(short)), "expected 4x3 = 12"),
                (Msg::BevMap(Arc::new(nan_res)), "resolution is NaN"),
            ]
        }
        Schema::ContainerView => {
            let Msg::ContainerView(mut v) = sample(schema) else {
                unreachable!()
            };
            v.objects[0].bbox.max[2] = f64::INFINITY;
            vec![(Msg::ContainerView(v), "bbox.max[2] is inf")]
        }
        Schema::ObjectObservations => {
            let Msg::ObjectObservations(mut o) = sample(schema) else {
                unreachable!()
            };
            o.robot.yaw = nan;
            vec![(Msg::ObjectObservations(o), "robot[2] is NaN")]
        }
        Schema::MapTopology => {
            let mut t = MapTopology::default();
            t.edges.push(GraphEdge {
                a: 0,
                b: 1,
                length: nan,
            });
            vec![(Msg::MapTopology(Arc::new(t)), "edges[0].length is NaN")]
        }
        Schema::PathRequest => vec![(
            Msg::PathRequest(PathRequest {
                from: [nan, 0.0],
                goal: PathGoal::Object(3),
            }),
            "from[0] is NaN",
        )],
        Schema::PathReply => vec![(
            Msg::PathReply(PathReply {
                length: Some(nan),
                waypoints: Vec::new(),
                reaches: false,
            }),
            "length is NaN",
        )],
        Schema::ActuationGoal => vec![(
            Msg::ActuationGoal(ActuationGoal {
                id: 1,
                kind: GoalKind::Turn { angle: nan },
            }),
            "angle is NaN",
        )],
        Schema::CmdVel => vec![
            (
                Msg::CmdVel(CmdVel {
                    linear: nan,
                    angular: 0.0,
                }),
                "linear is NaN",
            ),
            (
                Msg::CmdVel(CmdVel {
                    linear: 0.0,
                    angular: -9.0,
                }),
                "over the base's",
            ),
        ],
        Schema::ActuationStatus => vec![(
            Msg::ActuationStatus(ActuationStatus {
                goal_id: 1,
                state: GoalState::Active,
                driven: nan,
            }),
            "driven is NaN",
        )],
        Schema::GroundTruth => vec![(
            Msg::GroundTruth(GroundTruth {
                distance_travelled: f64::NEG_INFINITY,
                ..GroundTruth::default()
            }),
            "distance_travelled is -inf",
        )],
        Schema::HeadCommand => vec![
            (
                Msg::HeadCommand(HeadCommand {
                    pan: 0.0,
                    tilt: 2.0,
                    torso: 0.0,
                }),
                "tilt 2 outside the joint's range",
            ),
            (
                Msg::HeadCommand(HeadCommand {
                    pan: nan,
                    tilt: 0.0,
                    torso: 0.0,
                }),
                "head[0] is NaN",
            ),
        ],
        Schema::JointState => vec![(
            Msg::JointState(JointState {
                stamp: 1.0,
                pan: 0.0,
                tilt: 0.0,
                torso: f64::INFINITY,
            }),
            "joints[2] is inf",
        )],
        Schema::Safety => vec![(
            Msg::Safety(Safety {
                stamp: nan,
                stopped: true,
                reason: String::new(),
            }),
            "stamp is NaN",
        )],
        Schema::NodeMemory => vec![(
            Msg::NodeMemory(NodeMemory {
                node: String::new(),
                version: 1,
                saved_unix_ms: 0,
                bytes: Default::default(),
            }),
            "node is empty",
        )],
        Schema::PlanDecision
        | Schema::SceneGraph
        | Schema::Articulate
        | Schema::TaskRequest
        | Schema::TaskStatus
        | Schema::SimControl
        | Schema::SimReply
        | Schema::Blob
        | Schema::TickDone => Vec::new(),
    }
}
