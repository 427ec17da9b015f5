//! `PlannerNode`: runs one task with a `Planner`. It owns the task's bookkeeping (the
//! initial look-around, step and failure counts, the blacklist, success detection) and
//! turns decisions into actuation goals; it never drives the base itself.

use std::collections::{BTreeMap, BTreeSet, VecDeque};
use std::f64::consts::TAU;
use std::sync::Arc;

use cmar_msgs::{
    ActuationGoal, ActuationStatus, GoalKind, GoalState, Keys, MapTopology, Msg, ObservedObject,
    PathGoal, PathRequest, PlanDecision, Pose2, TargetSpec, TaskRequest, TaskState, TaskStatus,
};
use cmar_node::{Ctx, Input, Node, NodeError, NodeSpec, Params, Role};
use tracing::{info, warn};

use cmar_commonsense::Reasoner;

use crate::greedy::GreedyPlanner;
use crate::grounding::Grounding;
use crate::oracle::{OracleError, PathOracle};
use crate::planner::{Action, Belief, Blacklist, Outcome, Planner, StepRecord, NOTHING_LEFT};
use crate::random::RandomPlanner;
use crate::target::first_seen_target;

/// How often an awaited goal goes out again (seconds of robot time).
pub const GOAL_RESEND_S: f64 = 1.0;

/// Where the task is.
#[derive(Debug)]
enum Phase {
    /// The request arrived; the look-around goes out at this tick's end.
    Start,
    /// The initial 360° turn (MoMa-LLM protocol) is running.
    LookAround {
        goal: u64,
    },
    /// Ready for the next decision.
    Ready,
    /// A decision's goals are running: `current`, then `rest` in order.
    Executing {
        action: Action,
        current: u64,
        rest: VecDeque<GoalKind>,
    },
    Finished,
}

struct Task {
    request: TaskRequest,
    step_limit: u32,
    state: TaskState,
    phase: Phase,
    steps: u32,
    failures: u32,
    opened: BTreeSet<u32>,
    blacklist: Blacklist,
    history: Vec<StepRecord>,
}

pub struct PlannerNode {
    keys: Keys,
    planner: Box<dyn Planner>,
    default_step_limit: u32,
    max_failures: u32,
    /// Navigate tolerance for frontiers: within a body radius the camera sees past it.
    explore_tolerance: f64,
    robot: Pose2,
    objects: BTreeMap<u32, ObservedObject>,
    topology: Option<Arc<MapTopology>>,
    statuses: Vec<ActuationStatus>,
    task: Option<Task>,
    next_goal: u64,
    /// The goal last sent and when (robot time): re-sent every `GOAL_RESEND_S` while the
    /// task waits for it, since a goal or its end can be lost on a link that drops
    /// messages (zenoh drops rather than blocks on a congested link), and a lost one
    /// would leave the search waiting for ever.
    outgoing: Option<(ActuationGoal, f64)>,
    /// The latest odometry stamp (seconds): the robot's time under either clock.
    now: f64,
    /// Grounds instruction targets; without one, an instruction task fails at once.
    grounding: Option<Grounding>,
}

impl PlannerNode {
    pub const NAME: &'static str = "reasoning";

    pub fn new(keys: Keys, params: &Params, planner: Box<dyn Planner>) -> Self {
        Self {
            keys,
            planner,
            default_step_limit: params.planner.step_limit,
            max_failures: params.planner.max_consecutive_failures,
            explore_tolerance: params.fetch.radius,
            robot: Pose2::default(),
            objects: BTreeMap::new(),
            topology: None,
            statuses: Vec::new(),
            task: None,
            next_goal: 1,
            outgoing: None,
            now: 0.0,
            grounding: None,
        }
    }

    /// Grounds instruction targets with `reasoner` (question (f)).
    pub fn with_grounding(mut self, reasoner: Arc<dyn Reasoner>) -> Self {
        self.grounding = Some(Grounding::new(reasoner));
        self
    }

    /// The categories the current instruction is grounded to (empty for categories).
    fn grounded(&self) -> BTreeSet<String> {
        self.grounding
            .as_ref()
            .map(|g| g.satisfying().clone())
            .unwrap_or_default()
    }

    /// Judges newly observed categories against an instruction target.
    fn ground(&mut self) {
        let Some(TargetSpec::Instruction(text)) = self.task.as_ref().map(|t| &t.request.target)
        else {
            return;
        };
        let Some(g) = self.grounding.as_mut() else {
            return;
        };
        match g.update(text, self.objects.values()) {
            Ok(new) if !new.is_empty() => info!(instruction = %text, satisfying = ?new, "grounded"),
            Ok(_) => {}
            Err(e) => warn!("{e}"),
        }
    }

    pub fn greedy(keys: Keys, params: &Params) -> Self {
        Self::new(keys, params, Box::new(GreedyPlanner::new()))
    }

    pub fn random(keys: Keys, params: &Params) -> Self {
        Self::new(keys, params, Box::new(RandomPlanner::from_params(params)))
    }

    /// The current task state, if a task was requested.
    pub fn task_state(&self) -> Option<&TaskState> {
        self.task.as_ref().map(|t| &t.state)
    }

    fn merge(&mut self, obs: &[ObservedObject]) {
        for o in obs {
            match self.objects.get_mut(&o.instance) {
                Some(known) => {
                    // Seen and a visible handle are facts once established; open state,
                    // box and category follow perception's latest estimate.
                    known.seen |= o.seen;
                    known.openable |= o.openable;
                    known.open = o.open;
                    known.bbox = o.bbox;
                    known.pixels = o.pixels;
                    known.category.clone_from(&o.category);
                }
                None => {
                    self.objects.insert(o.instance, o.clone());
                }
            }
        }
    }

    fn send_goal(&mut self, kind: GoalKind, ctx: &mut Ctx<'_>) -> u64 {
        let id = self.next_goal;
        self.next_goal += 1;
        let goal = ActuationGoal { id, kind };
        ctx.publish(self.keys.goal(), Msg::ActuationGoal(goal.clone()));
        self.outgoing = Some((goal, self.now));
        id
    }

    /// Sends the awaited goal again once `GOAL_RESEND_S` has passed since it last went
    /// out. Actuation keeps executing a goal it already has and repeats the end of one it
    /// finished, so a repeat changes nothing but the messages on the link.
    fn resend_goal(&mut self, ctx: &mut Ctx<'_>) {
        let awaited = match self.task.as_ref().map(|t| &t.phase) {
            Some(Phase::LookAround { goal }) => *goal,
            Some(Phase::Executing { current, .. }) => *current,
            _ => return,
        };
        if let Some((goal, sent)) = self.outgoing.as_mut() {
            if goal.id == awaited && self.now - *sent >= GOAL_RESEND_S {
                ctx.publish(self.keys.goal(), Msg::ActuationGoal(goal.clone()));
                *sent = self.now;
            }
        }
    }

    fn finish(&mut self, state: TaskState, ctx: &mut Ctx<'_>) {
        let found = match &state {
            TaskState::Done { instance: Some(id) } => {
                self.objects.get(id).map(|o| o.category.as_str())
            }
            _ => None,
        };
        info!(?state, found, "task finished");
        self.send_goal(GoalKind::Stop, ctx);
        if let Some(task) = self.task.as_mut() {
            task.state = state;
            task.phase = Phase::Finished;
        }
    }

    /// Applies this tick's actuation statuses to the running goal.
    fn apply_statuses(&mut self, ctx: &mut Ctx<'_>) {
        for status in std::mem::take(&mut self.statuses) {
            let Some(task) = self.task.as_mut() else {
                return;
            };
            let outcome = match &status.state {
                GoalState::Active => continue,
                GoalState::Succeeded => Outcome::Succeeded,
                GoalState::Failed(reason) => Outcome::Failed(reason.clone()),
            };
            match &mut task.phase {
                Phase::LookAround { goal } if *goal == status.goal_id => {
                    if let Outcome::Failed(reason) = &outcome {
                        warn!("initial look-around failed: {reason}");
                    }
                    task.phase = Phase::Ready;
                }
                Phase::Executing {
                    action,
                    current,
                    rest,
                } if *current == status.goal_id => {
                    if outcome == Outcome::Succeeded {
                        if let Some(kind) = rest.pop_front() {
                            // Inlined `send_goal`: `task` still borrows `self.task`.
                            let id = self.next_goal;
                            self.next_goal += 1;
                            *current = id;
                            let goal = ActuationGoal { id, kind };
                            ctx.publish(self.keys.goal(), Msg::ActuationGoal(goal.clone()));
                            self.outgoing = Some((goal, self.now));
                            continue;
                        }
                    }
                    let action = action.clone();
                    self.end_step(action, outcome, ctx);
                }
                // A status of an older goal, or of the final Stop: not ours to act on.
                _ => {}
            }
        }
    }

    fn end_step(&mut self, action: Action, outcome: Outcome, ctx: &mut Ctx<'_>) {
        let max_failures = self.max_failures;
        let Some(task) = self.task.as_mut() else {
            return;
        };
        // Finished targets are blacklisted as well as failed ones: an explored frontier
        // that stays on the map, or an inspected receptacle, has nothing more to show.
        match &outcome {
            Outcome::Succeeded => task.blacklist.add_target(&action),
            Outcome::Failed(_) => task.blacklist.add_failed(&action),
        }
        let failed = match &outcome {
            Outcome::Succeeded => {
                if let Action::Open { instance } = action {
                    task.opened.insert(instance);
                }
                task.failures = 0;
                None
            }
            Outcome::Failed(reason) => {
                task.failures += 1;
                Some(reason.clone())
            }
        };
        task.history.push(StepRecord {
            step: task.steps,
            action,
            outcome,
        });
        task.phase = Phase::Ready;
        if let Some(reason) = failed {
            if task.failures >= max_failures {
                let n = task.failures;
                self.finish(
                    TaskState::Failed(format!("{n} consecutive failures (last: {reason})")),
                    ctx,
                );
            }
        }
    }

    fn decide(&mut self, ctx: &mut Ctx<'_>) {
        let Some(topology) = self.topology.clone() else {
            return; // Nothing to plan over until mapping has published once.
        };
        let grounded = self.grounded();
        let Some(task) = self.task.as_mut() else {
            return;
        };
        if task.steps >= task.step_limit {
            self.finish(TaskState::Failed("step limit".into()), ctx);
            return;
        }
        let mut oracle = QueryOracle {
            ctx: &mut *ctx,
            key: self.keys.path(),
            cache: BTreeMap::new(),
        };
        let decided = loop {
            let belief = Belief {
                task: task.request.task,
                target: task.request.target.clone(),
                robot: self.robot,
                objects: self.objects.clone(),
                topology: topology.clone(),
                opened: task.opened.clone(),
                blacklist: task.blacklist.clone(),
                step: task.steps,
                history: task.history.clone(),
                grounded: grounded.clone(),
            };
            let decided = self.planner.decide(&belief, &mut oracle);
            // Before giving up, the objects that failed once get their second try, on
            // the map as it is now (the same rule for every planner).
            let nothing_left = matches!(&decided,
                Ok(d) if d.action == Action::GiveUp(NOTHING_LEFT.into()));
            if !(nothing_left && task.blacklist.release_retries()) {
                break decided.map(|d| (d, belief));
            }
        };
        let (decision, belief) = match decided {
            Ok(d) => d,
            Err(e) => {
                // A planner error (a failing path server, say) costs no step but counts
                // as a failure, so a persistent fault still ends the task.
                warn!(planner = self.planner.name(), "planning failed: {e}");
                task.failures += 1;
                if task.failures >= self.max_failures {
                    self.finish(TaskState::Failed(format!("planner error: {e}")), ctx);
                }
                return;
            }
        };
        if decision.counts_as_step {
            task.steps += 1;
        }
        let step = task.steps;
        info!(step, action = %decision.action, reason = %decision.reason, "decision");
        ctx.publish(
            self.keys.plan(),
            Msg::PlanDecision(PlanDecision {
                step,
                action: decision.action.to_string(),
                reason: decision.reason.clone(),
            }),
        );
        if let Some(mut graph) = self.planner.take_scene_graph() {
            graph.step = step;
            ctx.publish(self.keys.f3dsg(), Msg::SceneGraph(Arc::new(graph)));
        }
        let mut goals: VecDeque<GoalKind> = match &decision.action {
            Action::Explore { centre } => [GoalKind::Navigate {
                target: *centre,
                tolerance: self.explore_tolerance,
            }]
            .into(),
            Action::Open { instance } => [
                GoalKind::Reach {
                    instance: *instance,
                },
                GoalKind::Open {
                    instance: *instance,
                },
            ]
            .into(),
            Action::Inspect { instance } => [GoalKind::Reach {
                instance: *instance,
            }]
            .into(),
            Action::Done => {
                let instance = first_seen_target(&belief.target, &belief.grounded, &self.objects);
                self.finish(TaskState::Done { instance }, ctx);
                return;
            }
            Action::GiveUp(reason) => {
                self.finish(TaskState::Failed(reason.clone()), ctx);
                return;
            }
        };
        let Some(first) = goals.pop_front() else {
            return;
        };
        let current = self.send_goal(first, ctx);
        if let Some(task) = self.task.as_mut() {
            task.phase = Phase::Executing {
                action: decision.action,
                current,
                rest: goals,
            };
        }
    }
}

impl Node for PlannerNode {
    fn spec(&self) -> NodeSpec {
        NodeSpec::new(Self::NAME, Role::Robot)
            .subscribe(self.keys.task_request())
            .subscribe(self.keys.objects())
            .subscribe(self.keys.topology())
            .subscribe(self.keys.actuation_status())
            .subscribe(self.keys.odom())
            .publish(self.keys.goal())
            .publish(self.keys.task_status())
            .publish(self.keys.plan())
            .publish(self.keys.f3dsg())
            .query(self.keys.path())
    }

    fn on_input(&mut self, input: &Input, ctx: &mut Ctx<'_>) -> Result<(), NodeError> {
        match input.msg() {
            Msg::TaskRequest(req) if input.key == self.keys.task_request() => {
                info!(target = ?req.target, "task requested");
                let step_limit = if req.step_limit > 0 {
                    req.step_limit
                } else {
                    self.default_step_limit
                };
                self.task = Some(Task {
                    request: req.clone(),
                    step_limit,
                    state: TaskState::Running,
                    phase: Phase::Start,
                    steps: 0,
                    failures: 0,
                    opened: BTreeSet::new(),
                    blacklist: Blacklist::default(),
                    history: Vec::new(),
                });
                // Statuses of an earlier task's goals must not leak into this one.
                self.statuses.clear();
                match self.grounding.as_mut() {
                    Some(g) => g.reset(),
                    None if matches!(req.target, TargetSpec::Instruction(_)) => self.finish(
                        TaskState::Failed(
                            "instruction targets need a reasoner to ground them; this planner \
                             has none"
                                .into(),
                        ),
                        ctx,
                    ),
                    None => {}
                }
            }
            Msg::ObjectObservations(obs) if input.key == self.keys.objects() => {
                self.merge(&obs.objects);
            }
            Msg::MapTopology(topo) if input.key == self.keys.topology() => {
                self.topology = Some(topo.clone());
            }
            Msg::ActuationStatus(s) if input.key == self.keys.actuation_status() => {
                self.statuses.push(s.clone());
            }
            Msg::Odometry(odom) if input.key == self.keys.odom() => {
                self.robot = odom.pose;
                self.now = odom.stamp;
            }
            other => return Err(NodeError::unexpected(&input.key, other)),
        }
        Ok(())
    }

    fn on_tick(&mut self, ctx: &mut Ctx<'_>) -> Result<(), NodeError> {
        if self.task.is_none() {
            return Ok(());
        }
        self.apply_statuses(ctx);
        let running = self.task.as_ref().is_some_and(|t| !t.state.is_terminal());
        if running {
            self.ground();
            // Success is checked every tick, not only between steps: the paper stops the
            // search "immediately ... upon visual acquisition of the target".
            let none = BTreeSet::new();
            let grounded = self.grounding.as_ref().map_or(&none, |g| g.satisfying());
            let seen = self
                .task
                .as_ref()
                .and_then(|t| first_seen_target(&t.request.target, grounded, &self.objects));
            if let Some(instance) = seen {
                self.finish(
                    TaskState::Done {
                        instance: Some(instance),
                    },
                    ctx,
                );
            }
        }
        match self.task.as_ref().map(|t| &t.phase) {
            Some(Phase::Start) => {
                let goal = self.send_goal(GoalKind::Turn { angle: TAU }, ctx);
                if let Some(task) = self.task.as_mut() {
                    task.phase = Phase::LookAround { goal };
                }
            }
            Some(Phase::Ready) => self.decide(ctx),
            _ => {}
        }
        self.resend_goal(ctx);
        if let Some(task) = &self.task {
            let usage = self.planner.usage();
            ctx.publish(
                self.keys.task_status(),
                Msg::TaskStatus(TaskStatus {
                    state: task.state.clone(),
                    steps: task.steps,
                    reasoner_calls: usage.calls,
                    tokens: usage.tokens,
                    fallbacks: usage.fallbacks,
                }),
            );
        }
        Ok(())
    }

    fn memory(&self) -> Option<(u16, Vec<u8>)> {
        cmar_node::memory_of(Self::NAME, MEMORY_VERSION, self.save_memory())
    }

    fn restore(&mut self, version: u16, bytes: &[u8]) -> Result<String, NodeError> {
        let m = PlannerMemory::decode(version, bytes).map_err(NodeError::Failed)?;
        Ok(self.take_memory(m))
    }
}

/// `PathOracle` over `map/path` queries from this tick's context, cached per decision
/// (planners often ask the same path twice).
struct QueryOracle<'c, 'a> {
    ctx: &'c mut Ctx<'a>,
    key: String,
    cache: BTreeMap<(u64, u64, GoalKey), Option<f64>>,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
enum GoalKey {
    Point(u64, u64),
    Object(u32),
}

impl PathOracle for QueryOracle<'_, '_> {
    fn length(&mut self, from: [f64; 2], goal: &PathGoal) -> Result<Option<f64>, OracleError> {
        let goal_key = match goal {
            PathGoal::Point(p) => GoalKey::Point(p[0].to_bits(), p[1].to_bits()),
            PathGoal::Object(i) => GoalKey::Object(*i),
        };
        let key = (from[0].to_bits(), from[1].to_bits(), goal_key);
        if let Some(l) = self.cache.get(&key) {
            return Ok(*l);
        }
        let request = Msg::PathRequest(PathRequest {
            from,
            goal: goal.clone(),
        });
        let length = match self.ctx.query(&self.key, Some(request)) {
            // A path that ends short of an object does not make it reachable.
            Ok(Msg::PathReply(reply)) => reply.length.filter(|_| reply.reaches),
            Ok(other) => {
                return Err(OracleError(format!(
                    "`{}` answered with {}",
                    self.key,
                    other.schema()
                )))
            }
            Err(e) => return Err(OracleError(e.to_string())),
        };
        self.cache.insert(key, length);
        Ok(length)
    }
}

mod memory;
#[cfg(test)]
mod tests;

pub use memory::{PlannerMemory, VERSION as MEMORY_VERSION};
