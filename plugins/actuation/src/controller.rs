//! The pure motion core: from a mode (follow a path, rotate by an angle, face a point,
//! idle) and the current pose, the next body velocity within the Fetch's speed and
//! acceleration limits. It knows nothing of nodes, keys or goals.

use std::f64::consts::PI;

use cmar_msgs::{CmdVel, Pose2};
use cmar_node::params::FetchParams;

/// Speed and acceleration limits of the base (REFERENCE §3).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Limits {
    pub max_linear: f64,
    pub max_angular: f64,
    pub accel_linear: f64,
    pub accel_angular: f64,
}

impl Limits {
    pub fn from_fetch(f: &FetchParams) -> Self {
        Self {
            max_linear: f.max_linear,
            max_angular: f.max_angular,
            accel_linear: f.accel_linear,
            accel_angular: f.accel_angular,
        }
    }
}

/// Controller shape; the defaults suit the Fetch at 10 Hz.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Gains {
    /// Pure-pursuit lookahead along the path (metres). Short, because the planner keeps
    /// only `map.inflation` (5 cm) beyond the footprint and a longer carrot cuts corners
    /// into door jambs: on the train houses (`cmar bench ios --houses train --episodes 3
    /// --methods greedy,cmar`) 0.45 m left 5 of 48 episodes stalled ("no progress"),
    /// 0.25 m none (SR greedy 79 -> 96 %, CMAR 71 -> 92 %); 0.15 m lowered SPL again.
    pub lookahead: f64,
    /// Angular velocity per radian of heading error.
    pub heading: f64,
    /// Beyond this heading error the base turns in place before driving (radians).
    pub turn_in_place: f64,
    /// Braking profiles use this share of the acceleration limit, leaving headroom for
    /// the one-tick command delay so the base still stops where it should.
    pub brake_share: f64,
}

impl Default for Gains {
    fn default() -> Self {
        Self {
            lookahead: 0.25,
            heading: 2.5,
            turn_in_place: 0.7,
            brake_share: 0.8,
        }
    }
}

/// What the controller is doing.
#[derive(Debug, Clone, PartialEq)]
pub enum Mode {
    /// Brake to a standstill and stay.
    Idle,
    /// Turn-then-drive towards a lookahead point on `path`, arriving within `tolerance`
    /// of its last point. `next` is the first waypoint not yet passed.
    Follow {
        path: Vec<[f64; 2]>,
        next: usize,
        tolerance: f64,
    },
    /// Rotate in place by `remaining` radians (integrated from the pose, so a full turn
    /// is a full turn and not zero).
    Rotate {
        remaining: f64,
        last_yaw: Option<f64>,
        tolerance: f64,
    },
    /// Rotate in place until facing `point`.
    Face { point: [f64; 2], tolerance: f64 },
    /// Back straight off at a crawl (recovery from a base pressed against an obstacle).
    Reverse,
}

/// Speed of `Mode::Reverse` (m/s).
pub const REVERSE_SPEED: f64 = 0.15;

#[derive(Debug, Clone, PartialEq)]
pub struct ControlState {
    pub limits: Limits,
    pub gains: Gains,
    pub mode: Mode,
    /// The previous command: the acceleration limits are applied against it.
    pub last: CmdVel,
    /// What is left of the mode after the latest call: metres along the path, or
    /// radians for the rotations (0 when idle).
    pub remaining: f64,
    /// The latest call found the mode's target reached; it stays set until the mode changes.
    pub arrived: bool,
}

impl ControlState {
    pub fn new(limits: Limits, gains: Gains) -> Self {
        Self {
            limits,
            gains,
            mode: Mode::Idle,
            last: CmdVel::default(),
            remaining: 0.0,
            arrived: false,
        }
    }

    /// Switches mode (keeping the last command, so the limits hold across the switch).
    pub fn set_mode(&mut self, mode: Mode) {
        self.mode = mode;
        self.arrived = false;
        self.remaining = 0.0;
    }

    /// Whether the last command was a standstill.
    pub fn stopped(&self) -> bool {
        self.last.linear == 0.0 && self.last.angular == 0.0
    }
}

/// Wraps an angle to [-π, π).
pub fn wrap(a: f64) -> f64 {
    (a + PI).rem_euclid(2.0 * PI) - PI
}

fn dist(a: [f64; 2], b: [f64; 2]) -> f64 {
    (a[0] - b[0]).hypot(a[1] - b[1])
}

/// The next command for `pose`, `dt` seconds after the previous one.
pub fn control(state: &mut ControlState, pose: Pose2, dt: f64) -> CmdVel {
    let desired = desired(state, pose);
    let cmd = limit(desired, state.last, &state.limits, dt);
    state.last = cmd;
    cmd
}

/// Clamps `desired` to the speed limits and to what the acceleration limits allow from
/// `last` in `dt`.
pub fn limit(desired: CmdVel, last: CmdVel, limits: &Limits, dt: f64) -> CmdVel {
    let axis = |want: f64, was: f64, max: f64, accel: f64| {
        let step = accel * dt.max(0.0);
        let v = if want.is_finite() { want } else { 0.0 };
        v.clamp(was - step, was + step).clamp(-max, max)
    };
    CmdVel {
        linear: axis(
            desired.linear,
            last.linear,
            limits.max_linear,
            limits.accel_linear,
        ),
        angular: axis(
            desired.angular,
            last.angular,
            limits.max_angular,
            limits.accel_angular,
        ),
    }
}

/// The fastest speed from which `distance` suffices to stop at `accel`.
fn braking_speed(distance: f64, accel: f64) -> f64 {
    (2.0 * accel * distance.max(0.0)).sqrt()
}

/// Angular velocity that turns by `error` radians and stops there.
fn rotation(error: f64, limits: &Limits, gains: &Gains) -> f64 {
    let brake = braking_speed(error.abs(), gains.brake_share * limits.accel_angular);
    let speed = (gains.heading * error.abs())
        .min(brake)
        .min(limits.max_angular);
    speed.copysign(error)
}

fn desired(state: &mut ControlState, pose: Pose2) -> CmdVel {
    let limits = state.limits;
    let gains = state.gains;
    let stop = CmdVel::default();
    match &mut state.mode {
        Mode::Idle => {
            state.remaining = 0.0;
            state.arrived = true;
            stop
        }
        Mode::Reverse => {
            state.arrived = false;
            CmdVel {
                linear: -REVERSE_SPEED,
                angular: 0.0,
            }
        }
        Mode::Follow {
            path,
            next,
            tolerance,
        } => {
            let Some(&goal) = path.last() else {
                state.arrived = true;
                return stop;
            };
            let here = pose.xy();
            // Pure pursuit: aim at the first waypoint beyond the lookahead (or the goal).
            while *next + 1 < path.len() && dist(here, path[*next]) < gains.lookahead {
                *next += 1;
            }
            let carrot = path[*next];
            let tail: f64 = path[*next..].windows(2).map(|w| dist(w[0], w[1])).sum();
            state.remaining = dist(here, carrot) + tail;
            if state.arrived || dist(here, goal) <= *tolerance {
                state.arrived = true;
                return stop;
            }
            let error = wrap((carrot[1] - pose.y).atan2(carrot[0] - pose.x) - pose.yaw);
            let angular = rotation(error, &limits, &gains);
            let linear = if error.abs() > gains.turn_in_place {
                0.0
            } else {
                let brake = braking_speed(
                    state.remaining - 0.5 * *tolerance,
                    gains.brake_share * limits.accel_linear,
                );
                limits.max_linear.min(brake) * error.cos()
            };
            CmdVel { linear, angular }
        }
        Mode::Rotate {
            remaining,
            last_yaw,
            tolerance,
        } => {
            if let Some(prev) = *last_yaw {
                *remaining -= wrap(pose.yaw - prev);
            }
            *last_yaw = Some(pose.yaw);
            state.remaining = *remaining;
            if state.arrived || remaining.abs() <= *tolerance {
                state.arrived = true;
                return stop;
            }
            CmdVel {
                linear: 0.0,
                angular: rotation(*remaining, &limits, &gains),
            }
        }
        Mode::Face { point, tolerance } => {
            let error = wrap((point[1] - pose.y).atan2(point[0] - pose.x) - pose.yaw);
            state.remaining = error;
            if state.arrived || error.abs() <= *tolerance {
                state.arrived = true;
                return stop;
            }
            CmdVel {
                linear: 0.0,
                angular: rotation(error, &limits, &gains),
            }
        }
    }
}

#[cfg(test)]
mod tests;
