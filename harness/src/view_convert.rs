//! What `cmar view` shows, as pure data: cmar messages turned into Foxglove's well-known
//! schemas (`RawImage`, `Grid`, `SceneUpdate`, `FrameTransforms`, `PosesInFrame`, `Log`,
//! `CameraCalibration`). No zenoh and no server here: [`ViewState::update`] takes one
//! decoded message and returns what to log on which channel, so the conversion is tested
//! without a network.
//!
//! Some panels need more than one message: the F3DSG names containers by instance, and
//! their boxes come from perception; room names come from the F3DSG and room centres
//! from mapping. The state keeps the latest of each, so a panel is redrawn whenever any
//! of its inputs changes.

use std::collections::{BTreeMap, HashMap};

use cmar_msgs::{
    Aabb3, ActuationGoal, ActuationStatus, BevMap, CameraFrame, FrontierKind, GoalKind, GoalState,
    MapTopology, Msg, ObjectObservations, Odometry, PlanDecision, Pose2, Pose3, Safety,
    SceneGraphMsg, TargetSpec, TaskRequest, TaskState, TaskStatus,
};
use foxglove::messages::{
    line_primitive, log, packed_element_field, scene_entity_deletion, CameraCalibration, Color,
    CubePrimitive, FrameTransform, FrameTransforms, Grid, LinePrimitive, Log, PackedElementField,
    Point3, Pose, PosesInFrame, Quaternion, RawImage, SceneEntity, SceneEntityDeletion,
    SceneUpdate, SpherePrimitive, TextPrimitive, Timestamp, Vector2, Vector3,
};

/// The fixed frame every scene, grid and path is drawn in.
pub const MAP_FRAME: &str = "map";
/// The robot base, placed by odometry.
pub const BASE_FRAME: &str = "base_link";
/// The head camera's optical frame (x right, y down, z forward), placed by each frame's pose.
pub const CAMERA_FRAME: &str = "head_camera_rgb_optical_frame";

/// The channels `cmar view` advertises; each [`Out`] says which it goes on.
pub mod topics {
    pub const RGB: &str = "/camera/rgb";
    pub const DEPTH: &str = "/camera/depth";
    pub const CALIBRATION: &str = "/camera/calibration";
    pub const TF: &str = "/tf";
    pub const PATH: &str = "/robot/path";
    pub const BEV: &str = "/map/bev";
    pub const GRAPH: &str = "/map/graph";
    pub const ROOMS: &str = "/map/rooms";
    pub const FRONTIERS: &str = "/map/frontiers";
    pub const F3DSG: &str = "/f3dsg";
    pub const OBJECTS: &str = "/perception/objects";
    pub const GOAL: &str = "/actuation/goal";
    pub const DECISIONS: &str = "/planner/decisions";
    pub const STATUS: &str = "/status";
    /// Every channel, in the order they are advertised.
    pub const ALL: [&str; 14] = [
        RGB,
        DEPTH,
        CALIBRATION,
        TF,
        PATH,
        BEV,
        GRAPH,
        ROOMS,
        FRONTIERS,
        F3DSG,
        OBJECTS,
        GOAL,
        DECISIONS,
        STATUS,
    ];
}

/// One message to log, with the channel it belongs on.
#[derive(Debug, Clone, PartialEq)]
pub enum Out {
    Image(&'static str, RawImage),
    Calibration(CameraCalibration),
    Grid(Grid),
    Scene(&'static str, SceneUpdate),
    Transforms(FrameTransforms),
    Path(PosesInFrame),
    Log(&'static str, Log),
}

impl Out {
    /// The channel's topic.
    pub fn topic(&self) -> &'static str {
        match self {
            Out::Image(t, _) | Out::Scene(t, _) | Out::Log(t, _) => t,
            Out::Calibration(_) => topics::CALIBRATION,
            Out::Grid(_) => topics::BEV,
            Out::Transforms(_) => topics::TF,
            Out::Path(_) => topics::PATH,
        }
    }
}

/// A robot pose is added to the path once it is this far from the last one (m).
const PATH_STEP: f64 = 0.05;
/// The path keeps at most this many poses; the oldest half is thinned beyond it.
const PATH_MAX: usize = 20_000;

/// Everything the view remembers between messages.
#[derive(Debug, Default)]
pub struct ViewState {
    /// Latest stamp seen on any input (seconds of the robot's clock).
    clock: f64,
    objects: BTreeMap<u32, ObjectSummary>,
    topology: Option<std::sync::Arc<MapTopology>>,
    graph: Option<std::sync::Arc<SceneGraphMsg>>,
    path: Vec<[f64; 2]>,
    last_goal_state: HashMap<u64, String>,
    last_task: Option<TaskStatus>,
}

/// What the view keeps of one object perception reported.
#[derive(Debug, Clone, PartialEq)]
struct ObjectSummary {
    category: String,
    bbox: Aabb3,
    seen: bool,
    open: bool,
}

impl ViewState {
    pub fn new() -> Self {
        Self::default()
    }

    /// The Foxglove messages one cmar message on `suffix` (the key under the robot's
    /// root, e.g. `map/bev`) turns into. Messages the view does not draw give nothing.
    pub fn update(&mut self, suffix: &str, msg: &Msg) -> Vec<Out> {
        match msg {
            Msg::CameraFrame(f) => self.camera(f),
            Msg::Odometry(o) => self.odometry(o),
            Msg::BevMap(m) => {
                self.tick(m.stamp);
                grid(m, self.now()).map(Out::Grid).into_iter().collect()
            }
            Msg::MapTopology(t) => {
                self.tick(t.stamp);
                self.topology = Some(t.clone());
                let mut out = vec![self.graph_scene(), self.frontier_scene()];
                out.push(self.room_scene());
                out
            }
            Msg::ObjectObservations(o) => self.observations(o),
            Msg::SceneGraph(g) => {
                self.graph = Some(g.clone());
                vec![self.f3dsg_scene(), self.room_scene()]
            }
            Msg::PlanDecision(d) => vec![Out::Log(topics::DECISIONS, self.decision(d))],
            Msg::ActuationGoal(g) => self.goal(g),
            Msg::ActuationStatus(s) => self.actuation_status(s),
            Msg::TaskRequest(r) => vec![Out::Log(topics::STATUS, self.task_request(r))],
            Msg::TaskStatus(s) => self.task_status(s),
            Msg::Safety(s) => vec![Out::Log(topics::STATUS, self.safety(suffix, s))],
            _ => Vec::new(),
        }
    }

    fn tick(&mut self, stamp: f64) {
        if stamp.is_finite() && stamp > self.clock {
            self.clock = stamp;
        }
    }

    fn now(&self) -> Timestamp {
        timestamp(self.clock)
    }

    fn camera(&mut self, f: &CameraFrame) -> Vec<Out> {
        self.tick(f.stamp);
        let t = timestamp(f.stamp);
        let (w, h) = (f.intrinsics.width, f.intrinsics.height);
        let mut out = vec![
            Out::Transforms(FrameTransforms {
                transforms: vec![frame_transform(t, CAMERA_FRAME, &f.camera_pose)],
            }),
            Out::Image(
                topics::RGB,
                RawImage {
                    timestamp: Some(t),
                    frame_id: CAMERA_FRAME.into(),
                    width: w,
                    height: h,
                    encoding: "rgb8".into(),
                    step: 3 * w,
                    data: f.rgb.clone(),
                },
            ),
            Out::Calibration(calibration(f, t)),
        ];
        if !f.depth.is_empty() {
            out.push(Out::Image(
                topics::DEPTH,
                RawImage {
                    timestamp: Some(t),
                    frame_id: CAMERA_FRAME.into(),
                    width: w,
                    height: h,
                    encoding: "16UC1".into(),
                    step: 2 * w,
                    data: depth_millimetres(&f.depth).into(),
                },
            ));
        }
        out
    }

    fn odometry(&mut self, o: &Odometry) -> Vec<Out> {
        self.tick(o.stamp);
        let t = timestamp(o.stamp);
        let base = base_pose(&o.pose);
        let mut out = vec![Out::Transforms(FrameTransforms {
            transforms: vec![frame_transform(t, BASE_FRAME, &base)],
        })];
        let moved = self
            .path
            .last()
            .is_none_or(|p| o.pose.distance_to(*p) >= PATH_STEP);
        if moved {
            self.path.push(o.pose.xy());
            if self.path.len() > PATH_MAX {
                // Thin the older half to every other pose, so a long run keeps its shape.
                let half = self.path.len() / 2;
                let mut kept: Vec<[f64; 2]> =
                    self.path[..half].iter().step_by(2).copied().collect();
                kept.extend_from_slice(&self.path[half..]);
                self.path = kept;
            }
            out.push(Out::Path(PosesInFrame {
                timestamp: Some(t),
                frame_id: MAP_FRAME.into(),
                poses: self
                    .path
                    .iter()
                    .map(|p| pose([p[0], p[1], 0.02], [0.0, 0.0, 0.0, 1.0]))
                    .collect(),
            }));
        }
        out
    }

    fn observations(&mut self, o: &ObjectObservations) -> Vec<Out> {
        self.tick(o.stamp);
        let mut entities = Vec::new();
        for obj in &o.objects {
            let summary = ObjectSummary {
                category: obj.category.clone(),
                bbox: obj.bbox,
                seen: obj.seen || self.objects.get(&obj.instance).is_some_and(|s| s.seen),
                open: obj.open,
            };
            if self.objects.get(&obj.instance) == Some(&summary) {
                continue;
            }
            let colour = if summary.seen {
                rgba(0.2, 0.6, 1.0, 0.35)
            } else {
                rgba(0.6, 0.6, 0.6, 0.2)
            };
            let mut e = entity(self.now(), format!("object-{}", obj.instance));
            e.cubes.push(cube(&summary.bbox, colour));
            e.texts.push(text(
                top_of(&summary.bbox, 0.05),
                format!(
                    "{} {}{}",
                    summary.category,
                    obj.instance,
                    if summary.open { " (open)" } else { "" }
                ),
                10.0,
            ));
            self.objects.insert(obj.instance, summary);
            entities.push(e);
        }
        let mut out = Vec::new();
        if !entities.is_empty() {
            out.push(Out::Scene(
                topics::OBJECTS,
                SceneUpdate {
                    deletions: Vec::new(),
                    entities,
                },
            ));
        }
        // Containers of the F3DSG move with their boxes.
        if self.graph.is_some() && !out.is_empty() {
            out.push(self.f3dsg_scene());
        }
        out
    }

    /// The Voronoi graph: nodes coloured by their room, edges as one line list.
    fn graph_scene(&self) -> Out {
        let mut e = entity(self.now(), "voronoi".into());
        if let Some(t) = &self.topology {
            let at: HashMap<u32, [f64; 2]> = t.nodes.iter().map(|n| (n.id, n.position)).collect();
            let mut points = Vec::new();
            for edge in &t.edges {
                if let (Some(a), Some(b)) = (at.get(&edge.a), at.get(&edge.b)) {
                    points.push(point(a[0], a[1], 0.03));
                    points.push(point(b[0], b[1], 0.03));
                }
            }
            e.lines.push(LinePrimitive {
                r#type: line_primitive::Type::LineList as i32,
                pose: Some(identity()),
                thickness: 0.03,
                scale_invariant: false,
                points,
                color: Some(rgba(0.3, 0.3, 0.3, 0.8)),
                colors: Vec::new(),
                indices: Vec::new(),
            });
            for n in &t.nodes {
                e.spheres.push(SpherePrimitive {
                    pose: Some(pose(
                        [n.position[0], n.position[1], 0.03],
                        [0.0, 0.0, 0.0, 1.0],
                    )),
                    size: Some(Vector3 {
                        x: 0.1,
                        y: 0.1,
                        z: 0.1,
                    }),
                    color: Some(match n.room {
                        Some(r) => palette(r, 0.9),
                        None => rgba(0.5, 0.5, 0.5, 0.9),
                    }),
                });
            }
        }
        replace_all(topics::GRAPH, vec![e])
    }

    fn frontier_scene(&self) -> Out {
        let mut entities = Vec::new();
        if let Some(t) = &self.topology {
            for f in &t.frontiers {
                let mut e = entity(self.now(), format!("frontier-{}", f.id));
                let size = (0.15 + 0.01 * f.cells as f64).min(0.6);
                let colour = match f.kind {
                    FrontierKind::LeadingOut => rgba(1.0, 0.5, 0.0, 0.9),
                    FrontierKind::Within => rgba(1.0, 0.85, 0.0, 0.9),
                };
                e.spheres.push(SpherePrimitive {
                    pose: Some(pose([f.centre[0], f.centre[1], 0.1], [0.0, 0.0, 0.0, 1.0])),
                    size: Some(Vector3 {
                        x: size,
                        y: size,
                        z: size,
                    }),
                    color: Some(colour),
                });
                e.texts.push(text(
                    [f.centre[0], f.centre[1], 0.4],
                    format!("frontier {}", f.id),
                    10.0,
                ));
                entities.push(e);
            }
        }
        replace_all(topics::FRONTIERS, entities)
    }

    /// Room labels at mapping's room centres, named by the F3DSG once it has them.
    fn room_scene(&self) -> Out {
        let mut entities = Vec::new();
        if let Some(t) = &self.topology {
            let names: HashMap<u32, &str> = self
                .graph
                .iter()
                .flat_map(|g| g.rooms.iter())
                .filter_map(|r| r.id.map(|id| (id, r.label.as_str())))
                .collect();
            for room in &t.rooms {
                let mut e = entity(self.now(), format!("room-{}", room.id));
                let label = match names.get(&room.id) {
                    Some(name) => format!("room {}: {}", room.id, name),
                    None => format!("room {}", room.id),
                };
                let mut t = text([room.centre[0], room.centre[1], 1.2], label, 16.0);
                t.color = Some(palette(room.id, 1.0));
                e.texts.push(t);
                entities.push(e);
            }
        }
        replace_all(topics::ROOMS, entities)
    }

    /// The F3DSG's functional areas: every container a box in its area's colour, the
    /// other members smaller, and the area's function written above its containers.
    fn f3dsg_scene(&self) -> Out {
        let mut entities = Vec::new();
        if let Some(g) = &self.graph {
            for area in &g.areas {
                let mut e = entity(self.now(), format!("area-{}", area.id));
                let colour = palette(area.id, 0.55);
                let mut extent = Aabb3::empty();
                for id in &area.containers {
                    if let Some(obj) = self.objects.get(id) {
                        e.cubes.push(cube(&obj.bbox, colour));
                        extent = extent.union(&obj.bbox);
                    }
                }
                for id in &area.others {
                    if let Some(obj) = self.objects.get(id) {
                        let c = obj.bbox.centre();
                        e.spheres.push(SpherePrimitive {
                            pose: Some(pose(c, [0.0, 0.0, 0.0, 1.0])),
                            size: Some(Vector3 {
                                x: 0.08,
                                y: 0.08,
                                z: 0.08,
                            }),
                            color: Some(palette(area.id, 1.0)),
                        });
                    }
                }
                if !extent.is_empty() {
                    let label = format!(
                        "area {}: {} ({} containers)",
                        area.id,
                        area.function.as_deref().unwrap_or("single container"),
                        area.containers.len()
                    );
                    e.texts.push(text(top_of(&extent, 0.3), label, 12.0));
                }
                e.metadata.push(foxglove::messages::KeyValuePair {
                    key: "reason".into(),
                    value: area.reason.clone(),
                });
                entities.push(e);
            }
        }
        replace_all(topics::F3DSG, entities)
    }

    fn decision(&self, d: &PlanDecision) -> Log {
        log_line(
            self.now(),
            log::Level::Info,
            "planner",
            format!("step {}: {} — {}", d.step, d.action, d.reason),
        )
    }

    fn goal(&self, g: &ActuationGoal) -> Vec<Out> {
        let target = match &g.kind {
            GoalKind::Navigate { target, .. } => Some([target[0], target[1], 0.0]),
            GoalKind::Reach { instance } | GoalKind::Open { instance } => {
                self.objects.get(instance).map(|o| o.bbox.centre())
            }
            GoalKind::Turn { .. } | GoalKind::Stop => None,
        };
        let mut e = entity(self.now(), "goal".into());
        if let Some(p) = target {
            e.spheres.push(SpherePrimitive {
                pose: Some(pose([p[0], p[1], p[2].max(0.1)], [0.0, 0.0, 0.0, 1.0])),
                size: Some(Vector3 {
                    x: 0.25,
                    y: 0.25,
                    z: 0.25,
                }),
                color: Some(rgba(0.9, 0.1, 0.9, 0.9)),
            });
            e.texts.push(text(
                [p[0], p[1], p[2].max(0.1) + 0.3],
                goal_label(&g.kind),
                12.0,
            ));
        }
        vec![
            replace_all(topics::GOAL, vec![e]),
            Out::Log(
                topics::STATUS,
                log_line(
                    self.now(),
                    log::Level::Debug,
                    "actuation",
                    format!("goal {}: {}", g.id, goal_label(&g.kind)),
                ),
            ),
        ]
    }

    /// A goal's status is logged when it changes, not on every tick.
    fn actuation_status(&mut self, s: &ActuationStatus) -> Vec<Out> {
        let state = match &s.state {
            GoalState::Active => "active".to_string(),
            GoalState::Succeeded => "succeeded".to_string(),
            GoalState::Failed(why) => format!("failed: {why}"),
        };
        if self.last_goal_state.get(&s.goal_id) == Some(&state) {
            return Vec::new();
        }
        self.last_goal_state.insert(s.goal_id, state.clone());
        let level = match s.state {
            GoalState::Failed(_) => log::Level::Warning,
            _ => log::Level::Debug,
        };
        vec![Out::Log(
            topics::STATUS,
            log_line(
                self.now(),
                level,
                "actuation",
                format!("goal {} {state} after {:.2} m", s.goal_id, s.driven),
            ),
        )]
    }

    fn task_request(&self, r: &TaskRequest) -> Log {
        let target = match &r.target {
            TargetSpec::Category(c) => format!("find a {c}"),
            TargetSpec::Instruction(i) => format!("\"{i}\""),
        };
        log_line(
            self.now(),
            log::Level::Info,
            "task",
            format!("{:?} task: {target} within {} steps", r.task, r.step_limit),
        )
    }

    /// The task's state and the Reasoner's account (questions asked, tokens, fallbacks),
    /// logged when any of them changes.
    fn task_status(&mut self, s: &TaskStatus) -> Vec<Out> {
        if self.last_task.as_ref() == Some(s) {
            return Vec::new();
        }
        self.last_task = Some(s.clone());
        let (level, state) = match &s.state {
            TaskState::Running => (log::Level::Info, "running".to_string()),
            TaskState::Done { instance } => (
                log::Level::Info,
                match instance {
                    Some(i) => format!("done: found instance {i}"),
                    None => "done".to_string(),
                },
            ),
            TaskState::Failed(why) => (log::Level::Warning, format!("failed: {why}")),
        };
        vec![Out::Log(
            topics::STATUS,
            log_line(
                self.now(),
                level,
                "reasoning",
                format!(
                    "task {state}; {} steps, {} reasoner questions, {} tokens, {} answered by the embedded fallback",
                    s.steps, s.reasoner_calls, s.tokens, s.fallbacks
                ),
            ),
        )]
    }

    fn safety(&self, suffix: &str, s: &Safety) -> Log {
        let who = if suffix.ends_with("estop") {
            "e-stop"
        } else {
            "safety"
        };
        log_line(
            self.now(),
            if s.stopped {
                log::Level::Warning
            } else {
                log::Level::Info
            },
            who,
            format!(
                "{}{}",
                if s.stopped {
                    "base stopped"
                } else {
                    "base free"
                },
                if s.reason.is_empty() {
                    String::new()
                } else {
                    format!(": {}", s.reason)
                }
            ),
        )
    }
}

fn goal_label(kind: &GoalKind) -> String {
    match kind {
        GoalKind::Navigate { target, .. } => {
            format!("navigate to ({:.2}, {:.2})", target[0], target[1])
        }
        GoalKind::Reach { instance } => format!("reach {instance}"),
        GoalKind::Open { instance } => format!("open {instance}"),
        GoalKind::Turn { angle } => format!("turn {:.0}°", angle.to_degrees()),
        GoalKind::Stop => "stop".into(),
    }
}

/// The BEV occupancy grid, one byte a cell: 0 unexplored, 1 free, 2 occupied, drawn by
/// the shipped layout with a gradient from transparent to dark. (Colours per cell would
/// send five times the bytes for the same picture.) `None` when the cells do not fill
/// the grid (decoding refuses such a map already).
pub fn grid(m: &BevMap, t: Timestamp) -> Option<Grid> {
    let cells = (m.width as usize).checked_mul(m.height as usize)?;
    if m.cells.len() != cells {
        return None;
    }
    Some(Grid {
        timestamp: Some(t),
        frame_id: MAP_FRAME.into(),
        pose: Some(pose([m.origin[0], m.origin[1], 0.0], [0.0, 0.0, 0.0, 1.0])),
        column_count: m.width,
        cell_size: Some(Vector2 {
            x: m.resolution,
            y: m.resolution,
        }),
        row_stride: m.width,
        cell_stride: 1,
        fields: vec![PackedElementField {
            name: "occupancy".into(),
            offset: 0,
            r#type: packed_element_field::NumericType::Uint8 as i32,
        }],
        data: m.cells.clone().into(),
    })
}

/// Depth in millimetres as little-endian u16 (Foxglove's `16UC1`), 0 where nothing was
/// hit or beyond 65 m: half the bytes of the metres, and the resolution of a real
/// sensor's own depth image.
fn depth_millimetres(depth: &cmar_msgs::Pixels<f32>) -> Vec<u8> {
    let mut out = Vec::with_capacity(2 * depth.len());
    for d in depth.iter() {
        let mm = if d.is_finite() && d > 0.0 {
            (d * 1000.0).round().min(u16::MAX as f32) as u16
        } else {
            0
        };
        out.extend_from_slice(&mm.to_le_bytes());
    }
    out
}

fn calibration(f: &CameraFrame, t: Timestamp) -> CameraCalibration {
    let i = &f.intrinsics;
    CameraCalibration {
        timestamp: Some(t),
        frame_id: CAMERA_FRAME.into(),
        width: i.width,
        height: i.height,
        distortion_model: "plumb_bob".into(),
        d: vec![0.0; 5],
        k: vec![i.fx, 0.0, i.cx, 0.0, i.fy, i.cy, 0.0, 0.0, 1.0],
        r: vec![1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
        p: vec![
            i.fx, 0.0, i.cx, 0.0, 0.0, i.fy, i.cy, 0.0, 0.0, 0.0, 1.0, 0.0,
        ],
    }
}

/// A Foxglove timestamp from seconds of the robot's clock (sim time starts at 0).
pub fn timestamp(seconds: f64) -> Timestamp {
    if !seconds.is_finite() || seconds <= 0.0 {
        return Timestamp::new(0, 0);
    }
    let sec = seconds.floor().min(u32::MAX as f64);
    let nsec = ((seconds - sec) * 1e9).clamp(0.0, 999_999_999.0);
    Timestamp::new(sec as u32, nsec as u32)
}

fn yaw_quaternion(yaw: f64) -> [f64; 4] {
    [0.0, 0.0, (0.5 * yaw).sin(), (0.5 * yaw).cos()]
}

fn frame_transform(t: Timestamp, child: &str, p: &Pose3) -> FrameTransform {
    let [x, y, z] = p.translation;
    let [qx, qy, qz, qw] = p.rotation;
    FrameTransform {
        timestamp: Some(t),
        parent_frame_id: MAP_FRAME.into(),
        child_frame_id: child.into(),
        translation: Some(Vector3 { x, y, z }),
        rotation: Some(Quaternion {
            x: qx,
            y: qy,
            z: qz,
            w: qw,
        }),
    }
}

fn pose(p: [f64; 3], q: [f64; 4]) -> Pose {
    Pose {
        position: Some(Vector3 {
            x: p[0],
            y: p[1],
            z: p[2],
        }),
        orientation: Some(Quaternion {
            x: q[0],
            y: q[1],
            z: q[2],
            w: q[3],
        }),
    }
}

fn identity() -> Pose {
    pose([0.0; 3], [0.0, 0.0, 0.0, 1.0])
}

fn point(x: f64, y: f64, z: f64) -> Point3 {
    Point3 { x, y, z }
}

fn rgba(r: f64, g: f64, b: f64, a: f64) -> Color {
    Color { r, g, b, a }
}

/// A colour per room or area id, the same for the same id in every panel.
fn palette(id: u32, alpha: f64) -> Color {
    use cmar_sim::render::TABLEAU_10 as COLOURS;
    let [r, g, b] = COLOURS[id as usize % COLOURS.len()];
    rgba(r as f64 / 255.0, g as f64 / 255.0, b as f64 / 255.0, alpha)
}

fn entity(t: Timestamp, id: String) -> SceneEntity {
    SceneEntity {
        timestamp: Some(t),
        frame_id: MAP_FRAME.into(),
        id,
        ..Default::default()
    }
}

fn cube(b: &Aabb3, colour: Color) -> CubePrimitive {
    let c = b.centre();
    CubePrimitive {
        pose: Some(pose(c, [0.0, 0.0, 0.0, 1.0])),
        size: Some(Vector3 {
            x: (b.max[0] - b.min[0]).max(0.02),
            y: (b.max[1] - b.min[1]).max(0.02),
            z: (b.max[2] - b.min[2]).max(0.02),
        }),
        color: Some(colour),
    }
}

fn top_of(b: &Aabb3, above: f64) -> [f64; 3] {
    let c = b.centre();
    [c[0], c[1], b.max[2] + above]
}

fn text(at: [f64; 3], text: String, font_size: f64) -> TextPrimitive {
    TextPrimitive {
        pose: Some(pose(at, [0.0, 0.0, 0.0, 1.0])),
        billboard: true,
        font_size,
        scale_invariant: true,
        color: Some(rgba(0.1, 0.1, 0.1, 1.0)),
        text,
    }
}

/// A scene update that replaces every entity of its topic: what is gone is gone.
fn replace_all(topic: &'static str, entities: Vec<SceneEntity>) -> Out {
    Out::Scene(
        topic,
        SceneUpdate {
            deletions: vec![SceneEntityDeletion {
                // Every entity before the end of time: the robot's clock may be sim time.
                timestamp: Some(Timestamp::new(u32::MAX, 0)),
                r#type: scene_entity_deletion::Type::All as i32,
                id: String::new(),
            }],
            entities,
        },
    )
}

fn log_line(t: Timestamp, level: log::Level, name: &str, message: String) -> Log {
    Log {
        timestamp: Some(t),
        level: level as i32,
        message,
        name: name.into(),
        file: String::new(),
        line: 0,
    }
}

fn base_pose(p: &Pose2) -> Pose3 {
    Pose3 {
        translation: [p.x, p.y, 0.0],
        rotation: yaw_quaternion(p.yaw),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use cmar_msgs::samples::sample;
    use cmar_msgs::{ObservedObject, Schema};

    fn scene<'a>(outs: &'a [Out], topic: &str) -> &'a SceneUpdate {
        outs.iter()
            .find_map(|o| match o {
                Out::Scene(t, s) if *t == topic => Some(s),
                _ => None,
            })
            .unwrap_or_else(|| panic!("no scene on {topic} in {outs:?}"))
    }

    #[test]
    fn a_camera_frame_becomes_rgb_depth_calibration_and_the_camera_transform() {
        let Msg::CameraFrame(f) = sample(Schema::CameraFrame) else {
            unreachable!()
        };
        let outs =
            ViewState::new().update("sensors/head_camera/frame", &Msg::CameraFrame(f.clone()));
        let images: BTreeMap<&str, &RawImage> = outs
            .iter()
            .filter_map(|o| match o {
                Out::Image(t, i) => Some((*t, i)),
                _ => None,
            })
            .collect();
        let rgb = images[topics::RGB];
        assert_eq!((rgb.width, rgb.height, rgb.step), (6, 4, 18));
        assert_eq!(rgb.encoding, "rgb8");
        assert_eq!(rgb.data.len(), 6 * 4 * 3);
        let depth = images[topics::DEPTH];
        assert_eq!((depth.encoding.as_str(), depth.step), ("16UC1", 12));
        for (i, d) in f.depth.iter().enumerate() {
            let mm = u16::from_le_bytes([depth.data[2 * i], depth.data[2 * i + 1]]);
            assert_eq!(mm, (d * 1000.0).round() as u16, "pixel {i}");
        }
        let tf = outs
            .iter()
            .find_map(|o| match o {
                Out::Transforms(t) => Some(&t.transforms[0]),
                _ => None,
            })
            .unwrap();
        assert_eq!(tf.child_frame_id, CAMERA_FRAME);
        assert_eq!(
            tf.translation.as_ref().unwrap().x,
            f.camera_pose.translation[0]
        );
        assert!(outs
            .iter()
            .any(|o| matches!(o, Out::Calibration(c) if c.k[0] == f.intrinsics.fx)));
    }

    #[test]
    fn the_bev_grid_keeps_every_cell() {
        let Msg::BevMap(m) = sample(Schema::BevMap) else {
            unreachable!()
        };
        let g = grid(&m, timestamp(1.5)).unwrap();
        assert_eq!(
            (g.column_count, g.row_stride, g.cell_stride),
            (m.width, m.width, 1)
        );
        assert_eq!(g.data, m.cells);
        let o = g.pose.unwrap().position.unwrap();
        assert_eq!([o.x, o.y], m.origin);
        let mut short = (*m).clone();
        short.cells.pop();
        assert!(grid(&short, timestamp(0.0)).is_none());
    }

    #[test]
    fn depth_beyond_the_range_or_missing_is_zero() {
        let d = cmar_msgs::Pixels::<f32>::from_le_bytes(
            [0.0f32, f32::NAN, 1.2345, 70.0]
                .iter()
                .flat_map(|v| v.to_le_bytes())
                .collect::<Vec<u8>>()
                .into(),
        );
        let mm: Vec<u16> = depth_millimetres(&d)
            .chunks(2)
            .map(|c| u16::from_le_bytes([c[0], c[1]]))
            .collect();
        assert_eq!(mm, vec![0, 0, 1235, u16::MAX]);
    }

    #[test]
    fn areas_are_drawn_at_their_containers_and_rooms_named_from_the_f3dsg() {
        let mut view = ViewState::new();
        view.update("map/topology", &sample(Schema::MapTopology));
        let container = ObservedObject {
            instance: 7,
            category: "counter".into(),
            bbox: Aabb3 {
                min: [1.0, 1.0, 0.0],
                max: [2.0, 1.5, 0.9],
            },
            openable: true,
            open: false,
            pixels: 50,
            seen: true,
        };
        view.update(
            "perception/objects",
            &Msg::ObjectObservations(ObjectObservations {
                stamp: 2.0,
                robot: Pose2::default(),
                objects: vec![container],
                container_view: None,
            }),
        );
        let outs = view.update("reasoning/f3dsg", &sample(Schema::SceneGraph));
        let areas = scene(&outs, topics::F3DSG);
        let area = &areas.entities[0];
        assert_eq!(area.id, "area-0");
        let c = area.cubes[0]
            .pose
            .as_ref()
            .unwrap()
            .position
            .as_ref()
            .unwrap();
        assert_eq!((c.x, c.y), (1.5, 1.25));
        assert!(area.texts[0].text.contains("cooking"), "{:?}", area.texts);
        assert_eq!(areas.deletions.len(), 1, "a redraw replaces the old areas");
        let rooms = scene(&outs, topics::ROOMS);
        assert_eq!(rooms.entities[0].texts[0].text, "room 1: kitchen");
    }

    #[test]
    fn the_graph_and_frontiers_follow_the_topology() {
        let outs = ViewState::new().update("map/topology", &sample(Schema::MapTopology));
        let graph = scene(&outs, topics::GRAPH);
        assert_eq!(graph.entities[0].lines[0].points.len(), 2, "one edge");
        assert_eq!(graph.entities[0].spheres.len(), 2, "two nodes");
        let frontiers = scene(&outs, topics::FRONTIERS);
        assert_eq!(frontiers.entities[0].id, "frontier-3");
    }

    #[test]
    fn statuses_are_logged_when_they_change_and_decisions_always() {
        let mut view = ViewState::new();
        let active = Msg::ActuationStatus(ActuationStatus {
            goal_id: 3,
            state: GoalState::Active,
            driven: 0.1,
        });
        assert_eq!(view.update("actuation/status", &active).len(), 1);
        assert_eq!(view.update("actuation/status", &active).len(), 0);
        let done = Msg::ActuationStatus(ActuationStatus {
            goal_id: 3,
            state: GoalState::Succeeded,
            driven: 2.0,
        });
        assert_eq!(view.update("actuation/status", &done).len(), 1);
        let d = Msg::PlanDecision(PlanDecision {
            step: 2,
            action: "open(15)".into(),
            reason: "inspect area 0".into(),
        });
        for _ in 0..2 {
            let outs = view.update("reasoning/plan", &d);
            assert!(matches!(&outs[..], [Out::Log(topics::DECISIONS, l)]
                if l.message == "step 2: open(15) — inspect area 0"));
        }
    }

    #[test]
    fn the_path_grows_only_when_the_robot_moves() {
        let mut view = ViewState::new();
        let at = |x: f64, stamp: f64| {
            Msg::Odometry(Odometry {
                stamp,
                pose: Pose2::new(x, 0.0, 0.0),
                linear: 0.0,
                angular: 0.0,
            })
        };
        let paths = |outs: Vec<Out>| {
            outs.into_iter()
                .filter_map(|o| match o {
                    Out::Path(p) => Some(p.poses.len()),
                    _ => None,
                })
                .collect::<Vec<_>>()
        };
        assert_eq!(paths(view.update("sensors/odom", &at(0.0, 0.1))), vec![1]);
        assert_eq!(
            paths(view.update("sensors/odom", &at(0.01, 0.2))),
            Vec::<usize>::new()
        );
        assert_eq!(paths(view.update("sensors/odom", &at(0.2, 0.3))), vec![2]);
    }

    #[test]
    fn the_shipped_layout_shows_exactly_the_advertised_channels() {
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../config/foxglove/cmar.json");
        let layout: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
        let panels = layout["configById"].as_object().unwrap();
        let mut named: Vec<String> = panels["3D!map"]["topics"]
            .as_object()
            .unwrap()
            .keys()
            .cloned()
            .collect();
        for panel in panels.values() {
            for topic in [&panel["imageMode"]["imageTopic"], &panel["topicToRender"]] {
                if let Some(t) = topic.as_str() {
                    named.push(t.to_string());
                }
            }
        }
        named.sort();
        named.dedup();
        let mut all: Vec<String> = topics::ALL.iter().map(|t| t.to_string()).collect();
        all.sort();
        assert_eq!(named, all);
    }

    #[test]
    fn stamps_become_foxglove_timestamps_and_bad_ones_zero() {
        assert_eq!(timestamp(12.25), Timestamp::new(12, 250_000_000));
        assert_eq!(timestamp(f64::NAN), Timestamp::new(0, 0));
        assert_eq!(timestamp(-1.0), Timestamp::new(0, 0));
    }
}
