//! The simulated head and torso: three joints (pan, tilt, torso lift) that move toward
//! their commanded targets at the Fetch's speed limits, one tick at a time. Where they
//! are poses the camera; how long they take to get there is time the episode spends.

use cmar_msgs::{HeadCommand, JointState};
use cmar_node::params::{CameraParams, FetchParams};

/// The head's joints and where they are going.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Head {
    now: JointState,
    goal: HeadCommand,
    head_speed: f64,
    torso_speed: f64,
}

impl Head {
    /// The head at rest as the camera parameters mount it: level pan, the configured
    /// tilt, the torso down.
    pub fn new(camera: &CameraParams, fetch: &FetchParams) -> Self {
        let rest = camera.rest_head();
        Self {
            now: JointState {
                stamp: 0.0,
                pan: rest.pan,
                tilt: rest.tilt,
                torso: rest.torso,
            },
            goal: rest,
            head_speed: fetch.head_speed,
            torso_speed: fetch.torso_speed,
        }
    }

    /// Where the joints are now.
    pub fn joints(&self) -> JointState {
        self.now
    }

    /// A new target, clamped into the joints' ranges.
    pub fn command(&mut self, goal: HeadCommand) {
        self.goal = goal.clamped();
    }

    /// Whether every joint is at its target.
    pub fn settled(&self) -> bool {
        self.now.pan == self.goal.pan
            && self.now.tilt == self.goal.tilt
            && self.now.torso == self.goal.torso
    }

    /// Moves every joint toward its target for `dt` seconds at its speed limit and stamps
    /// the state; returns whether anything moved.
    pub fn step(&mut self, dt: f64, stamp: f64) -> bool {
        let before = self.now;
        let head = self.head_speed * dt;
        self.now.pan = toward(self.now.pan, self.goal.pan, head);
        self.now.tilt = toward(self.now.tilt, self.goal.tilt, head);
        self.now.torso = toward(self.now.torso, self.goal.torso, self.torso_speed * dt);
        self.now.stamp = stamp;
        (before.pan, before.tilt, before.torso) != (self.now.pan, self.now.tilt, self.now.torso)
    }
}

/// `from` moved toward `to` by at most `step`; exactly `to` once within it.
fn toward(from: f64, to: f64, step: f64) -> f64 {
    let d = to - from;
    if d.abs() <= step {
        to
    } else {
        from + step.copysign(d)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use cmar_node::Params;

    #[test]
    fn joints_move_at_their_speed_limits_and_stop_at_the_clamped_target() {
        let p = Params::default();
        let mut head = Head::new(&p.camera, &p.fetch);
        assert!(head.settled());
        // Beyond every range: pan 3 rad, tilt -2 rad (up), torso 1 m.
        head.command(HeadCommand {
            pan: 3.0,
            tilt: -2.0,
            torso: 1.0,
        });
        let dt = 0.1;
        let mut ticks = 0;
        while !head.settled() {
            let before = head.joints();
            assert!(head.step(dt, ticks as f64 * dt));
            let now = head.joints();
            assert!((now.pan - before.pan).abs() <= p.fetch.head_speed * dt + 1e-12);
            assert!((now.tilt - before.tilt).abs() <= p.fetch.head_speed * dt + 1e-12);
            assert!((now.torso - before.torso).abs() <= p.fetch.torso_speed * dt + 1e-12);
            ticks += 1;
            assert!(ticks < 100, "the head never settled");
        }
        let j = head.joints();
        assert_eq!(j.pan, cmar_msgs::HEAD_PAN_LIMIT);
        assert_eq!(j.tilt, cmar_msgs::HEAD_TILT_MIN);
        assert_eq!(j.torso, cmar_msgs::TORSO_MAX);
        // The torso is the slow joint: 0.386 m at 0.1 m/s is 3.86 s, 39 ticks.
        assert_eq!(ticks, 39);
        assert!(!head.step(dt, 10.0), "a settled head does not move");
    }
}
