//! The planner node's memory across restarts: every object it has merged, the latest
//! map topology, the robot's pose, the goal counter and the task in hand with its
//! bookkeeping (steps, failures, opened containers, blacklist, history). A restarted
//! node goes on with the task from its next decision; the decision that was running
//! when the node stopped is not counted. The planner's own scene graph is rebuilt from
//! the restored objects and map at that decision, as after any new observation.

use std::collections::{BTreeMap, BTreeSet};
use std::sync::Arc;

use cmar_msgs::codec::{decode_value, encode_value};
use cmar_msgs::{validate, MapTopology, Msg, ObjectObservations, ObservedObject, Pose2};
use cmar_msgs::{TaskRequest, TaskState};
use serde::{Deserialize, Serialize};

use super::{Phase, PlannerNode, Task};
use crate::planner::{Blacklist, StepRecord};

/// The layout of the bytes below; a change of any field is a new version (2: the
/// blacklist's second tries).
pub const VERSION: u16 = 2;

/// Goal ids a restarted node skips: goals sent after the last save must never be
/// mistaken by actuation for the same goal again.
const GOAL_ID_GAP: u64 = 1 << 16;

/// What the planner node saves.
#[derive(Serialize, Deserialize)]
pub struct PlannerMemory {
    pub robot: Pose2,
    pub objects: BTreeMap<u32, ObservedObject>,
    pub topology: Option<MapTopology>,
    pub next_goal: u64,
    pub task: Option<TaskMemory>,
}

#[derive(Serialize, Deserialize)]
pub struct TaskMemory {
    pub request: TaskRequest,
    pub step_limit: u32,
    pub state: TaskState,
    pub started: bool,
    pub steps: u32,
    pub failures: u32,
    pub opened: BTreeSet<u32>,
    pub blacklist: Blacklist,
    pub history: Vec<StepRecord>,
}

impl PlannerMemory {
    /// Reads a saved memory of `version`, checking what the contract checks of the same
    /// data on the wire.
    pub fn decode(version: u16, bytes: &[u8]) -> Result<Self, String> {
        if version != VERSION {
            return Err(format!(
                "the planner's memory is version {version}; this build reads version {VERSION}"
            ));
        }
        let m: Self = decode_value(bytes).map_err(|e| format!("the planner's memory: {e}"))?;
        let objects = Msg::ObjectObservations(ObjectObservations {
            stamp: 0.0,
            robot: m.robot,
            objects: m.objects.values().cloned().collect(),
            container_view: None,
        });
        validate::check(&objects).map_err(|e| format!("the planner's remembered objects: {e}"))?;
        if let Some(t) = &m.topology {
            validate::check(&Msg::MapTopology(Arc::new(t.clone())))
                .map_err(|e| format!("the planner's remembered map: {e}"))?;
        }
        Ok(m)
    }

    /// One line for logs and `cmar memory show`.
    pub fn summary(&self) -> String {
        let map = match &self.topology {
            Some(t) => format!(
                "a map of {} rooms, {:.0} % explored",
                t.rooms.len(),
                t.explored_fraction * 100.0
            ),
            None => "no map".into(),
        };
        let task = match &self.task {
            Some(t) => format!(
                "task {:?}: {:?} after {} steps, {} opened",
                t.request.target,
                t.state,
                t.steps,
                t.opened.len()
            ),
            None => "no task".into(),
        };
        format!("{} objects, {map}, {task}", self.objects.len())
    }
}

impl PlannerNode {
    pub(super) fn save_memory(&self) -> Result<Vec<u8>, String> {
        let task = self.task.as_ref().map(|t| TaskMemory {
            request: t.request.clone(),
            step_limit: t.step_limit,
            state: t.state.clone(),
            started: !matches!(t.phase, Phase::Start),
            steps: t.steps,
            failures: t.failures,
            opened: t.opened.clone(),
            blacklist: t.blacklist.clone(),
            history: t.history.clone(),
        });
        encode_value(&PlannerMemory {
            robot: self.robot,
            objects: self.objects.clone(),
            topology: self.topology.as_deref().cloned(),
            next_goal: self.next_goal,
            task,
        })
    }

    /// Replaces this node's knowledge with `m` (decoded and checked in full first).
    pub(super) fn take_memory(&mut self, m: PlannerMemory) -> String {
        let summary = m.summary();
        self.robot = m.robot;
        self.objects = m.objects;
        self.topology = m.topology.map(Arc::new);
        self.next_goal = m.next_goal.saturating_add(GOAL_ID_GAP);
        self.statuses.clear();
        self.task = m.task.map(|t| {
            let phase = if t.state.is_terminal() {
                Phase::Finished
            } else if t.started {
                Phase::Ready
            } else {
                Phase::Start
            };
            Task {
                request: t.request,
                step_limit: t.step_limit,
                state: t.state,
                phase,
                steps: t.steps,
                failures: t.failures,
                opened: t.opened,
                blacklist: t.blacklist,
                history: t.history,
            }
        });
        if let Some(g) = self.grounding.as_mut() {
            // Judged again from the restored objects at the next tick.
            g.reset();
        }
        summary
    }
}
