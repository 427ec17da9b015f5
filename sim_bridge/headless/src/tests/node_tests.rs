use cmar_msgs::{CmdVel, Keys, Msg, Pose2, SimControl, SimReply};
use cmar_node::lockstep::StepOutcome;
use cmar_node::{Ctx, Input, Lockstep, Node, NodeError, NodeSpec, Params, Role};

use crate::episode::Episode;
use crate::geom2::wrap_angle;
use crate::node::SimNode;

/// Actuation stand-in: publishes one fixed command every tick, whatever it hears.
struct Driver {
    keys: Keys,
    cmd: CmdVel,
}

impl Node for Driver {
    fn spec(&self) -> NodeSpec {
        NodeSpec::new("driver", Role::Robot)
            .subscribe(self.keys.odom())
            .publish(self.keys.cmd_vel())
    }
    fn on_input(&mut self, _input: &Input, _ctx: &mut Ctx<'_>) -> Result<(), NodeError> {
        Ok(())
    }
    fn on_tick(&mut self, ctx: &mut Ctx<'_>) -> Result<(), NodeError> {
        ctx.publish(self.keys.cmd_vel(), Msg::CmdVel(self.cmd));
        Ok(())
    }
}

fn hallway_episode() -> Episode {
    let scene = match crate::fixture_house() {
        Ok(s) => s,
        Err(e) => panic!("{e}"),
    };
    Episode::new(scene, Pose2::new(1.0, 5.6, 0.0), "mug", 0)
}

fn lockstep(params: &Params, episode: Option<Episode>, cmd: CmdVel) -> (Lockstep, Keys) {
    let keys = Keys::new(&params.robot.id).expect("valid id");
    let sim = match episode {
        Some(ep) => SimNode::with_episode(params.clone(), ep),
        None => SimNode::new(params.clone()),
    }
    .expect("sim node");
    let driver = Driver {
        keys: keys.clone(),
        cmd,
    };
    let ls =
        Lockstep::new(vec![Box::new(sim), Box::new(driver)], &keys.sim_all()).expect("valid graph");
    (ls, keys)
}

#[test]
fn publishes_odom_every_tick_and_frames_by_the_render_rule() {
    let params = Params::default();
    let cmd = CmdVel {
        linear: 0.5,
        angular: 0.0,
    };
    let (mut ls, keys) = lockstep(&params, Some(hallway_episode()), cmd);
    let odom_tap = ls.tap(&keys.odom());
    let frame_tap = ls.tap(&keys.head_camera_frame());
    let task_tap = ls.tap(&keys.task_request());
    let n = 60;
    for k in 0..n {
        assert_eq!(ls.step(), StepOutcome::Ticked(k));
    }
    assert_eq!(ls.errors(), 0);
    let odom: Vec<(u64, Pose2)> = ls
        .drain_tap(odom_tap)
        .iter()
        .map(|i| match i.msg() {
            Msg::Odometry(o) => (i.stamped.tick, o.pose),
            other => panic!("odom carried {:?}", other.schema()),
        })
        .collect();
    assert_eq!(odom.len(), n as usize);
    assert!(odom.iter().enumerate().all(|(k, (t, _))| *t == k as u64));
    let moved = odom[n as usize - 1].1.x - odom[0].1.x;
    assert!(
        moved > 1.0,
        "the driver should have moved the robot, moved {moved}"
    );
    // Replay the render rule on the odometry to predict the frame ticks.
    let c = &params.camera;
    let mut expected = vec![0u64];
    let mut last = odom[0].1;
    for (t, pose) in &odom[1..] {
        let turned = wrap_angle(pose.yaw - last.yaw).abs().to_degrees();
        if last.distance_to(pose.xy()) >= c.render_every_m || turned >= c.render_every_deg {
            expected.push(*t);
            last = *pose;
        }
    }
    let frames = ls.drain_tap(frame_tap);
    let ticks: Vec<u64> = frames.iter().map(|i| i.stamped.tick).collect();
    assert_eq!(ticks, expected);
    assert!(expected.len() > 3);
    for f in &frames {
        let Msg::CameraFrame(f) = f.msg() else {
            panic!("frame key carried another schema")
        };
        assert!(f.check_shape().is_ok());
    }
    let tasks = ls.drain_tap(task_tap);
    assert_eq!(tasks.len(), 1);
    assert_eq!(tasks[0].stamped.tick, 0);
    let Ok(Msg::GroundTruth(gt)) = ls.query(&keys.ground_truth(), None) else {
        panic!("ground truth query failed")
    };
    assert_eq!(gt.tick, n - 1);
    assert!((gt.distance_travelled - moved).abs() < 0.2);
    assert_eq!(gt.collisions, 0);
    assert!(gt.shortest_path.is_some_and(|l| l > 0.0));
    assert!(!gt.target_seen);
}

#[test]
fn reset_stop_and_max_ticks_drive_the_idle_state() {
    let mut params = Params::default();
    params.sim.max_ticks = 5;
    let (mut ls, keys) = lockstep(&params, None, CmdVel::default());
    assert_eq!(
        ls.step(),
        StepOutcome::Idle,
        "a fresh bridge waits for a reset"
    );
    let bad = Msg::SimControl(SimControl::Reset {
        episode_json: "{\"scene\": 3}".into(),
    });
    match ls.query(&keys.sim_control(), Some(bad)) {
        Ok(Msg::SimReply(SimReply::Error(reason))) => assert!(reason.contains("scene"), "{reason}"),
        other => panic!("expected an error reply, got {other:?}"),
    }
    let good = Msg::SimControl(SimControl::Reset {
        episode_json: hallway_episode().to_json(),
    });
    assert_eq!(
        ls.query(&keys.sim_control(), Some(good)),
        Ok(Msg::SimReply(SimReply::Ok))
    );
    for k in 0..4 {
        assert_eq!(ls.step(), StepOutcome::Ticked(k));
    }
    assert_eq!(ls.step(), StepOutcome::Stopped(4));
    assert_eq!(ls.step(), StepOutcome::Idle);
    // A wrong message on a queryable is an error value, not a panic.
    assert!(ls
        .query(&keys.sim_control(), Some(Msg::CmdVel(CmdVel::default())))
        .is_err());
    let good = Msg::SimControl(SimControl::Reset {
        episode_json: hallway_episode().to_json(),
    });
    assert!(ls.query(&keys.sim_control(), Some(good)).is_ok());
    assert_eq!(ls.step(), StepOutcome::Ticked(5));
    let stop = Msg::SimControl(SimControl::Stop);
    assert_eq!(
        ls.query(&keys.sim_control(), Some(stop)),
        Ok(Msg::SimReply(SimReply::Ok))
    );
    assert_eq!(ls.step(), StepOutcome::Idle);
}

#[test]
fn bad_inputs_are_errors_and_container_views_follow_reach_and_open() {
    let params = Params::default();
    let mut ep = hallway_episode();
    // In front of the kitchen drawers (fronts face +x), facing them.
    ep.start = Pose2::new(1.05, 1.3, std::f64::consts::PI);
    let mut sim = SimNode::with_episode(params.clone(), ep).expect("sim node");
    let keys = Keys::new(&params.robot.id).expect("id");
    let drawer = {
        let w = sim.world().expect("running");
        let i = w.scene().object_index("kitchen_drawer_1").expect("drawer");
        w.ids().id(crate::Entity::Object(i))
    };
    struct NoQueries;
    impl cmar_node::QueryPort for NoQueries {
        fn query(
            &mut self,
            key: &str,
            _r: Option<Msg>,
            _t: u64,
        ) -> Result<Msg, cmar_node::QueryError> {
            Err(cmar_node::QueryError::NoServer(key.into()))
        }
        fn required_tick(&self, _key: &str, tick: u64) -> u64 {
            tick
        }
    }
    let mut port = NoQueries;
    let input = |key: String, msg: Msg| Input {
        key,
        stamped: cmar_msgs::Stamped {
            tick: 0,
            seq: 0,
            source: "t".into(),
            msg,
        },
    };
    let mut ctx = Ctx::new(0, &mut port);
    let nan = Msg::CmdVel(CmdVel {
        linear: f64::NAN,
        angular: 0.0,
    });
    assert!(sim.on_input(&input(keys.cmd_vel(), nan), &mut ctx).is_err());
    let wrong = Msg::SimReply(SimReply::Ok);
    assert!(sim
        .on_input(&input(keys.cmd_vel(), wrong), &mut ctx)
        .is_err());
    assert!(sim.on_tick(&mut ctx).is_ok());
    let views = |outs: &[(String, Msg)]| -> Vec<cmar_msgs::ContainerView> {
        outs.iter()
            .filter(|(k, _)| *k == keys.container_view())
            .filter_map(|(_, m)| match m {
                Msg::ContainerView(v) => Some(v.clone()),
                _ => None,
            })
            .collect()
    };
    let first = views(&ctx.take_outputs());
    // Stopped next to the counter run: the counter shows the apple on it.
    assert!(first
        .iter()
        .any(|v| !v.opened && v.objects.iter().any(|o| o.category == "apple")));
    let open = Msg::Articulate(cmar_msgs::Articulate {
        instance: drawer,
        action: cmar_msgs::ArticulateAction::Open,
    });
    let mut ctx = Ctx::new(1, &mut port);
    assert!(sim
        .on_input(&input(keys.articulate(), open), &mut ctx)
        .is_ok());
    assert!(sim.on_tick(&mut ctx).is_ok());
    let second = views(&ctx.take_outputs());
    let v = second
        .iter()
        .find(|v| v.container == drawer)
        .expect("the drawer's view");
    assert!(v.opened && v.objects.iter().any(|o| o.category == "spoon"));
    // Nothing changed: no view is repeated.
    let mut ctx = Ctx::new(2, &mut port);
    assert!(sim.on_tick(&mut ctx).is_ok());
    assert!(views(&ctx.take_outputs()).is_empty());
    let gt = sim.ground_truth().expect("ground truth");
    assert_eq!(gt.object_interactions, 1);
    assert!(gt.seen.contains(&"spoon".to_string()) && gt.seen.contains(&"apple".to_string()));
    let mut sorted = gt.seen.clone();
    sorted.sort();
    assert_eq!(sorted, gt.seen);
}

#[test]
fn two_runs_of_one_episode_publish_the_same_messages() {
    let params = Params::default();
    let cmd = CmdVel {
        linear: 0.4,
        angular: 0.2,
    };
    let run = || {
        let ep = Episode::ios(hallway_episode().scene, "toothbrush", 11, &params.fetch)
            .expect("an episode");
        let (mut ls, keys) = lockstep(&params, Some(ep), cmd);
        let tap = ls.tap(&format!("{}/**", keys.root()));
        for _ in 0..30 {
            ls.step();
        }
        ls.drain_tap(tap)
    };
    let (a, b) = (run(), run());
    assert!(a.len() > 30);
    assert_eq!(a, b);
}
