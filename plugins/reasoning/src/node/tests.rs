//! Planner-node tests over the lockstep executor with a fake world and a fake actuation.

use crate::registry::{planner_by_name, UnknownPlanner};

use std::sync::Arc;

use cmar_msgs::{
    Aabb3, ActuationStatus, Frontier, FrontierKind, GoalKind, GoalState, Keys, MapTopology, Msg,
    ObjectObservations, ObservedObject, Odometry, PathReply, PathRequest, Pose2, TargetSpec,
    TaskKind, TaskRequest, TaskState, TaskStatus,
};
use cmar_node::{
    Ctx, Input, Lockstep, Node, NodeError, NodeSpec, Params, QueryError, QueryPort, Role,
};

use super::*;
use crate::planner::{Decision, PlanError};

fn keys() -> Keys {
    Keys::new("fetch").unwrap()
}

fn object(instance: u32, category: &str, seen: bool) -> ObservedObject {
    ObservedObject {
        instance,
        category: category.into(),
        bbox: Aabb3 {
            min: [2.0, 2.0, 0.0],
            max: [2.5, 2.5, 0.5],
        },
        openable: false,
        open: false,
        pixels: 80,
        seen,
    }
}

/// The world's paths to this object end short of it, as behind a closed door.
const BEHIND_A_CLOSED_DOOR: u32 = 13;

/// Publishes the task at tick 0, odometry and a topology every tick, scheduled object
/// observations, and serves straight-line paths.
struct World {
    keys: Keys,
    target: TargetSpec,
    observations: Vec<(u64, Vec<ObservedObject>)>,
}

impl World {
    /// An apple search in a world that shows nothing.
    fn seeing_nothing() -> Self {
        World {
            keys: keys(),
            target: TargetSpec::Category("apple".into()),
            observations: vec![],
        }
    }
}

impl Node for World {
    fn spec(&self) -> NodeSpec {
        NodeSpec::new("world", Role::Bridge)
            .publish(self.keys.task_request())
            .publish(self.keys.odom())
            .publish(self.keys.topology())
            .publish(self.keys.objects())
            .serve(self.keys.path())
    }
    fn on_input(&mut self, _: &Input, _: &mut Ctx<'_>) -> Result<(), NodeError> {
        Ok(())
    }
    fn on_tick(&mut self, ctx: &mut Ctx<'_>) -> Result<(), NodeError> {
        let tick = ctx.tick();
        if tick == 0 {
            ctx.publish(
                self.keys.task_request(),
                Msg::TaskRequest(TaskRequest {
                    task: TaskKind::Ios,
                    target: self.target.clone(),
                    step_limit: 50,
                }),
            );
        }
        ctx.publish(
            self.keys.odom(),
            Msg::Odometry(Odometry {
                stamp: tick as f64 * 0.1,
                ..Default::default()
            }),
        );
        let frontiers = (0..3)
            .map(|i| Frontier {
                id: i,
                centre: [1.0 + i as f64, tick as f64],
                cells: 5,
                kind: FrontierKind::Within,
                room: None,
            })
            .collect();
        ctx.publish(
            self.keys.topology(),
            Msg::MapTopology(Arc::new(MapTopology {
                frontiers,
                ..Default::default()
            })),
        );
        for (_, objects) in self.observations.iter().filter(|(t, _)| *t == tick) {
            ctx.publish(
                self.keys.objects(),
                Msg::ObjectObservations(ObjectObservations {
                    stamp: tick as f64 * 0.1,
                    robot: Pose2::default(),
                    objects: objects.clone(),
                    container_view: None,
                }),
            );
        }
        Ok(())
    }
    fn on_query(&mut self, _: &str, req: Option<&Msg>, _: Option<u64>) -> Result<Msg, NodeError> {
        let Some(Msg::PathRequest(PathRequest { from, goal })) = req else {
            return Err(NodeError::Failed("not a path request".into()));
        };
        let length = match goal {
            PathGoal::Point(p) => {
                Some(((p[0] - from[0]).powi(2) + (p[1] - from[1]).powi(2)).sqrt())
            }
            PathGoal::Object(_) => Some(3.0),
        };
        Ok(Msg::PathReply(PathReply {
            length,
            waypoints: vec![],
            reaches: *goal != PathGoal::Object(BEHIND_A_CLOSED_DOOR),
        }))
    }
}

/// Ends every goal at once with a fixed outcome.
struct FakeActuation {
    keys: Keys,
    outcome: GoalState,
    goals: Vec<u64>,
}

impl Node for FakeActuation {
    fn spec(&self) -> NodeSpec {
        NodeSpec::new("actuation", Role::Robot)
            .subscribe(self.keys.goal())
            .publish(self.keys.actuation_status())
    }
    fn on_input(&mut self, input: &Input, _: &mut Ctx<'_>) -> Result<(), NodeError> {
        if let Msg::ActuationGoal(g) = input.msg() {
            self.goals.push(g.id);
        }
        Ok(())
    }
    fn on_tick(&mut self, ctx: &mut Ctx<'_>) -> Result<(), NodeError> {
        for goal_id in std::mem::take(&mut self.goals) {
            for state in [GoalState::Active, self.outcome.clone()] {
                ctx.publish(
                    self.keys.actuation_status(),
                    Msg::ActuationStatus(ActuationStatus {
                        goal_id,
                        state,
                        driven: 0.0,
                    }),
                );
            }
        }
        Ok(())
    }
}

/// Never finds anything: always explores somewhere new.
struct Wanderer {
    calls: u32,
}

impl Planner for Wanderer {
    fn name(&self) -> &str {
        "wanderer"
    }
    fn decide(&mut self, _: &Belief, _: &mut dyn PathOracle) -> Result<Decision, PlanError> {
        self.calls += 1;
        Ok(Decision::new(
            Action::Explore {
                centre: [self.calls as f64, 0.0],
            },
            "wandering",
        ))
    }
}

/// Always opens the same object.
struct Opener;

impl Planner for Opener {
    fn name(&self) -> &str {
        "opener"
    }
    fn decide(&mut self, _: &Belief, _: &mut dyn PathOracle) -> Result<Decision, PlanError> {
        Ok(Decision::new(Action::Open { instance: 7 }, "open it"))
    }
}

struct Run {
    statuses: Vec<(u64, TaskStatus)>,
    goals: Vec<(u64, cmar_msgs::ActuationGoal)>,
    plans: usize,
}

fn run(world: World, planner: Box<dyn Planner>, outcome: GoalState, ticks: u64) -> Run {
    let node = PlannerNode::new(keys(), &Params::default(), planner);
    run_node(world, node, outcome, ticks)
}

fn run_node(world: World, node: PlannerNode, outcome: GoalState, ticks: u64) -> Run {
    let k = keys();
    let nodes: Vec<Box<dyn Node>> = vec![
        Box::new(world),
        Box::new(node),
        Box::new(FakeActuation {
            keys: k.clone(),
            outcome,
            goals: vec![],
        }),
    ];
    let mut ls = Lockstep::new(nodes, &k.sim_all()).unwrap();
    let status_tap = ls.tap(&k.task_status());
    let goal_tap = ls.tap(&k.goal());
    let plan_tap = ls.tap(&k.plan());
    for _ in 0..ticks {
        ls.step();
    }
    assert_eq!(ls.errors(), 0);
    let statuses = ls
        .drain_tap(status_tap)
        .into_iter()
        .filter_map(|i| match i.stamped.msg {
            Msg::TaskStatus(s) => Some((i.stamped.tick, s)),
            _ => None,
        })
        .collect();
    let goals = ls
        .drain_tap(goal_tap)
        .into_iter()
        .filter_map(|i| match i.stamped.msg {
            Msg::ActuationGoal(g) => Some((i.stamped.tick, g)),
            _ => None,
        })
        .collect();
    Run {
        statuses,
        goals,
        plans: ls.drain_tap(plan_tap).len(),
    }
}

#[test]
fn ends_done_the_tick_a_matching_object_is_seen() {
    let world = World {
        keys: keys(),
        target: TargetSpec::Category("CoffeeMaker".into()),
        observations: vec![
            (3, vec![object(42, "coffee_maker", false)]),
            (
                9,
                vec![object(5, "table", true), object(42, "Coffee Maker", true)],
            ),
        ],
    };
    let r = run(
        world,
        Box::new(Wanderer { calls: 0 }),
        GoalState::Succeeded,
        20,
    );
    // One status per tick from the request on; Running up to tick 8, Done from tick 9.
    assert_eq!(r.statuses.len(), 20);
    for (tick, s) in &r.statuses {
        if *tick < 9 {
            assert_eq!(s.state, TaskState::Running, "tick {tick}");
        } else {
            assert_eq!(
                s.state,
                TaskState::Done { instance: Some(42) },
                "tick {tick}"
            );
        }
    }
    // The robot is stopped at the same tick, and nothing is sent after.
    let last = r.goals.last().unwrap();
    assert_eq!((last.0, &last.1.kind), (9, &GoalKind::Stop));
    assert!(r.goals.iter().filter(|(t, _)| *t >= 9).count() == 1);
    // The first goal is the initial look-around.
    assert_eq!(r.goals[0].1.kind, GoalKind::Turn { angle: TAU });
}

#[test]
fn an_instruction_is_grounded_by_the_reasoner_and_met_when_a_match_is_seen() {
    use crate::cmar::tests::StubReasoner;
    let world = |observations| World {
        keys: keys(),
        target: TargetSpec::Instruction("I am thirsty, find me a drink".into()),
        observations,
    };
    let seen = vec![
        (3, vec![object(5, "door", true), object(6, "sofa", true)]),
        (7, vec![object(42, "Milk", true)]),
    ];
    // The stub satisfies instructions with the names it ranks at 0.5 or more.
    let stub = StubReasoner {
        containers: vec![],
        p: vec![("Milk", 0.9)],
    };
    let node = PlannerNode::new(keys(), &Params::default(), Box::new(Wanderer { calls: 0 }))
        .with_grounding(Arc::new(stub));
    let r = run_node(world(seen.clone()), node, GoalState::Succeeded, 12);
    for (tick, s) in &r.statuses {
        let want = match *tick < 7 {
            true => TaskState::Running,
            false => TaskState::Done { instance: Some(42) },
        };
        assert_eq!(s.state, want, "tick {tick}");
    }
    // Without a reasoner nothing could ever match: the task fails at once, saying why.
    let r = run(
        world(seen),
        Box::new(Wanderer { calls: 0 }),
        GoalState::Succeeded,
        3,
    );
    let (_, last) = r.statuses.last().unwrap();
    assert!(
        matches!(&last.state, TaskState::Failed(why) if why.contains("reasoner")),
        "{last:?}"
    );
}

#[test]
fn a_planner_that_finds_nothing_ends_at_the_step_limit() {
    let world = World {
        keys: keys(),
        target: TargetSpec::Category("apple".into()),
        observations: vec![(2, vec![object(1, "banana", true)])],
    };
    let r = run(
        world,
        Box::new(Wanderer { calls: 0 }),
        GoalState::Succeeded,
        200,
    );
    let (_, last) = r.statuses.last().unwrap();
    assert_eq!(last.state, TaskState::Failed("step limit".into()));
    assert_eq!(last.steps, 50);
    assert_eq!(r.plans, 50);
    // Goal ids strictly increase: turn, 50 navigations, stop.
    assert_eq!(r.goals.len(), 52);
    assert!(r.goals.windows(2).all(|w| w[0].1.id < w[1].1.id));
    assert_eq!(r.goals.last().unwrap().1.kind, GoalKind::Stop);
    // Terminal states stay.
    let first_terminal = r
        .statuses
        .iter()
        .position(|(_, s)| s.state.is_terminal())
        .unwrap();
    assert!(r.statuses[first_terminal..]
        .iter()
        .all(|(_, s)| s.state == last.state));
}

/// Gives up at once, saying what the oracle answered for objects 12 and 13.
struct Prober;

impl Planner for Prober {
    fn name(&self) -> &str {
        "prober"
    }
    fn decide(
        &mut self,
        belief: &Belief,
        oracle: &mut dyn PathOracle,
    ) -> Result<Decision, PlanError> {
        let from = belief.robot.xy();
        let near = oracle.length(from, &PathGoal::Object(12))?;
        let behind = oracle.length(from, &PathGoal::Object(BEHIND_A_CLOSED_DOOR))?;
        Ok(Decision::new(
            Action::GiveUp(format!("{near:?} {behind:?}")),
            "probe",
        ))
    }
}

#[test]
fn an_object_whose_path_ends_short_of_it_is_unreachable_to_planners() {
    let world = World::seeing_nothing();
    let r = run(world, Box::new(Prober), GoalState::Succeeded, 10);
    let (_, last) = r.statuses.last().unwrap();
    assert_eq!(last.state, TaskState::Failed("Some(3.0) None".into()));
}

#[test]
fn consecutive_failures_end_the_task_and_blacklist_targets() {
    let world = World::seeing_nothing();
    let r = run(
        world,
        Box::new(GreedyPlanner::new()),
        GoalState::Failed("stuck".into()),
        100,
    );
    let (_, last) = r.statuses.last().unwrap();
    assert!(
        matches!(&last.state, TaskState::Failed(reason) if reason.contains("3 consecutive failures")),
        "{:?}",
        last.state
    );
    assert_eq!(last.steps, 3);
    // Each failed frontier was blacklisted, so greedy never tried the same one twice.
    let targets: Vec<[f64; 2]> = r
        .goals
        .iter()
        .filter_map(|(_, g)| match g.kind {
            GoalKind::Navigate { target, .. } => Some(target),
            _ => None,
        })
        .collect();
    assert_eq!(targets.len(), 3);
    for (i, a) in targets.iter().enumerate() {
        for b in &targets[i + 1..] {
            assert!((a[0] - b[0]).hypot(a[1] - b[1]) > Blacklist::POINT_RADIUS);
        }
    }
}

#[test]
fn open_becomes_reach_then_open() {
    let world = World::seeing_nothing();
    let r = run(world, Box::new(Opener), GoalState::Succeeded, 8);
    let kinds: Vec<&GoalKind> = r.goals.iter().map(|(_, g)| &g.kind).collect();
    assert_eq!(kinds[1], &GoalKind::Reach { instance: 7 });
    assert_eq!(kinds[2], &GoalKind::Open { instance: 7 });
}

struct NoPort;

impl QueryPort for NoPort {
    fn query(&mut self, key: &str, _: Option<Msg>, _: u64) -> Result<Msg, QueryError> {
        Err(QueryError::NoServer(key.into()))
    }
    fn required_tick(&self, _: &str, tick: u64) -> u64 {
        tick
    }
}

fn input(key: String, tick: u64, msg: Msg) -> Input {
    Input {
        key,
        stamped: cmar_msgs::Stamped {
            tick,
            seq: 0,
            source: "test".into(),
            msg,
        },
    }
}

fn goals_of(outputs: &[(String, Msg)]) -> Vec<cmar_msgs::ActuationGoal> {
    outputs
        .iter()
        .filter_map(|(_, m)| match m {
            Msg::ActuationGoal(g) => Some(g.clone()),
            _ => None,
        })
        .collect()
}

fn wandering(k: &Keys) -> PlannerNode {
    let wanderer = Box::new(Wanderer { calls: 0 });
    PlannerNode::new(k.clone(), &Params::default(), wanderer)
}

/// A search for an apple within 5 steps, with an empty map.
fn apple_request(k: &Keys) -> Vec<Input> {
    let req = Msg::TaskRequest(TaskRequest {
        task: TaskKind::Ios,
        target: TargetSpec::Category("apple".into()),
        step_limit: 5,
    });
    let topo = Msg::MapTopology(Arc::new(MapTopology::default()));
    vec![
        input(k.task_request(), 0, req),
        input(k.topology(), 0, topo),
    ]
}

#[test]
fn statuses_of_old_goals_are_ignored() {
    let k = keys();
    let mut node = wandering(&k);
    let mut port = NoPort;
    let mut tick = |node: &mut PlannerNode, t: u64, inputs: Vec<Input>| {
        let mut ctx = Ctx::new(t, &mut port);
        for i in &inputs {
            node.on_input(i, &mut ctx).unwrap();
        }
        node.on_tick(&mut ctx).unwrap();
        ctx.take_outputs()
    };
    let out = tick(&mut node, 0, apple_request(&k));
    let turn = goals_of(&out);
    assert_eq!(turn.len(), 1);
    // A status for an unknown goal changes nothing: no decision, no new goal.
    let stale = Msg::ActuationStatus(ActuationStatus {
        goal_id: turn[0].id + 10,
        state: GoalState::Succeeded,
        driven: 0.0,
    });
    let out = tick(&mut node, 1, vec![input(k.actuation_status(), 1, stale)]);
    assert!(goals_of(&out).is_empty());
    // The real one starts the first step.
    let done = Msg::ActuationStatus(ActuationStatus {
        goal_id: turn[0].id,
        state: GoalState::Succeeded,
        driven: 0.0,
    });
    let out = tick(&mut node, 2, vec![input(k.actuation_status(), 2, done)]);
    let next = goals_of(&out);
    assert_eq!(next.len(), 1);
    assert!(next[0].id > turn[0].id);
    assert!(matches!(next[0].kind, GoalKind::Navigate { .. }));
    assert_eq!(node.task_state(), Some(&TaskState::Running));
}

#[test]
fn an_awaited_goal_goes_out_again_every_second_until_its_end_is_heard() {
    let k = keys();
    let mut node = wandering(&k);
    let mut port = NoPort;
    let mut tick = |node: &mut PlannerNode, t: u64, mut inputs: Vec<Input>| {
        let odom = Msg::Odometry(Odometry {
            stamp: t as f64 * 0.1,
            ..Default::default()
        });
        inputs.push(input(k.odom(), t, odom));
        let mut ctx = Ctx::new(t, &mut port);
        for i in &inputs {
            node.on_input(i, &mut ctx).unwrap();
        }
        node.on_tick(&mut ctx).unwrap();
        goals_of(&ctx.take_outputs())
    };
    let turn = tick(&mut node, 0, apple_request(&k));
    assert_eq!(turn.len(), 1);
    // Nothing heard of the turn (the goal or its end lost): the same goal again at 1 s,
    // 2 s, ..., and not in between.
    let mut again = Vec::new();
    for t in 1..=25 {
        for g in tick(&mut node, t, vec![]) {
            assert_eq!(g, turn[0]);
            again.push(t);
        }
    }
    assert_eq!(again, vec![10, 20]);
    // Its end heard: the next goal, and the turn is not sent again.
    let done = Msg::ActuationStatus(ActuationStatus {
        goal_id: turn[0].id,
        state: GoalState::Succeeded,
        driven: 0.0,
    });
    let next = tick(&mut node, 26, vec![input(k.actuation_status(), 26, done)]);
    assert_eq!(next.len(), 1);
    assert_ne!(next[0].id, turn[0].id);
    for t in 27..=40 {
        assert!(tick(&mut node, t, vec![])
            .iter()
            .all(|g| g.id == next[0].id));
    }
}

#[test]
fn unexpected_messages_are_reported_not_swallowed() {
    let k = keys();
    let mut node = PlannerNode::greedy(k.clone(), &Params::default());
    let mut port = NoPort;
    let mut ctx = Ctx::new(0, &mut port);
    let bad = input(k.odom(), 0, Msg::CmdVel(Default::default()));
    assert!(matches!(
        node.on_input(&bad, &mut ctx),
        Err(NodeError::Unexpected { .. })
    ));
}

#[test]
fn planners_are_found_by_name() {
    let p = Params::default();
    assert_eq!(
        planner_by_name("greedy", &p, None).unwrap().name(),
        "greedy"
    );
    assert_eq!(
        planner_by_name("random", &p, None).unwrap().name(),
        "random"
    );
    assert!(matches!(
        planner_by_name("oracle", &p, None),
        Err(UnknownPlanner::Unknown(_))
    ));
    // Reasoner-backed planners say what they lack.
    assert!(matches!(
        planner_by_name("cmar", &p, None),
        Err(UnknownPlanner::NoReasoner(..))
    ));
}

#[test]
fn a_restarted_planner_takes_back_its_objects_map_and_task_all_or_nothing() {
    let k = keys();
    let mut port = NoPort;
    let mut ctx = Ctx::new(0, &mut port);
    let mut before = PlannerNode::greedy(k.clone(), &Params::default());
    let request = TaskRequest {
        task: TaskKind::Ios,
        target: TargetSpec::Category("apple".into()),
        step_limit: 50,
    };
    let topology = MapTopology {
        explored_fraction: 0.25,
        ..Default::default()
    };
    for (key, msg) in [
        (k.task_request(), Msg::TaskRequest(request.clone())),
        (
            k.objects(),
            Msg::ObjectObservations(ObjectObservations {
                stamp: 0.1,
                robot: Pose2::default(),
                objects: vec![object(3, "fridge", true), object(4, "mug", false)],
                container_view: None,
            }),
        ),
        (k.topology(), Msg::MapTopology(Arc::new(topology.clone()))),
    ] {
        before.on_input(&input(key, 0, msg), &mut ctx).unwrap();
    }
    // The look-around goes out: the task has started.
    before.on_tick(&mut ctx).unwrap();
    let (version, bytes) = before.memory().expect("the planner keeps memory");

    let mut after = PlannerNode::greedy(k.clone(), &Params::default());
    let what = after.restore(version, &bytes).unwrap();
    assert!(what.starts_with("2 objects"), "{what}");
    assert_eq!(after.objects, before.objects);
    assert_eq!(after.topology.as_deref(), Some(&topology));
    let task = after.task.as_ref().expect("the task is restored");
    assert_eq!(task.request, request);
    assert!(
        matches!(task.phase, Phase::Ready),
        "goes on from its next decision"
    );
    assert!(
        after.next_goal > before.next_goal,
        "goal ids are never reused"
    );
    // Saving what was restored gives the same knowledge back.
    let mut again = PlannerNode::greedy(k.clone(), &Params::default());
    again.restore(version, &after.memory().unwrap().1).unwrap();
    assert_eq!(again.objects, before.objects);

    // Another version, or bytes cut short: refused, the node left as it was.
    let mut fresh = PlannerNode::greedy(k, &Params::default());
    let err = fresh.restore(version + 1, &bytes).unwrap_err().to_string();
    assert!(
        err.contains(&format!("version {}", version + 1))
            && err.contains(&format!("reads version {version}")),
        "{err}"
    );
    assert!(fresh.restore(version, &bytes[..bytes.len() - 3]).is_err());
    assert!(fresh.objects.is_empty() && fresh.task.is_none() && fresh.topology.is_none());
}
