//! Actuation-node tests: the node driven tick by tick against a fake path server and a
//! unicycle base that applies each command one tick late, as the bridge does.

use cmar_msgs::{ObservedObject, Odometry, PathReply, Stamped};
use cmar_node::{QueryError, QueryPort};

use super::*;

type Server = Box<dyn FnMut(&PathRequest) -> PathReply>;

struct Port {
    server: Server,
    queries: u32,
}

impl QueryPort for Port {
    fn query(&mut self, key: &str, request: Option<Msg>, _: u64) -> Result<Msg, QueryError> {
        self.queries += 1;
        match request {
            Some(Msg::PathRequest(r)) => Ok(Msg::PathReply((self.server)(&r))),
            _ => Err(QueryError::Failed {
                key: key.into(),
                reason: "bad request".into(),
            }),
        }
    }
    fn required_tick(&self, _: &str, tick: u64) -> u64 {
        tick
    }
}

/// Straight paths to points, and to objects at `object_goal`.
fn straight(object_goal: [f64; 2]) -> Server {
    Box::new(move |r| {
        let to = match r.goal {
            PathGoal::Point(p) => p,
            PathGoal::Object(_) => object_goal,
        };
        let n = 20;
        let waypoints: Vec<[f64; 2]> = (0..=n)
            .map(|i| {
                let t = i as f64 / n as f64;
                [
                    r.from[0] + t * (to[0] - r.from[0]),
                    r.from[1] + t * (to[1] - r.from[1]),
                ]
            })
            .collect();
        PathReply {
            length: Some((to[0] - r.from[0]).hypot(to[1] - r.from[1])),
            waypoints,
            reaches: true,
        }
    })
}

struct Harness {
    keys: Keys,
    params: Params,
    node: ActuationNode,
    port: Port,
    pose: Pose2,
    applied: CmdVel,
    /// The base ignores commands (stuck against something).
    stuck: bool,
    tick: u64,
    statuses: Vec<(u64, ActuationStatus)>,
    articulations: Vec<Articulate>,
    cmds: Vec<CmdVel>,
}

impl Harness {
    fn new(server: Server) -> Self {
        let keys = Keys::new("fetch").unwrap();
        let params = Params::default();
        Self {
            node: ActuationNode::new(keys.clone(), &params),
            keys,
            params,
            port: Port { server, queries: 0 },
            pose: Pose2::default(),
            applied: CmdVel::default(),
            stuck: false,
            tick: 0,
            statuses: vec![],
            articulations: vec![],
            cmds: vec![CmdVel::default()],
        }
    }

    fn step(&mut self, mut extra: Vec<(String, Msg)>) {
        let dt = self.params.sim.dt;
        if !self.stuck {
            let v = self.applied;
            self.pose.x += v.linear * self.pose.yaw.cos() * dt;
            self.pose.y += v.linear * self.pose.yaw.sin() * dt;
            self.pose.yaw = crate::controller::wrap(self.pose.yaw + v.angular * dt);
        }
        extra.push((
            self.keys.odom(),
            Msg::Odometry(Odometry {
                stamp: self.tick as f64 * dt,
                pose: self.pose,
                linear: self.applied.linear,
                angular: self.applied.angular,
            }),
        ));
        // The executor's delivery order.
        extra.sort_by(|a, b| a.0.cmp(&b.0));
        let mut ctx = Ctx::new(self.tick, &mut self.port);
        for (seq, (key, msg)) in extra.into_iter().enumerate() {
            let input = Input {
                key,
                stamped: Stamped {
                    tick: self.tick,
                    seq: seq as u64,
                    source: "test".into(),
                    msg,
                },
            };
            self.node.on_input(&input, &mut ctx).unwrap();
        }
        self.node.on_tick(&mut ctx).unwrap();
        let mut cmd_count = 0;
        for (key, msg) in ctx.take_outputs() {
            match msg {
                Msg::CmdVel(c) => {
                    assert_eq!(key, self.keys.cmd_vel());
                    cmd_count += 1;
                    self.applied = c;
                    self.cmds.push(c);
                }
                Msg::ActuationStatus(s) => self.statuses.push((self.tick, s)),
                Msg::Articulate(a) => self.articulations.push(a),
                other => panic!("unexpected output {other:?}"),
            }
        }
        assert_eq!(cmd_count, 1, "one cmd_vel per tick");
        self.tick += 1;
    }

    fn goal(&self, id: u64, kind: GoalKind) -> (String, Msg) {
        (
            self.keys.goal(),
            Msg::ActuationGoal(ActuationGoal { id, kind }),
        )
    }

    /// Runs until goal `id` ends; returns its final state.
    fn run_until_end(&mut self, id: u64, max_ticks: u64) -> GoalState {
        for _ in 0..max_ticks {
            if let Some(end) = self.end_of(id) {
                return end;
            }
            self.step(vec![]);
        }
        self.end_of(id)
            .unwrap_or_else(|| panic!("goal {id} still running at {:?}", self.pose))
    }

    fn end_of(&self, id: u64) -> Option<GoalState> {
        self.statuses
            .iter()
            .find(|(_, s)| s.goal_id == id && s.state != GoalState::Active)
            .map(|(_, s)| s.state.clone())
    }

    fn states_of(&self, id: u64) -> Vec<GoalState> {
        self.statuses
            .iter()
            .filter(|(_, s)| s.goal_id == id)
            .map(|(_, s)| s.state.clone())
            .collect()
    }

    fn assert_within_limits(&self) {
        let f = &self.params.fetch;
        let dt = self.params.sim.dt;
        for w in self.cmds.windows(2) {
            assert!(w[1].linear.abs() <= f.max_linear + 1e-9);
            assert!(w[1].angular.abs() <= f.max_angular + 1e-9);
            assert!((w[1].linear - w[0].linear).abs() <= f.accel_linear * dt + 1e-9);
            assert!((w[1].angular - w[0].angular).abs() <= f.accel_angular * dt + 1e-9);
        }
    }
}

fn observation(objects: Vec<ObservedObject>, container_view: Option<(u32, bool)>) -> Msg {
    Msg::ObjectObservations(ObjectObservations {
        stamp: 0.0,
        robot: Pose2::default(),
        objects,
        container_view,
    })
}

fn cabinet(open: bool) -> ObservedObject {
    ObservedObject {
        instance: 7,
        category: "cabinet".into(),
        bbox: Aabb3 {
            min: [4.0, 2.0, 0.0],
            max: [4.6, 2.5, 0.9],
        },
        openable: true,
        open,
        pixels: 300,
        seen: true,
    }
}

#[test]
fn navigate_reaches_the_point_within_limits_and_reports_driven() {
    let mut h = Harness::new(straight([0.0, 0.0]));
    let goal = h.goal(
        1,
        GoalKind::Navigate {
            target: [3.0, -1.5],
            tolerance: 0.2,
        },
    );
    h.step(vec![goal]);
    assert_eq!(h.run_until_end(1, 400), GoalState::Succeeded);
    assert_eq!(
        h.states_of(1),
        vec![GoalState::Active, GoalState::Succeeded]
    );
    assert!(h.pose.distance_to([3.0, -1.5]) <= 0.2, "{:?}", h.pose);
    let driven = h.statuses.last().unwrap().1.driven;
    assert!(driven > 3.0 && driven < 3.8, "driven {driven}");
    // Idle afterwards: the base brakes to a standstill and stays there.
    for _ in 0..40 {
        h.step(vec![]);
    }
    assert_eq!(*h.cmds.last().unwrap(), CmdVel::default());
    h.assert_within_limits();
}

#[test]
fn navigate_fails_when_there_is_no_path() {
    let mut h = Harness::new(Box::new(|_| PathReply::none()));
    let goal = h.goal(
        4,
        GoalKind::Navigate {
            target: [3.0, 0.0],
            tolerance: 0.2,
        },
    );
    h.step(vec![goal]);
    let end = h.run_until_end(4, 1);
    assert!(
        matches!(&end, GoalState::Failed(r) if r.starts_with("no path")),
        "{end:?}"
    );
    assert_eq!(h.cmds.last(), Some(&CmdVel::default()));
}

#[test]
fn a_stuck_base_fails_with_no_progress_after_replanning() {
    let mut h = Harness::new(straight([0.0, 0.0]));
    h.stuck = true;
    let goal = h.goal(
        2,
        GoalKind::Navigate {
            target: [5.0, 0.0],
            tolerance: 0.2,
        },
    );
    h.step(vec![goal]);
    let end = h.run_until_end(2, 300);
    assert_eq!(end, GoalState::Failed("no progress".into()));
    // Ended after the stall timeout (12 s), replanning every 2 s meanwhile.
    let ended = h.statuses.last().unwrap().0;
    assert!((115..=125).contains(&ended), "ended at {ended}");
    assert!(h.port.queries >= 6, "{} queries", h.port.queries);
}

#[test]
fn open_fails_cleanly_when_no_open_observation_arrives() {
    let mut h = Harness::new(straight([0.0, 0.0]));
    let goal = h.goal(3, GoalKind::Open { instance: 7 });
    h.step(vec![
        goal,
        (h.keys.objects(), observation(vec![cabinet(false)], None)),
    ]);
    let end = h.run_until_end(3, 100);
    assert_eq!(end, GoalState::Failed("open failed".into()));
    assert_eq!(
        h.states_of(3),
        vec![GoalState::Active, GoalState::Failed("open failed".into())]
    );
    assert_eq!(
        h.articulations,
        vec![Articulate {
            instance: 7,
            action: ArticulateAction::Open
        }]
    );
    // The base never moved, and the node carries on publishing zero velocities.
    for _ in 0..5 {
        h.step(vec![]);
    }
    assert!(h.cmds.iter().all(|c| *c == CmdVel::default()));
    assert_eq!(h.articulations.len(), 1);
}

#[test]
fn open_succeeds_when_the_object_is_shown_open() {
    for msg in [
        observation(vec![], Some((7, true))),
        observation(vec![cabinet(true)], None),
    ] {
        let mut h = Harness::new(straight([0.0, 0.0]));
        let goal = h.goal(3, GoalKind::Open { instance: 7 });
        h.step(vec![goal]);
        h.step(vec![]);
        // A view of another container, or this one closed, proves nothing.
        h.step(vec![(
            h.keys.objects(),
            observation(vec![], Some((8, true))),
        )]);
        assert_eq!(h.end_of(3), None);
        h.step(vec![(h.keys.objects(), msg)]);
        assert_eq!(h.end_of(3), Some(GoalState::Succeeded));
        assert_eq!(h.articulations.len(), 1);
    }
}

#[test]
fn reach_stops_within_reach_facing_the_object() {
    // Mapping would lead to the free cell next to the cabinet's front.
    let mut h = Harness::new(straight([3.6, 2.25]));
    h.step(vec![(
        h.keys.objects(),
        observation(vec![cabinet(false)], None),
    )]);
    let goal = h.goal(5, GoalKind::Reach { instance: 7 });
    h.step(vec![goal]);
    assert_eq!(h.run_until_end(5, 500), GoalState::Succeeded);
    let b = cabinet(false).bbox;
    let d = box_distance(&b, h.pose.xy());
    assert!(
        d <= h.params.fetch.reach,
        "{d} from the box at {:?}",
        h.pose
    );
    let c = b.centre();
    let bearing = (c[1] - h.pose.y).atan2(c[0] - h.pose.x);
    assert!(crate::controller::wrap(bearing - h.pose.yaw).abs() < 0.15);
    h.assert_within_limits();
}

#[test]
fn turn_rotates_by_the_full_angle() {
    let mut h = Harness::new(straight([0.0, 0.0]));
    let goal = h.goal(
        1,
        GoalKind::Turn {
            angle: std::f64::consts::TAU,
        },
    );
    h.step(vec![goal]);
    assert_eq!(h.run_until_end(1, 300), GoalState::Succeeded);
    let turned: f64 = h.cmds.iter().map(|c| c.angular * h.params.sim.dt).sum();
    assert!(
        (turned - std::f64::consts::TAU).abs() < 0.15,
        "turned {turned}"
    );
    assert!(h.statuses.last().unwrap().1.driven.abs() < 1e-9);
}

#[test]
fn a_new_goal_preempts_and_stop_brakes_within_limits() {
    let mut h = Harness::new(straight([0.0, 0.0]));
    let goal = h.goal(
        1,
        GoalKind::Navigate {
            target: [10.0, 0.0],
            tolerance: 0.2,
        },
    );
    h.step(vec![goal]);
    for _ in 0..40 {
        h.step(vec![]);
    }
    assert!(h.applied.linear > 0.5);
    // Re-sending the same goal changes nothing.
    let same = h.goal(
        1,
        GoalKind::Navigate {
            target: [10.0, 0.0],
            tolerance: 0.2,
        },
    );
    h.step(vec![same]);
    assert_eq!(h.states_of(1), vec![GoalState::Active]);
    let stop = h.goal(2, GoalKind::Stop);
    h.step(vec![stop]);
    assert_eq!(
        h.states_of(1),
        vec![GoalState::Active, GoalState::Failed("preempted".into())]
    );
    assert_eq!(h.run_until_end(2, 100), GoalState::Succeeded);
    assert_eq!(*h.cmds.last().unwrap(), CmdVel::default());
    h.assert_within_limits();
}

#[test]
fn unexpected_messages_are_reported() {
    let mut h = Harness::new(straight([0.0, 0.0]));
    let mut ctx = Ctx::new(0, &mut h.port);
    let input = Input {
        key: h.keys.goal(),
        stamped: Stamped {
            tick: 0,
            seq: 0,
            source: "test".into(),
            msg: Msg::CmdVel(CmdVel::default()),
        },
    };
    assert!(matches!(
        h.node.on_input(&input, &mut ctx),
        Err(NodeError::Unexpected { .. })
    ));
}

#[test]
fn a_silent_planner_holds_the_base_and_the_goal_goes_on_when_it_is_heard_again() {
    let mut h = Harness::new(straight([0.0, 0.0]));
    let heard = |h: &Harness| {
        (
            h.keys.task_status(),
            Msg::TaskStatus(TaskStatus {
                state: TaskState::Running,
                steps: 1,
                reasoner_calls: 0,
                tokens: 0,
                fallbacks: 0,
            }),
        )
    };
    let goal = h.goal(
        1,
        GoalKind::Navigate {
            target: [8.0, 0.0],
            tolerance: 0.2,
        },
    );
    let status = heard(&h);
    h.step(vec![goal, status]);
    for _ in 0..30 {
        let status = heard(&h);
        h.step(vec![status]);
    }
    assert!(h.applied.linear > 0.2, "driving: {:?}", h.applied);
    // Silent: after `planner_silence` the base brakes within its limits to a standstill.
    let dt = h.params.sim.dt;
    let silence = (Tuning::default().planner_silence / dt).round() as u64;
    let f = &h.params.fetch;
    let braking = (h.applied.linear.abs() / (f.accel_linear * dt))
        .max(h.applied.angular.abs() / (f.accel_angular * dt))
        .ceil() as u64;
    for _ in 0..silence + braking + 2 {
        h.step(vec![]);
    }
    assert_eq!(h.applied, CmdVel::default());
    // It stays held far past the stall limit, and the goal neither ends nor fails.
    let held_at = h.pose;
    let long = (2.0 * Tuning::default().stall_fail / dt) as u64;
    for _ in 0..long {
        h.step(vec![]);
    }
    assert_eq!(h.pose, held_at);
    assert_eq!(h.end_of(1), None, "{:?}", h.statuses);
    // Heard again: the same goal goes on to its end.
    let mut end = None;
    for _ in 0..400 {
        let status = heard(&h);
        h.step(vec![status]);
        end = h.end_of(1);
        if end.is_some() {
            break;
        }
    }
    assert_eq!(end, Some(GoalState::Succeeded));
    assert!(h.pose.distance_to([8.0, 0.0]) <= 0.2, "{:?}", h.pose);
    h.assert_within_limits();
}

#[test]
fn a_goal_sent_again_is_not_done_again_and_a_finished_one_is_told_again() {
    let mut h = Harness::new(straight([0.0, 0.0]));
    let goal = h.goal(
        1,
        GoalKind::Navigate {
            target: [1.0, 0.0],
            tolerance: 0.1,
        },
    );
    h.step(vec![goal.clone()]);
    // Sent again while running: still the one goal, one Active.
    for _ in 0..5 {
        h.step(vec![goal.clone()]);
    }
    assert_eq!(h.states_of(1), vec![GoalState::Active]);
    assert_eq!(h.run_until_end(1, 400), GoalState::Succeeded);
    let queries = h.port.queries;
    let at = h.pose;
    // Sent again after it ended (its end lost on the way): the same end again, no new
    // path, no motion.
    h.step(vec![goal]);
    h.step(vec![]);
    assert_eq!(
        h.states_of(1),
        vec![
            GoalState::Active,
            GoalState::Succeeded,
            GoalState::Succeeded
        ]
    );
    assert_eq!(h.port.queries, queries);
    assert!(at
        .xy()
        .iter()
        .zip(h.pose.xy())
        .all(|(a, b)| (a - b).abs() < 0.05));
}
