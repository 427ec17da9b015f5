//! The contract every planner shares (CMAR and each baseline): a read-only `Belief` and a
//! `PathOracle` in, one high-level `Decision` out. Planners never publish, keep time or
//! track goals; the planner node does that, so every strategy is judged on equal terms.

use std::collections::{BTreeMap, BTreeSet};
use std::fmt;
use std::sync::Arc;

use serde::{Deserialize, Serialize};

use cmar_msgs::{Frontier, MapTopology, ObservedObject, PathGoal, Pose2, TargetSpec, TaskKind};

use crate::oracle::{OracleError, PathOracle};
use crate::target::{first_seen_target, matches_target};

/// The reason a baseline gives up with once no frontier or closed object is left.
pub const NOTHING_LEFT: &str = "nothing left to explore";

/// A macro action (the paper's §III-B action space, minus area inspection for now).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum Action {
    /// Drive to a frontier centre.
    Explore { centre: [f64; 2] },
    /// Go to an articulated object and open it.
    Open { instance: u32 },
    /// Go to an (open) receptacle and look at it.
    Inspect { instance: u32 },
    /// The target has been found: call done().
    Done,
    /// Stop searching, with the reason.
    GiveUp(String),
}

impl fmt::Display for Action {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Action::Explore { centre } => write!(f, "explore({:.2}, {:.2})", centre[0], centre[1]),
            Action::Open { instance } => write!(f, "open({instance})"),
            Action::Inspect { instance } => write!(f, "inspect({instance})"),
            Action::Done => write!(f, "done()"),
            Action::GiveUp(reason) => write!(f, "give_up({reason})"),
        }
    }
}

#[derive(Debug, Clone, PartialEq)]
pub struct Decision {
    pub action: Action,
    /// Why, for logs and `reasoning/plan`.
    pub reason: String,
    /// False for the later parts of one macro action (the container visits of an
    /// `inspect`): the step limit counts high-level steps.
    pub counts_as_step: bool,
}

impl Decision {
    pub fn new(action: Action, reason: impl Into<String>) -> Self {
        Self {
            action,
            reason: reason.into(),
            counts_as_step: true,
        }
    }

    /// This decision continues the macro action of an earlier one.
    pub fn within_macro(self) -> Self {
        Self {
            counts_as_step: false,
            ..self
        }
    }

    /// This decision starts a high-level step.
    pub fn counting(self) -> Self {
        Self {
            counts_as_step: true,
            ..self
        }
    }
}

/// How one executed high-level step ended.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum Outcome {
    Succeeded,
    Failed(String),
}

/// One executed step, kept for planners that reason over their history (MoMa-LLM shows
/// the last five).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StepRecord {
    pub step: u32,
    pub action: Action,
    pub outcome: Outcome,
}

/// Targets not to propose again: failed ones, and finished ones (an explored frontier
/// that is still on the map, an inspected receptacle). An object that failed once gets
/// one more try, but only when nothing else is left: a container the base could not get
/// to on a half-explored map is often reachable once the rest of the house is mapped.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Blacklist {
    objects: BTreeSet<u32>,
    points: Vec<[f64; 2]>,
    /// Objects that failed once and have not been tried again (a subset of `objects`).
    retry: BTreeSet<u32>,
    /// Objects already given their second try: a failure now is final.
    retried: BTreeSet<u32>,
}

impl Blacklist {
    /// Frontier ids are not stable across map updates, so frontiers are blacklisted by
    /// position: any frontier centre this close to a blacklisted point is skipped.
    pub const POINT_RADIUS: f64 = 0.5;

    pub fn add_object(&mut self, instance: u32) {
        self.objects.insert(instance);
    }

    pub fn add_point(&mut self, p: [f64; 2]) {
        self.points.push(p);
    }

    /// Blacklists whatever `action` targeted (nothing for Done / GiveUp).
    pub fn add_target(&mut self, action: &Action) {
        match action {
            Action::Explore { centre } => self.add_point(*centre),
            Action::Open { instance } | Action::Inspect { instance } => self.add_object(*instance),
            Action::Done | Action::GiveUp(_) => {}
        }
    }

    /// Blacklists what a failed `action` targeted; an object that had no second try yet
    /// may get one from `release_retries`.
    pub fn add_failed(&mut self, action: &Action) {
        self.add_target(action);
        if let Action::Open { instance } | Action::Inspect { instance } = action {
            if !self.retried.contains(instance) {
                self.retry.insert(*instance);
            }
        }
    }

    /// Takes the objects that failed once off the list for their second try; whether
    /// there were any. The planner calls it when nothing else is left.
    pub fn release_retries(&mut self) -> bool {
        let released = std::mem::take(&mut self.retry);
        for instance in &released {
            self.objects.remove(instance);
        }
        self.retried.extend(&released);
        !released.is_empty()
    }

    pub fn contains_object(&self, instance: u32) -> bool {
        self.objects.contains(&instance)
    }

    pub fn contains_point(&self, p: [f64; 2]) -> bool {
        let r2 = Self::POINT_RADIUS * Self::POINT_RADIUS;
        self.points
            .iter()
            .any(|q| (q[0] - p[0]).powi(2) + (q[1] - p[1]).powi(2) <= r2)
    }

    pub fn objects(&self) -> &BTreeSet<u32> {
        &self.objects
    }

    pub fn points(&self) -> &[[f64; 2]] {
        &self.points
    }
}

/// Everything a planner may know: the robot's own observations, never ground truth.
#[derive(Debug, Clone)]
pub struct Belief {
    pub task: TaskKind,
    pub target: TargetSpec,
    pub robot: Pose2,
    /// Every object observed so far, merged per instance (seen and openable are sticky).
    pub objects: BTreeMap<u32, ObservedObject>,
    /// The latest topology from mapping (frontiers, graph, rooms).
    pub topology: Arc<MapTopology>,
    /// Objects this task has opened.
    pub opened: BTreeSet<u32>,
    pub blacklist: Blacklist,
    /// High-level steps taken so far.
    pub step: u32,
    pub history: Vec<StepRecord>,
    /// Instruction targets: the (normalised) categories judged to satisfy it so far.
    pub grounded: BTreeSet<String>,
}

impl Belief {
    pub fn new(task: TaskKind, target: TargetSpec) -> Self {
        Self {
            task,
            target,
            robot: Pose2::default(),
            objects: BTreeMap::new(),
            topology: Arc::new(MapTopology::default()),
            opened: BTreeSet::new(),
            blacklist: Blacklist::default(),
            step: 0,
            history: Vec::new(),
            grounded: BTreeSet::new(),
        }
    }

    pub fn frontiers(&self) -> &[Frontier] {
        &self.topology.frontiers
    }

    pub fn is_target(&self, category: &str) -> bool {
        matches_target(&self.target, &self.grounded, category)
    }

    /// The lowest seen instance of the target, if any.
    pub fn seen_target(&self) -> Option<u32> {
        first_seen_target(&self.target, &self.grounded, &self.objects)
    }
}

/// The target as a phrase for a Reasoner.
pub fn target_text(t: &TargetSpec) -> &str {
    match t {
        TargetSpec::Category(c) | TargetSpec::Instruction(c) => c,
    }
}

/// Whether this task already opened, inspected or failed at object `c`.
pub fn visited(belief: &Belief, c: u32) -> bool {
    belief.blacklist.contains_object(c) || belief.opened.contains(&c)
}

/// The action on a container: open it when it is closed, else go and look.
pub fn visit(o: &ObservedObject) -> Action {
    if o.openable && !o.open {
        Action::Open {
            instance: o.instance,
        }
    } else {
        Action::Inspect {
            instance: o.instance,
        }
    }
}

/// A* length from the robot to `goal`; `None` when unreachable on the current map.
pub fn path_from_robot(
    belief: &Belief,
    oracle: &mut dyn PathOracle,
    goal: &PathGoal,
) -> Result<Option<f64>, PlanError> {
    Ok(oracle
        .length(belief.robot.xy(), goal)?
        .filter(|l| l.is_finite()))
}

/// A planner's usage: its own question count and the backend's tokens.
pub fn usage_of(calls: u32, reasoner: &dyn cmar_commonsense::Reasoner) -> Usage {
    let a = reasoner.accounting();
    Usage {
        calls,
        tokens: a.prompt_tokens + a.completion_tokens,
        fallbacks: a.fallbacks.len() as u32,
    }
}

/// What a planner spent on reasoners, for `TaskStatus`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Usage {
    pub calls: u32,
    pub tokens: u64,
    /// Questions the embedded fallback answered.
    pub fallbacks: u32,
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PlanError {
    #[error(transparent)]
    Oracle(#[from] OracleError),
    #[error("{0}")]
    Failed(String),
}

/// A search strategy. `decide` is called once per high-level step, only when no goal is
/// running and the target has not been seen.
pub trait Planner: Send {
    fn name(&self) -> &str;

    fn decide(
        &mut self,
        belief: &Belief,
        oracle: &mut dyn PathOracle,
    ) -> Result<Decision, PlanError>;

    /// Reasoner calls and tokens spent so far (zero for heuristic planners).
    fn usage(&self) -> Usage {
        Usage::default()
    }

    /// The scene graph the last decision was made over, once per rebuild (planners with
    /// an F3DSG); the node publishes it on `reasoning/f3dsg`.
    fn take_scene_graph(&mut self) -> Option<cmar_msgs::SceneGraphMsg> {
        None
    }
}

/// One actionable target of the baselines' action set: frontiers and closed objects.
#[derive(Debug, Clone, PartialEq)]
pub enum Candidate {
    Frontier { id: u32, centre: [f64; 2] },
    Object { instance: u32 },
}

impl Candidate {
    pub fn action(&self) -> Action {
        match self {
            Candidate::Frontier { centre, .. } => Action::Explore { centre: *centre },
            Candidate::Object { instance } => Action::Open {
                instance: *instance,
            },
        }
    }

    pub fn path_goal(&self) -> PathGoal {
        match self {
            Candidate::Frontier { centre, .. } => PathGoal::Point(*centre),
            Candidate::Object { instance } => PathGoal::Object(*instance),
        }
    }
}

impl fmt::Display for Candidate {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Candidate::Frontier { id, centre } => {
                write!(f, "frontier {id} at ({:.2}, {:.2})", centre[0], centre[1])
            }
            Candidate::Object { instance } => write!(f, "closed object {instance}"),
        }
    }
}

/// The frontiers and closed openable objects not blacklisted, in a fixed order (frontiers
/// by id, then objects by instance) so that planners tie-break reproducibly.
pub fn candidates(belief: &Belief) -> Vec<Candidate> {
    let mut frontiers: Vec<&Frontier> = belief
        .frontiers()
        .iter()
        .filter(|f| !belief.blacklist.contains_point(f.centre))
        .collect();
    frontiers.sort_by_key(|f| f.id);
    let objects = belief.objects.values().filter(|o| {
        o.openable
            && !o.open
            && !belief.opened.contains(&o.instance)
            && !belief.blacklist.contains_object(o.instance)
    });
    frontiers
        .into_iter()
        .map(|f| Candidate::Frontier {
            id: f.id,
            centre: f.centre,
        })
        .chain(objects.map(|o| Candidate::Object {
            instance: o.instance,
        }))
        .collect()
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use cmar_msgs::{Aabb3, FrontierKind};

    pub fn frontier(id: u32, centre: [f64; 2]) -> Frontier {
        Frontier {
            id,
            centre,
            cells: 10,
            kind: FrontierKind::Within,
            room: None,
        }
    }

    pub fn object(instance: u32, category: &str, openable: bool, open: bool) -> ObservedObject {
        ObservedObject {
            instance,
            category: category.into(),
            bbox: Aabb3 {
                min: [0.0; 3],
                max: [1.0; 3],
            },
            openable,
            open,
            pixels: 100,
            seen: false,
        }
    }

    pub fn belief(frontiers: Vec<Frontier>, objects: Vec<ObservedObject>) -> Belief {
        let mut b = Belief::new(TaskKind::Ios, TargetSpec::Category("apple".into()));
        b.topology = Arc::new(MapTopology {
            frontiers,
            ..Default::default()
        });
        b.objects = objects.into_iter().map(|o| (o.instance, o)).collect();
        b
    }

    #[test]
    fn a_failed_object_gets_one_second_try_when_released() {
        let mut b = Blacklist::default();
        let open = Action::Open { instance: 7 };
        b.add_failed(&open);
        b.add_target(&Action::Inspect { instance: 8 });
        assert!(b.contains_object(7) && b.contains_object(8));
        assert!(b.release_retries(), "7 failed once");
        assert!(!b.contains_object(7), "7 is back for its second try");
        assert!(b.contains_object(8), "a finished target stays done");
        b.add_failed(&open);
        assert!(!b.release_retries(), "the second failure is final");
        assert!(b.contains_object(7));
    }

    #[test]
    fn candidates_are_frontiers_and_closed_openables_not_blacklisted() {
        let mut b = belief(
            vec![frontier(2, [5.0, 0.0]), frontier(1, [1.0, 0.0])],
            vec![
                object(10, "fridge", true, false),
                object(11, "cabinet", true, true),
                object(12, "table", false, false),
                object(13, "drawer", true, false),
            ],
        );
        b.blacklist.add_object(13);
        b.blacklist.add_point([5.2, 0.1]);
        assert_eq!(
            candidates(&b),
            vec![
                Candidate::Frontier {
                    id: 1,
                    centre: [1.0, 0.0]
                },
                Candidate::Object { instance: 10 },
            ]
        );
    }
}
