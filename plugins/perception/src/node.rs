//! `PerceptionNode`: the thin shell that pairs each frame's detections with the frame
//! they are of, feeds them and the container views to the core in arrival order, and
//! publishes one `ObjectObservations` for each.
//!
//! Inputs are buffered and handled in `on_tick` because odometry's key sorts after the
//! camera's: by then the tick's pose is known and stamped on the observations. Frames
//! are kept a little longer: a detector on another machine answers a frame after it.

use std::collections::VecDeque;
use std::sync::Arc;

use cmar_msgs::{CameraFrame, ContainerView, Detections, Keys, Msg, Pose2};
use cmar_node::{Ctx, Input, Node, NodeError, NodeSpec, Params, Role};
use tracing::debug;

use crate::camera::CameraModel;
use crate::memory::{ObjectMemory, MEMORY_VERSION};
use crate::perceive::{Perception, SeenRule};

/// Frames kept for detections still to come: at 15 Hz, half a second of detector lag.
/// A sim's tick delivers every frame with its detections, so this bounds only the wall
/// clock; the first tick of a prior delivers many at once and they are paired at once.
const FRAMES_KEPT: usize = 8;

enum Pending {
    Detections(Arc<Detections>),
    View(ContainerView),
}

pub struct PerceptionNode {
    frame_key: String,
    detections_key: String,
    view_key: String,
    odom_key: String,
    objects_key: String,
    core: Perception,
    /// Latest odometry pose, or the pose under the latest camera before any odometry.
    robot: Option<Pose2>,
    odom_seen: bool,
    pending: Vec<Pending>,
    /// Recent frames, oldest first, awaiting or past their detections.
    frames: VecDeque<Arc<CameraFrame>>,
}

impl PerceptionNode {
    pub const NAME: &'static str = "perception";

    pub fn new(keys: &Keys, params: &Params) -> Self {
        Self {
            frame_key: keys.head_camera_frame(),
            detections_key: keys.head_camera_detections(),
            view_key: keys.container_view(),
            odom_key: keys.odom(),
            objects_key: keys.objects(),
            core: Perception::new(SeenRule::from_params(&params.camera)),
            robot: None,
            odom_seen: false,
            pending: Vec::new(),
            frames: VecDeque::new(),
        }
    }

    pub fn core(&self) -> &Perception {
        &self.core
    }
}

impl Node for PerceptionNode {
    fn spec(&self) -> NodeSpec {
        NodeSpec::new(Self::NAME, Role::Robot)
            .subscribe(self.frame_key.clone())
            .subscribe(self.detections_key.clone())
            .subscribe(self.view_key.clone())
            .subscribe(self.odom_key.clone())
            .publish(self.objects_key.clone())
    }

    fn on_input(&mut self, input: &Input, _ctx: &mut Ctx<'_>) -> Result<(), NodeError> {
        match input.msg() {
            Msg::CameraFrame(frame) if input.key == self.frame_key => {
                // Refuse a bad frame here, so the error names its input and the tick's
                // other inputs still go through.
                frame.check_shape().map_err(|reason| {
                    NodeError::Failed(format!("camera frame {}: {reason}", frame.seq))
                })?;
                CameraModel::new(&frame.intrinsics, &frame.camera_pose).map_err(|reason| {
                    NodeError::Failed(format!("camera frame {}: {reason}", frame.seq))
                })?;
                self.frames.push_back(Arc::clone(frame));
            }
            Msg::Detections(dets) if input.key == self.detections_key => {
                self.pending.push(Pending::Detections(Arc::clone(dets)));
            }
            Msg::ContainerView(view) if input.key == self.view_key => {
                self.pending.push(Pending::View(view.clone()));
            }
            Msg::Odometry(odom) if input.key == self.odom_key => {
                self.robot = Some(odom.pose);
                self.odom_seen = true;
            }
            other => return Err(NodeError::unexpected(&input.key, other)),
        }
        Ok(())
    }

    fn on_tick(&mut self, ctx: &mut Ctx<'_>) -> Result<(), NodeError> {
        let mut first_error = None;
        for pending in std::mem::take(&mut self.pending) {
            match pending {
                Pending::Detections(dets) => {
                    let Some(frame) = self
                        .frames
                        .iter()
                        .rev()
                        .find(|f| f.seq == dets.seq && f.stamp == dets.stamp)
                        .cloned()
                    else {
                        first_error.get_or_insert(NodeError::Failed(format!(
                            "detections of camera frame {} at {} s: no such frame among the \
                             last {FRAMES_KEPT} received",
                            dets.seq, dets.stamp
                        )));
                        continue;
                    };
                    let robot = self.robot.filter(|_| self.odom_seen);
                    match self.core.observe(&frame, &dets, robot) {
                        Ok(obs) => {
                            if !self.odom_seen {
                                self.robot = Some(obs.robot);
                            }
                            debug!(seq = frame.seq, objects = obs.objects.len(), "frame");
                            ctx.publish(self.objects_key.clone(), Msg::ObjectObservations(obs));
                        }
                        Err(e) => {
                            first_error.get_or_insert(NodeError::Failed(e.to_string()));
                        }
                    }
                }
                Pending::View(view) => {
                    let obs = self
                        .core
                        .observe_view(&view, self.robot.unwrap_or_default());
                    ctx.publish(self.objects_key.clone(), Msg::ObjectObservations(obs));
                }
            }
        }
        // Everything delivered before this tick is paired by now; keep the latest few
        // for detections still on their way.
        let excess = self.frames.len().saturating_sub(FRAMES_KEPT);
        self.frames.drain(..excess);
        first_error.map_or(Ok(()), Err)
    }

    fn memory(&self) -> Option<(u16, Vec<u8>)> {
        cmar_node::memory_of(Self::NAME, MEMORY_VERSION, self.core.memory().encode())
    }

    fn restore(&mut self, version: u16, bytes: &[u8]) -> Result<String, NodeError> {
        let memory = ObjectMemory::decode(version, bytes).map_err(NodeError::Failed)?;
        let summary = memory.summary();
        self.core.restore_memory(memory);
        Ok(summary)
    }
}
