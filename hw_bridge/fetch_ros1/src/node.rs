//! `FetchRos1Node`, the hardware bridge as a `cmar_node::Node` under the wall-clock
//! executor. It publishes what the ROS shell received (camera frames, odometry, joint
//! states, container views after an open, the safety state) and hands the shell what the
//! graph asks of the robot: velocity commands, opens, head targets and the e-stop. It
//! keeps what perception reported of each object, so an open request can tell the skill
//! where the container is.

use std::collections::BTreeMap;
use std::time::{Duration, Instant};

use cmar_msgs::keys::InvalidId;
use cmar_msgs::{Aabb3, ArticulateAction, Keys, Msg};
use cmar_node::{Ctx, Input, Node, NodeError, NodeSpec, Role};

use crate::shell::{Link, OpenRequest, ToRos};

/// The bridge's node name.
pub const NODE_NAME: &str = "fetch_ros1";

pub struct FetchRos1Node {
    keys: Keys,
    link: Link,
    /// instance -> (category, box), from perception's observations.
    objects: BTreeMap<u32, (String, Aabb3)>,
    last_tick: Instant,
}

/// The bridge ticks at least this often, so commands and the e-stop are delivered even
/// when no sensor data arrives.
const MAX_IDLE: Duration = Duration::from_millis(20);

impl FetchRos1Node {
    pub fn new(robot: &str, link: Link) -> Result<Self, InvalidId> {
        Ok(Self {
            keys: Keys::new(robot)?,
            link,
            objects: BTreeMap::new(),
            last_tick: Instant::now(),
        })
    }
}

impl FetchRos1Node {
    /// The bridge's place in the graph, for a machine that runs the other nodes (the
    /// laptop of a deployment) and has no ROS link.
    pub fn spec_for(keys: &Keys) -> NodeSpec {
        let k = keys;
        NodeSpec::new(NODE_NAME, Role::Bridge)
            .subscribe(k.cmd_vel())
            .subscribe(k.articulate())
            .subscribe(k.objects())
            .subscribe(k.estop())
            .subscribe(k.head())
            .publish(k.odom())
            .publish(k.joints())
            .publish(k.head_camera_frame())
            .publish(k.container_view())
            .publish(k.safety_status())
    }
}

impl Node for FetchRos1Node {
    fn spec(&self) -> NodeSpec {
        Self::spec_for(&self.keys)
    }

    fn on_input(&mut self, input: &Input, _ctx: &mut Ctx<'_>) -> Result<(), NodeError> {
        let key = input.key.as_str();
        let msg = input.msg();
        let k = &self.keys;
        let to_ros = if key == k.cmd_vel() {
            let Msg::CmdVel(c) = msg else {
                return Err(NodeError::unexpected(key, msg));
            };
            ToRos::Command([c.linear, c.angular])
        } else if key == k.estop() {
            let Msg::Safety(s) = msg else {
                return Err(NodeError::unexpected(key, msg));
            };
            ToRos::EStop(s.stopped.then(|| s.reason.clone()))
        } else if key == k.head() {
            let Msg::HeadCommand(h) = msg else {
                return Err(NodeError::unexpected(key, msg));
            };
            ToRos::Head(*h)
        } else if key == k.objects() {
            let Msg::ObjectObservations(o) = msg else {
                return Err(NodeError::unexpected(key, msg));
            };
            for obj in &o.objects {
                self.objects
                    .insert(obj.instance, (obj.category.clone(), obj.bbox));
            }
            return Ok(());
        } else if key == k.articulate() {
            let Msg::Articulate(a) = msg else {
                return Err(NodeError::unexpected(key, msg));
            };
            if a.action != ArticulateAction::Open {
                return Err(NodeError::Failed(format!(
                    "instance {}: only opening is served by the lab's skill",
                    a.instance
                )));
            }
            let (category, bbox) = self
                .objects
                .get(&a.instance)
                .cloned()
                .unwrap_or_else(|| (String::new(), Aabb3::empty()));
            ToRos::Open(OpenRequest {
                instance: a.instance,
                category,
                bbox,
            })
        } else {
            return Err(NodeError::unexpected(key, msg));
        };
        self.link.send(to_ros);
        Ok(())
    }

    fn on_tick(&mut self, ctx: &mut Ctx<'_>) -> Result<(), NodeError> {
        self.last_tick = Instant::now();
        for out in self.link.drain() {
            let key = match &out {
                Msg::CameraFrame(_) => self.keys.head_camera_frame(),
                Msg::Odometry(_) => self.keys.odom(),
                Msg::ContainerView(_) => self.keys.container_view(),
                Msg::Safety(_) => self.keys.safety_status(),
                Msg::JointState(_) => self.keys.joints(),
                other => {
                    return Err(NodeError::Failed(format!(
                        "the ROS shell produced a {} message",
                        other.schema()
                    )))
                }
            };
            ctx.publish(key, out);
        }
        if let Some(reason) = self.link.failed() {
            return Err(NodeError::Failed(format!("ROS shell: {reason}")));
        }
        Ok(())
    }

    /// Ticks when the ROS side has delivered something, and at least every `MAX_IDLE`
    /// (inputs are delivered at ticks).
    fn is_idle(&self) -> bool {
        !self.link.has_output() && self.last_tick.elapsed() < MAX_IDLE
    }
}
