//! What may leave the bridge for the base, decided here and nowhere else.
//!
//! The watchdog is checked every few milliseconds with the arrival times of the latest
//! command, camera frame and odometry and the e-stop state. While everything is fresh it
//! forwards actuation's command, clamped to the velocity and acceleration limits, at the
//! configured rate (the base controller drops a command older than 0.25 s, so a moving
//! base needs a stream). When anything is missing or stale, or the e-stop is engaged, it
//! sends one zero Twist and then nothing: a silent bridge is a stopped base, and a
//! session to the rest of the graph that is lost or an actuation peer that died both
//! arrive here as commands that stopped.

use std::fmt;

use cmar_actuation::controller::{limit, Limits};
use cmar_msgs::CmdVel;

use crate::config::{BaseSection, SafetySection};

/// The limits of the topic map's `[base]`, in the form actuation's limiter takes: the
/// bridge clamps with the same function actuation plans with, so the two cannot disagree
/// on what "within the limits" means.
fn limits(b: &BaseSection) -> Limits {
    Limits {
        max_linear: b.max_linear,
        max_angular: b.max_angular,
        accel_linear: b.accel_linear,
        accel_angular: b.accel_angular,
    }
}

/// The longest ramp step the watchdog allows in one send (seconds).
const MAX_STEP_S: f64 = 0.5;

/// Why the bridge holds the base stopped.
#[derive(Debug, Clone, PartialEq)]
pub enum Hold {
    EStop(String),
    /// No command yet, or none for longer than the command timeout.
    NoCommand {
        age: Option<f64>,
    },
    /// A sensor stream has not arrived yet, or is older than the sensor timeout.
    Stale {
        stream: &'static str,
        age: Option<f64>,
    },
}

impl Hold {
    /// What holds the base, without how long: the status is said again only when this
    /// changes, not every time the age ticks.
    pub fn cause(&self) -> String {
        match self {
            Hold::EStop(by) => format!("e-stop ({by})"),
            Hold::NoCommand { .. } => "no command".into(),
            Hold::Stale { stream, .. } => format!("{stream} stale"),
        }
    }
}

impl fmt::Display for Hold {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Hold::EStop(by) => write!(f, "e-stop engaged ({by})"),
            Hold::NoCommand { age: None } => write!(f, "no command from actuation yet"),
            Hold::NoCommand { age: Some(a) } => {
                write!(f, "no command from actuation for {a:.2} s")
            }
            Hold::Stale { stream, age: None } => write!(f, "no {stream} yet"),
            Hold::Stale {
                stream,
                age: Some(a),
            } => write!(f, "{stream} stale for {a:.2} s"),
        }
    }
}

/// What the watchdog knows at one check: arrival times (seconds on one monotonic clock)
/// of the latest command with its value, camera frame and odometry, and the e-stop.
#[derive(Debug, Clone, Default)]
pub struct Inputs {
    pub command: Option<(f64, [f64; 2])>,
    pub camera: Option<f64>,
    pub odom: Option<f64>,
    pub estop: Option<String>,
}

#[derive(Debug, Clone)]
pub struct Watchdog {
    safety: SafetySection,
    period: f64,
    limits: Limits,
    /// The last command sent, the start of the next ramp.
    last: CmdVel,
    holding: Option<Hold>,
    zero_sent: bool,
    last_sent: Option<f64>,
    last_command: Option<f64>,
}

impl Watchdog {
    pub fn new(base: &BaseSection, safety: &SafetySection) -> Self {
        Self {
            safety: safety.clone(),
            period: 1.0 / base.rate_hz,
            limits: limits(base),
            last: CmdVel::default(),
            holding: None,
            zero_sent: false,
            last_sent: None,
            last_command: None,
        }
    }

    /// Why the base is held, if it is.
    pub fn holding(&self) -> Option<&Hold> {
        self.holding.as_ref()
    }

    fn hold(&self, now: f64, inputs: &Inputs) -> Option<Hold> {
        if let Some(by) = &inputs.estop {
            return Some(Hold::EStop(by.clone()));
        }
        let sensor = self.safety.sensor_timeout_s;
        for (stream, at) in [("camera", inputs.camera), ("odometry", inputs.odom)] {
            match at {
                None => return Some(Hold::Stale { stream, age: None }),
                Some(t) if now - t > sensor => {
                    return Some(Hold::Stale {
                        stream,
                        age: Some(now - t),
                    })
                }
                Some(_) => {}
            }
        }
        match inputs.command {
            None => Some(Hold::NoCommand { age: None }),
            Some((t, _)) if now - t > self.safety.command_timeout_s => {
                Some(Hold::NoCommand { age: Some(now - t) })
            }
            Some(_) => None,
        }
    }

    /// One check at `now`: the Twist (linear, angular) to publish now, if any.
    pub fn step(&mut self, now: f64, inputs: &Inputs) -> Option<[f64; 2]> {
        self.holding = self.hold(now, inputs);
        if self.holding.is_some() {
            self.last = CmdVel::default();
            self.last_command = None;
            if self.zero_sent {
                return None;
            }
            // After a hold the ramp restarts from rest, one period at a time.
            self.zero_sent = true;
            self.last_sent = None;
            return Some([0.0; 2]);
        }
        let Some((arrived, want)) = inputs.command else {
            return None; // unreachable: no hold means a fresh command
        };
        let fresh = self.last_command != Some(arrived);
        // A millisecond of slack: checks land on a grid that rounding can shift.
        let due = self.last_sent.is_none_or(|t| now - t + 1e-3 >= self.period);
        if !(fresh || due) {
            return None;
        }
        let dt = self.last_sent.map_or(self.period, |t| now - t);
        self.zero_sent = false;
        self.last_sent = Some(now);
        self.last_command = Some(arrived);
        // A non-finite request is a stop, ramped like any other.
        let want = CmdVel {
            linear: want[0],
            angular: want[1],
        };
        self.last = limit(want, self.last, &self.limits, dt.clamp(0.0, MAX_STEP_S));
        Some([self.last.linear, self.last.angular])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn dog() -> Watchdog {
        Watchdog::new(&BaseSection::default(), &SafetySection::default())
    }

    fn live(now: f64, cmd: (f64, [f64; 2])) -> Inputs {
        Inputs {
            command: Some(cmd),
            camera: Some(now),
            odom: Some(now),
            estop: None,
        }
    }

    #[test]
    fn limits_clamp_speed_and_acceleration() {
        let mut w = dog();
        // The first send ramps from rest over one period (50 ms at 20 Hz): 0.75 m/s^2
        // and 0.8 rad/s^2.
        let out = w.step(0.0, &live(0.0, (0.0, [5.0, -5.0]))).unwrap();
        assert!(
            (out[0] - 0.0375).abs() < 1e-12 && (out[1] + 0.04).abs() < 1e-12,
            "{out:?}"
        );
        let mut t = 0.0;
        for _ in 0..200 {
            t += 0.05;
            w.step(t, &live(t, (t, [5.0, -5.0])));
        }
        t += 0.05;
        assert_eq!(w.step(t, &live(t, (t, [5.0, -5.0]))), Some([1.0, -1.5]));
        // NaN is a stop, still within the deceleration limit.
        t += 0.1;
        let out = w.step(t, &live(t, (t, [f64::NAN, f64::INFINITY]))).unwrap();
        assert!(
            (out[0] - 0.925).abs() < 1e-9 && (out[1] + 1.42).abs() < 1e-9,
            "{out:?}"
        );
    }

    #[test]
    fn fresh_commands_stream_at_the_rate() {
        let mut w = dog();
        let cmd = (0.0, [0.5, 0.0]);
        let sent: Vec<f64> = (0..=20)
            .map(|i| i as f64 * 0.01)
            .filter(|&t| w.step(t, &live(t, cmd)).is_some())
            .collect();
        // The first check sends; then one every 50 ms (20 Hz) while the command holds.
        assert_eq!(sent.len(), 5, "{sent:?}");
        assert!(w.holding().is_none());
    }

    #[test]
    fn a_stopped_command_stream_sends_one_zero_then_silence() {
        let mut w = dog();
        let mut now = 0.0;
        while now < 1.0 {
            let out = w.step(now, &live(now, (now, [0.8, 0.2])));
            assert!(out.is_some_and(|v| v[0] > 0.0 || now == 0.0));
            now += 0.05;
        }
        let last_cmd = now - 0.05;
        let mut sent = Vec::new();
        let mut t = now;
        while t < now + 1.0 {
            if let Some(v) = w.step(t, &live(t, (last_cmd, [0.8, 0.2]))) {
                sent.push((t, v));
            }
            t += 0.01;
        }
        // The last command is re-sent until it is older than 0.25 s, then one zero and
        // nothing after it.
        let zeros: Vec<_> = sent.iter().filter(|(_, v)| *v == [0.0; 2]).collect();
        assert_eq!(zeros.len(), 1, "{sent:?}");
        let (at, _) = *sent.last().unwrap();
        assert_eq!(sent.last().unwrap().1, [0.0; 2], "{sent:?}");
        let age = at - last_cmd;
        assert!(
            age > 0.25 && age <= 0.27,
            "stopped {age} s after the last command"
        );
        assert!(matches!(w.holding(), Some(Hold::NoCommand { .. })));
    }

    #[test]
    fn stale_sensors_and_the_estop_hold_the_base() {
        let mut w = dog();
        w.step(0.0, &live(0.0, (0.0, [0.5, 0.0])));
        let mut stale = live(2.0, (2.0, [0.5, 0.0]));
        stale.camera = Some(0.5);
        assert_eq!(w.step(2.0, &stale), Some([0.0; 2]));
        assert_eq!(w.holding().unwrap().to_string(), "camera stale for 1.50 s");
        assert_eq!(w.step(2.01, &stale), None);
        let mut no_odom = live(3.0, (3.0, [0.5, 0.0]));
        no_odom.odom = None;
        w.step(3.0, &no_odom);
        assert_eq!(w.holding().unwrap().to_string(), "no odometry yet");
        // Back to fresh: the ramp restarts from rest.
        let out = w.step(3.1, &live(3.1, (3.1, [0.5, 0.0]))).unwrap();
        assert!(out[0] > 0.0 && out[0] < 0.1, "{out:?}");
        let mut estop = live(3.2, (3.2, [0.5, 0.0]));
        estop.estop = Some("operator".into());
        assert_eq!(w.step(3.2, &estop), Some([0.0; 2]));
        assert_eq!(w.holding(), Some(&Hold::EStop("operator".into())));
        assert_eq!(w.step(3.25, &estop), None);
    }
}
