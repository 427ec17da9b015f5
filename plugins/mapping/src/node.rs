//! `MappingNode`: the thin shell over `Mapper`. Buffers a tick's inputs and applies them
//! in `on_tick` (pose, then frames: odometry's key sorts after the camera's, and the
//! grid must be centred on the first pose), publishes the BEV map and the topology after
//! each tick that integrated a frame, and serves path queries.

use std::sync::Arc;

use cmar_msgs::{CameraFrame, Keys, Msg, Pose2};
use cmar_node::{Ctx, Input, Node, NodeError, NodeSpec, Params, Role};
use tracing::debug;

use crate::mapper::{MapConfig, Mapper};
use crate::memory::{MapMemory, MEMORY_VERSION};

pub struct MappingNode {
    frame_key: String,
    odom_key: String,
    objects_key: String,
    bev_key: String,
    topology_key: String,
    path_key: String,
    mapper: Mapper,
    pose: Option<Pose2>,
    frames: Vec<Arc<CameraFrame>>,
}

impl MappingNode {
    pub const NAME: &'static str = "mapping";

    pub fn new(keys: &Keys, params: &Params) -> Self {
        Self {
            frame_key: keys.head_camera_frame(),
            odom_key: keys.odom(),
            objects_key: keys.objects(),
            bev_key: keys.bev(),
            topology_key: keys.topology(),
            path_key: keys.path(),
            mapper: Mapper::new(MapConfig::from_params(params)),
            pose: None,
            frames: Vec::new(),
        }
    }

    pub fn mapper(&self) -> &Mapper {
        &self.mapper
    }
}

impl Node for MappingNode {
    fn spec(&self) -> NodeSpec {
        NodeSpec::new(Self::NAME, Role::Robot)
            .subscribe(self.frame_key.clone())
            .subscribe(self.odom_key.clone())
            .subscribe(self.objects_key.clone())
            .publish(self.bev_key.clone())
            .publish(self.topology_key.clone())
            .serve(self.path_key.clone())
    }

    fn on_input(&mut self, input: &Input, _ctx: &mut Ctx<'_>) -> Result<(), NodeError> {
        match input.msg() {
            Msg::CameraFrame(frame) if input.key == self.frame_key => {
                // Refused here, so the error names its input and the rest of the tick
                // goes on.
                frame.check_shape().map_err(|reason| {
                    NodeError::Failed(format!("camera frame {}: {reason}", frame.seq))
                })?;
                self.frames.push(Arc::clone(frame));
            }
            Msg::Odometry(odom) if input.key == self.odom_key => {
                if odom.pose.x.is_finite() && odom.pose.y.is_finite() && odom.pose.yaw.is_finite() {
                    self.pose = Some(odom.pose);
                } else {
                    return Err(NodeError::Failed(format!(
                        "odometry pose {:?} is not finite",
                        odom.pose
                    )));
                }
            }
            Msg::ObjectObservations(obs) if input.key == self.objects_key => {
                self.mapper.observe_objects(obs);
            }
            other => return Err(NodeError::unexpected(&input.key, other)),
        }
        Ok(())
    }

    fn on_tick(&mut self, ctx: &mut Ctx<'_>) -> Result<(), NodeError> {
        if let Some(pose) = self.pose.take() {
            self.mapper.set_robot(pose);
        }
        let mut stamp = None;
        let mut first_error = None;
        for frame in std::mem::take(&mut self.frames) {
            match self.mapper.integrate_frame(&frame) {
                Ok(stats) => {
                    debug!(seq = frame.seq, ?stats, "frame integrated");
                    stamp = Some(frame.stamp);
                }
                Err(e) => {
                    first_error.get_or_insert(NodeError::Failed(e.to_string()));
                }
            }
        }
        if let Some(stamp) = stamp {
            if let Some(bev) = self.mapper.bev_map(stamp) {
                ctx.publish(self.bev_key.clone(), Msg::BevMap(Arc::new(bev)));
            }
            let topology = self.mapper.topology(stamp);
            ctx.publish(
                self.topology_key.clone(),
                Msg::MapTopology(Arc::new(topology)),
            );
        }
        first_error.map_or(Ok(()), Err)
    }

    fn on_query(
        &mut self,
        key: &str,
        request: Option<&Msg>,
        _tick: Option<u64>,
    ) -> Result<Msg, NodeError> {
        if key != self.path_key {
            return Err(NodeError::Failed(format!("no queryable on `{key}`")));
        }
        match request {
            Some(Msg::PathRequest(req)) => self
                .mapper
                .path(req)
                .map(Msg::PathReply)
                .map_err(|e| NodeError::Failed(e.to_string())),
            Some(other) => Err(NodeError::unexpected(key, other)),
            None => Err(NodeError::Failed("path query without a PathRequest".into())),
        }
    }

    fn memory(&self) -> Option<(u16, Vec<u8>)> {
        cmar_node::memory_of(Self::NAME, MEMORY_VERSION, self.mapper.memory().encode())
    }

    fn restore(&mut self, version: u16, bytes: &[u8]) -> Result<String, NodeError> {
        let m = MapMemory::decode(version, bytes).map_err(NodeError::Failed)?;
        let summary = m.summary();
        let pose = m.robot;
        self.mapper.restore(m).map_err(NodeError::Failed)?;
        self.pose = pose;
        Ok(summary)
    }
}
