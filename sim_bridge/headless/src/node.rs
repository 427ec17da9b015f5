//! `SimNode`, the headless bridge as a `cmar_node::Node`: it owns the clock and the world,
//! applies actuation's commands of tick k-1 at tick k (base velocity, articulation, head
//! and torso targets), publishes odometry, joint states, camera frames (by the render
//! rule), container views and the task request, and serves `sim/control` and
//! `sim/ground_truth`. Bad input is an error value, never a panic.

use std::collections::BTreeMap;
use std::sync::Arc;

use cmar_msgs::keys::InvalidId;
use cmar_msgs::{
    ArticulateAction, CameraFrame, CmdVel, ContainerView, GroundTruth, HeadCommand, JointState,
    Keys, Msg, Odometry, Pose2, Relation, SimControl, SimReply, TaskRequest, ViewedObject,
};
use cmar_node::{Ctx, Input, Node, NodeError, NodeSpec, Params, Role};
use cmar_perception::ground_truth;
use tracing::debug;

use crate::camera::{seen_instances, Camera, Geometry};
use crate::episode::{shortest_path_any, Episode};
use crate::geom2::wrap_angle;
use crate::head::Head;
use crate::prior::{self, Prior};
use crate::scene::{ObjectKind, Placement, SpecError};
use crate::structure::Entity;
use crate::world::World;
use cmar_msgs::MEMORY_STAMP;

/// The bridge's node name.
pub const NODE_NAME: &str = "sim";
/// The reach rule: the robot must face a container within this angle to inspect it.
pub const REACH_FACING_DEG: f64 = 60.0;

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SimError {
    #[error("robot id: {0}")]
    Keys(#[from] InvalidId),
    #[error("episode: {0}")]
    Episode(#[from] SpecError),
    #[error("start: the robot's footprint collides at ({x:.2}, {y:.2})")]
    StartInCollision { x: f64, y: f64 },
}

/// What a container view showed last, to publish it once per change.
type Shown = (bool, Vec<(u32, Relation)>);

/// One running (or finished) episode.
struct Run {
    task_request: TaskRequest,
    /// Categories whose sighting is success (the target, or an instruction's accepted ones).
    targets: Vec<String>,
    world: World,
    geometry: Geometry,
    geometry_stale: bool,
    /// Episode ticks processed so far.
    ticks: u64,
    last_frame: Option<Pose2>,
    /// The head's joints when the last frame was rendered.
    last_frame_joints: JointState,
    head: Head,
    /// A head target received this tick, applied at the next.
    head_cmd: Option<HeadCommand>,
    /// Sim time of the last frame rendered.
    last_frame_stamp: f64,
    frame_seq: u64,
    cmd: CmdVel,
    articulate: Vec<(u32, ArticulateAction)>,
    shortest_path: Option<f64>,
    shown: BTreeMap<usize, Shown>,
    finished: bool,
    /// Ground truth frozen when the planner reported the end of the task, so that metrics
    /// do not depend on how long a supervisor takes to stop the bridge.
    frozen: Option<GroundTruth>,
    /// NTS / TR: the world before the change and the prior block, delivered at tick 0.
    prior: Option<(Prior, World)>,
}

pub struct SimNode {
    params: Params,
    keys: Keys,
    camera: Camera,
    run: Option<Run>,
}

impl SimNode {
    /// A bridge that stays idle until a `SimControl::Reset`.
    pub fn new(params: Params) -> Result<Self, SimError> {
        let keys = Keys::new(&params.robot.id)?;
        Ok(Self {
            camera: Camera::new(&params.camera),
            keys,
            params,
            run: None,
        })
    }

    /// A bridge that starts ticking `episode` at once.
    pub fn with_episode(params: Params, episode: Episode) -> Result<Self, SimError> {
        let mut node = Self::new(params)?;
        node.reset(episode)?;
        Ok(node)
    }

    /// Starts `episode` from its tick 0. A start in collision is refused: the robot could
    /// never move (every step would be refused), so the episode would measure nothing.
    pub fn reset(&mut self, episode: Episode) -> Result<(), SimError> {
        let p = &self.params;
        let start = episode.start;
        let task_request = episode.task_request(p.planner.step_limit);
        let targets = episode.accepted();
        let world = World::new(episode.scene, start, &p.fetch, &p.sim);
        if world.collides_at(start.xy()) {
            return Err(SimError::StartInCollision {
                x: start.x,
                y: start.y,
            });
        }
        let shortest_path = shortest_path_any(world.scene(), start, &targets, &p.fetch);
        let prior = match &episode.prior {
            Some(block) => Some((
                block.clone(),
                block.world_before(world.scene(), &p.fetch, &p.sim)?,
            )),
            None => None,
        };
        self.run = Some(Run {
            task_request,
            targets,
            geometry: Geometry::build(&world),
            geometry_stale: false,
            world,
            ticks: 0,
            last_frame: None,
            last_frame_joints: JointState::default(),
            head: Head::new(&p.camera, &p.fetch),
            head_cmd: None,
            last_frame_stamp: 0.0,
            frame_seq: 0,
            cmd: CmdVel::default(),
            articulate: Vec::new(),
            shortest_path,
            shown: BTreeMap::new(),
            finished: false,
            frozen: None,
            prior,
        });
        Ok(())
    }

    /// The world of the current episode, for tests and tools.
    pub fn world(&self) -> Option<&World> {
        self.run.as_ref().map(|r| &r.world)
    }

    pub fn ground_truth(&self) -> Option<GroundTruth> {
        let run = self.run.as_ref()?;
        if let Some(frozen) = &run.frozen {
            return Some(frozen.clone());
        }
        let w = &run.world;
        let opened = (0..w.scene().objects.len())
            .filter(|&i| w.is_object_open(i) && !w.scene().objects[i].open)
            .map(|i| w.scene().objects[i].id.clone())
            .collect();
        Some(GroundTruth {
            tick: run.ticks.saturating_sub(1),
            robot: w.pose(),
            distance_travelled: w.distance_travelled(),
            object_interactions: w.object_interactions(),
            seen: w.seen_ids(),
            target_seen: run.targets.iter().any(|t| w.category_seen(t)),
            shortest_path: run.shortest_path,
            collisions: w.collisions(),
            opened,
            finished: run.finished,
        })
    }

    /// Ends the episode: freezes the ground truth and stops ticking.
    fn finish(&mut self) {
        if let Some(run) = self.run.as_mut() {
            run.finished = true;
        }
        let frozen = self.ground_truth();
        if let Some(run) = self.run.as_mut() {
            if run.frozen.is_none() {
                run.frozen = frozen;
            }
        }
    }

    fn control(&mut self, request: Option<&Msg>, key: &str) -> Result<Msg, NodeError> {
        match request {
            Some(Msg::SimControl(SimControl::Reset { episode_json })) => {
                let started = Episode::from_json_str(episode_json)
                    .map_err(SimError::from)
                    .and_then(|ep| self.reset(ep));
                Ok(Msg::SimReply(match started {
                    Ok(()) => SimReply::Ok,
                    Err(e) => SimReply::Error(e.to_string()),
                }))
            }
            Some(Msg::SimControl(SimControl::Stop)) => {
                self.finish();
                Ok(Msg::SimReply(SimReply::Ok))
            }
            Some(other) => Err(NodeError::unexpected(key, other)),
            None => Err(NodeError::Failed(format!(
                "`{key}` needs a SimControl request"
            ))),
        }
    }
}

impl Run {
    /// What inspecting container `i` shows now: what is on it, and inside it if open.
    fn view_of(&self, i: usize) -> (Shown, Vec<ViewedObject>) {
        let w = &self.world;
        let open = w.is_object_open(i);
        let mut children: Vec<(usize, Placement)> = w
            .children(i, Placement::OnTop)
            .into_iter()
            .map(|c| (c, Placement::OnTop))
            .collect();
        if open {
            children.extend(
                w.children(i, Placement::Inside)
                    .into_iter()
                    .map(|c| (c, Placement::Inside)),
            );
        }
        let objects: Vec<ViewedObject> = children
            .iter()
            .map(|&(c, rel)| {
                let o = &w.scene().objects[c];
                ViewedObject {
                    instance: w.ids().id(Entity::Object(c)),
                    category: o.category.clone(),
                    bbox: o.aabb(),
                    relation: rel.to_msg(),
                }
            })
            .collect();
        let key = objects.iter().map(|o| (o.instance, o.relation)).collect();
        ((open, key), objects)
    }

    /// Publishes container `i`'s view if it shows something new, and marks it seen.
    fn inspect(&mut self, i: usize, stamp: f64, out: &mut Vec<ContainerView>) {
        let (shown, objects) = self.view_of(i);
        if self.shown.get(&i) == Some(&shown) {
            return;
        }
        for o in &objects {
            if let Some(Entity::Object(c)) = self.world.ids().entity(o.instance) {
                self.world.mark_seen(c);
            }
        }
        out.push(ContainerView {
            stamp,
            container: self.world.ids().id(Entity::Object(i)),
            opened: shown.0,
            objects,
        });
        self.shown.insert(i, shown);
    }
}

impl Node for SimNode {
    fn spec(&self) -> NodeSpec {
        let k = &self.keys;
        NodeSpec::new(NODE_NAME, Role::Bridge)
            .subscribe(k.cmd_vel())
            .subscribe(k.articulate())
            .subscribe(k.head())
            .subscribe(k.task_status())
            .publish(k.odom())
            .publish(k.joints())
            .publish(k.head_camera_frame())
            .publish(k.head_camera_detections())
            .publish(k.container_view())
            .publish(k.task_request())
            .serve(k.sim_control())
            .serve(k.ground_truth())
    }

    fn on_input(&mut self, input: &Input, _ctx: &mut Ctx<'_>) -> Result<(), NodeError> {
        let key = input.key.as_str();
        let msg = input.msg();
        if key == self.keys.cmd_vel() {
            let Msg::CmdVel(cmd) = msg else {
                return Err(NodeError::unexpected(key, msg));
            };
            if !(cmd.linear.is_finite() && cmd.angular.is_finite()) {
                return Err(NodeError::Failed(format!(
                    "cmd_vel must be finite, got {cmd:?}"
                )));
            }
            if let Some(run) = self.run.as_mut() {
                run.cmd = *cmd;
            }
            Ok(())
        } else if key == self.keys.articulate() {
            let Msg::Articulate(a) = msg else {
                return Err(NodeError::unexpected(key, msg));
            };
            if let Some(run) = self.run.as_mut() {
                run.articulate.push((a.instance, a.action));
            }
            Ok(())
        } else if key == self.keys.head() {
            let Msg::HeadCommand(cmd) = msg else {
                return Err(NodeError::unexpected(key, msg));
            };
            if let Some(run) = self.run.as_mut() {
                run.head_cmd = Some(*cmd);
            }
            Ok(())
        } else if key == self.keys.task_status() {
            let Msg::TaskStatus(status) = msg else {
                return Err(NodeError::unexpected(key, msg));
            };
            if status.state.is_terminal() {
                self.finish();
            }
            Ok(())
        } else {
            Err(NodeError::unexpected(key, msg))
        }
    }

    fn on_tick(&mut self, ctx: &mut Ctx<'_>) -> Result<(), NodeError> {
        let params = &self.params;
        let Some(run) = self.run.as_mut() else {
            return Ok(());
        };
        if run.finished {
            return Ok(());
        }
        let k = run.ticks;
        let stamp = k as f64 * params.sim.dt;
        let mut views = Vec::new();
        if k > 0 {
            for (instance, action) in std::mem::take(&mut run.articulate) {
                match run.world.articulate(instance, action) {
                    Ok(e) => {
                        run.geometry_stale = true;
                        if let (Entity::Object(i), ArticulateAction::Open) = (e, action) {
                            run.inspect(i, stamp, &mut views);
                        }
                    }
                    Err(e) => debug!(instance, "articulate refused: {e}"),
                }
            }
            // A missing command is a stop: the bridge never replays a stale command.
            let cmd = std::mem::take(&mut run.cmd);
            run.world.step(cmd);
            if let Some(target) = run.head_cmd.take() {
                run.head.command(target);
            }
        } else {
            run.articulate.clear();
            run.cmd = CmdVel::default();
            run.head_cmd = None;
        }
        // The head holds its target: unlike the base, a joint that stops receiving
        // commands stays where it is.
        let head_moved = run
            .head
            .step(if k > 0 { params.sim.dt } else { 0.0 }, stamp);
        let joints = run.head.joints();
        ctx.publish(self.keys.joints(), Msg::JointState(joints));
        let (linear, angular) = run.world.velocity();
        let pose = run.world.pose();
        ctx.publish(
            self.keys.odom(),
            Msg::Odometry(Odometry {
                stamp,
                pose,
                linear,
                angular,
            }),
        );
        if k == 0 {
            ctx.publish(
                self.keys.task_request(),
                Msg::TaskRequest(run.task_request.clone()),
            );
        }
        if k == 0 {
            // The prior, as the robot's earlier visit would have left it: frames of the
            // house as it was and the contents of the containers it knows. Not "seen"
            // for the metrics: that was before this episode.
            if let Some((block, before)) = run.prior.take() {
                let (frames, prior_views) =
                    prior::deliver(&before, &block, &self.camera, run.frame_seq, MEMORY_STAMP);
                run.frame_seq += frames.len() as u64;
                for f in frames {
                    publish_frame(ctx, &self.keys, f);
                }
                for v in prior_views {
                    ctx.publish(self.keys.container_view(), Msg::ContainerView(v));
                }
            }
        }
        let c = &params.camera;
        let due = match run.last_frame {
            None => true,
            Some(last) => {
                last.distance_to(pose.xy()) >= c.render_every_m
                    || wrap_angle(pose.yaw - last.yaw).abs().to_degrees() >= c.render_every_deg
                    || run.geometry_stale
                    // A head that has just come to rest somewhere new: the look it was
                    // sent for.
                    || (head_moved && run.head.settled() && moved_head(&run.last_frame_joints, &joints))
                    || (c.render_every_s > 0.0
                        && stamp - run.last_frame_stamp >= c.render_every_s - 1e-9)
            }
        };
        if due {
            if run.geometry_stale {
                run.geometry = Geometry::build(&run.world);
                run.geometry_stale = false;
            }
            let frame = self
                .camera
                .render_with(&run.geometry, pose, &joints, run.frame_seq, stamp);
            run.frame_seq += 1;
            run.last_frame = Some(pose);
            run.last_frame_joints = joints;
            run.last_frame_stamp = stamp;
            for id in seen_instances(&frame, c.seen_min_pixels, c.seen_max_depth) {
                if let Some(Entity::Object(i)) = run.world.ids().entity(id) {
                    run.world.mark_seen(i);
                }
            }
            publish_frame(ctx, &self.keys, frame);
        }
        if run.world.is_stopped() {
            let facing = REACH_FACING_DEG.to_radians();
            let reached: Vec<usize> = (0..run.world.scene().objects.len())
                .filter(|&i| run.world.scene().objects[i].kind != ObjectKind::Movable)
                .filter(|&i| run.world.has_reached(i, facing))
                .collect();
            for i in reached {
                run.inspect(i, stamp, &mut views);
            }
        }
        for v in views {
            ctx.publish(self.keys.container_view(), Msg::ContainerView(v));
        }
        run.ticks += 1;
        if run.ticks >= params.sim.max_ticks {
            self.finish();
            ctx.request_stop();
        }
        Ok(())
    }

    fn on_query(
        &mut self,
        key: &str,
        request: Option<&Msg>,
        _tick: Option<u64>,
    ) -> Result<Msg, NodeError> {
        if key == self.keys.sim_control() {
            self.control(request, key)
        } else if key == self.keys.ground_truth() {
            self.ground_truth()
                .map(Msg::GroundTruth)
                .ok_or_else(|| NodeError::Failed("no episode has been started".into()))
        } else {
            Err(NodeError::Failed(format!("no queryable on `{key}`")))
        }
    }

    fn is_idle(&self) -> bool {
        self.run.as_ref().is_none_or(|r| r.finished)
    }
}

/// Whether the head's joints differ between two states.
fn moved_head(a: &JointState, b: &JointState) -> bool {
    (a.pan, a.tilt, a.torso) != (b.pan, b.tilt, b.torso)
}

/// A frame and its ground-truth detections: the simulator is its own perfect detector,
/// on the same key a real detector publishes on.
fn publish_frame(ctx: &mut Ctx<'_>, keys: &Keys, frame: CameraFrame) {
    let detections = ground_truth::detections(&frame);
    ctx.publish(keys.head_camera_frame(), Msg::CameraFrame(Arc::new(frame)));
    ctx.publish(
        keys.head_camera_detections(),
        Msg::Detections(Arc::new(detections)),
    );
}
