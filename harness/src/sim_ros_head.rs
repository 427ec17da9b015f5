//! The emulator's head and torso controllers: what the Fetch's robot_controllers and
//! robot_state_publisher do for `cmar sim-ros`. A `control_msgs/PointHead` goal becomes
//! the pan and tilt that aim the head at its point (the torso where it is now), a
//! torso `FollowJointTrajectory` goal the lift of its last point; both go to the
//! simulated joints, which move at their speed limits, and a goal's result is sent when
//! the joints reach it (preempted by a newer goal, aborted when it is not valid). The
//! joints go out on `/joint_states` and as the `base_link -> head_tilt_link` transform on
//! `/tf`; the camera's mount on the tilt link is on `/tf_static`, as on the robot.

use std::sync::mpsc::Sender;

use anyhow::Result;
use cmar_fetch_ros1::config::HeadSection;
use cmar_fetch_ros1::head::{pan_tilt_for, torso_target};
use cmar_fetch_ros1::ros::{actionlib_msgs, control_msgs, sensor_msgs};
use cmar_fetch_ros1::shell::subscribe;
use cmar_msgs::{HeadCommand, JointState, Pose3};
use nalgebra::{UnitQuaternion, Vector3};
use roslibrust::ros1::NodeHandle;
use tracing::warn;

/// The link the head's pan and tilt move, parent of the camera's mount.
pub const TILT_LINK: &str = "head_tilt_link";
/// actionlib's GoalStatus codes.
const PREEMPTED: u8 = 2;
const SUCCEEDED: u8 = 3;
const ABORTED: u8 = 4;
/// A joint is at its goal within this (rad, m).
const REACHED: f64 = 1e-3;

/// A goal from the bridge.
#[derive(Debug, Clone)]
pub enum HeadGoal {
    /// PointHead: the goal id, the target's frame and point.
    Point {
        id: actionlib_msgs::GoalID,
        frame: String,
        point: [f64; 3],
    },
    /// The torso trajectory: the goal id and its last point's lift, or why it is invalid.
    Torso {
        id: actionlib_msgs::GoalID,
        lift: Result<f64, String>,
    },
}

/// Which controller a result is from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Controller {
    Head,
    Torso,
}

/// A result to send: the controller, the goal, its status and a reason.
#[derive(Debug, Clone, PartialEq)]
pub struct Outcome {
    pub controller: Controller,
    pub id: actionlib_msgs::GoalID,
    pub status: u8,
    pub text: String,
}

/// The two controllers' goals and the joints' target.
#[derive(Debug, Clone)]
pub struct Controllers {
    base_frame: String,
    target: HeadCommand,
    head: Option<(actionlib_msgs::GoalID, f64, f64)>,
    torso: Option<(actionlib_msgs::GoalID, f64)>,
}

impl Controllers {
    /// Idle, the joints held at `rest`.
    pub fn new(rest: HeadCommand, base_frame: &str) -> Self {
        Self {
            base_frame: base_frame.to_string(),
            target: rest,
            head: None,
            torso: None,
        }
    }

    /// Where the joints are sent.
    pub fn target(&self) -> HeadCommand {
        self.target
    }

    /// Takes a goal with the joints at `now`; returns the results it ends at once (the
    /// goal it preempts, or the goal itself when it is not valid).
    pub fn goal(&mut self, goal: HeadGoal, now: &JointState) -> Vec<Outcome> {
        let mut out = Vec::new();
        match goal {
            HeadGoal::Point { id, frame, point } => {
                if frame != self.base_frame {
                    out.push(outcome(
                        Controller::Head,
                        id,
                        ABORTED,
                        format!(
                            "the target is in {frame:?}; this controller takes {:?}",
                            self.base_frame
                        ),
                    ));
                    return out;
                }
                if !point.iter().all(|v| v.is_finite()) {
                    out.push(outcome(
                        Controller::Head,
                        id,
                        ABORTED,
                        "the target is not finite".into(),
                    ));
                    return out;
                }
                let (pan, tilt) = pan_tilt_for(point, now.torso);
                let aim = HeadCommand {
                    pan,
                    tilt,
                    torso: self.target.torso,
                }
                .clamped();
                if let Some((old, _, _)) = self.head.take() {
                    out.push(outcome(
                        Controller::Head,
                        old,
                        PREEMPTED,
                        "a newer goal came".into(),
                    ));
                }
                self.target.pan = aim.pan;
                self.target.tilt = aim.tilt;
                self.head = Some((id, aim.pan, aim.tilt));
            }
            HeadGoal::Torso { id, lift } => match lift {
                Err(why) => out.push(outcome(Controller::Torso, id, ABORTED, why)),
                Ok(lift) => {
                    let lift = HeadCommand {
                        torso: lift,
                        ..self.target
                    }
                    .clamped()
                    .torso;
                    if let Some((old, _)) = self.torso.take() {
                        out.push(outcome(
                            Controller::Torso,
                            old,
                            PREEMPTED,
                            "a newer goal came".into(),
                        ));
                    }
                    self.target.torso = lift;
                    self.torso = Some((id, lift));
                }
            },
        }
        out
    }

    /// The goals the joints have reached.
    pub fn reached(&mut self, now: &JointState) -> Vec<Outcome> {
        let mut out = Vec::new();
        if let Some((_, pan, tilt)) = &self.head {
            if (now.pan - pan).abs() <= REACHED && (now.tilt - tilt).abs() <= REACHED {
                let (id, _, _) = self.head.take().expect("just matched");
                out.push(outcome(Controller::Head, id, SUCCEEDED, "pointed".into()));
            }
        }
        if let Some((_, lift)) = &self.torso {
            if (now.torso - lift).abs() <= REACHED {
                let (id, _) = self.torso.take().expect("just matched");
                out.push(outcome(Controller::Torso, id, SUCCEEDED, "reached".into()));
            }
        }
        out
    }
}

fn outcome(
    controller: Controller,
    id: actionlib_msgs::GoalID,
    status: u8,
    text: String,
) -> Outcome {
    Outcome {
        controller,
        id,
        status,
        text,
    }
}

/// `/joint_states` as robot_state_publisher reads it.
pub fn joint_state_msg(
    j: &JointState,
    c: &HeadSection,
    header: cmar_fetch_ros1::ros::std_msgs::Header,
) -> sensor_msgs::JointState {
    sensor_msgs::JointState {
        header,
        name: vec![
            c.torso_joint.clone(),
            c.pan_joint.clone(),
            c.tilt_joint.clone(),
        ],
        position: vec![j.torso, j.pan, j.tilt],
        velocity: vec![0.0; 3],
        effort: vec![0.0; 3],
    }
}

/// `head_tilt_link` in `base_link`: at the camera (the simulator's pan and tilt axes pass
/// through it), turned by pan then tilt.
pub fn tilt_link(camera_at_rest_origin: &Pose3, j: &JointState) -> Pose3 {
    let q = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), j.pan)
        * UnitQuaternion::from_axis_angle(&Vector3::y_axis(), j.tilt);
    let c = q.coords;
    let [x, y, z] = camera_at_rest_origin.translation;
    Pose3 {
        translation: [x, y, z + j.torso],
        rotation: [c[0], c[1], c[2], c[3]],
    }
}

/// Subscribes both controllers' goal topics; goals go to `goals`.
pub async fn subscribe_goals(
    nh: &NodeHandle,
    c: &HeadSection,
    goals: Sender<HeadGoal>,
) -> Result<()> {
    let topic = format!("{}/goal", c.point_head);
    let mut point = subscribe::<control_msgs::PointHeadActionGoal>(nh, &topic, 4).await?;
    let tx = goals.clone();
    tokio::spawn(async move {
        while let Some(got) = point.next().await {
            match got {
                Ok(g) => {
                    let p = &g.goal.target.point;
                    let goal = HeadGoal::Point {
                        id: g.goal_id,
                        frame: g.goal.target.header.frame_id,
                        point: [p.x, p.y, p.z],
                    };
                    if tx.send(goal).is_err() {
                        return;
                    }
                }
                Err(e) => warn!("a bad point_head goal: {e}"),
            }
        }
    });
    let topic = format!("{}/goal", c.torso);
    let mut torso =
        subscribe::<control_msgs::FollowJointTrajectoryActionGoal>(nh, &topic, 4).await?;
    let joint = c.torso_joint.clone();
    tokio::spawn(async move {
        while let Some(got) = torso.next().await {
            match got {
                Ok(g) => {
                    let goal = HeadGoal::Torso {
                        lift: torso_target(&g.goal, &joint),
                        id: g.goal_id,
                    };
                    if goals.send(goal).is_err() {
                        return;
                    }
                }
                Err(e) => warn!("a bad torso goal: {e}"),
            }
        }
    });
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use cmar_fetch_ros1::head::aim_point;

    fn joints(pan: f64, tilt: f64, torso: f64) -> JointState {
        JointState {
            stamp: 0.0,
            pan,
            tilt,
            torso,
        }
    }

    fn id(s: &str) -> actionlib_msgs::GoalID {
        actionlib_msgs::GoalID {
            id: s.into(),
            ..Default::default()
        }
    }

    #[test]
    fn goals_set_the_target_succeed_when_reached_and_a_newer_one_preempts() {
        let rest = HeadCommand {
            pan: 0.0,
            tilt: 0.35,
            torso: 0.0,
        };
        let mut c = Controllers::new(rest, "base_link");
        let at_rest = joints(0.0, 0.35, 0.0);
        let up = HeadCommand {
            pan: 0.0,
            tilt: -0.35,
            torso: 0.0,
        };
        let point = aim_point(&up, 2.0);
        let g = HeadGoal::Point {
            id: id("h1"),
            frame: "base_link".into(),
            point,
        };
        assert!(c.goal(g.clone(), &at_rest).is_empty());
        assert!((c.target().tilt + 0.35).abs() < 1e-9);
        assert!(c.reached(&at_rest).is_empty());
        // A second goal preempts the first.
        let g2 = HeadGoal::Point {
            id: id("h2"),
            frame: "base_link".into(),
            point,
        };
        let out = c.goal(g2, &at_rest);
        assert_eq!(out.len(), 1);
        assert_eq!((out[0].id.id.as_str(), out[0].status), ("h1", PREEMPTED));
        let there = joints(0.0, c.target().tilt, 0.0);
        let out = c.reached(&there);
        assert_eq!((out[0].id.id.as_str(), out[0].status), ("h2", SUCCEEDED));
        // Another frame, or a bad trajectory, is aborted at once.
        let wrong = HeadGoal::Point {
            id: id("h3"),
            frame: "map".into(),
            point,
        };
        assert_eq!(c.goal(wrong, &there)[0].status, ABORTED);
        let bad = HeadGoal::Torso {
            id: id("t1"),
            lift: Err("no points".into()),
        };
        assert_eq!(c.goal(bad, &there)[0].status, ABORTED);
        // The torso beyond its range is clamped to it.
        let lift = HeadGoal::Torso {
            id: id("t2"),
            lift: Ok(1.0),
        };
        assert!(c.goal(lift, &there).is_empty());
        assert_eq!(c.target().torso, cmar_msgs::TORSO_MAX);
        let out = c.reached(&joints(0.0, c.target().tilt, cmar_msgs::TORSO_MAX));
        assert_eq!(
            (out[0].controller, out[0].status),
            (Controller::Torso, SUCCEEDED)
        );
    }
}
