//! `ActuationNode`: executes one goal at a time (navigate, reach, open, turn, stop) by
//! path queries, the pure controller, articulation requests and head targets. It reports
//! every goal state change and publishes a velocity every tick; it never decides what to
//! do next. With `[inspection] look_up_deg` set, a goal that leaves the robot at a place
//! ends with a look up and back (the same for every method), timed by the joint states.
//!
//! The planner's task status arrives every tick while it runs. Once heard, its silence
//! for `Tuning::planner_silence` (a cut link to the laptop, a dead planner) holds the
//! base: it brakes within its limits and the goal waits, its timers stopped, until the
//! planner is heard again. A goal given without a planner is never held.

use std::collections::BTreeMap;

use cmar_msgs::{
    Aabb3, ActuationGoal, ActuationStatus, Articulate, ArticulateAction, CmdVel, GoalKind,
    GoalState, HeadCommand, JointState, Keys, Msg, ObjectObservations, PathGoal, PathRequest,
    Pose2,
};
#[cfg(test)]
use cmar_msgs::{TaskState, TaskStatus};
use cmar_node::{Ctx, Input, Node, NodeError, NodeSpec, Params, Role};
use tracing::{debug, info, warn};

use crate::controller::{control, limit, ControlState, Gains, Limits, Mode};

/// Execution tunables. They are not in `config/cmar.toml` yet; the defaults suit the
/// Fetch at 10 Hz.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Tuning {
    pub gains: Gains,
    /// Replan the path this often while driving (seconds): the map grows as we go.
    pub replan_period: f64,
    /// Replan early after this long without progress (seconds) ...
    pub stall_replan: f64,
    /// ... and give up after this long (seconds).
    pub stall_fail: f64,
    /// A stalled drive backs off for `recover_reverse` seconds, first after twice
    /// `stall_replan` and then every `recover_period` seconds of stall.
    pub recover_period: f64,
    pub recover_reverse: f64,
    /// Back-offs per goal before the stall is left to fail it.
    pub max_recoveries: u32,
    /// Remaining path must shrink by this much to count as progress (metres).
    pub progress: f64,
    /// Smallest accepted arrival tolerance (metres).
    pub min_tolerance: f64,
    /// Arrival tolerance at the end of a Reach path (metres).
    pub reach_tolerance: f64,
    /// A Reach stops this far inside the reach distance, so tolerance and braking still
    /// leave the object within reach (metres).
    pub reach_margin: f64,
    /// Tolerance of Turn goals and of facing the object after a Reach (radians).
    pub angle_tolerance: f64,
    /// How long an Open waits for the object to be observed open (seconds).
    pub open_timeout: f64,
    /// Hold the base after the planner, once heard, has been silent this long (seconds).
    /// Silence is seen on the next odometry tick (10 Hz on the emulator), so braking
    /// begins up to a tick later: 0.5 s put it at 0.50-0.59 s after a cut link, past the
    /// deployment's goal of a stop within 0.5 s.
    pub planner_silence: f64,
}

impl Default for Tuning {
    fn default() -> Self {
        Self {
            gains: Gains::default(),
            replan_period: 0.5,
            stall_replan: 1.0,
            stall_fail: 12.0,
            recover_period: 3.0,
            recover_reverse: 0.8,
            max_recoveries: 2,
            progress: 0.1,
            min_tolerance: 0.05,
            reach_tolerance: 0.1,
            reach_margin: 0.2,
            angle_tolerance: 0.05,
            open_timeout: 3.0,
            planner_silence: 0.3,
        }
    }
}

/// A Navigate or the driving part of a Reach.
#[derive(Debug, Clone)]
struct Drive {
    goal: PathGoal,
    tolerance: f64,
    /// The object of a Reach: its box trims the path and is faced at the end.
    reach: Option<u32>,
    planned: u64,
    best: f64,
    progress: u64,
    /// Odometer reading at the last progress: a base that pushes against an obstacle
    /// drives nowhere, whatever a replanned path's length says.
    odometer_mark: f64,
    /// Backing off an obstacle until this tick, then replanning.
    recover_until: Option<u64>,
    /// Back-offs so far: a goal that keeps getting stuck fails.
    recoveries: u32,
}

#[derive(Debug, Clone)]
enum Job {
    Drive(Drive),
    /// The end of a Reach: turning to the object's box centre.
    Face,
    Turn,
    Stop,
    Open {
        instance: u32,
        sent: u64,
        confirmed: bool,
    },
    /// The end of a goal that succeeded at a place: the head looks up (`back` false),
    /// then comes back to rest (`back` true). `since` is when this phase's target was sent.
    Look {
        target: HeadCommand,
        back: bool,
        since: u64,
    },
}

/// A joint is at its target within this (radians, metres).
const JOINT_TOLERANCE: f64 = 1e-3;

#[derive(Debug, Clone)]
struct Active {
    id: u64,
    start_odometer: f64,
    job: Job,
}

#[derive(Debug, Clone, Copy)]
struct Known {
    bbox: Aabb3,
    open: bool,
}

pub struct ActuationNode {
    keys: Keys,
    dt: f64,
    reach: f64,
    tuning: Tuning,
    control: ControlState,
    pose: Option<Pose2>,
    /// Distance integrated from odometry since the node started.
    odometer: f64,
    objects: BTreeMap<u32, Known>,
    incoming: Option<ActuationGoal>,
    /// The last goal that ended, with its final status: the planner re-sends a goal
    /// whose end it has not heard (lost on the link), and is told again.
    ended: Option<(u64, Msg)>,
    active: Option<Active>,
    /// The head at rest, and where it looks up to; `None`: no look.
    rest: HeadCommand,
    look_up: Option<HeadCommand>,
    look_timeout: f64,
    /// The last head target sent, and the joints as last measured.
    head_target: HeadCommand,
    joints: Option<JointState>,
    /// The odometry stamp when the planner's task status last arrived (None: never: no
    /// planner). Odometry's stamps are the robot's time under either clock.
    planner_heard: Option<f64>,
    /// Ticks spent holding the base: the goals' own clock stands still meanwhile.
    held_ticks: u64,
    holding: bool,
    /// The latest odometry stamp (seconds).
    stamp: Option<f64>,
}

/// Distance in the floor plane from `p` to the footprint of `b`.
fn box_distance(b: &Aabb3, p: [f64; 2]) -> f64 {
    let dx = (b.min[0] - p[0]).max(p[0] - b.max[0]).max(0.0);
    let dy = (b.min[1] - p[1]).max(p[1] - b.max[1]).max(0.0);
    dx.hypot(dy)
}

fn path_length(from: [f64; 2], path: &[[f64; 2]]) -> f64 {
    std::iter::once(from)
        .chain(path.iter().copied())
        .collect::<Vec<_>>()
        .windows(2)
        .map(|w| (w[0][0] - w[1][0]).hypot(w[0][1] - w[1][1]))
        .sum()
}

impl ActuationNode {
    pub const NAME: &'static str = "actuation";

    pub fn new(keys: Keys, params: &Params) -> Self {
        Self::with_tuning(keys, params, Tuning::default())
    }

    pub fn with_tuning(keys: Keys, params: &Params, tuning: Tuning) -> Self {
        Self {
            keys,
            dt: params.sim.dt,
            reach: params.fetch.reach,
            tuning,
            control: ControlState::new(Limits::from_fetch(&params.fetch), tuning.gains),
            pose: None,
            odometer: 0.0,
            objects: BTreeMap::new(),
            incoming: None,
            ended: None,
            active: None,
            rest: params.camera.rest_head(),
            look_up: (params.inspection.look_up_deg > 0.0).then(|| {
                HeadCommand {
                    tilt: -params.inspection.look_up_deg.to_radians(),
                    ..params.camera.rest_head()
                }
                .clamped()
            }),
            look_timeout: params.inspection.look_timeout_s,
            head_target: params.camera.rest_head(),
            joints: None,
            planner_heard: None,
            held_ticks: 0,
            holding: false,
            stamp: None,
        }
    }

    /// The planner, once heard, has been silent past `planner_silence` by the robot's
    /// latest odometry stamp.
    fn planner_silent(&self) -> bool {
        match (self.planner_heard, self.stamp) {
            (Some(heard), Some(now)) => now - heard > self.tuning.planner_silence + 1e-9,
            _ => false,
        }
    }

    /// Slows to a standstill within the limits.
    fn brake(&mut self) -> CmdVel {
        let cmd = limit(
            CmdVel::default(),
            self.control.last,
            &self.control.limits,
            self.dt,
        );
        self.control.last = cmd;
        cmd
    }

    fn point_head(&mut self, target: HeadCommand, ctx: &mut Ctx<'_>) {
        self.head_target = target;
        ctx.publish(self.keys.head(), Msg::HeadCommand(target));
    }

    fn head_at(&self, target: &HeadCommand) -> bool {
        self.joints.is_some_and(|j| {
            (j.pan - target.pan).abs() <= JOINT_TOLERANCE
                && (j.tilt - target.tilt).abs() <= JOINT_TOLERANCE
                && (j.torso - target.torso).abs() <= JOINT_TOLERANCE
        })
    }

    /// One tick of a look: the next phase once the head is at its target (or the
    /// timeout passed), the goal's success once it is back.
    fn supervise_look(
        &mut self,
        target: HeadCommand,
        back: bool,
        since: u64,
        tick: u64,
        ctx: &mut Ctx<'_>,
    ) -> Option<Job> {
        let timed_out = tick.saturating_sub(since) >= self.ticks(self.look_timeout);
        if !(self.head_at(&target) || timed_out) {
            return Some(Job::Look {
                target,
                back,
                since,
            });
        }
        if timed_out {
            warn!(?target, "the head did not reach its target in time");
        }
        if back {
            return None;
        }
        let rest = self.rest;
        self.point_head(rest, ctx);
        Some(Job::Look {
            target: rest,
            back: true,
            since: tick,
        })
    }

    fn ticks(&self, seconds: f64) -> u64 {
        (seconds / self.dt).round().max(1.0) as u64
    }

    fn known_box(&self, instance: u32) -> Option<Aabb3> {
        self.objects
            .get(&instance)
            .map(|k| k.bbox)
            .filter(|b| !b.is_empty())
    }

    fn observe(&mut self, obs: &ObjectObservations) {
        for o in &obs.objects {
            self.objects.insert(
                o.instance,
                Known {
                    bbox: o.bbox,
                    open: o.open,
                },
            );
        }
        if let Some(Active {
            job:
                Job::Open {
                    instance,
                    confirmed,
                    ..
                },
            ..
        }) = &mut self.active
        {
            let shown_open = obs.container_view == Some((*instance, true))
                || obs
                    .objects
                    .iter()
                    .any(|o| o.instance == *instance && o.open);
            *confirmed |= shown_open;
        }
    }

    fn status(&self, id: u64, start_odometer: f64, state: GoalState) -> Msg {
        Msg::ActuationStatus(ActuationStatus {
            goal_id: id,
            state,
            driven: self.odometer - start_odometer,
        })
    }

    /// Asks mapping for a path and hands it to the controller. `Err` carries the reason
    /// to fail the goal with; a transport error keeps the current path when there is one.
    fn plan(&mut self, drive: &mut Drive, tick: u64, ctx: &mut Ctx<'_>) -> Result<(), String> {
        let pose = self.pose.ok_or("no odometry yet")?;
        let here = pose.xy();
        drive.planned = tick;
        let request = Msg::PathRequest(PathRequest {
            from: here,
            goal: drive.goal.clone(),
        });
        let reply = match ctx.query(&self.keys.path(), Some(request)) {
            Ok(Msg::PathReply(reply)) => reply,
            Ok(other) => return Err(format!("path server answered with {}", other.schema())),
            Err(e) if matches!(self.control.mode, Mode::Follow { .. }) => {
                warn!("replanning failed, keeping the current path: {e}");
                return Ok(());
            }
            Err(e) => return Err(format!("path query failed: {e}")),
        };
        if reply.length.is_none() {
            return Err(format!("no path to {:?}", drive.goal));
        }
        let mut path = reply.waypoints;
        if let Some(b) = drive.reach.and_then(|i| self.known_box(i)) {
            // Stop at the first waypoint within reach instead of driving up to the box:
            // shorter, and the braking profile plans for the real stopping point.
            let within = self.reach - self.tuning.reach_margin;
            if box_distance(&b, here) <= within {
                path.clear();
            } else if let Some(i) = path.iter().position(|p| box_distance(&b, *p) <= within) {
                path.truncate(i + 1);
            }
        }
        if path.is_empty() {
            path.push(here);
        }
        drive.best = path_length(here, &path);
        self.control.set_mode(Mode::Follow {
            path,
            next: 0,
            tolerance: drive.tolerance,
        });
        Ok(())
    }

    /// Starts `goal`; returns a terminal state when it ends at once.
    fn start(&mut self, goal: &ActuationGoal, tick: u64, ctx: &mut Ctx<'_>) -> Option<GoalState> {
        let drive = |goal: PathGoal, tolerance: f64, reach: Option<u32>| Drive {
            goal,
            tolerance,
            reach,
            planned: tick,
            best: f64::INFINITY,
            odometer_mark: self.odometer,
            recover_until: None,
            recoveries: 0,
            progress: tick,
        };
        let (job, end) = match goal.kind {
            GoalKind::Navigate { target, tolerance } => {
                let tolerance = tolerance.max(self.tuning.min_tolerance);
                let mut d = drive(PathGoal::Point(target), tolerance, None);
                let end = self.plan(&mut d, tick, ctx).err().map(GoalState::Failed);
                (Job::Drive(d), end)
            }
            GoalKind::Reach { instance } => {
                let tolerance = self.tuning.reach_tolerance;
                let mut d = drive(PathGoal::Object(instance), tolerance, Some(instance));
                let end = self.plan(&mut d, tick, ctx).err().map(GoalState::Failed);
                (Job::Drive(d), end)
            }
            GoalKind::Open { instance } => {
                self.control.set_mode(Mode::Idle);
                let already = self.objects.get(&instance).is_some_and(|k| k.open);
                if !already {
                    ctx.publish(
                        self.keys.articulate(),
                        Msg::Articulate(Articulate {
                            instance,
                            action: ArticulateAction::Open,
                        }),
                    );
                }
                let job = Job::Open {
                    instance,
                    sent: tick,
                    confirmed: already,
                };
                (job, None)
            }
            GoalKind::Turn { angle } => {
                self.control.set_mode(Mode::Rotate {
                    remaining: angle,
                    last_yaw: None,
                    tolerance: self.tuning.angle_tolerance,
                });
                (Job::Turn, None)
            }
            GoalKind::Stop => {
                self.control.set_mode(Mode::Idle);
                (Job::Stop, None)
            }
        };
        self.active = Some(Active {
            id: goal.id,
            start_odometer: self.odometer,
            job,
        });
        end
    }

    /// Checks the active goal after this tick's command; returns its end, if reached.
    fn supervise(&mut self, tick: u64, ctx: &mut Ctx<'_>) -> Option<GoalState> {
        let mut active = self.active.take()?;
        let end = match &mut active.job {
            Job::Drive(drive) => match self.supervise_drive(drive, tick, ctx) {
                DriveStep::Going => None,
                DriveStep::Ended(state) => Some(state),
                DriveStep::Face(point) => {
                    self.control.set_mode(Mode::Face {
                        point,
                        tolerance: self.tuning.angle_tolerance,
                    });
                    active.job = Job::Face;
                    None
                }
            },
            Job::Face | Job::Turn => self.control.arrived.then_some(GoalState::Succeeded),
            Job::Stop => self.control.stopped().then_some(GoalState::Succeeded),
            Job::Open {
                sent, confirmed, ..
            } => {
                if *confirmed {
                    Some(GoalState::Succeeded)
                } else if tick.saturating_sub(*sent) >= self.ticks(self.tuning.open_timeout) {
                    Some(GoalState::Failed("open failed".into()))
                } else {
                    None
                }
            }
            Job::Look {
                target,
                back,
                since,
            } => {
                let (target, back, since) = (*target, *back, *since);
                match self.supervise_look(target, back, since, tick, ctx) {
                    Some(job) => {
                        active.job = job;
                        None
                    }
                    None => Some(GoalState::Succeeded),
                }
            }
        };
        // A goal that succeeded at a place ends with the look, when there is one.
        let at_place = matches!(active.job, Job::Drive(_) | Job::Face | Job::Open { .. });
        let end = match (end, self.look_up) {
            (Some(GoalState::Succeeded), Some(up)) if at_place => {
                self.control.set_mode(Mode::Idle);
                self.point_head(up, ctx);
                active.job = Job::Look {
                    target: up,
                    back: false,
                    since: tick,
                };
                None
            }
            (end, _) => end,
        };
        if end.is_none() {
            self.active = Some(active);
        } else {
            self.finished(active, end.clone(), ctx);
        }
        end
    }

    fn finished(&mut self, active: Active, end: Option<GoalState>, ctx: &mut Ctx<'_>) {
        if let Some(state) = end {
            debug!(goal = active.id, ?state, "goal ended");
            self.control.set_mode(Mode::Idle);
            let msg = self.status(active.id, active.start_odometer, state);
            ctx.publish(self.keys.actuation_status(), msg.clone());
            self.ended = Some((active.id, msg));
        }
    }

    fn supervise_drive(&mut self, drive: &mut Drive, tick: u64, ctx: &mut Ctx<'_>) -> DriveStep {
        if self.control.arrived {
            let Some(instance) = drive.reach else {
                return DriveStep::Ended(GoalState::Succeeded);
            };
            let (Some(b), Some(pose)) = (self.known_box(instance), self.pose) else {
                // Nothing to face: the path's end is as close as mapping can take us.
                return DriveStep::Ended(GoalState::Succeeded);
            };
            let d = box_distance(&b, pose.xy());
            if d > self.reach {
                return DriveStep::Ended(GoalState::Failed(format!(
                    "could not get within reach of object {instance} ({d:.2} m from it)"
                )));
            }
            let c = b.centre();
            return DriveStep::Face([c[0], c[1]]);
        }
        // Progress: the remaining path shrank, and the base really moved. Replanning
        // resets `best`, so the shrinking alone would be fooled by every new path.
        let moved = self.odometer - drive.odometer_mark >= self.tuning.progress;
        if moved && self.control.remaining < drive.best - self.tuning.progress {
            drive.best = self.control.remaining;
            drive.progress = tick;
            drive.odometer_mark = self.odometer;
        }
        let stalled = tick.saturating_sub(drive.progress);
        if stalled >= self.ticks(self.tuning.stall_fail) {
            return DriveStep::Ended(GoalState::Failed("no progress".into()));
        }
        // Recovery: a base stuck against a door frame or a table corner (path following
        // cuts corners) backs off briefly, then drives a fresh path from where it is.
        if let Some(until) = drive.recover_until {
            if tick < until {
                return DriveStep::Going;
            }
            drive.recover_until = None;
            if let Err(reason) = self.plan(drive, tick, ctx) {
                return DriveStep::Ended(GoalState::Failed(reason));
            }
            return DriveStep::Going;
        }
        let period = self.ticks(self.tuning.recover_period).max(1);
        if drive.recoveries < self.tuning.max_recoveries
            && stalled >= self.ticks(self.tuning.stall_replan) * 2
            && (stalled - self.ticks(self.tuning.stall_replan) * 2).is_multiple_of(period)
        {
            drive.recoveries += 1;
            drive.recover_until = Some(tick + self.ticks(self.tuning.recover_reverse));
            self.control.set_mode(Mode::Reverse);
            // The base stands still against the obstacle whatever was commanded: ramp
            // from zero, not from the last command.
            self.control.last = CmdVel::default();
            return DriveStep::Going;
        }
        let due = tick.saturating_sub(drive.planned) >= self.ticks(self.tuning.replan_period);
        if due || stalled == self.ticks(self.tuning.stall_replan) {
            if let Err(reason) = self.plan(drive, tick, ctx) {
                return DriveStep::Ended(GoalState::Failed(reason));
            }
        }
        DriveStep::Going
    }
}

enum DriveStep {
    Going,
    Face([f64; 2]),
    Ended(GoalState),
}

impl Node for ActuationNode {
    fn spec(&self) -> NodeSpec {
        NodeSpec::new(Self::NAME, Role::Robot)
            .subscribe(self.keys.goal())
            .subscribe(self.keys.odom())
            .subscribe(self.keys.objects())
            .subscribe(self.keys.joints())
            // A heartbeat only: under the wall clock it must not start ticks.
            .subscribe_passive(self.keys.task_status())
            .publish(self.keys.cmd_vel())
            .publish(self.keys.articulate())
            .publish(self.keys.head())
            .publish(self.keys.actuation_status())
            .query(self.keys.path())
    }

    fn on_input(&mut self, input: &Input, _ctx: &mut Ctx<'_>) -> Result<(), NodeError> {
        match input.msg() {
            Msg::TaskStatus(_) if input.key == self.keys.task_status() => {
                self.planner_heard = Some(self.stamp.unwrap_or(0.0));
            }
            Msg::ActuationGoal(goal) if input.key == self.keys.goal() => {
                // The latest goal of a tick wins; earlier ones were superseded unseen.
                self.incoming = Some(goal.clone());
            }
            Msg::Odometry(odom) if input.key == self.keys.odom() => {
                if let Some(prev) = self.pose {
                    self.odometer += prev.distance_to(odom.pose.xy());
                }
                self.pose = Some(odom.pose);
                self.stamp = Some(odom.stamp);
            }
            Msg::ObjectObservations(obs) if input.key == self.keys.objects() => self.observe(obs),
            Msg::JointState(j) if input.key == self.keys.joints() => self.joints = Some(*j),
            other => return Err(NodeError::unexpected(&input.key, other)),
        }
        Ok(())
    }

    fn on_tick(&mut self, ctx: &mut Ctx<'_>) -> Result<(), NodeError> {
        if self.active.is_some() && self.planner_silent() {
            if !self.holding {
                warn!("the planner is silent: holding the base until it is heard again");
                self.holding = true;
            }
            self.held_ticks += 1;
            let cmd = self.brake();
            ctx.publish(self.keys.cmd_vel(), Msg::CmdVel(cmd));
            return Ok(());
        }
        if std::mem::take(&mut self.holding) {
            info!("the planner is heard again: the goal goes on");
        }
        // The goals' clock: it stood still while the base was held.
        let tick = ctx.tick() - self.held_ticks;
        if let Some(goal) = self.incoming.take() {
            if self.active.as_ref().is_some_and(|a| a.id == goal.id) {
                // A repeated goal is the same goal: keep executing it.
            } else if let Some((_, end)) = self.ended.as_ref().filter(|(id, _)| *id == goal.id) {
                // A finished goal again: its end did not reach the planner.
                ctx.publish(self.keys.actuation_status(), end.clone());
            } else {
                if let Some(old) = self.active.take() {
                    let msg = self.status(
                        old.id,
                        old.start_odometer,
                        GoalState::Failed("preempted".into()),
                    );
                    ctx.publish(self.keys.actuation_status(), msg);
                }
                debug!(goal = goal.id, kind = ?goal.kind, "goal started");
                // A goal that cut a look short brings the head back first.
                if self.head_target != self.rest {
                    let rest = self.rest;
                    self.point_head(rest, ctx);
                }
                let msg = self.status(goal.id, self.odometer, GoalState::Active);
                ctx.publish(self.keys.actuation_status(), msg);
                if let Some(end) = self.start(&goal, tick, ctx) {
                    let active = self.active.take();
                    if let Some(active) = active {
                        self.finished(active, Some(end), ctx);
                    }
                }
            }
        }
        let cmd = match self.pose {
            Some(pose) => control(&mut self.control, pose, self.dt),
            // Without odometry the only safe command is braking.
            None => self.brake(),
        };
        ctx.publish(self.keys.cmd_vel(), Msg::CmdVel(cmd));
        self.supervise(tick, ctx);
        Ok(())
    }
}

#[cfg(test)]
mod tests;
