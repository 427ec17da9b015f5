//! Controller tests in a simulated unicycle loop, with the bridge's one-tick delay.

use super::*;
use cmar_node::Params;

const DT: f64 = 0.1;
const EPS: f64 = 1e-9;

fn state() -> ControlState {
    ControlState::new(
        Limits::from_fetch(&Params::default().fetch),
        Gains::default(),
    )
}

/// Integrates a unicycle: the command of tick k moves the base during tick k + 1.
struct Sim {
    pose: Pose2,
    applied: CmdVel,
    cmds: Vec<CmdVel>,
}

impl Sim {
    fn new(pose: Pose2) -> Self {
        Self {
            pose,
            applied: CmdVel::default(),
            cmds: vec![CmdVel::default()],
        }
    }

    fn step(&mut self, s: &mut ControlState) -> CmdVel {
        let v = self.applied;
        self.pose.x += v.linear * self.pose.yaw.cos() * DT;
        self.pose.y += v.linear * self.pose.yaw.sin() * DT;
        self.pose.yaw = wrap(self.pose.yaw + v.angular * DT);
        let cmd = control(s, self.pose, DT);
        self.applied = cmd;
        self.cmds.push(cmd);
        cmd
    }

    fn assert_within_limits(&self, l: &Limits) {
        for w in self.cmds.windows(2) {
            let (a, b) = (w[0], w[1]);
            assert!(b.linear.abs() <= l.max_linear + EPS, "{b:?}");
            assert!(b.angular.abs() <= l.max_angular + EPS, "{b:?}");
            assert!(
                (b.linear - a.linear).abs() <= l.accel_linear * DT + EPS,
                "{a:?} -> {b:?}"
            );
            assert!(
                (b.angular - a.angular).abs() <= l.accel_angular * DT + EPS,
                "{a:?} -> {b:?}"
            );
        }
    }
}

/// Runs until the mode reports arrival and the base stands still; returns the ticks used.
fn settle(sim: &mut Sim, s: &mut ControlState, max_ticks: usize) -> usize {
    for t in 0..max_ticks {
        sim.step(s);
        if s.arrived {
            s.set_mode(Mode::Idle);
        }
        if matches!(s.mode, Mode::Idle) && s.stopped() && sim.applied == CmdVel::default() {
            return t;
        }
    }
    panic!(
        "did not settle in {max_ticks} ticks: {:?} at {:?}",
        s.mode, sim.pose
    );
}

#[test]
fn follows_paths_to_the_goal_within_limits() {
    let cases: Vec<(Pose2, Vec<[f64; 2]>)> = vec![
        (Pose2::new(0.0, 0.0, 0.0), vec![[0.0, 0.0], [5.0, 0.0]]),
        // The goal is behind: turn in place first.
        (Pose2::new(0.0, 0.0, 0.0), vec![[-3.0, 0.5]]),
        // An L-shaped corridor with dense grid waypoints.
        (
            Pose2::new(0.0, 0.0, 1.0),
            (0..=40)
                .map(|i| [i as f64 * 0.1, 0.0])
                .chain((1..=30).map(|i| [4.0, i as f64 * 0.1]))
                .collect(),
        ),
        // A short hop sideways.
        (Pose2::new(1.0, 1.0, -2.0), vec![[1.0, 1.6]]),
    ];
    for (start, path) in cases {
        let goal = *path.last().unwrap();
        let mut s = state();
        let tolerance = 0.1;
        s.set_mode(Mode::Follow {
            path,
            next: 0,
            tolerance,
        });
        let mut sim = Sim::new(start);
        settle(&mut sim, &mut s, 2000);
        sim.assert_within_limits(&s.limits);
        let miss = sim.pose.distance_to(goal);
        // Arrival is declared within tolerance; braking from the approach speed adds little.
        assert!(
            miss <= tolerance + 0.08,
            "missed {goal:?} by {miss} from {start:?}"
        );
    }
}

#[test]
fn never_exceeds_limits_even_when_asked_for_the_impossible() {
    let l = Limits::from_fetch(&Params::default().fetch);
    let mut last = CmdVel::default();
    for i in 0..200 {
        let want = if (i / 20) % 2 == 0 {
            CmdVel {
                linear: 50.0,
                angular: -50.0,
            }
        } else {
            CmdVel {
                linear: -50.0,
                angular: f64::NAN,
            }
        };
        let next = limit(want, last, &l, DT);
        assert!(next.linear.abs() <= l.max_linear + EPS);
        assert!(next.angular.abs() <= l.max_angular + EPS);
        assert!((next.linear - last.linear).abs() <= l.accel_linear * DT + EPS);
        assert!((next.angular - last.angular).abs() <= l.accel_angular * DT + EPS);
        last = next;
    }
}

#[test]
fn a_full_turn_is_a_full_turn() {
    let mut s = state();
    s.set_mode(Mode::Rotate {
        remaining: 2.0 * PI,
        last_yaw: None,
        tolerance: 0.05,
    });
    let mut sim = Sim::new(Pose2::new(0.0, 0.0, 0.3));
    settle(&mut sim, &mut s, 500);
    sim.assert_within_limits(&s.limits);
    let turned: f64 = sim.cmds.iter().map(|c| c.angular * DT).sum();
    assert!((turned - 2.0 * PI).abs() < 0.1, "turned {turned}");
    assert!(sim.pose.x.abs() < EPS && sim.pose.y.abs() < EPS);
}

#[test]
fn faces_a_point() {
    let mut s = state();
    s.set_mode(Mode::Face {
        point: [-1.0, -1.0],
        tolerance: 0.05,
    });
    let mut sim = Sim::new(Pose2::new(0.0, 0.0, 0.5));
    settle(&mut sim, &mut s, 300);
    let want = (-1.0f64).atan2(-1.0);
    assert!(
        wrap(sim.pose.yaw - want).abs() < 0.1,
        "yaw {}",
        sim.pose.yaw
    );
}

#[test]
fn idle_brakes_within_the_acceleration_limit() {
    let mut s = state();
    s.last = CmdVel {
        linear: 1.0,
        angular: -1.5,
    };
    let mut sim = Sim::new(Pose2::default());
    sim.cmds = vec![s.last];
    sim.applied = s.last;
    s.set_mode(Mode::Idle);
    let ticks = settle(&mut sim, &mut s, 100);
    sim.assert_within_limits(&s.limits);
    // 1 m/s at 0.35 m/s² takes about 29 ticks.
    assert!((28..=31).contains(&ticks), "{ticks}");
}

#[test]
fn wrap_stays_in_range() {
    for a in [-7.0, -PI, 0.0, PI, 7.0, 100.0] {
        let w = wrap(a);
        assert!((-PI..PI).contains(&w));
        assert!(
            ((a - w) / (2.0 * PI)).fract().abs() < 1e-9
                || ((a - w) / (2.0 * PI)).fract().abs() > 1.0 - 1e-9
        );
    }
}
