//! `Msg`, the sum of every message body, and `Stamped`, the envelope that carries one
//! through a bus with the tick that caused it.

use std::sync::Arc;

use crate::keys::Schema;
use crate::types::*;

/// Any message of the contract. Large bodies are shared, so fan-out does not copy them.
#[derive(Debug, Clone, PartialEq)]
pub enum Msg {
    CameraFrame(Arc<CameraFrame>),
    Odometry(Odometry),
    ContainerView(ContainerView),
    ObjectObservations(ObjectObservations),
    BevMap(Arc<BevMap>),
    MapTopology(Arc<MapTopology>),
    PathRequest(PathRequest),
    PathReply(PathReply),
    PlanDecision(PlanDecision),
    SceneGraph(Arc<SceneGraphMsg>),
    ActuationGoal(ActuationGoal),
    CmdVel(CmdVel),
    Articulate(Articulate),
    ActuationStatus(ActuationStatus),
    TaskRequest(TaskRequest),
    TaskStatus(TaskStatus),
    SimControl(SimControl),
    SimReply(SimReply),
    GroundTruth(GroundTruth),
    Blob(Blob),
    TickDone(TickDone),
    Safety(Safety),
    Detections(Arc<Detections>),
    HeadCommand(HeadCommand),
    JointState(JointState),
    NodeMemory(NodeMemory),
}

impl Msg {
    pub fn schema(&self) -> Schema {
        match self {
            Msg::CameraFrame(_) => Schema::CameraFrame,
            Msg::Odometry(_) => Schema::Odometry,
            Msg::ContainerView(_) => Schema::ContainerView,
            Msg::ObjectObservations(_) => Schema::ObjectObservations,
            Msg::BevMap(_) => Schema::BevMap,
            Msg::MapTopology(_) => Schema::MapTopology,
            Msg::PathRequest(_) => Schema::PathRequest,
            Msg::PathReply(_) => Schema::PathReply,
            Msg::PlanDecision(_) => Schema::PlanDecision,
            Msg::SceneGraph(_) => Schema::SceneGraph,
            Msg::ActuationGoal(_) => Schema::ActuationGoal,
            Msg::CmdVel(_) => Schema::CmdVel,
            Msg::Articulate(_) => Schema::Articulate,
            Msg::ActuationStatus(_) => Schema::ActuationStatus,
            Msg::TaskRequest(_) => Schema::TaskRequest,
            Msg::TaskStatus(_) => Schema::TaskStatus,
            Msg::SimControl(_) => Schema::SimControl,
            Msg::SimReply(_) => Schema::SimReply,
            Msg::GroundTruth(_) => Schema::GroundTruth,
            Msg::Blob(_) => Schema::Blob,
            Msg::TickDone(_) => Schema::TickDone,
            Msg::Safety(_) => Schema::Safety,
            Msg::Detections(_) => Schema::Detections,
            Msg::HeadCommand(_) => Schema::HeadCommand,
            Msg::JointState(_) => Schema::JointState,
            Msg::NodeMemory(_) => Schema::NodeMemory,
        }
    }
}

/// A message as it travels: the tick of the input that caused it, the publisher's
/// sequence number on that key, and the publishing node.
#[derive(Debug, Clone, PartialEq)]
pub struct Stamped {
    pub tick: u64,
    pub seq: u64,
    pub source: String,
    pub msg: Msg,
}
