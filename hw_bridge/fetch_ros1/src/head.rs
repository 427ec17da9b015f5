//! The head and torso over ROS 1, pure: a `HeadCommand` (pan, tilt, torso) as the Fetch's
//! controllers take it — a `control_msgs/PointHead` goal aimed at a point along the
//! commanded direction, a `FollowJointTrajectory` goal for the torso lift timed by its
//! speed — and back (the point a PointHead goal aims at as pan and tilt, which the
//! emulator needs), and the head's joints read out of `/joint_states`.
//!
//! The geometry is the Fetch URDF's (fetch_description): the pan axis stands 0.98 m above
//! `base_link` with the torso down, 3.4 cm behind its origin; the tilt axis is 14.3 cm
//! ahead of the pan axis and 5.8 cm above it. The head controller points the tilt link's
//! x axis at the target, so a point on the ray from the tilt axis gives back exactly the
//! pan and tilt it was made from.

use cmar_msgs::{HeadCommand, JointState};

use crate::config::HeadSection;
use crate::convert::ros_time;
use crate::ros::{
    actionlib_msgs, control_msgs, geometry_msgs, sensor_msgs, std_msgs, trajectory_msgs,
};

/// `base_link` -> `torso_lift_link` (torso down) -> `head_pan_link` (fetch.urdf).
const PAN_AXIS: [f64; 3] = [-0.086875 + 0.053125, 0.0, 0.37743 + 0.603_001_417_713_939];
/// `head_pan_link` -> `head_tilt_link`.
const TILT_OFFSET: [f64; 2] = [0.14253, 0.057999];

/// Where the tilt axis is in `base_link` for a pan angle and torso lift.
fn tilt_axis(pan: f64, torso: f64) -> [f64; 3] {
    let (s, c) = pan.sin_cos();
    [
        PAN_AXIS[0] + TILT_OFFSET[0] * c,
        PAN_AXIS[1] + TILT_OFFSET[0] * s,
        PAN_AXIS[2] + TILT_OFFSET[1] + torso,
    ]
}

/// The point in `base_link` `distance` metres along the head's view for `cmd` (tilt
/// positive down), once the torso is at `cmd.torso`.
pub fn aim_point(cmd: &HeadCommand, distance: f64) -> [f64; 3] {
    let o = tilt_axis(cmd.pan, cmd.torso);
    let (sp, cp) = cmd.pan.sin_cos();
    let (st, ct) = cmd.tilt.sin_cos();
    [
        o[0] + distance * ct * cp,
        o[1] + distance * ct * sp,
        o[2] - distance * st,
    ]
}

/// The pan and tilt that point the head at `point` (in `base_link`) with the torso at
/// `torso`: what the Fetch's point_head controller computes.
pub fn pan_tilt_for(point: [f64; 3], torso: f64) -> (f64, f64) {
    let pan = (point[1] - PAN_AXIS[1]).atan2(point[0] - PAN_AXIS[0]);
    let o = tilt_axis(pan, torso);
    let r = (point[0] - o[0]).hypot(point[1] - o[1]);
    let tilt = (o[2] - point[2]).atan2(r);
    (pan, tilt)
}

fn duration(seconds: f64) -> roslibrust::codegen::integral_types::Duration {
    // Whole nanoseconds first: 0.3 / 0.1 is 2.999... and must still be 3 s.
    let ns = (seconds.max(0.0) * 1e9).round() as i64;
    roslibrust::codegen::integral_types::Duration {
        sec: (ns / 1_000_000_000) as i32,
        nsec: (ns % 1_000_000_000) as i32,
    }
}

/// The PointHead goal that turns the head to `cmd`'s pan and tilt (with the torso
/// already at `cmd.torso`), in `frame`, stamped `now` (unix seconds).
pub fn point_head_goal(
    id: &str,
    cmd: &HeadCommand,
    c: &HeadSection,
    frame: &str,
    now: f64,
) -> control_msgs::PointHeadActionGoal {
    let p = aim_point(cmd, c.look_distance_m);
    let stamp = ros_time(now);
    control_msgs::PointHeadActionGoal {
        header: std_msgs::Header {
            stamp: stamp.clone(),
            ..Default::default()
        },
        goal_id: actionlib_msgs::GoalID {
            stamp: stamp.clone(),
            id: id.to_string(),
        },
        goal: control_msgs::PointHeadGoal {
            target: geometry_msgs::PointStamped {
                header: std_msgs::Header {
                    stamp,
                    frame_id: frame.to_string(),
                    ..Default::default()
                },
                point: geometry_msgs::Point {
                    x: p[0],
                    y: p[1],
                    z: p[2],
                },
            },
            pointing_axis: geometry_msgs::Vector3 {
                x: 1.0,
                y: 0.0,
                z: 0.0,
            },
            pointing_frame: c.pointing_frame.clone(),
            min_duration: duration(0.0),
            max_velocity: c.max_velocity,
        },
    }
}

/// The torso trajectory from `from` to `to` metres: one point, reached at the torso's
/// speed (never faster than the controller allows).
pub fn torso_goal(
    id: &str,
    from: f64,
    to: f64,
    c: &HeadSection,
    now: f64,
) -> control_msgs::FollowJointTrajectoryActionGoal {
    let stamp = ros_time(now);
    let seconds = ((to - from).abs() / c.torso_speed).max(0.1);
    control_msgs::FollowJointTrajectoryActionGoal {
        header: std_msgs::Header {
            stamp: stamp.clone(),
            ..Default::default()
        },
        goal_id: actionlib_msgs::GoalID {
            stamp: stamp.clone(),
            id: id.to_string(),
        },
        goal: control_msgs::FollowJointTrajectoryGoal {
            trajectory: trajectory_msgs::JointTrajectory {
                header: std_msgs::Header {
                    stamp,
                    ..Default::default()
                },
                joint_names: vec![c.torso_joint.clone()],
                points: vec![trajectory_msgs::JointTrajectoryPoint {
                    positions: vec![to],
                    velocities: vec![0.0],
                    time_from_start: duration(seconds),
                    ..Default::default()
                }],
            },
            ..Default::default()
        },
    }
}

/// The torso target of a trajectory goal for `joint`: its last point's position.
pub fn torso_target(
    goal: &control_msgs::FollowJointTrajectoryGoal,
    joint: &str,
) -> Result<f64, String> {
    let t = &goal.trajectory;
    let i = t
        .joint_names
        .iter()
        .position(|n| n == joint)
        .ok_or_else(|| format!("the trajectory does not move {joint}"))?;
    let last = t.points.last().ok_or("the trajectory has no points")?;
    match last.positions.get(i) {
        Some(p) if p.is_finite() => Ok(*p),
        Some(p) => Err(format!("{joint}'s target is {p}")),
        None => Err(format!(
            "the last point has {} positions for {} joints",
            last.positions.len(),
            t.joint_names.len()
        )),
    }
}

/// The head's three joints as `/joint_states` last gave them. The Fetch publishes some
/// joints in separate messages (the gripper's), so a message without the head's joints
/// is no error; a head joint without a finite position is.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct HeadJoints {
    pan: Option<f64>,
    tilt: Option<f64>,
    torso: Option<f64>,
}

impl HeadJoints {
    /// Takes the head's joints from one message; `Ok(true)` when it had any.
    pub fn update(
        &mut self,
        msg: &sensor_msgs::JointState,
        c: &HeadSection,
    ) -> Result<bool, String> {
        if msg.position.len() != msg.name.len() {
            return Err(format!(
                "{} names and {} positions",
                msg.name.len(),
                msg.position.len()
            ));
        }
        let mut any = false;
        for (name, &p) in msg.name.iter().zip(&msg.position) {
            let slot = if *name == c.pan_joint {
                &mut self.pan
            } else if *name == c.tilt_joint {
                &mut self.tilt
            } else if *name == c.torso_joint {
                &mut self.torso
            } else {
                continue;
            };
            if !p.is_finite() {
                return Err(format!("{name} is at {p}"));
            }
            *slot = Some(p);
            any = true;
        }
        Ok(any)
    }

    /// All three, once each has been heard of.
    pub fn state(&self, stamp: f64) -> Option<JointState> {
        Some(JointState {
            stamp,
            pan: self.pan?,
            tilt: self.tilt?,
            torso: self.torso?,
        })
    }

    /// The torso lift last heard of.
    pub fn torso(&self) -> Option<f64> {
        self.torso
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn section() -> HeadSection {
        HeadSection::default()
    }

    #[test]
    fn an_aim_point_gives_back_the_pan_and_tilt_it_was_made_from() {
        for (pan, tilt, torso) in [
            (0.0, 0.35, 0.0),
            (0.0, -0.35, 0.0),
            (1.2, 0.7, 0.2),
            (-1.57, -0.76, 0.386),
            (0.4, 1.45, 0.1),
        ] {
            let cmd = HeadCommand { pan, tilt, torso };
            let p = aim_point(&cmd, 2.0);
            let (p2, t2) = pan_tilt_for(p, torso);
            assert!(
                (p2 - pan).abs() < 1e-9 && (t2 - tilt).abs() < 1e-9,
                "{cmd:?}: {p2} {t2}"
            );
        }
        // Level and straight ahead: 2 m in front of the tilt axis, at its height.
        let p = aim_point(
            &HeadCommand {
                pan: 0.0,
                tilt: 0.0,
                torso: 0.0,
            },
            2.0,
        );
        assert!(
            (p[0] - (2.0 + 0.10878)).abs() < 1e-9 && p[1].abs() < 1e-12,
            "{p:?}"
        );
        assert!((p[2] - 1.038_430_417_713_939).abs() < 1e-9, "{p:?}");
        // Tilted down (positive), the point is below the axis.
        let down = aim_point(
            &HeadCommand {
                pan: 0.0,
                tilt: 0.3,
                torso: 0.0,
            },
            2.0,
        );
        assert!(down[2] < p[2]);
    }

    #[test]
    fn goals_carry_the_target_the_frame_and_the_torso_timing() {
        let c = section();
        let cmd = HeadCommand {
            pan: 0.2,
            tilt: -0.3,
            torso: 0.3,
        };
        let g = point_head_goal("h1", &cmd, &c, "base_link", 1.5e9);
        assert_eq!(g.goal_id.id, "h1");
        assert_eq!(g.goal.target.header.frame_id, "base_link");
        assert_eq!(g.goal.max_velocity, c.max_velocity);
        let t = &g.goal.target.point;
        let (pan, tilt) = pan_tilt_for([t.x, t.y, t.z], 0.3);
        assert!((pan - 0.2).abs() < 1e-9 && (tilt + 0.3).abs() < 1e-9);

        let g = torso_goal("t1", 0.0, 0.3, &c, 1.5e9);
        let points = &g.goal.trajectory.points;
        assert_eq!(
            g.goal.trajectory.joint_names,
            vec!["torso_lift_joint".to_string()]
        );
        assert_eq!(points.len(), 1);
        // 0.3 m at 0.1 m/s: three seconds.
        assert_eq!(points[0].time_from_start.sec, 3);
        assert_eq!(torso_target(&g.goal, "torso_lift_joint"), Ok(0.3));
        assert!(torso_target(&g.goal, "head_pan_joint")
            .unwrap_err()
            .contains("head_pan_joint"));
    }

    #[test]
    fn joint_states_fill_the_head_and_bad_ones_are_errors() {
        let c = section();
        let mut head = HeadJoints::default();
        let gripper = sensor_msgs::JointState {
            name: vec!["l_gripper_finger_joint".into()],
            position: vec![0.05],
            ..Default::default()
        };
        assert_eq!(head.update(&gripper, &c), Ok(false));
        let body = sensor_msgs::JointState {
            name: vec![
                "torso_lift_joint".into(),
                "head_pan_joint".into(),
                "head_tilt_joint".into(),
            ],
            position: vec![0.1, 0.2, 0.3],
            ..Default::default()
        };
        assert_eq!(head.state(1.0), None);
        assert_eq!(head.update(&body, &c), Ok(true));
        let s = head.state(1.0).unwrap();
        assert_eq!((s.pan, s.tilt, s.torso), (0.2, 0.3, 0.1));
        let nan = sensor_msgs::JointState {
            name: vec!["head_tilt_joint".into()],
            position: vec![f64::NAN],
            ..Default::default()
        };
        assert!(head
            .update(&nan, &c)
            .unwrap_err()
            .contains("head_tilt_joint"));
        let short = sensor_msgs::JointState {
            name: vec!["head_tilt_joint".into()],
            ..Default::default()
        };
        assert!(head
            .update(&short, &c)
            .unwrap_err()
            .contains("1 names and 0 positions"));
    }

    fn md5<T: roslibrust::RosMessageType>() -> &'static str {
        T::DESCRIPTION.md5sum
    }

    /// TCPROS refuses a connection whose md5 sums differ: these are the sums the Fetch's
    /// own controllers and robot_state_publisher use (rosmsg md5, and Debian's genmsg
    /// over the vendored files).
    #[test]
    fn md5_sums_are_ros_ones() {
        let sums = [
            (
                md5::<sensor_msgs::JointState>(),
                "3066dcd76a6cfaef579bd0f34173e9fd",
            ),
            (
                md5::<geometry_msgs::PointStamped>(),
                "c63aecb41bfdfd6b7e1fac37c7cbe7bf",
            ),
            (
                md5::<trajectory_msgs::JointTrajectory>(),
                "65b4f94a94d1ed67169da35a02f33d3f",
            ),
            (
                md5::<control_msgs::PointHeadGoal>(),
                "8b92b1cd5e06c8a94c917dc3209a4c1d",
            ),
            (
                md5::<control_msgs::FollowJointTrajectoryGoal>(),
                "69636787b6ecbde4d61d711979bc7ecb",
            ),
        ];
        for (ours, ros) in sums {
            assert_eq!(ours, ros);
        }
    }
}
