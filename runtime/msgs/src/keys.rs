//! The key-expression contract, version 1: every key of a robot is built here from the
//! robot id, and every key names the one schema its payloads carry. No other module
//! spells a key.
//!
//! | key (under `cmar/<robot>/`)  | schema            | published by           |
//! |------------------------------|-------------------|------------------------|
//! | `sensors/head_camera/frame`  | CameraFrame       | bridge                 |
//! | `sensors/head_camera/detections` | Detections    | detector (sim: bridge) |
//! | `sensors/odom`               | Odometry          | bridge                 |
//! | `sensors/container_view`     | ContainerView     | bridge                 |
//! | `sensors/joints`             | JointState        | bridge                 |
//! | `perception/objects`         | ObjectObservations| perception             |
//! | `map/bev`                    | BevMap            | mapping                |
//! | `map/topology`               | MapTopology       | mapping                |
//! | `map/path` (queryable)       | PathRequest → PathReply | mapping          |
//! | `reasoning/plan`             | PlanDecision      | reasoning              |
//! | `reasoning/f3dsg`            | SceneGraph        | reasoning              |
//! | `actuation/goal`             | ActuationGoal     | reasoning              |
//! | `actuation/cmd_vel`          | CmdVel            | actuation              |
//! | `actuation/articulate`       | Articulate        | actuation              |
//! | `actuation/head`             | HeadCommand       | actuation              |
//! | `actuation/status`           | ActuationStatus   | actuation              |
//! | `task/request`               | TaskRequest       | operator / supervisor  |
//! | `task/status`                | TaskStatus        | reasoning              |
//! | `safety/estop`               | Safety            | operator               |
//! | `safety/status`              | Safety            | bridge                 |
//! | `sim/control` (queryable)    | SimControl → SimReply | bridge only        |
//! | `sim/ground_truth` (queryable)| → GroundTruth    | bridge only (metrics)  |
//! | `sim/head_camera/detections` | Detections        | ROS emulator (truth)   |
//! | `tick/<node>`                | TickDone          | every node             |
//! | `diag/<name>`                | Blob              | tests and benchmarks   |
//! | `alive/<node>`               | liveliness token  | every node             |
//! | `memory/<node>`              | NodeMemory        | nodes that keep memory; the robot's store serves it back |
//!
//! Edge services live outside the robot: `cmar/llm/<name>/chat`, `cmar/llm/<name>/alive`.

use std::fmt;

use serde::{Deserialize, Serialize};

/// Version of this contract; bump it when a key or a schema changes incompatibly.
/// 2: `TaskStatus` counts the questions the embedded fallback answered.
pub const CONTRACT_VERSION: u16 = 2;

/// The schema of a payload. Its name and version travel in the zenoh `Encoding`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub enum Schema {
    CameraFrame,
    Odometry,
    ContainerView,
    ObjectObservations,
    BevMap,
    MapTopology,
    PathRequest,
    PathReply,
    PlanDecision,
    SceneGraph,
    ActuationGoal,
    CmdVel,
    Articulate,
    ActuationStatus,
    TaskRequest,
    TaskStatus,
    SimControl,
    SimReply,
    GroundTruth,
    Blob,
    TickDone,
    Safety,
    Detections,
    HeadCommand,
    JointState,
    NodeMemory,
}

impl Schema {
    pub const ALL: [Schema; 26] = [
        Schema::CameraFrame,
        Schema::Odometry,
        Schema::ContainerView,
        Schema::ObjectObservations,
        Schema::BevMap,
        Schema::MapTopology,
        Schema::PathRequest,
        Schema::PathReply,
        Schema::PlanDecision,
        Schema::SceneGraph,
        Schema::ActuationGoal,
        Schema::CmdVel,
        Schema::Articulate,
        Schema::ActuationStatus,
        Schema::TaskRequest,
        Schema::TaskStatus,
        Schema::SimControl,
        Schema::SimReply,
        Schema::GroundTruth,
        Schema::Blob,
        Schema::TickDone,
        Schema::Safety,
        Schema::Detections,
        Schema::HeadCommand,
        Schema::JointState,
        Schema::NodeMemory,
    ];

    /// The schema's name on the wire, e.g. `cmar.Odometry`.
    pub fn name(self) -> &'static str {
        match self {
            Schema::CameraFrame => "cmar.CameraFrame",
            Schema::Odometry => "cmar.Odometry",
            Schema::ContainerView => "cmar.ContainerView",
            Schema::ObjectObservations => "cmar.ObjectObservations",
            Schema::BevMap => "cmar.BevMap",
            Schema::MapTopology => "cmar.MapTopology",
            Schema::PathRequest => "cmar.PathRequest",
            Schema::PathReply => "cmar.PathReply",
            Schema::PlanDecision => "cmar.PlanDecision",
            Schema::SceneGraph => "cmar.SceneGraph",
            Schema::ActuationGoal => "cmar.ActuationGoal",
            Schema::CmdVel => "cmar.CmdVel",
            Schema::Articulate => "cmar.Articulate",
            Schema::ActuationStatus => "cmar.ActuationStatus",
            Schema::TaskRequest => "cmar.TaskRequest",
            Schema::TaskStatus => "cmar.TaskStatus",
            Schema::SimControl => "cmar.SimControl",
            Schema::SimReply => "cmar.SimReply",
            Schema::GroundTruth => "cmar.GroundTruth",
            Schema::Blob => "cmar.Blob",
            Schema::TickDone => "cmar.TickDone",
            Schema::Safety => "cmar.Safety",
            Schema::Detections => "cmar.Detections",
            Schema::HeadCommand => "cmar.HeadCommand",
            Schema::JointState => "cmar.JointState",
            Schema::NodeMemory => "cmar.NodeMemory",
        }
    }

    /// Version of the schema's layout.
    pub fn version(self) -> u16 {
        CONTRACT_VERSION
    }

    /// Parses `cmar.Name/V` as written by [`fmt::Display`].
    pub fn parse(text: &str) -> Option<(Schema, u16)> {
        let (name, version) = text.split_once('/')?;
        let version: u16 = version.parse().ok()?;
        let schema = Schema::ALL.into_iter().find(|s| s.name() == name)?;
        Some((schema, version))
    }
}

impl fmt::Display for Schema {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}/{}", self.name(), self.version())
    }
}

/// A key-expression error: a robot or node id that is not a single plain chunk.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("`{0}` is not a valid id: use letters, digits, `_` and `-` only")]
pub struct InvalidId(pub String);

fn check_id(id: &str) -> Result<(), InvalidId> {
    let ok = !id.is_empty()
        && id
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-');
    if ok {
        Ok(())
    } else {
        Err(InvalidId(id.to_string()))
    }
}

/// Builds every key of one robot. Cheap to clone.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Keys {
    root: String,
}

/// Key suffixes under the robot root, with their schema.
const TOPICS: &[(&str, Schema)] = &[
    ("sensors/head_camera/frame", Schema::CameraFrame),
    ("sensors/head_camera/detections", Schema::Detections),
    ("sensors/odom", Schema::Odometry),
    ("sensors/container_view", Schema::ContainerView),
    ("sensors/joints", Schema::JointState),
    ("perception/objects", Schema::ObjectObservations),
    ("map/bev", Schema::BevMap),
    ("map/topology", Schema::MapTopology),
    ("reasoning/plan", Schema::PlanDecision),
    ("reasoning/f3dsg", Schema::SceneGraph),
    ("actuation/goal", Schema::ActuationGoal),
    ("actuation/cmd_vel", Schema::CmdVel),
    ("actuation/articulate", Schema::Articulate),
    ("actuation/head", Schema::HeadCommand),
    ("actuation/status", Schema::ActuationStatus),
    ("task/request", Schema::TaskRequest),
    ("task/status", Schema::TaskStatus),
    ("safety/estop", Schema::Safety),
    ("safety/status", Schema::Safety),
    ("sim/head_camera/detections", Schema::Detections),
];

impl Keys {
    pub fn new(robot: &str) -> Result<Self, InvalidId> {
        check_id(robot)?;
        Ok(Self {
            root: format!("cmar/{robot}"),
        })
    }

    fn key(&self, suffix: &str) -> String {
        format!("{}/{suffix}", self.root)
    }

    /// `cmar/<robot>`.
    pub fn root(&self) -> &str {
        &self.root
    }

    pub fn head_camera_frame(&self) -> String {
        self.key("sensors/head_camera/frame")
    }
    pub fn head_camera_detections(&self) -> String {
        format!("{}/sensors/head_camera/detections", self.root)
    }
    pub fn odom(&self) -> String {
        self.key("sensors/odom")
    }
    pub fn container_view(&self) -> String {
        self.key("sensors/container_view")
    }
    pub fn objects(&self) -> String {
        self.key("perception/objects")
    }
    pub fn bev(&self) -> String {
        self.key("map/bev")
    }
    pub fn topology(&self) -> String {
        self.key("map/topology")
    }
    pub fn path(&self) -> String {
        self.key("map/path")
    }
    pub fn plan(&self) -> String {
        self.key("reasoning/plan")
    }
    pub fn f3dsg(&self) -> String {
        self.key("reasoning/f3dsg")
    }
    pub fn goal(&self) -> String {
        self.key("actuation/goal")
    }
    pub fn cmd_vel(&self) -> String {
        self.key("actuation/cmd_vel")
    }
    /// Head and torso joint targets.
    pub fn head(&self) -> String {
        self.key("actuation/head")
    }
    /// Head and torso joint positions as the bridge measures them.
    pub fn joints(&self) -> String {
        self.key("sensors/joints")
    }
    pub fn articulate(&self) -> String {
        self.key("actuation/articulate")
    }
    pub fn actuation_status(&self) -> String {
        self.key("actuation/status")
    }
    pub fn task_request(&self) -> String {
        self.key("task/request")
    }
    pub fn task_status(&self) -> String {
        self.key("task/status")
    }
    /// An operator's emergency stop: the bridge stops the base while it is engaged.
    pub fn estop(&self) -> String {
        self.key("safety/estop")
    }
    /// The bridge's safety state: whether it is holding the base stopped, and why.
    pub fn safety_status(&self) -> String {
        self.key("safety/status")
    }
    pub fn sim_control(&self) -> String {
        self.key("sim/control")
    }
    pub fn ground_truth(&self) -> String {
        self.key("sim/ground_truth")
    }
    /// Everything under `sim/`: only bridges and metrics may touch it.
    /// Ground-truth detections of the ROS emulator's images, for the example detector.
    pub fn sim_detections(&self) -> String {
        format!("{}/sim/head_camera/detections", self.root)
    }
    pub fn sim_all(&self) -> String {
        self.key("sim/**")
    }
    pub fn tick(&self, node: &str) -> Result<String, InvalidId> {
        check_id(node)?;
        Ok(self.key(&format!("tick/{node}")))
    }
    /// Every node's tick marker.
    pub fn tick_all(&self) -> String {
        self.key("tick/*")
    }
    pub fn diag(&self, name: &str) -> Result<String, InvalidId> {
        check_id(name)?;
        Ok(self.key(&format!("diag/{name}")))
    }
    /// Every diagnostic key.
    pub fn diag_all(&self) -> String {
        self.key("diag/*")
    }
    pub fn alive(&self, node: &str) -> Result<String, InvalidId> {
        check_id(node)?;
        Ok(self.key(&format!("alive/{node}")))
    }
    pub fn alive_all(&self) -> String {
        self.key("alive/*")
    }
    /// Where `node`'s memory is saved to, and asked back from, the robot's store.
    pub fn memory(&self, node: &str) -> Result<String, InvalidId> {
        check_id(node)?;
        Ok(self.key(&format!("memory/{node}")))
    }
    pub fn memory_all(&self) -> String {
        self.key("memory/*")
    }

    /// The node name inside a `tick/<node>` or `alive/<node>` key of this robot.
    pub fn node_of<'a>(&self, key: &'a str, kind: &str) -> Option<&'a str> {
        let rest = key.strip_prefix(self.root.as_str())?.strip_prefix('/')?;
        rest.strip_prefix(kind)?.strip_prefix('/')
    }

    /// Every fixed key of this robot (not `tick/*`, `diag/*`, `alive/*` or the
    /// queryables) with the schema its payloads carry.
    pub fn topics(&self) -> Vec<(String, Schema)> {
        TOPICS
            .iter()
            .map(|(suffix, schema)| (format!("{}/{suffix}", self.root), *schema))
            .collect()
    }

    /// The schema that payloads published on `key` must carry, if `key` is in the contract.
    pub fn schema_of(&self, key: &str) -> Option<Schema> {
        let rest = key.strip_prefix(self.root.as_str())?.strip_prefix('/')?;
        if let Some((_, schema)) = TOPICS.iter().find(|(suffix, _)| *suffix == rest) {
            return Some(*schema);
        }
        let (head, tail) = rest.split_once('/')?;
        if check_id(tail).is_err() {
            return None;
        }
        match head {
            "tick" => Some(Schema::TickDone),
            "diag" => Some(Schema::Blob),
            "memory" => Some(Schema::NodeMemory),
            _ => None,
        }
    }
}

/// Edge-side keys of one LLM service.
pub fn llm_chat(name: &str) -> Result<String, InvalidId> {
    check_id(name)?;
    Ok(format!("cmar/llm/{name}/chat"))
}

pub fn llm_alive(name: &str) -> Result<String, InvalidId> {
    check_id(name)?;
    Ok(format!("cmar/llm/{name}/alive"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_topic_maps_back_to_its_schema() {
        let keys = Keys::new("fetch1").unwrap();
        assert_eq!(keys.schema_of(&keys.odom()), Some(Schema::Odometry));
        assert_eq!(
            keys.schema_of(&keys.head_camera_frame()),
            Some(Schema::CameraFrame)
        );
        assert_eq!(
            keys.schema_of(&keys.tick("mapping").unwrap()),
            Some(Schema::TickDone)
        );
        assert_eq!(keys.schema_of("cmar/other/sensors/odom"), None);
        assert_eq!(keys.schema_of("cmar/fetch1/unknown"), None);
        assert_eq!(keys.node_of("cmar/fetch1/alive/sim", "alive"), Some("sim"));
    }

    #[test]
    fn ids_with_wildcards_or_slashes_are_refused() {
        assert!(Keys::new("a/b").is_err());
        assert!(Keys::new("*").is_err());
        assert!(Keys::new("").is_err());
        let keys = Keys::new("r").unwrap();
        assert!(keys.tick("x$y").is_err());
    }

    #[test]
    fn schema_text_round_trips() {
        for s in Schema::ALL {
            assert_eq!(Schema::parse(&s.to_string()), Some((s, s.version())));
        }
        assert_eq!(Schema::parse("cmar.Nope/1"), None);
    }
}
