//! Message bodies of the data flow, one struct per schema (see `keys` for who publishes
//! what). Fields are plain data so that the Python bridge can mirror the bincode layout.

use bytes::Bytes;
use serde::{Deserialize, Serialize};

use crate::geometry::{Aabb3, Pose2, Pose3};
use crate::pixels::Pixels;

/// Pinhole intrinsics of a camera image.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Intrinsics {
    pub width: u32,
    pub height: u32,
    pub fx: f64,
    pub fy: f64,
    pub cx: f64,
    pub cy: f64,
}

impl Intrinsics {
    /// Intrinsics of an ideal pinhole with the given horizontal field of view.
    pub fn from_hfov(width: u32, height: u32, hfov_rad: f64) -> Self {
        let fx = 0.5 * width as f64 / (0.5 * hfov_rad).tan();
        Self {
            width,
            height,
            fx,
            fy: fx,
            cx: 0.5 * width as f64,
            cy: 0.5 * height as f64,
        }
    }

    pub fn pixels(&self) -> usize {
        self.width as usize * self.height as usize
    }
}

/// The label of one instance id that appears in a segmentation image.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct InstanceLabel {
    pub instance: u32,
    pub category: String,
    /// A handle is visible: the object can be opened (the paper assumes handle detection).
    pub openable: bool,
    /// The object is visibly open (an open door, drawer or fridge).
    pub open: bool,
}

/// The stamp of sensor data from an earlier visit (the prior of an NTS / TR episode):
/// anything stamped below zero is memory. Perception learns the house from it but never
/// counts what it shows as seen in this episode.
pub const MEMORY_STAMP: f64 = -1.0;

/// Whether a stamp marks memory rather than a live observation.
pub fn is_memory_stamp(stamp: f64) -> bool {
    stamp < 0.0
}

/// One head-camera frame: RGB, metric depth, instance segmentation, all row-major.
///
/// `depth` is in metres along the optical axis, 0 where nothing was hit;
/// `segmentation` holds instance ids, 0 for no object, and is empty when the camera has
/// none (a real one): objects then come from a detector (`Detections`). `labels` names
/// every id present.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CameraFrame {
    pub seq: u64,
    pub stamp: f64,
    pub intrinsics: Intrinsics,
    /// Camera-to-world pose of the optical frame (x right, y down, z forward).
    pub camera_pose: Pose3,
    /// Shared buffers: a received frame's pixels stay in the payload they came in (see
    /// `shared`). `rgb` is one length and the bytes on the wire, `depth` and
    /// `segmentation` a length and little-endian values, as a `Vec` of them would be.
    pub rgb: Bytes,
    pub depth: Pixels<f32>,
    pub segmentation: Pixels<u32>,
    pub labels: Vec<InstanceLabel>,
}

impl CameraFrame {
    /// Checks that every image has `width * height` pixels.
    pub fn check_shape(&self) -> Result<(), String> {
        let n = self.intrinsics.pixels();
        if self.rgb.len() != 3 * n {
            return Err(format!(
                "rgb has {} bytes, expected {}",
                self.rgb.len(),
                3 * n
            ));
        }
        if self.depth.len() != n {
            return Err(format!(
                "depth has {} pixels, expected {n}",
                self.depth.len()
            ));
        }
        if !self.segmentation.is_empty() && self.segmentation.len() != n {
            return Err(format!(
                "segmentation has {} pixels, expected {n} or none",
                self.segmentation.len()
            ));
        }
        Ok(())
    }
}

/// What a detector found in one camera frame: a category per detection, a box and,
/// when the detector segments, the detection's pixels. Perception lifts each detection
/// to a world object with the frame's depth. The simulator bridges publish their ground
/// truth this way, so perception has one code path for simulated and real frames.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Detections {
    /// `seq` and `stamp` of the `CameraFrame` these detections are of.
    pub seq: u64,
    pub stamp: f64,
    /// Size of the image the boxes and the mask refer to (the frame's).
    pub width: u32,
    pub height: u32,
    /// Who detected: `ground-truth` for a simulator, else the model's name.
    pub detector: String,
    /// Row-major, `width * height` values: the `id` of the detection covering each pixel,
    /// 0 for none. Empty when the detector gives boxes only.
    pub mask: Pixels<u32>,
    pub detections: Vec<Detection>,
}

/// One detected instance in a frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Detection {
    /// Non-zero and unique in its message: the value of its pixels in `mask`.
    pub id: u32,
    /// A persistent instance id the detector vouches for (the simulator's ground truth,
    /// or a tracker's): perception keeps its memory under it. `None` lets perception
    /// associate the detection with a remembered instance of the category by position.
    pub instance: Option<u32>,
    pub category: String,
    /// Detector confidence in 0..=1.
    pub score: f32,
    /// Pixel box `[u0, v0, u1, v1]`, `u1` and `v1` exclusive.
    pub bbox: [u32; 4],
    /// A handle is visible: the object can be opened.
    pub openable: bool,
    /// The object is visibly open.
    pub open: bool,
}

impl Detections {
    /// Checks that the mask, when present, has `width * height` pixels.
    pub fn check_shape(&self) -> Result<(), String> {
        let n = self.width as usize * self.height as usize;
        if !self.mask.is_empty() && self.mask.len() != n {
            return Err(format!(
                "mask has {} pixels, expected {n} or none",
                self.mask.len()
            ));
        }
        Ok(())
    }
}

/// Base odometry: pose in the world (map) frame and body velocities.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Odometry {
    pub stamp: f64,
    pub pose: Pose2,
    pub linear: f64,
    pub angular: f64,
}

/// How an observed object relates to the container it was seen with.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub enum Relation {
    Inside,
    OnTop,
}

/// Objects a close inspection of one container shows: what lies on it once the robot has
/// reached it, and what lies inside it once it is open (the paper's observability rule).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ContainerView {
    pub stamp: f64,
    pub container: u32,
    pub opened: bool,
    pub objects: Vec<ViewedObject>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ViewedObject {
    pub instance: u32,
    pub category: String,
    pub bbox: Aabb3,
    pub relation: Relation,
}

/// One object instance as perception knows it: a category, a world box, evidence.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ObservedObject {
    pub instance: u32,
    pub category: String,
    pub bbox: Aabb3,
    pub openable: bool,
    pub open: bool,
    /// Pixels of the instance in the frame that produced this observation.
    pub pixels: u32,
    /// True once the object has been seen by the paper's rule (≥ N pixels within range,
    /// or shown by a container view).
    pub seen: bool,
}

/// Perception's output for one input: the instances it observed in it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ObjectObservations {
    pub stamp: f64,
    pub robot: Pose2,
    pub objects: Vec<ObservedObject>,
    /// Container a `ContainerView` was about, when this observation came from one.
    pub container_view: Option<(u32, bool)>,
}

/// Occupancy of one bird's-eye-view cell.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[repr(u8)]
pub enum Cell {
    Unexplored = 0,
    Free = 1,
    Occupied = 2,
}

/// The bird's-eye-view occupancy grid (row-major, row 0 at `origin[1]`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BevMap {
    pub stamp: f64,
    pub resolution: f64,
    pub origin: [f64; 2],
    pub width: u32,
    pub height: u32,
    /// `Cell` values as bytes.
    #[serde(with = "serde_bytes")]
    pub cells: Vec<u8>,
}

/// Whether a frontier leads out of the mapped rooms or lies within one.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum FrontierKind {
    LeadingOut,
    Within,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Frontier {
    pub id: u32,
    pub centre: [f64; 2],
    pub cells: u32,
    pub kind: FrontierKind,
    pub room: Option<u32>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GraphNode {
    pub id: u32,
    pub position: [f64; 2],
    pub room: Option<u32>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GraphEdge {
    pub a: u32,
    pub b: u32,
    pub length: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MapRoom {
    pub id: u32,
    pub centre: [f64; 2],
    pub nodes: Vec<u32>,
}

/// The navigation topology mapping publishes after each update.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct MapTopology {
    pub stamp: f64,
    pub nodes: Vec<GraphNode>,
    pub edges: Vec<GraphEdge>,
    pub rooms: Vec<MapRoom>,
    pub frontiers: Vec<Frontier>,
    /// `(instance, node)`: the graph node each mapped object is reached from.
    pub object_nodes: Vec<(u32, u32)>,
    /// Fraction of the map's bounding cells that are explored, for progress reports.
    pub explored_fraction: f64,
}

/// Where a path query should lead.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum PathGoal {
    Point([f64; 2]),
    /// The reachable free cell nearest to a mapped object's footprint.
    Object(u32),
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PathRequest {
    pub from: [f64; 2],
    pub goal: PathGoal,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PathReply {
    /// `None` when no path exists on the current map.
    pub length: Option<f64>,
    pub waypoints: Vec<[f64; 2]>,
    /// Whether the path ends where the goal is served: within reach of an object's
    /// footprint (always true for a point). A path that only gets near an object (it
    /// lies behind a closed door, say) still drives as close as the map allows, but
    /// planners should not count the object as reachable.
    pub reaches: bool,
}

impl PathReply {
    /// No path on the current map.
    pub fn none() -> Self {
        Self {
            length: None,
            waypoints: Vec::new(),
            reaches: false,
        }
    }
}

/// A command for actuation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum GoalKind {
    /// Drive to within `tolerance` of `target` along an A* path.
    Navigate { target: [f64; 2], tolerance: f64 },
    /// Drive next to an object and stop facing it.
    Reach { instance: u32 },
    /// Open an articulated object within reach (doors, drawers, fridges, cabinets).
    Open { instance: u32 },
    /// Turn in place by `angle` radians (the initial 360° look-around, for instance).
    Turn { angle: f64 },
    /// Stop and stay.
    Stop,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ActuationGoal {
    pub id: u64,
    pub kind: GoalKind,
}

/// Body velocities for the differential-drive base.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct CmdVel {
    pub linear: f64,
    pub angular: f64,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum ArticulateAction {
    Open,
    Close,
}

/// Ask the bridge to move a joint of an articulated object.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Articulate {
    pub instance: u32,
    pub action: ArticulateAction,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum GoalState {
    Active,
    Succeeded,
    Failed(String),
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ActuationStatus {
    pub goal_id: u64,
    pub state: GoalState,
    /// Distance driven since the goal started (metres).
    pub driven: f64,
}

/// What the robot is asked to find.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum TargetSpec {
    Category(String),
    Instruction(String),
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum TaskKind {
    Ios,
    Nts,
    Tr,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TaskRequest {
    pub task: TaskKind,
    pub target: TargetSpec,
    pub step_limit: u32,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum TaskState {
    Running,
    /// The planner called done() having seen `instance`.
    Done {
        instance: Option<u32>,
    },
    /// The planner gave up or hit a limit.
    Failed(String),
}

impl TaskState {
    pub fn is_terminal(&self) -> bool {
        !matches!(self, TaskState::Running)
    }
}

/// The Fetch's head and torso joint ranges (fetch_description URDF, REFERENCE §3).
pub const HEAD_PAN_LIMIT: f64 = 1.57;
pub const HEAD_TILT_MIN: f64 = -0.76;
pub const HEAD_TILT_MAX: f64 = 1.45;
pub const TORSO_MAX: f64 = 0.386;

/// Head and torso joint targets, in the Fetch's joint conventions: `pan` left positive,
/// `tilt` down positive (radians), `torso` the lift above its lowest position (metres).
/// The bridge moves the joints there at their speed limits.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct HeadCommand {
    pub pan: f64,
    pub tilt: f64,
    pub torso: f64,
}

/// Head and torso joint positions as the bridge measures them, same conventions as
/// [`HeadCommand`].
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct JointState {
    /// Seconds of the bridge's clock (sim time in the simulators).
    pub stamp: f64,
    pub pan: f64,
    pub tilt: f64,
    pub torso: f64,
}

impl HeadCommand {
    /// The targets clamped into the joints' ranges.
    pub fn clamped(self) -> Self {
        Self {
            pan: self.pan.clamp(-HEAD_PAN_LIMIT, HEAD_PAN_LIMIT),
            tilt: self.tilt.clamp(HEAD_TILT_MIN, HEAD_TILT_MAX),
            torso: self.torso.clamp(0.0, TORSO_MAX),
        }
    }
}

/// A safety state: on `safety/estop` an operator's emergency stop (engaged or released),
/// on `safety/status` whether the bridge holds the base stopped and why.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Safety {
    /// Wall-clock seconds of the sender.
    pub stamp: f64,
    pub stopped: bool,
    /// Who engaged the stop, or why the base is held ("camera stale for 1.2 s").
    pub reason: String,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TaskStatus {
    pub state: TaskState,
    /// High-level decisions taken so far.
    pub steps: u32,
    pub reasoner_calls: u32,
    pub tokens: u64,
    /// Reasoner questions the embedded fallback answered because the LLM behind the
    /// configured backend was absent, late or wrong (0 on the embedded backend).
    pub fallbacks: u32,
}

/// The planner's latest decision, for logs and visualisation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PlanDecision {
    pub step: u32,
    pub action: String,
    pub reason: String,
}

/// The Functional 3D Scene Graph as reasoning holds it (paper §III-A): rooms, their
/// functional areas, the containers of each and what they carry, and the changes seen
/// against memory. Published on `reasoning/f3dsg` whenever it was rebuilt.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct SceneGraphMsg {
    pub step: u32,
    pub rooms: Vec<SceneGraphRoom>,
    pub areas: Vec<SceneGraphArea>,
    /// `(movable, container)` support pairs.
    pub support: Vec<(u32, u32)>,
    /// Objects seen moved, missing and new against memory so far.
    pub moved: u32,
    pub missing: u32,
    pub new: u32,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SceneGraphRoom {
    /// Mapping's room id; `None` for objects whose room is not known yet.
    pub id: Option<u32>,
    pub label: String,
    pub areas: Vec<u32>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SceneGraphArea {
    pub id: u32,
    pub room: Option<u32>,
    /// Function label; `None` for merged single-container areas.
    pub function: Option<String>,
    pub reason: String,
    pub containers: Vec<u32>,
    pub others: Vec<u32>,
}

/// Requests served by a bridge on `sim/control`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum SimControl {
    /// Reset the world to an episode (the episode file's JSON text) and start ticking.
    Reset { episode_json: String },
    /// Stop ticking.
    Stop,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum SimReply {
    Ok,
    Error(String),
}

/// What the bridge knows that no robot node may: used for metrics only.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct GroundTruth {
    pub tick: u64,
    pub robot: Pose2,
    pub distance_travelled: f64,
    pub object_interactions: u32,
    /// Scene object ids seen so far by the paper's rule.
    pub seen: Vec<String>,
    /// Whether an instance of the target has been seen.
    pub target_seen: bool,
    /// Shortest collision-free path from the start to the nearest target (metres).
    pub shortest_path: Option<f64>,
    pub collisions: u32,
    /// Scene object ids the robot opened during the episode.
    pub opened: Vec<String>,
    /// The episode has ended (the planner reported a terminal task status, the bridge
    /// was stopped, or the tick limit passed): these figures are final.
    pub finished: bool,
}

/// What one node knows and must not lose on a restart (its map, its objects, its task),
/// saved to the robot's store on `memory/<node>` and served back from there when the node
/// starts again. `bytes` are the node's own encoding of its knowledge, at `version`; a
/// node refuses a version it cannot read rather than load part of it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct NodeMemory {
    pub node: String,
    pub version: u16,
    /// Milliseconds since the Unix epoch when the node saved it.
    pub saved_unix_ms: u64,
    pub bytes: Bytes,
}

/// Opaque bytes on a diagnostic key (benchmarks, tests).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Blob {
    pub bytes: Bytes,
}

/// Sent by every node after its outputs for a tick: how many messages it published on
/// each key at that tick, so a consumer knows when its inputs for the tick are complete
/// whatever the transport's ordering.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TickDone {
    pub node: String,
    pub counts: Vec<(String, u32)>,
}
